"""Per-frame cost of the synthesis hot path: mapping + queue push + MLPG.

Prints the median and 99th percentile (microseconds per frame) of the
mapping (``StateMapping.map_weighted``, or ``map`` for the full engines)
plus one engine push, for three set-ups:

(a) the recipe's: 27 output statics (81 values) with HCopy regression
    windows ``regression_windows(2, 2)`` (delta +-2, acceleration +-4
    frames), 36 observed inputs, diagonal MLPG, P=20 C=1 F=0 — what the
    realtime reconstructor runs per frame;
(b) 24 output statics (72 values) with the HTS windows, 12 inputs (the
    issue's XMM comparison: 10 states, 12 inputs, 24 outputs), diagonal
    window engine and the recursive engine at F=0 and F=30 (SPTK's
    "30 frames" figure);
(c) full covariance: the window engine (``covariance="full"``) and
    :class:`RecursiveFullMLPG` for both set-ups.

Every set-up uses 10 random full-covariance states visited left to right
(~5 frames each).  Figures to compare (issue 6): XMM ~80-100 us/frame
without MLPG, SPTK recursive MLPG ~23 us/frame for 24 dims with 30
frames of past; the whole reconstructor should stay under ~80 us median.

With ``--model-dir DIR`` (a ``gaitkit train`` folder): also the whole
:class:`~gaitkit.realtime.reconstructor.Reconstructor` per frame (decoder,
mapping, queue, MLPG) on inputs drawn around the training mean.

With ``--walk``: also a quick end-to-end check on the HTK reference set
(``../shared/fixtures/htk``): the 4 test takes, states from HVite's forced
alignment, input Spine + arms statics, output the 12 leg statics; RMSE
(radians) of the synthesised legs with and without the mapping.

Measured (2026-12-13, the 2-core shared development machine, load
average ~3.8, ``OPENBLAS_NUM_THREADS=1 python tools/bench_synth.py
--frames 3000 --full-frames 300``; before = the synth package before the
speed-ups, same script), median / p99 in us:

=========================================  ===============  ===============
set-up                                     before           after
=========================================  ===============  ===============
(a) map + WindowMLPG diag P20 C1 F0        75.6 / 164       55.2 / 125
(a) map + RecursiveMLPG F0                 47.9 / 100       43.9 / 100
(b) map + WindowMLPG diag P20 C1 F0        37.7 / 83        29.8 / 72
(b) map + RecursiveMLPG F0 / F30           38.3 / 108       33.7 / 113
(c) (a) map + WindowMLPG full              4862 / 14311     4286 / 8408
(c) (a) map + RecursiveFullMLPG            2480 / 2845      1218 / 5295
(c) (b) map + WindowMLPG full              859 / 1053       878 / 1275
(c) (b) map + RecursiveFullMLPG            192 / 368        169 / 343
=========================================  ===============  ===============

The diagonal window engine's floor is LAPACK's band Cholesky (``dpbtrf``,
~45 ns per column idle, 27 x 21 columns with half-bandwidth 8, ~25 us
idle): every window is a new system, so it is factored at every frame;
the rest is two BLAS products (band, right-hand side), one ``dtbsv`` and
one division per dimension.

Usage: ``OPENBLAS_NUM_THREADS=1 python tools/bench_synth.py [--frames N]
[--seed S] [--only a,b,c] [--model-dir DIR] [--walk]`` (one BLAS thread
gives steadier tails on a shared machine; the script prints ``uptime``'s
load so figures can be compared).
"""
from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np

from gaitkit.hmm.model import Gaussian
from gaitkit.synth import (RecursiveFullMLPG, RecursiveMLPG, WindowMLPG, hts_windows,
                           regression_windows)
from gaitkit.synth.mapping import StateMapping, stacked_dims

WARMUP = 100


def make_mapping(n_states, nx, n_out, n_windows, rng, covariance):
    n = nx + n_windows * n_out
    gs = []
    for _ in range(n_states):
        a = rng.normal(size=(n, n))
        gs.append(Gaussian.from_covariance(rng.normal(size=n), a @ a.T / n + 0.5 * np.eye(n)))
    x_dims = np.arange(nx)
    y_dims = nx + stacked_dims(np.arange(n_out), n_out, n_windows)
    return StateMapping(gs, x_dims, y_dims, covariance=covariance, warn=False)


def time_engine(mapping, engine, states, xs):
    """Per-frame time (us) of map + push, as the reconstructor does it for
    diagonal engines (``map_weighted`` + ``push_weighted``) and as
    :class:`ReactiveSynthesiser` does it for full ones (``map`` + ``push``)."""
    times = np.empty(len(states))
    clock = time.perf_counter_ns
    full = mapping.covariance == "full"
    engine.reset()
    for i, (s, x) in enumerate(zip(states, xs)):
        t0 = clock()
        if full:
            m, p = mapping.map(s, x)
            engine.push(m, p)
        else:
            w, p = mapping.map_weighted(s, x)
            engine.push_weighted(w, p)
        times[i] = clock() - t0
    return times / 1000.0


def report(label, times):
    t = times[WARMUP:]
    print(f"  {label:<50s} median {np.median(t):8.1f} us   p99 {np.percentile(t, 99):8.1f} us",
          flush=True)


def setup(name, n_out, nx, wins, rng, frames, full_frames):
    n_states = 10
    map_d = make_mapping(n_states, nx, n_out, len(wins), rng, "diag")
    map_f = make_mapping(n_states, nx, n_out, len(wins), rng, "full")
    states = (np.arange(frames) // 5) % n_states
    xs = rng.normal(size=(frames, nx))
    print(f"({name}) {n_out} output statics x {len(wins)} windows "
          f"(reach {min(w.left for w in wins)}..{max(w.right for w in wins)}), "
          f"{nx} inputs, {n_states} states:", flush=True)
    return map_d, map_f, states, xs, min(frames, full_frames)


def bench_diag(label, map_d, wins, n_out, states, xs, recursive_lags=()):
    eng = WindowMLPG(wins, n_out, past=20, current=1, future=0)
    report(f"map_weighted + WindowMLPG diag P20 C1 F0 [{label}]",
           time_engine(map_d, eng, states, xs))
    for f in recursive_lags:
        eng = RecursiveMLPG(wins, n_out, future=f)
        report(f"map_weighted + RecursiveMLPG F{f} [{label}]", time_engine(map_d, eng, states, xs))
    clock = time.perf_counter_ns
    t = np.empty(len(states))
    for i, (s, x) in enumerate(zip(states, xs)):
        t0 = clock()
        map_d.map_weighted(s, x)
        t[i] = clock() - t0
    report(f"map_weighted alone [{label}]", t / 1000.0)


def bench_full(label, map_f, wins, n_out, states, xs):
    eng = WindowMLPG(wins, n_out, past=20, current=1, future=0, covariance="full")
    report(f"map + WindowMLPG full P20 C1 F0 [{label}]", time_engine(map_f, eng, states, xs))
    eng = RecursiveFullMLPG(wins, n_out, future=0)
    report(f"map + RecursiveFullMLPG F0 [{label}]", time_engine(map_f, eng, states, xs))


def bench_reconstructor(model_dir, frames, rng, engines=("window",), covariances=("diag",)):
    from gaitkit.realtime.reconstructor import Reconstructor, load_model_dir

    model_set, manifest, stats = load_model_dir(model_dir)
    in_static = manifest.input_static
    mean = stats.mean[in_static] if stats is not None else np.zeros(in_static.size)
    std = stats.std[in_static] if stats is not None else np.ones(in_static.size)
    xs = mean + 0.3 * std * rng.normal(size=(frames, in_static.size))
    print(f"whole reconstructor, {model_dir}: {in_static.size} inputs, "
          f"{manifest.output_static.size} output statics, {frames} frames", flush=True)
    clock = time.perf_counter_ns
    for engine in engines:
        for cov in covariances:
            rec = Reconstructor(model_set, manifest, engine=engine, covariance=cov)
            rec.reset()
            t = np.empty(frames)
            for i, x in enumerate(xs):
                t0 = clock()
                rec.push(x)
                t[i] = clock() - t0
            report(f"Reconstructor.push engine={engine} cov={cov}", t / 1000.0)


def walk_check(root):
    """RMSE of the reactive synthesis on the reference set's test takes."""
    from gaitkit.htk.label import find_labels, read_mlf
    from gaitkit.htk.mmf import read_mmf
    from gaitkit.htk.param import read_param
    from gaitkit.synth import ReactiveSynthesiser

    wins = regression_windows(2, 2)                     # config/hcopy_D_A.cfg
    x_dims = stacked_dims(range(9), 21, (0,))           # Spine, UpperArm_L/R statics
    y_dims = stacked_dims(range(9, 21), 21)             # legs: statics, deltas, accels
    takes = ["angry", "giant", "old", "sad"]
    for flavour, last in (("full", "hmm3"), ("diag", "hmm4")):
        ms = read_mmf([os.path.join(root, flavour, last, "hmmdefs")],
                      hmm_list=os.path.join(root, "lists", "models.list"))
        mlf = read_mlf(os.path.join(root, flavour, "hvite", "align_states.mlf"))
        maps = {"mapping, diag MLPG": StateMapping.from_model_set(ms, x_dims, y_dims),
                "mapping, full MLPG": StateMapping.from_model_set(ms, x_dims, y_dims,
                                                                  covariance="full"),
                "no mapping (state means)": StateMapping.from_model_set(
                    ms, x_dims, y_dims, condition=False)}
        print(f"walk check, {flavour} models ({last}), forced-alignment states, "
              f"RMSE of the 12 leg statics in rad (mean over 4 test takes):")
        for label, m in maps.items():
            for future in (0, 5):
                errs = []
                for take in takes:
                    name = f"param/USER_D_A/dataset-1_walk_{take}_002.htk"
                    data = read_param(os.path.join(root, name)).data.astype(np.float64)
                    idx, model = [], None
                    for lab in find_labels(name, mlfs=[mlf], label_ext="rec").labels:
                        if lab.aux:
                            model = lab.aux[0].name
                        k = int(lab.name[lab.name.index("[") + 1:-1])
                        n = round(lab.end / 333333) - round(lab.start / 333333)
                        idx += [m.index(model, k)] * n
                    syn = ReactiveSynthesiser(m, wins, past=20, current=1, future=future)
                    out = np.concatenate([syn.push(i, data[t, x_dims]) for t, i in enumerate(idx)]
                                         + [syn.flush()])
                    errs.append(np.sqrt(np.mean((out - data[:, 9:21]) ** 2)))
                print(f"  {label:<28s} P20 C1 F{future}: {np.mean(errs):.4f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=5000)
    ap.add_argument("--full-frames", type=int, default=1000,
                    help="frames for the full-covariance engines (default 1000)")
    ap.add_argument("--seed", type=int, default=20261213)
    ap.add_argument("--only", default="a,b,c", help="comma-separated subset of a,b,c")
    ap.add_argument("--model-dir", help="also time the whole reconstructor on this model folder")
    ap.add_argument("--walk", action="store_true", help="also run the walk check")
    args = ap.parse_args()
    which = set(args.only.split(","))
    rng = np.random.default_rng(args.seed)
    try:
        load = " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        load = "unknown"
    print(f"seed {args.seed}, {args.frames} frames per run ({args.full_frames} for full "
          f"covariance; first {WARMUP} not counted); load average {load}; "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}", flush=True)
    warnings.simplefilter("ignore")
    regr, hts = regression_windows(2, 2), hts_windows()
    sets = {}
    if which & {"a", "c"}:
        sets["a"] = setup("a", 27, 36, regr, rng, args.frames, args.full_frames)
        if "a" in which:
            map_d, _, states, xs, _ = sets["a"]
            bench_diag("a", map_d, regr, 27, states, xs, recursive_lags=(0,))
    if which & {"b", "c"}:
        sets["b"] = setup("b", 24, 12, hts, rng, args.frames, args.full_frames)
        if "b" in which:
            map_d, _, states, xs, _ = sets["b"]
            bench_diag("b", map_d, hts, 24, states, xs, recursive_lags=(0, 30))
    if "c" in which:
        print("(c) full covariance:", flush=True)
        for name, wins, n_out in (("a", regr, 27), ("b", hts, 24)):
            _, map_f, states, xs, n_full = sets[name]
            bench_full(name, map_f, wins, n_out, states[:n_full], xs[:n_full])
    if args.model_dir:
        bench_reconstructor(args.model_dir, args.frames, rng)
    if args.walk:
        root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared",
                            "fixtures", "htk")
        if os.path.isdir(root):
            walk_check(root)
        else:
            print("walk check skipped: ../shared/fixtures/htk not found")


if __name__ == "__main__":
    main()
