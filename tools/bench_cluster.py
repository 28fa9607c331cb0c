"""Benchmark: one HERest iteration in process and on a local Dask cluster.

The corpus is the synthetic walker's (``gaitkit prepare --synthetic``),
grown with ``--takes`` and ``--seconds`` to about ``--frames`` frames
(10^6 by default: 11 styles x 51 takes x 60 s at 30 fps, 189 dims,
USER_D_A); the models are the recipe's, trained on a small corpus of the
same walker, full covariance, 5 states.  One iteration is the E-step over
the fixed shards of the training list (:mod:`gaitkit.train.shards`) plus
the M-step, exactly as ``gaitkit train`` runs it.

It prints, for in process and for LocalClusters of 1 and 2 workers:
seconds and frames/s of the iteration (cluster start-up excluded, printed
apart), the speed-up over in process, the peak memory of the client
(growth during the iteration) and of each worker, and the bytes sent per
iteration (model set to every worker, shard descriptions, accumulators
back).  Every engine's accumulators are checked to be bit-identical.

Usage::

    python tools/bench_cluster.py [--frames 1000000] [--workers 1,2] [--repeats 3]
                                  [--shard-frames 50000] [--out out/bench_cluster]

Each repeat runs one iteration on every engine in turn (in process, 1
worker, 2 workers; each cluster started for its turn only), so the load
of a shared machine falls on all of them alike; the table gives each
engine's median and the median over repeats of its ratio to the
in-process run.  A second table gives the CPU seconds of the client and
of each worker per iteration, which other processes on the machine do
not change, and the speed-up they imply on an idle machine.

The corpus and models are kept in ``--out`` and reused by later runs.
The load average of the machine is printed with the figures.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import os
import pickle
import resource
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from gaitkit.blas import use_threads  # noqa: E402
from gaitkit.htk.hmmlist import read_hmm_list  # noqa: E402
from gaitkit.htk.label import find_labels, read_mlf  # noqa: E402
from gaitkit.htk.mmf import read_mmf  # noqa: E402
from gaitkit.htk.script import read_script  # noqa: E402
from gaitkit.recipe.cluster import DaskEngine  # noqa: E402
from gaitkit.recipe.prepare import prepare_synthetic  # noqa: E402
from gaitkit.recipe.train import train_models  # noqa: E402
from gaitkit.train.herest import reestimate  # noqa: E402
from gaitkit.train.shards import collect_sharded, partition, utterances_of  # noqa: E402

FPS = 30.0
SECONDS = 60.0
STYLES = 11


def _status_kb(field, pid="self"):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return 0


def _reset_peak():
    # Linux: writing 5 to clear_refs resets VmHWM to the current RSS
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def _worker_peak_mb():
    return _status_kb("VmHWM") / 1024.0


def _cpu_seconds():
    # user + system CPU of the calling process, all its threads
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _pid_and_cpu():
    return os.getpid(), _cpu_seconds()


def _cluster_cpu(engine):
    """CPU seconds so far of every worker process, and of the scheduler when it
    is not this process (a LocalCluster's runs in the client's)."""
    client = engine._client
    pid, sched = client.run_on_scheduler(_pid_and_cpu)
    return client.run(_cpu_seconds), (None if pid == os.getpid() else sched)


def build(out, frames, shard_frames):
    corpus = os.path.join(out, f"corpus_{frames}")
    takes = max(1, math.ceil(frames / (STYLES * SECONDS * FPS)))
    if not os.path.isfile(os.path.join(corpus, "manifest.json")):
        t0 = time.perf_counter()
        prepare_synthetic(corpus, takes=takes, seconds=SECONDS, fps=FPS)
        print(f"corpus: {takes} takes x {STYLES} styles x {SECONDS:g} s prepared in "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
    models = os.path.join(out, "models")
    if not os.path.isfile(os.path.join(models, "hmmdefs")):
        small = os.path.join(out, "corpus_small")
        if not os.path.isfile(os.path.join(small, "manifest.json")):
            prepare_synthetic(small, takes=2, seconds=8.0, fps=FPS)
        t0 = time.perf_counter()
        train_models(small, models)
        print(f"models trained on the small corpus in {time.perf_counter() - t0:.0f} s",
              flush=True)
    names = read_hmm_list(os.path.join(models, "models.list"))
    ms = read_mmf([os.path.join(models, "hmmdefs")], hmm_list=names)
    mlf = read_mlf(os.path.join(corpus, "labels", "steps.mlf"))
    entries = []
    for e in read_script(os.path.join(corpus, "lists", "all.scp")):
        path = os.path.join(corpus, e.physical)
        labels = find_labels(e.logical, mlfs=[mlf]).labels
        entries.append((e.logical, path, [lab.name for lab in labels]))
    utts = utterances_of(entries)
    return ms, utts


def _cpu_delta(before, engine):
    client0, cluster0 = before
    client = _cpu_seconds() - client0
    if engine is None:
        return client, [], 0.0
    workers, scheduler = _cluster_cpu(engine)
    return (client, [workers[w] - cluster0[0].get(w, 0.0) for w in sorted(workers)],
            None if scheduler is None else scheduler - cluster0[1])


def iteration(ms, utts, engine, shard_frames):
    t0 = time.perf_counter()
    acc, _ = collect_sharded(ms, utts, engine, shard_frames=shard_frames)
    t1, c1 = time.perf_counter(), _cpu_seconds()
    model = pickle.loads(pickle.dumps(ms))          # the M-step edits its model set
    reestimate(model, acc)
    mstep[0] = time.perf_counter() - t1, _cpu_seconds() - c1
    return acc, time.perf_counter() - t0


mstep = [(0.0, 0.0)]                    # the last iteration's M-step: wall, CPU seconds


def _bits(acc):
    return [getattr(m, a).tobytes() for m in acc.models.values()
            for a in ("trans", "occ", "gauss_occ", "sum_x", "sum_xx")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--shard-frames", type=int, default=50_000)
    ap.add_argument("--repeats", type=int, default=3,
                    help="iterations per engine, the engines taking turns")
    ap.add_argument("--out", default=os.path.join(ROOT, "out", "bench_cluster"))
    args = ap.parse_args(argv)
    use_threads(1)
    ms, utts = build(args.out, args.frames, args.shard_frames)
    n_frames = sum(u.n_frames for u in utts)
    shards = partition(utts, args.shard_frames)
    print(f"{len(utts)} utterances, {n_frames} frames, {ms.options.vec_size} dims "
          f"{ms.options.cov_kind}, {len(shards)} shards of >= {args.shard_frames} frames; "
          f"load average {os.getloadavg()[0]:.2f} at start", flush=True)
    model_bytes = len(pickle.dumps(ms))
    task_bytes = sum(len(pickle.dumps(s)) for s in shards)

    counts = [int(w) for w in args.workers.split(",") if w]
    names = ["in process"] + [f"{n} worker{'s' if n > 1 else ''}" for n in counts]
    seconds = {name: [] for name in names}
    cpu = {name: [] for name in names}      # (client, [each worker], scheduler) CPU seconds
    loads = []
    client_mb, peaks, start_up = {}, {}, {}
    ref = None
    for rep in range(args.repeats):
        # the engines take turns within each repeat, so that a change of the
        # machine's load falls on all of them alike; each cluster is started
        # for its turn only, so that no idle scheduler runs beside another
        # engine's iteration
        for name, n in zip(names, [0] + counts):
            with contextlib.ExitStack() as stack:
                engine = None
                if n:
                    t0 = time.perf_counter()
                    engine = stack.enter_context(DaskEngine(workers=n, timeout=60))
                    start_up.setdefault(name, []).append(time.perf_counter() - t0)
                loads.append(os.getloadavg()[0])
                rss0 = _status_kb("VmRSS")
                _reset_peak()
                cpu0 = _cpu_seconds(), _cluster_cpu(engine) if engine is not None else None
                acc, took = iteration(ms, utts, engine, args.shard_frames)
                cpu[name].append(_cpu_delta(cpu0, engine) + mstep[0])
                client_mb[name] = max(client_mb.get(name, 0.0),
                                      (_status_kb("VmHWM") - rss0) / 1024.0)
                if engine is not None:
                    peaks[name] = engine._client.run(_worker_peak_mb)
            if ref is None:
                ref = acc
            elif _bits(acc) != _bits(ref):
                raise SystemExit(f"{name}: the accumulators differ from in process")
            seconds[name].append(took)
            c = cpu[name][-1]
            print(f"repeat {rep + 1}: {name} {took:.1f} s, CPU s client {c[0]:.1f} workers "
                  f"{' / '.join(f'{v:.1f}' for v in c[1]) or '-'} "
                  f"(load average {loads[-1]:.2f})", flush=True)
    acc_bytes = len(pickle.dumps(ref))
    base = statistics.median(seconds["in process"])
    print(f"\n| engine | s / iteration (median of {args.repeats}) | frames/s | vs in process "
          "(median of the repeats' ratios) | client growth MB | worker peak MB | bytes sent |")
    print("|---|---|---|---|---|---|---|")
    ratios = {}
    for name, n in zip(names, [0] + counts):
        med = statistics.median(seconds[name])
        ratios[name] = statistics.median(b / t for b, t in zip(seconds["in process"],
                                                                  seconds[name]))
        sent = n * model_bytes + task_bytes + len(shards) * acc_bytes if n else 0
        label = name + (f" (start-up {statistics.median(start_up[name]):.1f} s)" if n else "")
        workers = " / ".join(f"{v:.0f}" for v in peaks[name].values()) if n else "-"
        print(f"| {label} | {med:.1f} | {n_frames / med:,.0f} | {ratios[name]:.2f}x "
              f"| {client_mb[name]:.0f} | {workers} | {f'{sent / 1e6:.1f} MB' if n else '-'} |")
    # CPU seconds do not depend on how many other processes share the cores:
    # they show what each engine costs, and so what it would give on an idle
    # machine, when the wall-clock figures of a busy one cannot
    # idle estimate: the M-step (client) after the busiest worker's E-step,
    # and never less than all the CPU time shared out over the cores (one per
    # worker and one for the client, as many as the machine has)
    print("\n| engine | CPU s / iteration: client (of which M-step) | each worker | "
          "E-step CPU over in process | idle estimate vs in process |")
    print("|---|---|---|---|---|")
    base_cpu = statistics.median(c[0] for c in cpu["in process"])
    base_e = base_cpu - statistics.median(c[4] for c in cpu["in process"])
    idle_ratio = {}
    for name, n in zip(names, [0] + counts):
        client = statistics.median(c[0] for c in cpu[name])
        m_cpu = statistics.median(c[4] for c in cpu[name])
        if not n:
            print(f"| {name} | {client:.1f} ({m_cpu:.1f}) | - | 1.00x | 1.00x |")
            continue
        each = [statistics.median(c[1][k] for c in cpu[name]) for k in range(n)]
        sched = [c[2] for c in cpu[name] if c[2] is not None]
        total = client + sum(each) + (statistics.median(sched) if sched else 0.0)
        cores = min(os.cpu_count() or 1, n + 1)     # the workers' and the client's
        idle = max(max(each) + m_cpu, total / cores)
        idle_ratio[name] = base_cpu / idle
        print(f"| {name} | {client:.1f} ({m_cpu:.1f}) | {' / '.join(f'{v:.1f}' for v in each)}"
              f" | {sum(each) / base_e:.2f}x | {base_cpu / idle:.2f}x |")
    print(f"\nbit-identical accumulators on every engine and repeat; load average "
          f"{min(loads):.2f} to {max(loads):.2f} at the iterations' starts, "
          f"{os.getloadavg()[0]:.2f} at the end")
    multi = [(n, name) for n, name in zip(counts, names[1:]) if n > 1]
    if not multi:
        return
    n, name = multi[-1]
    hours100 = 100 * 3600 * FPS
    print(f"\n100 h at {FPS:g} fps = {hours100:,.0f} frames; one iteration on 1, 8 and 64 "
          f"cores at the parallel efficiency of {n} workers:")
    # from the wall clock (right on an idle machine), and from the CPU seconds
    # (one core's frames per CPU second, the idle estimate's efficiency)
    for what, per_core, eff in (("wall clock", n_frames / base, ratios[name] / n),
                                ("CPU seconds", n_frames / base_cpu, idle_ratio[name] / n)):
        times = [hours100 / (per_core * (c * eff if c > 1 else 1)) / 60 for c in (1, 8, 64)]
        print(f"  {what}: {per_core:,.0f} frames/s of one core, efficiency {eff:.2f}: "
              + ", ".join(f"{c} cores {t:.1f} min" for c, t in zip((1, 8, 64), times)))


if __name__ == "__main__":
    main()
