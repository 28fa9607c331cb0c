"""MLPG kernels side by side: gaitkit's batch and streaming MLPG against
nnmnkwii's ``paramgen.mlpg`` and SPTK's ``mlpg`` (issue 18's table).

Set-up (issue 18): T frames (10^4 and 10^5 by default), 24 static
dimensions, windows static, ``[-0.5, 0, 0.5]`` and ``[1, -2, 1]``, means
N(0, 1), variances U(0.1, 2), seed 0.  Every method runs in a fresh
process of its own (``--worker``), which makes the data, records its
resident memory, then times the first call ("cold") and the median of
``--repeat`` more ("warm"); the peak memory is the process' peak resident
set during the calls (``VmHWM``, reset once the inputs are made), inputs
included, and its increase over the memory after the inputs were made.  One BLAS thread.

* nnmnkwii is timed when it is installed (``pip install nnmnkwii``, never
  a gaitkit dependency).
* SPTK's ``mlpg`` is timed when ``SPTK_BIN`` names a folder holding it
  (SPTK 4 built outside the repository).  Its input is written to a
  temporary file first (not timed); the time is the whole process.
* Every output is compared with gaitkit's batch solution (HMGenS's edge
  rule, which nnmnkwii follows too: window rows reaching outside the take
  are dropped).
* The full-covariance batch MLPG gets its own row at ``--full-frames``
  frames (random SPD precision blocks of 72 x 72 per frame).

It prints the table, the ratios to nnmnkwii and SPTK, and ``uptime``'s
load average (the machine is shared).  Usage, from the project root::

    OPENBLAS_NUM_THREADS=1 python tools/bench_mlpg.py [--frames 10000,100000]
        [--repeat 3] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

DIM = 24
WINDOWS = [(0, 0, [1.0]), (1, 1, [-0.5, 0.0, 0.5]), (1, 1, [1.0, -2.0, 1.0])]
STREAM_LAG = 30

# name -> (label, kind): kind "batch" (zero-padded edges), "stream" (HMGenS edges)
METHODS = {
    "gaitkit": ("gaitkit batch (`gaitkit.synth.mlpg`)", "batch"),
    "gaitkit-lapack": ("gaitkit batch, numpy/LAPACK path (no numba)", "batch"),
    "nnmnkwii": ("nnmnkwii `paramgen.mlpg`", "batch"),
    "sptk": ("SPTK `mlpg -R 1` (non-recursive)", "batch"),
    "gaitkit-full": ("gaitkit batch, full covariance", "full"),
    "recursive-F0": ("gaitkit recursive engine, F=0", "stream"),
    "window-P20": ("gaitkit window engine, P=20 C=1 F=0", "stream"),
    "recursive-F30": (f"gaitkit recursive engine, F={STREAM_LAG} (SPTK's lag)", "stream"),
    "recursive-F31": (f"gaitkit recursive engine, F={STREAM_LAG + 1} (SPTK's -s {STREAM_LAG} "
                      f"delay)", "stream"),
    "recursive-F30-numpy": (f"gaitkit recursive engine, F={STREAM_LAG}, numpy path", "stream"),
    "window-P20-numpy": ("gaitkit window engine, P=20 C=1 F=0, numpy path", "stream"),
    "sptk-stream": (f"SPTK `mlpg -s {STREAM_LAG}` (recursive)", "stream"),
}


def make_data(n_frames, seed=0):
    """Means (T, 72) N(0, 1) and variances (T, 72) U(0.1, 2), seed 0."""
    rng = np.random.default_rng(seed)
    means = rng.normal(size=(n_frames, 3 * DIM))
    variances = rng.uniform(0.1, 2.0, size=(n_frames, 3 * DIM))
    return means, variances


def _rss_mb():
    with open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _peak_mb():
    """Peak resident memory since :func:`_reset_peak` (VmHWM), MB."""
    with open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _reset_peak():
    """Reset the kernel's peak-RSS mark to the current RSS (Linux clear_refs 5)."""
    try:
        with open("/proc/self/clear_refs", "w", encoding="ascii") as f:
            f.write("5")
    except OSError:
        pass


def _sptk_tool(name):
    folder = os.environ.get("SPTK_BIN")
    if not folder:
        return None
    path = os.path.join(folder, name)
    return path if os.access(path, os.X_OK) else None


def _sptk_run(means, variances, recursive, tmp):
    """SPTK mlpg on the set-up: input file of (mean, variance) per frame."""
    tool = _sptk_tool("mlpg")
    n = means.shape[0]
    data = np.concatenate([means, variances], axis=1)          # (T, 2 * 72), SPTK's -q 0
    src = os.path.join(tmp, "pdf.dbl")
    data.astype("<f8").tofile(src)
    argv = [tool, "-l", str(DIM), "-d", "-0.5", "0", "0.5", "-d", "1", "-2", "1"]
    argv += ["-R", "0", "-s", str(STREAM_LAG)] if recursive else ["-R", "1"]
    t0 = time.perf_counter()
    with open(src, "rb") as fin:
        proc = subprocess.run(argv, stdin=fin, stdout=subprocess.PIPE, check=True)
    seconds = time.perf_counter() - t0
    out = np.frombuffer(proc.stdout, dtype="<f8").reshape(-1, DIM)
    usage = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    if out.shape[0] != n:
        raise RuntimeError(f"SPTK mlpg gave {out.shape[0]} frames for {n}")
    return out, seconds, usage


def worker(method, n_frames, repeat, out_path):
    """One method in this (fresh) process; prints a JSON line."""
    if method == "gaitkit-lapack" or method.endswith("-numpy"):
        os.environ["GAITKIT_NUMBA"] = "0"               # before gaitkit is imported
    means, variances = make_data(n_frames)
    result = {"method": method, "frames": n_frames}
    if method in ("sptk", "sptk-stream"):
        with tempfile.TemporaryDirectory() as tmp:
            out, seconds, peak = _sptk_run(means, variances, method == "sptk-stream", tmp)
        result.update(cold_s=seconds, warm_s=None, peak_mb=peak, extra_mb=None)
        np.save(out_path, out)
        print(json.dumps(result))
        return
    windows = [(left, right, np.array(c)) for left, right, c in WINDOWS]
    if method == "nnmnkwii":
        from nnmnkwii import paramgen

        def call():
            return paramgen.mlpg(means, variances, windows)
    else:
        from gaitkit.synth.mlpg import mlpg
        from gaitkit.synth.reactive import RecursiveMLPG, WindowMLPG

        np.reciprocal(variances, out=variances)                 # gaitkit takes precisions
        precisions = variances
        if method in ("gaitkit", "gaitkit-lapack"):
            def call():
                return mlpg(means, precisions, windows)
        elif method == "gaitkit-full":
            rng = np.random.default_rng(1)
            k = 3 * DIM
            a = rng.normal(size=(n_frames, k, k)) / np.sqrt(k)
            full = a @ a.transpose(0, 2, 1) + np.eye(k)
            del a

            def call():
                return mlpg(means, full, windows)
        else:
            if method.startswith("window"):
                engine = WindowMLPG(windows, DIM, 20, 1, 0)
            else:
                lag = int(method.split("-")[1][1:])
                engine = RecursiveMLPG(windows, DIM, future=lag)

            def call():
                # frame by frame, as a live stream pushes them
                engine.reset()
                rows = [engine.push(m, p) for m, p in zip(means, precisions)]
                rows.append(engine.flush())
                return np.concatenate(rows)
    _reset_peak()
    base = _rss_mb()
    t0 = time.perf_counter()
    out = call()
    cold = time.perf_counter() - t0
    warm = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        call()
        warm.append(time.perf_counter() - t0)
    result.update(cold_s=cold, warm_s=float(np.median(warm)) if warm else None,
                  peak_mb=_peak_mb(), extra_mb=_peak_mb() - base)
    np.save(out_path, np.asarray(out))
    print(json.dumps(result))


def _reference(n_frames):
    from gaitkit.synth.mlpg import mlpg
    means, variances = make_data(n_frames)
    return mlpg(means, 1.0 / variances, WINDOWS)


def _run_worker(method, n_frames, repeat, tmp):
    out_path = os.path.join(tmp, f"{method}-{n_frames}.npy")
    argv = [sys.executable, os.path.abspath(__file__), "--worker", method,
            "--frames", str(n_frames), "--repeat", str(repeat), "--out", out_path]
    proc = subprocess.run(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if proc.returncode != 0:
        return None, proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "failed"
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    return row, np.load(out_path)


def _fmt(x, unit, scale=1.0, digits=3):
    return "" if x is None else f"{x * scale:.{digits}g} {unit}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", default="10000,100000")
    ap.add_argument("--full-frames", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--json")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(args.worker, int(args.frames), args.repeat, args.out)
        return 0
    have_nnmnkwii = subprocess.run([sys.executable, "-c", "import nnmnkwii"],
                                   capture_output=True).returncode == 0
    have_sptk = _sptk_tool("mlpg") is not None
    load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    print(f"load before: {load}")
    methods = [m for m in args.methods.split(",") if m]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in [int(v) for v in args.frames.split(",")]:
            refs = {}
            print(f"\nT = {n}, {DIM} static dims, one BLAS thread, fresh process per method")
            print(f"| method | cold | warm | per frame (cold) | peak RSS | over inputs | "
                  f"max abs diff |")
            print("|---|---|---|---|---|---|---|")
            times = {}
            for method in methods:
                label, kind = METHODS[method]
                if method.startswith("nnmnkwii") and not have_nnmnkwii:
                    print(f"| {label} | not installed | | | | | |")
                    continue
                if method.startswith("sptk") and not have_sptk:
                    print(f"| {label} | SPTK_BIN not set | | | | | |")
                    continue
                frames = args.full_frames if kind == "full" else n
                if kind == "full" and n != max(int(v) for v in args.frames.split(",")):
                    continue
                row, out = _run_worker(method, frames, args.repeat, tmp)
                if row is None:
                    print(f"| {label} | failed: {out} | | | | | |")
                    continue
                key = (frames, kind != "batch" and kind != "full", kind == "full")
                if key not in refs:
                    if kind == "full":
                        refs[key] = None
                    else:
                        refs[key] = _reference(frames)
                ref = refs[key]
                diff = None if ref is None else float(np.max(np.abs(out - ref)))
                row["max_abs_diff"] = diff
                row["label"] = label
                rows.append(row)
                times[method] = row["cold_s"], row["warm_s"]
                print(f"| {label} | {_fmt(row['cold_s'], 's')} | {_fmt(row['warm_s'], 's')} | "
                      f"{_fmt(row['cold_s'] / frames, 'us', 1e6)} | "
                      f"{_fmt(row['peak_mb'], 'MB')} | {_fmt(row['extra_mb'], 'MB')} | "
                      f"{'' if diff is None else f'{diff:.1e}'} |")
            for ours, theirs in (("gaitkit", "nnmnkwii"), ("gaitkit", "sptk"),
                                 ("recursive-F30", "sptk-stream"),
                                 ("recursive-F31", "sptk-stream"),
                                 ("window-P20", "sptk-stream")):
                if ours in times and theirs in times:
                    c = times[theirs][0] / times[ours][0]
                    w = (times[theirs][1] / times[ours][1]
                         if times[ours][1] and times[theirs][1] else None)
                    print(f"{ours} vs {theirs}: {c:.2f}x faster cold"
                          + (f", {w:.2f}x warm" if w else ""))
    load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    print(f"\nload after: {load}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump({"rows": rows, "load": load}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
