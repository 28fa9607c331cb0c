"""Hostile and careless senders against the real reconstructor, over loopback.

A legitimate performer streams a take at 30 fps (stream id ``"legit"``)
to a server with the default limits, while another sender attacks: a
configuration bomb, ``past 1000000``, a hijack of the stream from another
port, 500 new source ports; and the performer itself sends one frame of
1e300.  In each, every one of the performer's frames is answered within
1 s, and its output index keeps increasing (no restart).  Each test takes
a few seconds (bounded socket timeouts).
"""
import re
import select
import socket
import threading
import time

import numpy as np
import pytest
from test_serve_reconstructor import (
    COLUMNS,
    model_dir,  # noqa: F401 -- the small trained model
)

from gaitkit.realtime.osc import decode_packet, encode_bundle, encode_message
from gaitkit.realtime.replay import load_take
from gaitkit.realtime.server import ServerConfig, StreamHub, UDPServer, model_dir_factory

N_LEGIT = 45  # 1.5 s at 30 fps


@pytest.fixture
def server(model_dir):  # noqa: F811 -- the fixture imported above
    hub = StreamHub(model_dir_factory(model_dir), ServerConfig())
    srv = UDPServer(hub, "127.0.0.1", 0)
    thread = srv.serve_in_thread()
    yield srv
    srv.stop()
    # the server waits up to 5 s for a reconstructor build in flight, which a
    # loaded machine stretches: 30 s still fails a server that never stops
    thread.join(timeout=30)
    srv.close()
    assert not thread.is_alive()


def _socket():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    return sock


class Performer(threading.Thread):
    """Streams the take at 30 fps and records when each output frame arrived."""

    def __init__(self, address, frames, bad_at=None):
        super().__init__(daemon=True)
        self.address, self.frames, self.bad_at = address, frames, bad_at
        self.sock = _socket()
        self.sent, self.received, self.indices, self.errors = {}, {}, [], []
        self.started = threading.Event()

    def _drain(self, until):
        while True:
            wait = until - time.monotonic()
            ready, _, _ = select.select([self.sock], [], [], max(0.0, wait))
            if not ready:
                if wait <= 0:
                    return
                continue
            message = decode_packet(self.sock.recv(65536))
            if message.address == "/gaitkit/out":
                index = message.args[1]
                self.indices.append(index)
                self.received.setdefault(index, time.monotonic())
            elif message.address == "/gaitkit/error":
                self.errors.append(message.args)

    def run(self):
        # the stream exists before the attack starts
        self.sock.sendto(encode_message("/gaitkit/reset", ["legit"]), self.address)
        self._drain(time.monotonic() + 0.2)
        self.started.set()
        start = time.monotonic()
        for k, frame in enumerate(self.frames):
            if k == self.bad_at:
                huge = [1e300] + [float(v) for v in frame[1:]]
                self.sock.sendto(encode_message("/gaitkit/frame", ["legit", *huge],
                                                "s" + "d" * len(huge)), self.address)
            self.sent[k] = time.monotonic()
            self.sock.sendto(encode_message("/gaitkit/frame", ["legit", *map(float, frame)]),
                             self.address)
            self._drain(start + (k + 1) / 30.0)
        self._drain(time.monotonic() + 1.0)
        self.sock.close()

    def check(self):
        assert self.indices == list(range(len(self.frames))), self.indices
        latency = np.array([self.received[k] - self.sent[k] for k in self.sent])
        assert latency.max() < 1.0, latency.max()
        return latency


@pytest.fixture(scope="module")
def frames(model_dir):  # noqa: F811
    take = load_take(model_dir / "walk.bvh", input_names=COLUMNS[:3])
    return np.resize(take.frames, (N_LEGIT, 3)).astype(np.float32).astype(np.float64)


def _run(server, frames, attack, **performer):
    legit = Performer(server.address, frames, **performer)
    legit.start()
    assert legit.started.wait(5)
    with _socket() as attacker:
        attacker.setblocking(False)
        result = attack(attacker, server.address)
    legit.join(timeout=20)
    assert not legit.is_alive()
    legit.check()
    return legit, result


def _replies(sock, seconds=0.3):
    out, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        ready, _, _ = select.select([sock], [], [], 0.05)
        if ready:
            out.append(decode_packet(sock.recv(65536)))
    return out


def test_config_bomb(server, frames):
    def attack(sock, to):
        on = encode_message("/gaitkit/config", ["bomb", "mapping", "on"], "sss")
        off = encode_message("/gaitkit/config", ["bomb", "mapping", "off"], "sss")
        for k in range(30):  # 30 bundles of 64 configurations, 0.5 s
            sock.sendto(encode_bundle([on if (k + j) % 2 else off for j in range(64)]), to)
            time.sleep(1 / 60)
        return _replies(sock)

    _run(server, frames, attack)
    hub = server.hub
    # 1920 configurations in 0.5 s: merged while they wait, refused over the
    # rebuild rate (config_rate, 1/s, burst 3) or the message rate, or left to
    # the kernel; a handful of rebuilds
    assert hub.counters["configs_merged"] + hub.errors["busy"] + hub.errors["flood"] > 100
    assert 1 <= hub.counters["rebuilds"] <= 8


def test_past_a_million_is_refused_naming_the_limit(server, frames):
    def attack(sock, to):
        for _ in range(20):
            sock.sendto(encode_message("/gaitkit/config", ["past", 1000000], "si"), to)
            time.sleep(0.02)
        return _replies(sock)

    _, replies = _run(server, frames, attack)
    errors = [m.args for m in replies if m.address == "/gaitkit/error"]
    assert errors and all(code == "bad_config" for code, _ in errors)
    assert "past must be within 0..150 frames" in errors[0][1]


def test_a_1e300_frame_is_refused_and_the_next_one_answered(server, frames):
    legit, _ = _run(server, frames, lambda sock, to: None, bad_at=10)
    (error,) = legit.errors
    assert error[0] == "out_of_range" and "max_input" in error[1]


def test_hijack_from_another_port_is_refused(server, frames):
    def attack(sock, to):
        for _ in range(10):
            sock.sendto(encode_message("/gaitkit/reset", ["legit"]), to)
            sock.sendto(encode_message("/gaitkit/config", ["legit", "mapping", 0]), to)
            sock.sendto(encode_message("/gaitkit/frame", ["legit", 0.0, 0.0, 0.0]), to)
            sock.sendto(encode_message("/gaitkit/claim", ["legit", "0" * 16]), to)
            time.sleep(0.05)
        sock.sendto(encode_message("/gaitkit/status", ["legit"]), to)
        return _replies(sock)

    _, replies = _run(server, frames, attack)
    codes = {m.args[0] for m in replies if m.address == "/gaitkit/error"}
    assert codes == {"not_owner"}
    assert not [m for m in replies if m.address in ("/gaitkit/status", "/gaitkit/out")]


def test_500_new_ports_never_evict_the_performer(server, frames):
    def attack(sock, to):
        frame = encode_message("/gaitkit/frame", [0.0, 0.0, 0.0])
        for k in range(500):  # 500 ports in 1 s
            with _socket() as newcomer:
                newcomer.sendto(frame, to)
            if k % 5 == 4:
                time.sleep(0.01)

    _run(server, frames, attack)
    hub = server.hub
    assert hub.counters["streams_evicted"] == 0
    assert hub.errors["new_stream_rate"] + hub.errors["too_many_streams"] > 400
    assert hub.n_streams <= hub.limits["max_streams"]


@pytest.mark.parametrize("config, match", [
    (ServerConfig(max_frame_ms=1e-4), r"ms a frame, over the server's 0.0001 ms \(max_frame_ms\)"),
    (ServerConfig(max_stream_mb=0.001), r"MB, over the server's 0.001 MB per stream "
                                        r"\(max_stream_mb\)"),
])
def test_settings_dearer_than_the_limits_are_refused_and_the_stream_goes_on(
        model_dir, frames, config, match):  # noqa: F811 -- the fixture imported above
    hub = StreamHub(model_dir_factory(model_dir), config)
    addr = ("127.0.0.1", 40000)
    first = hub.handle(encode_message("/gaitkit/frame", list(frames[0])), addr)
    replies = hub.handle(encode_message("/gaitkit/config", ["future", 2]), addr)
    (error,) = [m.args for m in (decode_packet(raw) for raw, _ in replies)
                if m.address == "/gaitkit/error"]
    assert error[0] == "bad_config" and re.search(match, error[1]), error
    assert "keeps its settings" in error[1]
    (out,) = [decode_packet(raw) for raw, _ in
              hub.handle(encode_message("/gaitkit/frame", list(frames[1])), addr)]
    assert decode_packet(first[0][0]).args[0] == 0 and out.args[0] == 1  # the same take
