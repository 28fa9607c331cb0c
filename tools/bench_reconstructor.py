"""Benchmark of the whole realtime reconstructor (decoder + mapping + queue + MLPG).

Prints, per configuration, the per-frame time of ``Reconstructor.push``
(median and 99th percentile, microseconds), the frames per second of
streaming a take frame by frame and of ``Reconstructor.replay`` (the same
frames computed a take at a time) with their ratio to realtime, and the
memory the stream holds after many frames (``tracemalloc``: it must not
grow with the stream).

Without ``--model-dir`` a synthetic corpus and its models are made in a
temporary folder first (about a minute: the default recipe, 11 styles x 3
takes, full covariance).  Run from the project root::

    OPENBLAS_NUM_THREADS=1 python tools/bench_reconstructor.py [--model-dir M --corpus C]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import tracemalloc

import numpy as np

CONFIGS = (
    ("paper: mapping P20 C1 F0, viterbi", {}),
    ("soft assignment", {"assignment": "soft"}),
    ("F2", {"future": 2}),
    ("fixed-lag L2", {"strategy": "fixed-lag", "lag": 2}),
    ("recursive engine", {"engine": "recursive"}),
    ("input statics+deltas", {"input_deltas": True}),
    ("no mapping", {"mapping": False}),
)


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model-dir")
    ap.add_argument("--corpus")
    ap.add_argument("--memory-frames", type=int, default=100_000,
                    help="frames streamed for the memory check")
    ap.add_argument("--json", help="write the table as JSON")
    args = ap.parse_args(argv)
    from gaitkit.corpus import Manifest
    from gaitkit.realtime.reconstructor import Reconstructor
    from gaitkit.recipe.reconstruct import replay_features

    with tempfile.TemporaryDirectory() as tmp:
        if args.model_dir:
            if not args.corpus:
                ap.error("--model-dir needs --corpus (the test takes to replay)")
            corpus, models = args.corpus, args.model_dir
        else:
            print("making a synthetic corpus and models ...", file=sys.stderr)
            corpus, models = _make_models(tmp)
        manifest = Manifest.of_corpus(corpus)
        rows = []
        print(f"{'configuration':38s} {'median us':>10s} {'p99 us':>8s} {'stream fps':>11s} "
              f"{'replay fps':>11s} {'x realtime':>10s}")
        for name, opts in CONFIGS:
            rec = Reconstructor.from_model_dir(models, **opts)
            takes = _inputs(corpus, manifest, rec)
            replay_features(rec, takes[0][:50])                   # warm up
            times, frames, wall = [], 0, 0.0
            for x in takes:
                res = replay_features(rec, x)
                times.append(res.push_seconds[:-1])
                frames += x.shape[0]
                wall += res.wall_seconds
            us = np.concatenate(times) * 1e6
            walls = []
            for _ in range(3):
                t0 = time.perf_counter()
                for x in takes:
                    rec.replay(x)
                walls.append(time.perf_counter() - t0)
            replay_fps = frames / min(walls)
            row = {"configuration": name, "median_us": float(np.median(us)),
                   "p99_us": float(np.percentile(us, 99)), "stream_fps": frames / wall,
                   "replay_fps": replay_fps, "realtime_factor": replay_fps / rec.frame_rate,
                   "frames": frames}
            rows.append(row)
            print(f"{name:38s} {row['median_us']:10.1f} {row['p99_us']:8.1f} "
                  f"{row['stream_fps']:11.0f} {row['replay_fps']:11.0f} "
                  f"{row['realtime_factor']:10.0f}")
        # memory: stream one take over and over, compare the heap early and late
        rec = Reconstructor.from_model_dir(models)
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
        if args.json:
            with open(args.json, "w", encoding="utf-8") as f:
                json.dump({"rows": rows, "memory_growth_bytes": grew,
                           "memory_frames": args.memory_frames}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
