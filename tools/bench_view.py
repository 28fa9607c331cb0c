"""Benchmark ``gaitkit view``: time, file size and peak memory per format.

    python tools/bench_view.py [--seconds 10] [--repeat 3] [--bvh A.bvh B.bvh]

Two takes side by side (default: the synthetic walker, styles normal and
proud, 10 s at 30 fps; or two BVH files), written as

* the canvas player (``.html``, what ``gaitkit view`` writes),
* matplotlib's ``to_jshtml`` page of the same animation (one PNG per
  frame; the alternative the issue asked to measure),
* GIF (matplotlib's Pillow writer) and MP4 (ffmpeg, when found),

each measured in a fresh process (wall and CPU time, ffmpeg's included:
medians of --repeat runs, reading the BVH files included; peak resident
memory of the process, imports included),
then a long take (--long-seconds, default 100 s = 3000 frames) as HTML.
The load average before and after is printed: the machine may be shared.
"""
from __future__ import annotations

import argparse
import multiprocessing
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path


def _job(kind, paths, out, queue):
    """One measurement, in its own process (clean peak memory)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from gaitkit.recipe import view as V

    if kind != "view":
        from matplotlib import animation  # noqa: F401  (imported before the clock starts)
    start = resource.getrusage(resource.RUSAGE_SELF)
    cpu0 = start.ru_utime + start.ru_stime
    t0 = time.perf_counter()
    if kind == "jshtml":
        # the alternative: matplotlib's own HTML animation of the same figure
        from matplotlib import animation

        takes = [V.ViewTake(V.read_bvh(p), Path(p).stem, None, str(p)) for p in paths]
        scene = V.build_scene(takes)
        fig, _, update = V._animation_figure(scene, 64)
        anim = animation.FuncAnimation(fig, update, frames=scene.n_frames, blit=False,
                                       interval=1000.0 / scene.fps)
        with open(out, "w", encoding="utf-8") as f:
            f.write(anim.to_jshtml(fps=scene.fps, default_mode="loop"))
        n = scene.n_frames
    else:
        n = V.view_files(paths, out, max_frames=10**6).n_frames
    wall = time.perf_counter() - t0
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)        # ffmpeg
    cpu = me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime - cpu0
    queue.put((wall, cpu, me.ru_maxrss / 1024.0, os.path.getsize(out), n))


def _measure(kind, paths, out, repeat):
    ctx = multiprocessing.get_context("spawn")
    runs = []
    for _ in range(repeat):
        q = ctx.Queue()
        p = ctx.Process(target=_job, args=(kind, [str(x) for x in paths], str(out), q))
        p.start()
        result = q.get(timeout=1800)
        p.join()
        runs.append(result)
    return (statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs),
            max(r[2] for r in runs), runs[-1][3], runs[-1][4])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--long-seconds", type=float, default=100.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--bvh", nargs="+", help="BVH files instead of the walker")
    ap.add_argument("--skip-jshtml", action="store_true")
    args = ap.parse_args(argv)

    from gaitkit.mocap.bvh import write_bvh
    from gaitkit.mocap.synthetic import walk

    load_before = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if args.bvh:
            paths = [Path(p) for p in args.bvh]
        else:
            paths = []
            for style, seed in (("normal", 1), ("proud", 2)):
                p = tmp / f"walk_{style}.bvh"
                write_bvh(p, walk(style, seconds=args.seconds, fps=30.0, seed=seed))
                paths.append(p)
        kinds = [("canvas player .html", "view", "v.html")]
        if not args.skip_jshtml:
            kinds.append(("matplotlib to_jshtml .html", "jshtml", "j.html"))
        kinds.append(("GIF (Pillow writer)", "view", "v.gif"))
        if shutil.which("ffmpeg"):
            kinds.append(("MP4 (ffmpeg writer)", "view", "v.mp4"))
        for label, kind, name in kinds:
            repeat = args.repeat if kind == "view" else 1
            wall, cpu, peak, size, n = _measure(kind, paths, tmp / name, repeat)
            rows.append((f"{label}, {n} frames x {len(paths)} takes", wall, cpu, peak, size))
        if not args.bvh and args.long_seconds:
            long_paths = []
            for style, seed in (("normal", 1), ("proud", 2)):
                p = tmp / f"long_{style}.bvh"
                write_bvh(p, walk(style, seconds=args.long_seconds, fps=30.0, seed=seed))
                long_paths.append(p)
            wall, cpu, peak, size, n = _measure("view", long_paths, tmp / "long.html", 1)
            rows.append((f"canvas player .html, long take: {n} frames x 2 takes", wall, cpu,
                         peak, size))
    load_after = os.getloadavg()
    print(f"gaitkit view benchmark ({os.cpu_count()} cores; "
          f"load average before {load_before[0]:.2f} {load_before[1]:.2f}, "
          f"after {load_after[0]:.2f} {load_after[1]:.2f})")
    print(f"{'output':56s} {'wall s':>7s} {'CPU s':>6s} {'peak MB':>8s} {'size MB':>8s}")
    for label, wall, cpu, peak, size in rows:
        print(f"{label:56s} {wall:7.2f} {cpu:6.2f} {peak:8.0f} {size / 1e6:8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
