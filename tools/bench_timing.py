#!/usr/bin/env python
"""The state timing inside the decoded steps, measured on trained model folders.

For every test take of each model folder (the ``split-*`` folders of
``tools/evaluate_bandai.py --both-splits --work DIR``, or ``--model-dir M
--corpus C`` pairs) and every ``state_timing`` of the reconstructor
(:class:`gaitkit.decode.timing.StateTimer`): the frame agreement of the
decided (model, state) with the offline all-dimension alignment (HVite's
Viterbi on every dimension, the legs included), the agreement of the model
alone (the ceiling of any timing inside the decoder's steps, which keeps
the decoded model), and the mean rotation error of the output joints
(the evaluation's ``rot``; the recipe's defaults otherwise).

Then what the timing would give with the right steps: the states of the
all-dimension alignment's own steps timed online (frames since the step
began, tempo from the steps before; no input), for each source of the
state durations (the transition matrices' ``1 / (1 - a_ii)``, the mean
state durations of the training takes' all-dimension alignment, HTS's
``HRest -g`` duration models over the training steps), and the rotation
error of the mapping driven by those states or by the alignment itself.

Usage::

    python tools/bench_timing.py --work /path/of/evaluate_bandai/work
    python tools/bench_timing.py --model-dir M --corpus C [--model-dir M2 --corpus C2]
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import evaluate_bandai as EB  # noqa: E402  (the recipe's options, as the evaluation uses them)

from gaitkit.decode.timing import TIMINGS, StateTimer, expected_state_durations  # noqa: E402
from gaitkit.decode.viterbi import StateScorer, decode  # noqa: E402
from gaitkit.fileio import atomic_write  # noqa: E402
from gaitkit.htk.param import read_param  # noqa: E402
from gaitkit.realtime.reconstructor import (  # noqa: E402
    Reconstructor,
    load_model_dir,
    phase_features,
)
from gaitkit.recipe import evaluate as E  # noqa: E402
from gaitkit.recipe.config import load_config  # noqa: E402
from gaitkit.train.hrest import state_durations  # noqa: E402


def steps_of(states, net):
    """``[(start, end)]`` of the runs of one model instance whose state never goes back."""
    inst, num = net.state_model_inst, np.asarray(net.state_num)
    out, start = [], 0
    for t in range(1, len(states) + 1):
        if t < len(states) and inst[states[t]] == inst[states[start]] \
                and num[states[t]] >= num[states[t - 1]]:
            continue
        out.append((start, t))
        start = t
    return out


def duration_sources(model_set, manifest, corpus_dir, net, scorer):
    """Per-state durations of every model from three sources (see the module doc)."""
    names = sorted({str(m) for m in net.state_model})
    num = np.asarray(net.state_num)
    counts = {m: [] for m in names}
    segments = {m: [] for m in names}
    for f in manifest.takes_of("train"):
        data = read_param(manifest.param_path(corpus_dir, f)).data.astype(np.float64)
        ref = decode(net, data, scorer=scorer).states
        steps = steps_of(ref, net)
        for a, b in steps[1:-1]:                  # the take's ends cut its first and last
            m = str(net.state_model[ref[a]])
            counts[m].append(np.bincount(num[ref[a:b]] - 2, minlength=len(model_set[m].states)))
        for a, b, lab in f.steps:
            segments[str(lab)].append(data[a:b])
    return {"1/(1-a_ii)": expected_state_durations(model_set, names),
            "training alignment": {m: np.mean(counts[m], axis=0) for m in names},
            "HRest -g": {m: state_durations(model_set[m], segments[m])[:, 0] for m in names}}


def step_shares(states, net):
    """Per complete step of a state path (not a take's first or last): the
    share of the step each state of its model takes, shape (n_steps, E)."""
    num = np.asarray(net.state_num)
    out = []
    steps = steps_of(states, net)
    for a, b in steps[1:-1]:
        c = np.bincount(num[states[a:b]] - 2, minlength=int(num.max()) - 1)
        out.append(c / c.sum())
    return out


def boundary_offsets(ref, dec, net):
    """For every step boundary of `ref`, the nearest step boundary of `dec`
    minus it, frames (> 0: the decoder changes step later)."""
    rb = np.array([a for a, _ in steps_of(ref, net)[1:]])
    db = np.array([a for a, _ in steps_of(dec, net)[1:]])
    if not rb.size or not db.size:
        return []
    near = db[np.abs(db[None, :] - rb[:, None]).argmin(axis=1)]
    return list(near - rb)


def map_states(rec, x, net_states):
    """The reconstructor's hard-assignment mapping and MLPG driven by given
    network states (what :meth:`Reconstructor.replay` does after deciding)."""
    if rec.options["input_deltas"]:
        raise SystemExit("bench_timing maps without input deltas (the recipe's default)")
    raw = rec.calibration.apply_all(x)
    obs = phase_features(raw) if rec.causal_deltas else raw
    if not rec.options["mapping"]:
        obs = obs[:, :0]
    m, net = rec.mapping, rec.decoder.network
    to_map = np.array([m.index(str(net.state_model[j]), int(net.state_num[j]))
                       for j in range(net.n_states)])
    s = to_map[net_states]
    wm = m.weighted_offsets[s].copy()
    if m.nx:
        for k in np.unique(s):
            rows = s == k
            wm[rows] += obs[rows] @ m.weighted_regressions[k].T
    rec.engine.reset()
    return rec.engine.run_weighted(wm, m.precisions[s])


def bench(model_dir, corpus_dir, options):
    model_set, manifest, stats = load_model_dir(model_dir)
    mean = None if stats is None else stats.mean
    recs = {mode: Reconstructor(model_set, manifest, train_mean=mean, state_timing=mode,
                                **options) for mode in TIMINGS}
    rec = recs["decoder"]
    net = rec.decoder.network
    index_of = {(str(net.state_model[j]), int(net.state_num[j])): j for j in range(net.n_states)}
    scorer = StateScorer(net.pdfs, model_set.options.stream_widths)
    sources = duration_sources(model_set, manifest, corpus_dir, net, scorer)
    prior = rec.timer.step_frames
    timers = {k: StateTimer(net, prior, "duration", state_durations=d) for k, d in sources.items()}
    take_scorer = E.TakeScorer(manifest, E.load_takes(corpus_dir, manifest, "train"))
    rows = {}
    train_shares, test_shares, offsets = [], [], []
    for f in manifest.takes_of("train"):
        data = read_param(manifest.param_path(corpus_dir, f)).data.astype(np.float64)
        train_shares += step_shares(decode(net, data, scorer=scorer).states, net)

    def add(key, take, states, ref, y, s):
        r = rows.setdefault(key, {"agree": [], "model": [], "rot": {}})
        r["agree"].append(states == ref)
        r["model"].append(net.state_model_inst[states] == net.state_model_inst[ref])
        if y is not None:
            r["rot"][take] = take_scorer.score(s, y)["rot_deg"]

    for name, _, s in E.load_takes(corpus_dir, manifest, "test"):
        data = read_param(manifest.param_path(corpus_dir, manifest.take(name))).data
        ref = decode(net, data.astype(np.float64), scorer=scorer).states
        x = s[:, rec.in_static]
        dec_states = None
        for mode, r in recs.items():
            res = r.replay(x)
            states = np.array([index_of[(lab, int(n))] for lab, n in zip(res.labels, res.states)])
            if mode == "decoder":
                dec_states = states
                offsets += boundary_offsets(ref, states, net)
            add(f"state_timing {mode}", name, states, ref, res.outputs, s)
        test_shares += step_shares(ref, net)
        add("offline all-dims alignment", name, ref, ref, map_states(rec, x, ref), s)
        for k, timer in timers.items():
            add(f"true steps, timed by {k}", name, timer.run(ref), ref,
                map_states(rec, x, timer.run(ref)) if k == "1/(1-a_ii)" else None, s)
            if k != "1/(1-a_ii)":
                add(f"decoder's steps, timed by {k}", name, timer.run(dec_states), ref,
                    map_states(rec, x, timer.run(dec_states)), s)
    out = {}
    for key, r in rows.items():
        out[key] = {"agree_pct": 100 * float(np.concatenate(r["agree"]).mean()),
                    "model_agree_pct": 100 * float(np.concatenate(r["model"]).mean()),
                    "rot_deg": float(np.mean(list(r["rot"].values()))) if r["rot"] else None,
                    "rot_per_take": r["rot"]}
    shares = {}
    for key, v in (("train", train_shares), ("test", test_shares)):
        cum = np.cumsum(v, axis=1)[:, :-1]
        shares[key] = {"mean": np.mean(v, axis=0).tolist(), "boundary_sd": cum.std(axis=0).tolist()}
    off = np.asarray(offsets, dtype=np.float64)
    diagnostics = {"state_shares": shares,
                   "boundary_offset": {"median_abs": float(np.median(np.abs(off))),
                                       "mean": float(off.mean()),
                                       "within_1": float(np.mean(np.abs(off) <= 1))}}
    return out, diagnostics


def format_rows(title, rows, diagnostics) -> str:
    lines = [title, f"  {'':44s} {'agree':>7s} {'model':>7s} {'rot(deg)':>9s}"]
    for key, r in rows.items():
        rot = f"{r['rot_deg']:9.2f}" if r["rot_deg"] is not None else f"{'':9s}"
        lines.append(f"  {key:44s} {r['agree_pct']:6.1f}% {r['model_agree_pct']:6.1f}% {rot}")
    for key, v in diagnostics["state_shares"].items():
        lines.append(f"  all-dims alignment, {key} takes' complete steps: state shares "
                     f"{np.round(v['mean'], 3).tolist()}, boundary sd "
                     f"{np.round(v['boundary_sd'], 3).tolist()} of a step")
    b = diagnostics["boundary_offset"]
    lines.append(f"  decoder's step boundaries against the alignment's: median |offset| "
                 f"{b['median_abs']:.1f} frames, mean {b['mean']:+.2f}, "
                 f"{100 * b['within_1']:.0f}% within 1 frame")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", help="an evaluate_bandai --both-splits work folder")
    ap.add_argument("--model-dir", action="append", default=[])
    ap.add_argument("--corpus", action="append", default=[])
    ap.add_argument("--config", default=EB.DEFAULT_RECIPE, help="the recipe (TOML)")
    ap.add_argument("--json", help="also write the figures here")
    args = ap.parse_args(argv)
    pairs = list(zip(args.model_dir, args.corpus))
    if len(args.model_dir) != len(args.corpus):
        ap.error("give one --corpus per --model-dir")
    if args.work:
        for d in sorted(glob.glob(os.path.join(args.work, "split-*"))):
            pairs.append((os.path.join(d, "models"), os.path.join(d, "corpus")))
    if not pairs:
        ap.error("give --work or --model-dir/--corpus")
    options = EB.base_options(load_config(args.config))
    result = {}
    for model_dir, corpus_dir in pairs:
        rows, diagnostics = bench(model_dir, corpus_dir, options)
        result[model_dir] = {"rows": rows, "diagnostics": diagnostics}
        print(format_rows(f"{model_dir} (agreement with the offline all-dims alignment: "
                          f"(model, state) and model alone)", rows, diagnostics), flush=True)
    if args.json:
        with atomic_write(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
