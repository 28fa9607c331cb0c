"""``tools/bench_serve.py --abuse``: a legitimate performer against attackers.

The server (a child process, default limits, the real reconstructor of
``--model-dir``) serves a performer streaming at the frame rate from this
process, alone and then during each attack; each attack is sent by its
own process (``bench_serve.py --_attack NAME``) for ``--attack-seconds``,
at ``--attack-rate`` datagrams per second at most (10,000 by default, 30
to 300 times the server's rate limit per sender; a bundle carries 64
messages).
"""
from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import sys
import time

import numpy as np

from gaitkit.realtime.osc import decode_packet, encode_bundle, encode_message
from gaitkit.realtime.replay import query_status

ATTACKS = ("config bomb", "past 1000000", "1e300 frames", "hijack", "1000 new ports",
           "frame flood", "expensive settings", "7 busy streams")


def _socket():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    return sock


class _Pace:
    """At most `rate` datagrams per second (a sender on a link, not a CPU hog)."""

    def __init__(self, rate):
        self.rate, self.start, self.n = rate, time.monotonic(), 0

    def __call__(self, k=1):
        self.n += k
        if self.n % 50 < k:
            ahead = self.start + self.n / self.rate - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)


_pace = None


def _send(sock, datagram, to) -> int:
    _pace()
    try:
        sock.sendto(datagram, to)
        return 1
    except OSError:  # a full send buffer: the attacker sends faster than loopback takes
        return 0


def _drain(socks):
    for sock in socks:
        try:
            while sock.recv(65536):
                pass
        except OSError:
            pass


def attack(name, to, seconds, dim, rate) -> None:
    """Send attack `name` to `to` for `seconds` at `rate` datagrams/s; print the count."""
    global _pace
    _pace = _Pace(rate)
    rng = np.random.default_rng(5)
    frame = [float(v) for v in rng.normal(scale=0.1, size=dim)]
    end = time.monotonic() + seconds
    sent = 0
    socks = [_socket()]
    sock = socks[0]
    if name == "config bomb":
        on = encode_message("/gaitkit/config", ["bomb", "mapping", "on"], "sss")
        off = encode_message("/gaitkit/config", ["bomb", "mapping", "off"], "sss")
        bundles = [encode_bundle([on, off] * 32), encode_bundle([off, on] * 32)]
        while time.monotonic() < end:
            sent += 64 * _send(sock, bundles[sent % 2], to)
            _drain(socks)
    elif name == "past 1000000":
        big = [encode_message("/gaitkit/config", ["past", 1000000], "si"),
               encode_message("/gaitkit/config", ["future", 100000], "si")]
        while time.monotonic() < end:
            sent += _send(sock, big[sent % 2], to)
            _drain(socks)
    elif name == "1e300 frames":
        bad = encode_message("/gaitkit/frame", ["x", 1e300] + frame[1:], "s" + "d" * dim)
        good = encode_message("/gaitkit/frame", ["x"] + frame)
        while time.monotonic() < end:
            sent += _send(sock, bad if sent % 2 else good, to)
            _drain(socks)
    elif name == "hijack":
        msgs = [encode_message("/gaitkit/reset", ["legit"]),
                encode_message("/gaitkit/config", ["legit", "mapping", 0]),
                encode_message("/gaitkit/frame", ["legit"] + frame),
                encode_message("/gaitkit/status", ["legit"]),
                encode_message("/gaitkit/claim", ["legit", "0123456789abcdef"])]
        while time.monotonic() < end:
            sent += _send(sock, msgs[sent % len(msgs)], to)
            _drain(socks)
    elif name == "1000 new ports":
        datagram = encode_message("/gaitkit/frame", frame)
        while time.monotonic() < end and sent < 1000:
            with _socket() as newcomer:
                sent += _send(newcomer, datagram, to)
            time.sleep(seconds / 1000 * 0.5)
    elif name == "frame flood":
        datagram = encode_message("/gaitkit/frame", ["flood"] + frame)
        while time.monotonic() < end:
            sent += _send(sock, datagram, to)
            _drain(socks)
    elif name == "expensive settings":
        dear = encode_message("/gaitkit/config", ["dear", "past", 150, "future", 60,
                                                  "current", 1, "covariance", "full"])
        cheap = encode_message("/gaitkit/config", ["dear", "engine", "recursive",
                                                   "covariance", "full", "future", 60])
        datagram = encode_message("/gaitkit/frame", ["dear"] + frame)
        while time.monotonic() < end:
            sent += _send(sock, dear if sent % 3 == 0 else cheap if sent % 3 == 1
                          else datagram, to)
            _drain(socks)
            time.sleep(0.001)
    elif name == "7 busy streams":
        socks = [_socket() for _ in range(7)]
        datagrams = [encode_message("/gaitkit/frame", [f"busy{k}"] + frame) for k in range(7)]
        while time.monotonic() < end:
            for s, d in zip(socks, datagrams):
                sent += _send(s, d, to)
            _drain(socks)
    else:
        raise SystemExit(f"unknown attack {name!r}")
    for s in socks:
        s.close()
    print(json.dumps({"attack": name, "sent": sent, "rate": rate}), flush=True)


def _rss_bytes(pid) -> int:
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0


class Performer:
    """The legitimate stream: paced frames, and when each answer came."""

    def __init__(self, to, frames, fps):
        self.to, self.frames, self.fps = to, frames, fps
        self.sock = _socket()
        self.index = 0          # the stream's frame index (no reset between conditions)
        self.sock.sendto(encode_message("/gaitkit/reset", ["legit"]), to)
        self.sent: dict = {}
        self.received: dict = {}
        self.out_of_order = 0
        self.errors: dict = {}

    def _receive(self, until, on_tick=None):
        while True:
            wait = until - time.monotonic()
            if wait <= 0:
                return
            ready, _, _ = select.select([self.sock], [], [], min(wait, 0.25))
            if on_tick:
                on_tick()
            if not ready:
                continue
            try:
                message = decode_packet(self.sock.recv(65536))
            except OSError:
                continue
            if message.address == "/gaitkit/error":
                self.errors[message.args[0]] = self.errors.get(message.args[0], 0) + 1
            elif message.address == "/gaitkit/out":
                index = message.args[1]
                if self.received and index < max(self.received):
                    self.out_of_order += 1
                self.received.setdefault(index, time.monotonic())

    def run(self, seconds, on_tick=None) -> dict:
        """Stream for `seconds`; the latencies of this run's frames."""
        # a new take: the output index starts at 0 again, so that a frame lost in
        # one condition does not shift the next condition's indices
        self.sock.sendto(encode_message("/gaitkit/reset", ["legit"]), self.to)
        self._receive(time.monotonic() + 0.1)
        self.index, self.sent, self.received = 0, {}, {}
        first = self.index
        self.errors = {}
        n = int(round(seconds * self.fps))
        start = time.monotonic()
        for k in range(n):
            x = self.frames[self.index % len(self.frames)]
            self.sent[self.index] = time.monotonic()
            self.sock.sendto(encode_message("/gaitkit/frame", ["legit", *map(float, x)]),
                             self.to)
            self.index += 1
            self._receive(start + (k + 1) / self.fps, on_tick)
        self._receive(time.monotonic() + 1.0, on_tick)  # 1 s for the last answers
        own = range(first, self.index)
        lat = np.array([self.received[i] - self.sent[i] for i in own if i in self.received])
        return {"frames": n, "unanswered": sum(i not in self.received for i in own),
                "latency_ms_median": float(np.median(lat) * 1e3) if lat.size else None,
                "latency_ms_p99": float(np.percentile(lat, 99) * 1e3) if lat.size else None,
                "latency_ms_max": float(lat.max() * 1e3) if lat.size else None,
                "performer_errors": dict(self.errors)}


def run_abuse(args, script, root) -> int:
    """The --abuse table (see tools/bench_serve.py)."""
    env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    child = subprocess.Popen([sys.executable, script, "--_serve", "--abuse", "--model-dir",
                              args.model_dir], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             env=env, text=True)
    rows = []
    try:
        port = int(child.stdout.readline())
        to = ("127.0.0.1", port)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(("127.0.0.1", 0))
            status = query_status(sock, to, timeout=10.0)
        dim = int(status["input_dim"])
        frames = np.random.default_rng(1).normal(scale=0.1, size=(300, dim))
        performer = Performer(to, frames, args.fps)
        performer.run(1.0)                      # warm up: the stream exists
        rss_start = _rss_bytes(child.pid)
        rss_peak = [rss_start]

        def tick():
            rss_peak[0] = max(rss_peak[0], _rss_bytes(child.pid))

        for name in ("alone",) + tuple(args.attacks.split(",") if args.attacks else ATTACKS):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
                sock.bind(("127.0.0.1", 0))
                before = query_status(sock, to, timeout=5.0)
            attacker = None
            if name != "alone":
                attacker = subprocess.Popen(
                    [sys.executable, script, "--_attack", name, "--_to", str(port),
                     "--attack-seconds", str(args.attack_seconds), "--attack-rate",
                     str(args.attack_rate), "--fake-dims", str(dim), "1"],
                    stdout=subprocess.PIPE, env=env, text=True)
                time.sleep(0.5)                 # the attacker's interpreter starts
            row = performer.run(args.attack_seconds - 0.5 if attacker else args.attack_seconds,
                                tick)
            sent = None
            if attacker is not None:
                out, _ = attacker.communicate(timeout=60)
                sent = json.loads(out.strip().splitlines()[-1])["sent"] if out.strip() else None
            time.sleep(0.5)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
                sock.bind(("127.0.0.1", 0))
                after = query_status(sock, to, timeout=5.0)
            row.update(condition=name, attack_sent=sent,
                       refused=int(after["errors"]) - int(before["errors"]),
                       rebuilds=int(after["rebuilds"]) - int(before["rebuilds"]),
                       rss_mb=_rss_bytes(child.pid) / 1e6)
            rows.append(row)
        limits = {k: after.get(k) for k in ("max_streams", "rate_limit", "frame_ms")}
    finally:
        child.stdin.close()
        child.wait(timeout=20)
    growth = (rss_peak[0] - rss_start) / 1e6
    load = os.getloadavg()
    print(f"gaitkit serve --abuse over loopback -- model {args.model_dir} (the real "
          f"reconstructor), default limits: {limits}")
    print(f"machine: {os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} "
          f"{load[2]:.2f} (shared with other processes; each attacker is its own process, "
          f"{args.attack_rate:g} datagrams/s at most)")
    print(f"{'condition':<20} {'sent':>8} {'refused':>8} {'rebuilds':>8} {'frames':>6} "
          f"{'unansw.':>7} {'lat med':>8} {'lat p99':>8} {'lat max':>8}")

    def f(x, fmt):
        return f"{x:{fmt}}" if x is not None else "n/a"

    for r in rows:
        print(f"{r['condition']:<20} {f(r['attack_sent'], '8d')} {r['refused']:>8} "
              f"{r['rebuilds']:>8} {r['frames']:>6} {r['unanswered']:>7} "
              f"{f(r['latency_ms_median'], '8.2f')} {f(r['latency_ms_p99'], '8.2f')} "
              f"{f(r['latency_ms_max'], '8.2f')}"
              + (f"  performer refused: {r['performer_errors']}" if r["performer_errors"]
                 else ""))
    print(f"performer: latency in ms (its frame sent -> its output received), "
          f"{performer.out_of_order} answers out of order; server RSS {rss_start / 1e6:.1f} MB "
          f"at the start, grew by {growth:.1f} MB at most")
    if args.json:
        from gaitkit.fileio import atomic_write
        with atomic_write(args.json, "w") as fh:
            json.dump({"rows": rows, "rss_start_mb": rss_start / 1e6, "rss_growth_mb": growth,
                       "limits": limits, "load_average": list(load),
                       "cores": os.cpu_count()}, fh, indent=2)
            fh.write("\n")
    worst = max((r["latency_ms_p99"] or 1e9) for r in rows)
    unanswered = sum(r["unanswered"] for r in rows)
    return 0 if worst < 50 and unanswered == 0 and growth < 100 else 1
