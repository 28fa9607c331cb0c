"""Benchmark of the whole realtime reconstructor (decoder + mapping + queue + MLPG).

Prints, per configuration, the per-frame time of ``Reconstructor.push``
(median and 99th percentile, microseconds; a timed streamed
``Reconstructor.replay``), the frames per second of that stream and of
the whole-file ``Reconstructor.replay`` (the same frames computed a take
at a time) with its ratio to realtime and per CPU second (the steadier
figure when other processes share the cores), and the memory the stream holds
after many frames (``tracemalloc``: it must not grow with the stream).

``--busy`` starts one competing process that loops on the CPU for the
whole run (a performer's laptop also runs a 3D engine and an audio
patch), and stops it at the end.  ``--gc-freeze`` also times the paper's
configuration after ``gc.freeze()`` (everything allocated at set-up moved
out of the collector's reach) and with a ``blas.limit_threads`` context
entered around every push (what a per-frame BLAS limit would cost).
``uptime``'s load is printed before and after: the machine may be shared.

Without ``--model-dir`` a synthetic corpus and its models are made in a
temporary folder first (about a minute: the default recipe, 11 styles x 3
takes, full covariance).  Run from the project root::

    OPENBLAS_NUM_THREADS=1 python tools/bench_reconstructor.py [--model-dir M --corpus C]
        [--busy] [--gc-freeze] [--mixture-mapping moment|best|heaviest]
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import tempfile
import time
import tracemalloc

import numpy as np

#: (label, reconstructor options over the model folder's defaults); the
#: paper's set-up (:data:`gaitkit.recipe.evaluate.PAPER`) is added as row 2
#: by :func:`_configs`.
CONFIGS = (
    ("model folder defaults", {}),
    ("hard assignment", {"assignment": "hard"}),
    ("soft assignment", {"assignment": "soft"}),
    ("F2", {"future": 2}),
    ("fixed-lag L2", {"strategy": "fixed-lag", "lag": 2}),
    ("recursive engine", {"engine": "recursive"}),
    ("input statics+deltas", {"input_deltas": True}),
    ("no mapping", {"mapping": False}),
)


def _configs():
    """:data:`CONFIGS` with the paper's set-up as row 2 (the exact mapping,
    P20 C1 F0, the bare forward-only Viterbi decision on the mapping's
    input, hard assignment)."""
    from gaitkit.recipe.evaluate import PAPER

    return CONFIGS[:1] + (("paper: mapping P20 C1 F0, viterbi", dict(PAPER)),) + CONFIGS[1:]


def _make_models(work):
    from gaitkit.recipe.config import load_config
    from gaitkit.recipe.prepare import prepare_synthetic
    from gaitkit.recipe.train import train_models

    corpus, models = os.path.join(work, "corpus"), os.path.join(work, "models")
    prepare_synthetic(corpus, takes=3, seed=0)
    train_models(corpus, models, load_config())
    return corpus, models


def _inputs(corpus, manifest, rec):
    from gaitkit.recipe.evaluate import load_takes
    takes = load_takes(corpus, manifest, "test")
    return [s[:, rec.in_static] for _, _, s in takes]


def _uptime():
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _stream_times(rec, takes):
    """Per-push seconds over every take (timed streamed replays), and the wall time."""
    times, wall = [], 0.0
    for x in takes:
        res = rec.replay(x, timed=True)
        times.append(res.push_seconds[:-1])
        wall += res.wall_seconds
    return np.concatenate(times), wall


def _limited_push_times(rec, takes):
    """Per-push seconds with ``blas.limit_threads(1)`` entered around each push."""
    from gaitkit.blas import limit_threads

    out = []
    clock = time.perf_counter
    for x in takes:
        rec.reset()
        for row in x:
            t0 = clock()
            with limit_threads(1):
                rec.push(row)
            out.append(clock() - t0)
        rec.flush()
    return np.array(out)


def _mixture(args) -> dict:
    return {"mixture_mapping": args.mixture_mapping} if args.mixture_mapping else {}


def _pct(seconds):
    us = np.asarray(seconds) * 1e6
    return float(np.median(us)), float(np.percentile(us, 99))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model-dir")
    ap.add_argument("--corpus")
    ap.add_argument("--memory-frames", type=int, default=100_000,
                    help="frames streamed for the memory check")
    ap.add_argument("--busy", action="store_true",
                    help="run one competing busy-looping process meanwhile")
    ap.add_argument("--gc-freeze", action="store_true",
                    help="also time the paper's set-up after gc.freeze() and with a "
                         "per-push BLAS limit")
    ap.add_argument("--only", help="comma-separated configuration numbers (1-based)")
    ap.add_argument("--json", help="write the table as JSON")
    ap.add_argument("--mixture-mapping", choices=("moment", "best", "heaviest"),
                    help="how mixture states map the input, in every configuration "
                         "(default: the reconstructor's)")
    args = ap.parse_args(argv)
    busy = None
    if args.busy:
        busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        return _run(args)
    finally:
        if busy is not None:
            busy.kill()
            busy.wait()


def _run(args) -> int:
    from gaitkit.corpus import Manifest
    from gaitkit.realtime.reconstructor import Reconstructor

    print(f"load before: {_uptime()}" + ("  (with one competing busy process)"
                                         if args.busy else ""))
    with tempfile.TemporaryDirectory() as tmp:
        if args.model_dir:
            if not args.corpus:
                sys.exit("--model-dir needs --corpus (the test takes to replay)")
            corpus, models = args.corpus, args.model_dir
        else:
            print("making a synthetic corpus and models ...", file=sys.stderr)
            corpus, models = _make_models(tmp)
        manifest = Manifest.of_corpus(corpus)
        print(f"models: {models} ({manifest.vec_size} dims, "
              f"{manifest.input_static.size} input statics)")
        rows = []
        print(f"{'configuration':38s} {'median us':>10s} {'p99 us':>8s} {'stream fps':>11s} "
              f"{'replay fps':>11s} {'x realtime':>10s} {'per CPU s':>11s}")
        configs = list(enumerate(_configs(), 1))
        if args.only:
            keep = {int(v) for v in args.only.split(",")}
            configs = [c for c in configs if c[0] in keep]
        for _, (name, opts) in configs:
            rec = Reconstructor.from_model_dir(models, **dict(_mixture(args), **opts))
            takes = _inputs(corpus, manifest, rec)
            rec.replay(takes[0][:50], timed=True)                 # warm up both paths
            rec.replay(takes[0][:50])
            push, wall = _stream_times(rec, takes)
            frames = sum(x.shape[0] for x in takes)
            walls, cpus = [], []
            for _ in range(3):
                t0, c0 = time.perf_counter(), time.process_time()
                for x in takes:
                    rec.replay(x)
                walls.append(time.perf_counter() - t0)
                cpus.append(time.process_time() - c0)
            replay_fps = frames / min(walls)
            med, p99 = _pct(push)
            row = {"configuration": name, "median_us": med, "p99_us": p99,
                   "stream_fps": frames / wall, "replay_fps": replay_fps,
                   "realtime_factor": replay_fps / rec.frame_rate, "frames": frames,
                   # per CPU second: the steadier figure on a loaded machine
                   "replay_fps_cpu": frames / min(cpus)}
            rows.append(row)
            print(f"{name:38s} {med:10.1f} {p99:8.1f} {row['stream_fps']:11.0f} "
                  f"{replay_fps:11.0f} {row['realtime_factor']:10.0f} "
                  f"{row['replay_fps_cpu']:11.0f}")
        extra = {}
        if args.gc_freeze:
            rec = Reconstructor.from_model_dir(models, **dict(_configs()[1][1]))
            takes = _inputs(corpus, manifest, rec)
            rec.replay(takes[0][:50], timed=True)
            plain = _pct(_stream_times(rec, takes)[0])
            gc.freeze()
            frozen = _pct(_stream_times(rec, takes)[0])
            gc.unfreeze()
            limited = _pct(_limited_push_times(rec, takes))
            extra = {"plain": plain, "gc_freeze": frozen, "limit_threads_per_push": limited}
            for k, (med, p99) in extra.items():
                print(f"paper set-up, {k:28s} median {med:7.1f} us  p99 {p99:7.1f} us")
        # memory: stream one take over and over, compare the heap early and late
        rec = Reconstructor.from_model_dir(models, **_mixture(args))
        x = _inputs(corpus, manifest, rec)[0]
        rec.reset()
        tracemalloc.start()
        n, marks = 0, {}
        t0 = time.perf_counter()
        while n < args.memory_frames:
            for row_in in x:
                rec.push(row_in)
                n += 1
                if n in (1000, args.memory_frames):
                    marks[n] = tracemalloc.get_traced_memory()[0]
                if n >= args.memory_frames:
                    break
        tracemalloc.stop()
        grew = marks[args.memory_frames] - marks[1000]
        print(f"memory: {grew} bytes more after {args.memory_frames} frames than after 1000 "
              f"({time.perf_counter() - t0:.1f} s)")
        load = _uptime()
        print(f"load after: {load}")
        if args.json:
            with open(args.json, "w", encoding="utf-8") as f:
                json.dump({"rows": rows, "memory_growth_bytes": grew, "busy": args.busy,
                           "memory_frames": args.memory_frames, "gc": extra, "load": load},
                          f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
