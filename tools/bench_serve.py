"""Benchmark ``gaitkit serve`` over loopback: latency at 30 fps, sustained frame rate.

The server runs in its own process (so client and server do not share an
interpreter lock), on 127.0.0.1 with an ephemeral port; the client streams
with :func:`gaitkit.realtime.replay.replay_streams`.

Measured, for 1 and 8 simultaneous streams:

* **paced**: every stream sends at the frame rate (30 fps by default) for
  ``--seconds``; end-to-end latency per frame (median, 99th percentile) and
  the processing latency (without the reconstructor's own delay), lost
  frames;
* **fast**: every stream keeps ``--window`` frames in flight, as fast as the
  server answers; the sustained frame rate (all streams together, and per
  stream) and the latency under that load, lost frames;
* **in-process**: the protocol alone (:class:`StreamHub.handle`, no
  sockets), microseconds per frame.

With ``--abuse`` (a model directory is needed: the real reconstructor),
the server runs with its default limits and a legitimate performer streams
at the frame rate (stream id ``legit``) alone and then during each attack,
every attack sent by a separate process (so that the performer's timing
is not the attacker's): a configuration bomb (bundles of 64
``/gaitkit/config``), ``past 1000000`` and ``future 100000``, frames of
1e300, a hijack of ``legit`` from another port, 1000 new source ports, a
flood of valid frames from one sender, the most expensive settings, and
seven other streams at full speed.  Printed per condition: the
performer's median and p99 latency, its frames unanswered, the frames and
messages the server refused, and the server's RSS growth.

Usage::

    python tools/bench_serve.py                       # the fake reconstructor
    python tools/bench_serve.py --model-dir out/demo/models
    python tools/bench_serve.py --json bench_serve.json
    python tools/bench_serve.py --abuse --model-dir out/bandai/models

Without ``--model-dir`` the reconstructor is the test suite's deterministic
fake (``tests/realtime/serve_fakes.py``): the figures are then the server's
own cost (OSC, sockets, bookkeeping), and the output says so.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FAKES = ROOT / "tests" / "realtime"


def _factory(model_dir, fake_dims, work):
    if model_dir:
        from gaitkit.realtime.server import model_dir_factory
        return model_dir_factory(model_dir), f"model {model_dir}"
    sys.path.insert(0, str(FAKES))
    from serve_fakes import FakeReconstructor
    n_in, n_out = fake_dims
    return (lambda: FakeReconstructor(n_in, n_out, work=work),
            f"FAKE reconstructor ({n_in} in, {n_out} out, work={work}; no model)")


def _serve_child(args) -> None:
    """Child process: run the server, print its port, serve until stdin closes."""
    import threading

    from gaitkit.realtime.server import ServerConfig, StreamHub, UDPServer

    factory, _ = _factory(args.model_dir, args.fake_dims, args.work)
    # --abuse: the server's own default limits; else unlimited, to measure capacity
    config = ServerConfig() if args.abuse else ServerConfig(max_streams=16, rate_limit=0)
    hub = StreamHub(factory, config)
    server = UDPServer(hub, "127.0.0.1", 0)
    print(server.address[1], flush=True)
    threading.Thread(target=lambda: (sys.stdin.read(), server.stop()), daemon=True).start()
    server.serve_forever()
    server.close()


def _row(name, results):
    lat = np.concatenate([r.latencies() for r in results]) * 1e3
    proc = np.concatenate([r.processing_latencies() for r in results]) * 1e3
    received = sum(r.n_received for r in results)
    lost = sum(r.lost for r in results)
    starts = [np.nanmin(r.sent_at) for r in results]
    ends = [np.nanmax(r.received_at) for r in results if r.n_received]
    span = max(ends) - min(starts) if ends else float("nan")
    return {
        "condition": name,
        "streams": len(results),
        "frames": received,
        "lost": lost,
        "latency_ms_median": float(np.median(lat)) if lat.size else None,
        "latency_ms_p99": float(np.percentile(lat, 99)) if lat.size else None,
        "processing_ms_median": float(np.median(proc)) if proc.size else None,
        "processing_ms_p99": float(np.percentile(proc, 99)) if proc.size else None,
        "total_fps": received / span if span > 0 else None,
        "per_stream_fps": received / span / len(results) if span > 0 else None,
    }


def _in_process(args, n_frames=3000) -> dict:
    from gaitkit.realtime.osc import encode_message
    from gaitkit.realtime.server import ServerConfig, StreamHub

    factory, _ = _factory(args.model_dir, args.fake_dims, args.work)
    hub = StreamHub(factory, ServerConfig(rate_limit=0))
    rng = np.random.default_rng(0)
    datagrams = [encode_message("/gaitkit/frame", rng.normal(size=hub.input_dim).tolist(),
                                "f" * hub.input_dim) for _ in range(200)]
    addr = ("127.0.0.1", 1)
    times = np.empty(n_frames)
    for k in range(n_frames):
        t = time.perf_counter()
        hub.handle(datagrams[k % 200], addr)
        times[k] = time.perf_counter() - t
    times = times[200:] * 1e6
    return {"hub_us_median": float(np.median(times)), "hub_us_p99": float(np.percentile(times, 99))}


def _memory(args, n_frames) -> dict:
    """Traced memory before and after `n_frames` frames through the hub (4 streams)."""
    import tracemalloc

    from gaitkit.realtime.osc import encode_message
    from gaitkit.realtime.server import ServerConfig, StreamHub

    factory, _ = _factory(args.model_dir, args.fake_dims, args.work)
    hub = StreamHub(factory, ServerConfig(max_streams=4, rate_limit=0))
    rng = np.random.default_rng(2)
    datagrams = [encode_message("/gaitkit/frame", rng.normal(size=hub.input_dim).tolist(),
                                "f" * hub.input_dim) for _ in range(200)]
    warm = min(2000, n_frames)
    for k in range(warm):
        hub.handle(datagrams[k % 200], ("127.0.0.1", 1 + k % 4))
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for k in range(n_frames):
        hub.handle(datagrams[k % 200], ("127.0.0.1", 1 + k % 4))
    after, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {"frames": n_frames, "growth_bytes": after - before, "peak_bytes": peak - before}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model-dir", help="a trained model directory (default: the fake)")
    parser.add_argument("--take", help="a take to stream (.bvh or HTK file); default "
                                       "seeded random frames")
    parser.add_argument("--fps", type=float, default=30.0, help="paced frame rate")
    parser.add_argument("--seconds", type=float, default=10.0, help="paced duration")
    parser.add_argument("--fast-frames", type=int, default=3000,
                        help="frames per stream in the fast runs")
    parser.add_argument("--window", type=int, default=8, help="frames in flight per stream (fast)")
    parser.add_argument("--streams", default="1,8", help="comma-separated stream counts")
    parser.add_argument("--fake-dims", type=int, nargs=2, default=(24, 30), metavar=("IN", "OUT"))
    parser.add_argument("--work", type=int, default=0,
                        help="fake only: size of a matrix applied 4 times per frame")
    parser.add_argument("--memory-frames", type=int, default=0,
                        help="also trace memory over this many frames through the hub")
    parser.add_argument("--json", help="write the table as JSON")
    parser.add_argument("--abuse", action="store_true",
                        help="the performer alone and during each attack (needs --model-dir)")
    parser.add_argument("--attack-seconds", type=float, default=6.0,
                        help="--abuse: seconds of each attack")
    parser.add_argument("--attacks", help="--abuse: comma-separated attacks (default all)")
    parser.add_argument("--attack-rate", type=float, default=10000.0,
                        help="--abuse: datagrams per second each attacker sends at most")
    parser.add_argument("--_serve", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--_attack", help=argparse.SUPPRESS)
    parser.add_argument("--_to", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    args.fake_dims = tuple(args.fake_dims)
    if args._serve:
        _serve_child(args)
        return 0
    if args._attack:
        from bench_serve_abuse import attack
        attack(args._attack, ("127.0.0.1", args._to), args.attack_seconds, args.fake_dims[0],
               args.attack_rate)
        return 0
    if args.abuse:
        if not args.model_dir:
            parser.error("--abuse needs --model-dir (the real reconstructor)")
        from bench_serve_abuse import run_abuse
        return run_abuse(args, __file__, ROOT)

    from gaitkit.realtime.replay import Take, load_take, query_status, replay_streams

    _, label = _factory(args.model_dir, args.fake_dims, args.work)
    child_args = [sys.executable, __file__, "--_serve", "--work", str(args.work),
                  "--fake-dims", *map(str, args.fake_dims)]
    if args.model_dir:
        child_args += ["--model-dir", args.model_dir]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    child = subprocess.Popen(child_args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env,
                             text=True)
    rows = []
    try:
        port = int(child.stdout.readline())
        to = ("127.0.0.1", port)
        import socket
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(("127.0.0.1", 0))
            status = query_status(sock, to, timeout=10.0)
        dim = int(status["input_dim"])
        if args.take:
            columns = None
            if not args.take.lower().endswith(".bvh") and args.model_dir:
                # a corpus parameter file: send its input statics
                with open(os.path.join(args.model_dir, "manifest.json"), encoding="utf-8") as fh:
                    columns = ",".join(map(str, json.load(fh)["mask"]["input_static"]))
            frames = load_take(args.take, input_names=str(status.get("input_names", "")).split(),
                               frame_rate=status.get("frame_rate"), columns=columns).frames
        else:
            frames = np.random.default_rng(1).normal(size=(max(args.fast_frames, 1), dim))
        n_paced = int(round(args.seconds * args.fps))
        for n_streams in [int(s) for s in args.streams.split(",")]:
            paced = [Take(np.resize(frames, (n_paced, dim)), args.fps, f"s{k}")
                     for k in range(n_streams)]
            results = replay_streams(paced, to, record=False)
            rows.append(_row(f"paced {args.fps:g} fps", results))
            fast = [Take(np.resize(frames, (args.fast_frames, dim)), args.fps, f"s{k}")
                    for k in range(n_streams)]
            results = replay_streams(fast, to, fast=True, window=args.window, record=False)
            rows.append(_row(f"fast, window {args.window}", results))
    finally:
        child.stdin.close()
        child.wait(timeout=10)
    in_process = _in_process(args)
    memory = _memory(args, args.memory_frames) if args.memory_frames else None

    load = os.getloadavg()
    print(f"gaitkit serve over loopback -- {label}")
    print(f"machine: {os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} "
          f"{load[2]:.2f} (other processes share the cores: p99 figures include their "
          "preemption)")
    print(f"{'condition':<20} {'streams':>7} {'frames':>7} {'lost':>5} "
          f"{'lat med':>8} {'lat p99':>8} {'proc med':>8} {'proc p99':>8} "
          f"{'total fps':>10} {'fps/stream':>10}")

    def f(x, fmt):
        return f"{x:{fmt}}" if x is not None else "n/a"

    for r in rows:
        print(f"{r['condition']:<20} {r['streams']:>7} {r['frames']:>7} {r['lost']:>5} "
              f"{f(r['latency_ms_median'], '8.3f')} {f(r['latency_ms_p99'], '8.3f')} "
              f"{f(r['processing_ms_median'], '8.3f')} {f(r['processing_ms_p99'], '8.3f')} "
              f"{f(r['total_fps'], '10.0f')} {f(r['per_stream_fps'], '10.0f')}")
    print("latencies in ms (lat: input frame sent -> its output frame received; "
          "proc: without the reconstructor's own delay)")
    print(f"in-process StreamHub.handle: median {in_process['hub_us_median']:.1f} us/frame, "
          f"p99 {in_process['hub_us_p99']:.1f} us")
    if memory:
        print(f"memory: {memory['frames']} frames through 4 streams: traced memory grew "
              f"{memory['growth_bytes']} bytes (peak {memory['peak_bytes']} above the start)")
    if args.json:
        sys.path.insert(0, str(ROOT))
        from gaitkit.fileio import atomic_write
        with atomic_write(args.json, "w") as fh:
            json.dump({"reconstructor": label, "rows": rows, "in_process": in_process,
                       "memory": memory, "load_average": list(load),
                       "cores": os.cpu_count()}, fh, indent=2)
            fh.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
