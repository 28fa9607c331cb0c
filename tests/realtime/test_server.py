"""The serve protocol (StreamHub), the UDP server on loopback, and the stdin mode.

The reconstructor is the deterministic fake of ``serve_fakes.py``; every
exchange is bounded (frame counts, socket timeouts of a few seconds).
"""
import io
import re
import socket
import threading
import time
import tracemalloc

import numpy as np
import pytest

from gaitkit.errors import UsageError
from gaitkit.realtime.osc import decode_packet, encode_bundle, encode_message
from gaitkit.realtime.server import (ServerConfig, StreamHub, UDPServer, config_value,
                                     derived_limits,
                                     parse_host_port, serve_stdin)
from serve_fakes import FakeReconstructor, offline

D = 4  # the fake's input dimensions
ADDR_A = ("127.0.0.1", 40001)
ADDR_B = ("127.0.0.1", 40002)


def _frames(seed, n=50):
    """Input frames, shape (n, D), seeded; float32 values, as OSC's 'f' carries them."""
    return np.random.default_rng(seed).normal(size=(n, D)).astype(np.float32).astype(np.float64)


def _hub(config=None, **fake_options):
    return StreamHub(lambda: FakeReconstructor(D, 3, **fake_options), config or ServerConfig())


def _decoded(replies):
    return [(decode_packet(raw), dest) for raw, dest in replies]


def _outs(replies):
    return [m for m, _ in _decoded(replies) if m.address == "/gaitkit/out"]


def _errors(replies):
    return [m.args for m, _ in _decoded(replies) if m.address == "/gaitkit/error"]


def _assert_same_as_offline(messages, expected, with_id=False):
    """OSC output frames equal the offline frames (values at float32)."""
    assert len(messages) == len(expected)
    k = 1 if with_id else 0
    for message, frame in zip(messages, expected):
        index, label, state = message.args[k:k + 3]
        assert (index, label, state) == (frame.index, frame.label, frame.state)
        np.testing.assert_array_equal(np.array(message.args[k + 3:]),
                                      frame.values.astype(np.float32))


# ----------------------------------------------------------------- the protocol
def test_frames_give_exactly_the_offline_outputs():
    frames = _frames(seed=1)
    hub = _hub()
    replies = []
    for frame in frames:
        replies += hub.handle(encode_message("/gaitkit/frame", list(frame)), ADDR_A)
    _assert_same_as_offline(_outs(replies), offline(frames))
    assert all(dest == ADDR_A for _, dest in replies)
    assert hub.counters["frames"] == 50 and hub.counters["outputs"] == 50
    assert sum(hub.errors.values()) == 0


def test_stream_ids_and_pd_style_float_ids():
    frames = _frames(seed=2, n=10)
    hub = _hub()
    replies = []
    for frame in frames:
        # Pure Data sends every number as a float: 7.0 is stream 7
        replies += hub.handle(encode_message("/gaitkit/frame", [7.0, *frame]), ADDR_A)
    outs = _outs(replies)
    assert {m.args[0] for m in outs} == {7} and outs[0].tags.startswith("iisi")
    _assert_same_as_offline(outs, offline(frames), with_id=True)
    replies = hub.handle(encode_message("/gaitkit/frame", ["dancer", *frames[0]]), ADDR_A)
    assert _outs(replies)[0].args[:2] == ("dancer", 0)
    assert hub.n_streams == 2


@pytest.mark.parametrize("stream_id", [None, 7, "dancer"])
def test_output_datagrams_are_what_the_general_encoder_makes(stream_id):
    frame = _frames(seed=18, n=1)[0]
    head = [] if stream_id is None else [stream_id]
    (raw, _), = _hub().handle(encode_message("/gaitkit/frame", head + list(frame)), ADDR_A)
    (expected,) = offline(frame[None, :])
    assert raw == encode_message("/gaitkit/out", head + [0, expected.label, expected.state]
                                 + [float(v) for v in expected.values])


def test_joints_by_name_equal_frames_by_position():
    frames = _frames(seed=3, n=8)
    hub = _hub()
    replies = []
    for frame in frames:
        pairs = []
        for i in reversed(range(D)):  # any order
            pairs += [f"in{i}", float(frame[i])]
        replies += hub.handle(encode_message("/gaitkit/joints", pairs), ADDR_A)
    _assert_same_as_offline(_outs(replies), offline(frames))


def test_two_streams_interleaved_do_not_disturb_each_other():
    fa, fb = _frames(seed=4), _frames(seed=5)
    hub = _hub()
    ra, rb = [], []
    for a, b in zip(fa, fb):
        ra += hub.handle(encode_message("/gaitkit/frame", list(a)), ADDR_A)
        hub.handle(b"garbage!", ADDR_B)  # errors in between change nothing
        rb += hub.handle(encode_message("/gaitkit/frame", list(b)), ADDR_B)
    _assert_same_as_offline(_outs(ra), offline(fa))
    _assert_same_as_offline(_outs(rb), offline(fb))
    assert hub.errors["malformed"] == 50


def test_bundles_are_unpacked_in_order():
    frames = _frames(seed=6, n=5)
    hub = _hub()
    raw = encode_bundle([encode_message("/gaitkit/frame", list(f)) for f in frames])
    _assert_same_as_offline(_outs(hub.handle(raw, ADDR_A)), offline(frames))


# ----------------------------------------------------------------- control
def test_reset_restarts_the_take():
    frames = _frames(seed=7, n=6)
    hub = _hub()
    for frame in frames:
        hub.handle(encode_message("/gaitkit/frame", list(frame)), ADDR_A)
    assert hub.handle(encode_message("/gaitkit/reset"), ADDR_A) == []
    replies = []
    for frame in frames:
        replies += hub.handle(encode_message("/gaitkit/frame", list(frame)), ADDR_A)
    _assert_same_as_offline(_outs(replies), offline(frames))


def test_flush_sends_the_frames_waiting_in_the_delay():
    frames = _frames(seed=17, n=7)
    hub = _hub(future=2)
    assert hub.handle(encode_message("/gaitkit/flush"), ADDR_A) == []  # no stream yet
    replies = []
    for frame in frames:
        replies += hub.handle(encode_message("/gaitkit/frame", ["p", *frame]), ADDR_A)
    assert len(_outs(replies)) == 5
    replies += hub.handle(encode_message("/gaitkit/flush", ["p"]), ADDR_A)
    _assert_same_as_offline(_outs(replies), offline(frames, future=2, flush=True), with_id=True)
    (message, _), = _decoded(hub.handle(encode_message("/gaitkit/status", ["p"]), ADDR_A))
    assert dict(zip(message.args[::2], message.args[1::2]))["stream.flush"] == 1


def test_config_changes_future_and_mapping_of_that_stream_only():
    frames = _frames(seed=8, n=12)
    hub = _hub()
    assert hub.handle(encode_message("/gaitkit/config", ["future", 2, "mapping", False]),
                      ADDR_A) == []
    ra, rb = [], []
    for frame in frames:
        ra += hub.handle(encode_message("/gaitkit/frame", list(frame)), ADDR_A)
        rb += hub.handle(encode_message("/gaitkit/frame", list(frame)), ADDR_B)
    _assert_same_as_offline(_outs(ra), offline(frames, future=2, mapping=False))
    _assert_same_as_offline(_outs(rb), offline(frames))


def test_a_refused_config_leaves_the_stream_as_it_was():
    hub = _hub()
    frame = encode_message("/gaitkit/frame", [1.0] * D)
    hub.handle(frame, ADDR_A)
    (error,) = _errors(hub.handle(encode_message("/gaitkit/config", ["strategy", "beam"]),
                                  ADDR_A))
    assert error[0] == "bad_config" and "unknown strategy 'beam'" in error[1]
    # a value the settings accept but the (fake) reconstructor refuses when built aside
    (error,) = _errors(hub.handle(encode_message("/gaitkit/config", ["strategy", "fixed-lag",
                                                                     "lag", 2]), ADDR_A))
    assert error[0] == "bad_config" and "keeps its settings" in error[1]
    assert _outs(hub.handle(frame, ADDR_A))[0].args[0] == 1


def test_status_answers_counters_and_the_streams_options():
    hub = _hub()
    hub.handle(encode_message("/gaitkit/config", ["s1", "strategy", "filter"]), ADDR_A)
    hub.handle(encode_message("/gaitkit/frame", ["s1", 1.0, 2.0, 3.0, 4.0]), ADDR_A)
    (message, dest), = _decoded(hub.handle(encode_message("/gaitkit/status", ["s1"]), ADDR_A))
    assert message.address == "/gaitkit/status" and dest == ADDR_A
    status = dict(zip(message.args[::2], message.args[1::2]))
    assert status["stream"] == "s1" and status["stream.frames"] == 1
    assert len(status["stream.token"]) == 16
    assert status["stream.reconstructor.strategy"] == "filter"
    assert status["input_dim"] == D and status["output_dim"] == 3 and status["streams"] == 1
    # a sender without a stream gets the server's part only
    (message, _), = _decoded(hub.handle(encode_message("/gaitkit/status"), ADDR_B))
    assert "stream" not in message.args and "frames" in message.args


def test_send_to_redirects_outputs_status_and_errors():
    target = ("127.0.0.1", 45000)
    hub = _hub(ServerConfig(send_to=target))
    replies = hub.handle(encode_message("/gaitkit/frame", [0.0] * D), ADDR_A)
    replies += hub.handle(encode_message("/gaitkit/status"), ADDR_A)
    replies += hub.handle(b"bad!", ADDR_A)
    assert len(replies) == 3 and {dest for _, dest in replies} == {target}


@pytest.mark.parametrize("key, value, expected", [
    ("past", 10, 10), ("future", 2.0, 2), ("lag", "3", 3), ("mapping", "off", False),
    ("mapping", True, True), ("mapping", 1.0, True), ("strategy", "filter", "filter"),
    ("engine", "recursive", "recursive"), ("input_deltas", "on", True),
    ("assignment", "soft", "soft"), ("shrinkage", "0.5", 0.5), ("shrinkage", 1, 1.0),
])
def test_config_values(key, value, expected):
    assert config_value(key, value) == expected


@pytest.mark.parametrize("key, value, match", [
    ("speed", 1, "unknown config key 'speed'"),
    ("past", -1, r"past must be within 0\.\.150 frames \(the limit of this setting\), got -1"),
    ("past", 1000000, r"past must be within 0\.\.150 frames"),
    ("future", 1.5, "whole number"), ("lag", "x", "lag takes a whole number in 0..60 frames"),
    ("mapping", 2, "mapping takes on/off"), ("strategy", 3, "unknown strategy 3"),
    ("input_deltas", "maybe", "input_deltas takes on/off"),
    ("shrinkage", -1.5, r"shrinkage must be within -1\.\.1e\+06"),
    ("shrinkage", "x", "shrinkage takes a number"), ("shrinkage", True, "shrinkage takes a number"),
    ("shrinkage", float("nan"), "shrinkage takes a number"),
])
def test_config_values_refused(key, value, match):
    with pytest.raises(UsageError, match=match):
        config_value(key, value)


# ----------------------------------------------------------------- errors
@pytest.mark.parametrize("raw, code, match", [
    (b"not osc", "malformed", "multiple of 4"),
    (encode_message("/gaitkit/nothing", [1]), "unknown_address", "unknown address"),
    (encode_message("/gaitkit/frame", [1.0, 2.0]), "frame_size", "takes 4 values"),
    (encode_message("/gaitkit/frame", [1.0, float("nan"), 2.0, 3.0]), "non_finite", "in1"),
    (encode_message("/gaitkit/frame", [1.0, "x", 2.0, 3.0]), "bad_args", "must be numbers"),
    (encode_message("/gaitkit/frame", [None, 1.0, 2.0, 3.0, 4.0]), "bad_args", "stream id"),
    (encode_message("/gaitkit/frame", [1.5, 1.0, 2.0, 3.0, 4.0]), "bad_args", "whole number"),
    (encode_message("/gaitkit/frame", [1e12, 1.0, 2.0, 3.0, 4.0], "dffff"), "bad_args", "int32"),
    (encode_message("/gaitkit/frame", ["x" * 65, 1.0, 2.0, 3.0, 4.0]), "bad_args", "1 to 64"),
    (encode_message("/gaitkit/joints", ["in0", 1.0, "knee", 2.0]), "unknown_joint", "'knee'"),
    (encode_message("/gaitkit/joints", ["in0", 1.0]), "missing_joint", "in1, in2, in3"),
    (encode_message("/gaitkit/joints", [1.0, "in0"]), "bad_args", "name/value pairs"),
    (encode_message("/gaitkit/config", ["past", -2]), "bad_config", "within 0..150"),
    (encode_message("/gaitkit/frame", [1.0, 1e300, 2.0, 3.0], "fdff"), "out_of_range",
     r"in1 = 1e\+300"),
    (encode_bundle([encode_message("/gaitkit/status")] * 65), "malformed", "at most 64"),
    (encode_bundle([encode_bundle([encode_bundle([encode_message("/gaitkit/status")])])]),
     "malformed", "nested more than 2 deep"),
    (encode_message("/gaitkit/config", ["strategy", "beam"]), "bad_config", "unknown strategy"),
    (encode_message("/gaitkit/config", []), "bad_args", "key/value pairs"),
    (encode_message("/gaitkit/reset", [1, 2]), "bad_args", "at most a stream id"),
    (encode_message("/gaitkit/status", [1, 2]), "bad_args", "at most a stream id"),
    (encode_message("/gaitkit/flush", [1, 2]), "bad_args", "at most a stream id"),
])
def test_errors_are_counted_and_answered(raw, code, match):
    hub = _hub()
    replies = hub.handle(raw, ADDR_A)
    (error,) = _errors(replies)
    assert error[0] == code
    assert re.search(match, error[1]), error[1]
    assert hub.errors[code] == 1 and replies[0][1] == ADDR_A
    assert hub.counters["frames"] == 0


def test_reconstructor_refusals_and_internal_errors_are_answered():
    class Picky(FakeReconstructor):
        def push(self, frame):
            if frame[0] > 100:
                raise UsageError("value out of the model's range")
            if frame[0] < -100:
                raise RuntimeError("bug")
            return super().push(frame)

    hub = StreamHub(lambda: Picky(D, 3))
    good = _frames(seed=9, n=3)
    replies = hub.handle(encode_message("/gaitkit/frame", [500.0, 0, 0, 0.0]), ADDR_A)
    replies += hub.handle(encode_message("/gaitkit/frame", [-500.0, 0, 0, 0.0]), ADDR_A)
    assert [e[0] for e in _errors(replies)] == ["reconstructor", "internal"]
    assert "out of the model's range" in _errors(replies)[0][1]
    replies = []
    for frame in good:
        replies += hub.handle(encode_message("/gaitkit/frame", list(frame)), ADDR_A)
    _assert_same_as_offline(_outs(replies), offline(good))


def test_only_an_idle_stream_is_evicted_for_a_newcomer():
    now = [0.0]
    hub = StreamHub(lambda: FakeReconstructor(D, 3),
                    ServerConfig(max_streams=2, idle_seconds=5), clock=lambda: now[0])
    frame = encode_message("/gaitkit/frame", [1.0] * D)
    for port in (1, 2, 1):
        hub.handle(frame, ("127.0.0.1", port))
    (error,) = _errors(hub.handle(frame, ("127.0.0.1", 3)))  # both active: refused
    assert error[0] == "too_many_streams" and "idle_seconds" in error[1]
    now[0] = 4.0
    hub.handle(frame, ("127.0.0.1", 1))
    now[0] = 6.0  # stream 2 idle for 6 s, stream 1 for 2 s
    assert _outs(hub.handle(frame, ("127.0.0.1", 3)))
    assert hub.n_streams == 2 and hub.counters["streams_evicted"] == 1
    again = _outs(hub.handle(frame, ("127.0.0.1", 1)))
    assert again[0].args[0] == 3  # stream 1 kept its history
    now[0] = 20.0
    restarted = _outs(hub.handle(frame, ("127.0.0.1", 2)))
    assert restarted[0].args[0] == 0  # stream 2 was evicted and starts anew


def test_refuse_policy_answers_too_many_streams():
    hub = _hub(ServerConfig(max_streams=1, eviction="refuse"))
    frame = encode_message("/gaitkit/frame", [1.0] * D)
    assert _outs(hub.handle(frame, ADDR_A))
    (error,) = _errors(hub.handle(frame, ADDR_B))
    assert error[0] == "too_many_streams" and hub.n_streams == 1
    assert _outs(hub.handle(frame, ADDR_A))[0].args[0] == 1


def test_flood_is_limited_per_sender_and_others_go_on():
    now = [0.0]
    hub = StreamHub(lambda: FakeReconstructor(D, 3),
                    ServerConfig(rate_limit=100, burst=10, error_rate=2), clock=lambda: now[0])
    frame = encode_message("/gaitkit/frame", [1.0] * D)
    flood = [hub.handle(frame, ADDR_A) for _ in range(1000)]  # all at one instant
    assert sum(len(_outs(r)) for r in flood) == 10
    assert hub.errors["flood"] == 990
    assert sum(len(_errors(r)) for r in flood) == 2  # error replies are limited too
    assert len(_outs(hub.handle(frame, ADDR_B))) == 1  # another sender is not affected
    now[0] += 0.05  # 5 tokens later
    assert sum(len(_outs(hub.handle(frame, ADDR_A))) for _ in range(20)) == 5


def test_fuzzed_datagrams_never_stop_the_hub():
    """4000 damaged datagrams (seed 8), then a good stream still gives the offline frames."""
    rng = np.random.default_rng(8)
    now = [0.0]
    hub = StreamHub(lambda: FakeReconstructor(D, 3),
                    ServerConfig(rate_limit=0, idle_seconds=1.0), clock=lambda: now[0])
    valid = [encode_message("/gaitkit/frame", [1.0] * D),
             encode_message("/gaitkit/joints", ["in0", 1.0, "in1", 2.0, "in2", 3.0, "in3", 4.0]),
             encode_message("/gaitkit/config", ["past", 3]),
             encode_bundle([encode_message("/gaitkit/status"), encode_message("/gaitkit/reset")])]
    for k in range(4000):
        raw = bytearray(valid[k % len(valid)])
        for _ in range(1 + k % 3):
            raw[rng.integers(len(raw))] = int(rng.integers(256))
        if k % 5 == 0:
            raw = raw[:int(rng.integers(len(raw)))]
        hub.handle(bytes(raw), ("127.0.0.1", 50000 + k % 7))
        now[0] += 0.01
    assert sum(hub.errors.values()) > 1000 and hub.errors["internal"] == 0
    now[0] += 2.0  # the fuzzed streams are idle now
    frames = _frames(seed=10, n=5)
    replies = []
    for frame in frames:
        replies += hub.handle(encode_message("/gaitkit/frame", list(frame)), ADDR_A)
    _assert_same_as_offline(_outs(replies), offline(frames))


def test_memory_stays_constant_over_a_long_stream():
    hub = _hub(ServerConfig(max_streams=4, max_senders=16, rate_limit=0))
    datagrams = [encode_message("/gaitkit/frame", list(f)) for f in _frames(seed=11, n=100)]

    def run(n):
        for k in range(n):
            # 40 senders cycling through a table of 16, 4 streams kept
            hub.handle(datagrams[k % 100], ("127.0.0.1", 1000 + k % 40))

    run(3000)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        run(8000)
        after = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert after - before < 64 * 1024
    assert hub.n_streams == 4 and len(hub._senders) == 16


# ----------------------------------------------------------------- UDP on loopback
@pytest.fixture
def server():
    # no rate limit: lock-step streaming on loopback runs at many kHz
    hub = _hub(ServerConfig(max_streams=4, rate_limit=0))
    srv = UDPServer(hub, "127.0.0.1", 0)
    thread = srv.serve_in_thread()
    yield srv
    srv.stop()
    thread.join(timeout=30)
    srv.close()
    assert not thread.is_alive()


def _client():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(5.0)
    return sock


def _stream_lockstep(sock, address, frames, stream_id=None):
    """Send each frame and wait for its output (the fake has no delay)."""
    outs = []
    for frame in frames:
        head = [] if stream_id is None else [stream_id]
        sock.sendto(encode_message("/gaitkit/frame", head + list(frame)), address)
        outs.append(decode_packet(sock.recv(65536)))
    return outs


def test_udp_stream_gives_exactly_the_offline_frames(server):
    frames = _frames(seed=12, n=300)
    with _client() as sock:
        outs = _stream_lockstep(sock, server.address, frames)
    _assert_same_as_offline(outs, offline(frames))


def test_udp_two_streams_at_once(server):
    fa, fb = _frames(seed=13, n=200), _frames(seed=14, n=200)
    results = {}

    def run(name, frames):
        with _client() as sock:
            results[name] = _stream_lockstep(sock, server.address, frames)

    threads = [threading.Thread(target=run, args=("a", fa)),
               threading.Thread(target=run, args=("b", fb))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    _assert_same_as_offline(results["a"], offline(fa))
    _assert_same_as_offline(results["b"], offline(fb))
    assert server.hub.n_streams == 2


def test_udp_errors_are_answered_and_status_reports_them(server):
    with _client() as sock:
        sock.sendto(b"\x00\x01\x02\x03", server.address)
        code, text = decode_packet(sock.recv(65536)).args
        assert code == "malformed" and "starts with '/'" in text
        sock.sendto(encode_message("/gaitkit/frame", [1.0]), server.address)
        assert decode_packet(sock.recv(65536)).args[0] == "frame_size"
        sock.sendto(encode_message("/gaitkit/status"), server.address)
        status = decode_packet(sock.recv(65536))
    pairs = dict(zip(status.args[::2], status.args[1::2]))
    assert pairs["errors.malformed"] == 1 and pairs["errors.frame_size"] == 1


def test_udp_send_to_another_port():
    receiver = _client()
    hub = _hub(ServerConfig(send_to=receiver.getsockname(), rate_limit=0))
    frames = _frames(seed=15, n=20)
    with UDPServer(hub, "127.0.0.1", 0) as srv, _client() as sender, receiver:
        thread = srv.serve_in_thread()
        outs = []
        for frame in frames:
            sender.sendto(encode_message("/gaitkit/frame", list(frame)), srv.address)
            outs.append(decode_packet(receiver.recv(65536)))
        srv.stop()
        thread.join(timeout=30)
    _assert_same_as_offline(outs, offline(frames))


def test_stop_ends_the_loop_promptly():
    srv = UDPServer(_hub(), "127.0.0.1", 0)
    thread = srv.serve_in_thread()
    time.sleep(0.05)
    started = time.monotonic()
    srv.stop()
    thread.join(timeout=30)
    srv.close()
    assert not thread.is_alive() and time.monotonic() - started < 1.0


def test_port_in_use_is_a_usage_error():
    with _client() as taken:
        with pytest.raises(UsageError, match="cannot listen on 127.0.0.1"):
            UDPServer(_hub(), "127.0.0.1", taken.getsockname()[1])


@pytest.mark.parametrize("text, expected", [
    ("127.0.0.1:9000", ("127.0.0.1", 9000)), ("9001", ("127.0.0.1", 9001)),
    (":9002", ("127.0.0.1", 9002)),
])
def test_parse_host_port(text, expected):
    assert parse_host_port(text) == expected


@pytest.mark.parametrize("text, match", [("host:port", "expected HOST:PORT"),
                                         ("127.0.0.1:70000", "0..65535")])
def test_parse_host_port_refuses(text, match):
    with pytest.raises(UsageError, match=match):
        parse_host_port(text)


# ----------------------------------------------------------------- stdin mode
def test_stdin_refused_config_leaves_the_take_going():
    stdout, stderr = io.StringIO(), io.StringIO()
    lines = "1 2 3 4\nconfig strategy beam\nconfig past 1000000\n1 2 3 4\n"
    counts = serve_stdin(lambda: FakeReconstructor(D, 3), io.StringIO(lines), stdout, stderr)
    assert counts["errors"] == 2
    errors = stderr.getvalue().splitlines()[2:]
    assert errors == ["gaitkit: stdin line 2: unknown strategy 'beam' (choose viterbi, filter, "
                      "fixed-lag)",
                      "gaitkit: stdin line 3: past must be within 0..150 frames (the limit of "
                      "this setting), got 1e+06"]
    assert [line.split()[0] for line in stdout.getvalue().splitlines()] == ["0", "1"]


def test_stdin_mode_lines_in_lines_out():
    frames = _frames(seed=16, n=10)
    lines = ["# a comment", ""] + [" ".join(repr(float(v)) for v in f) for f in frames[:5]]
    lines += ["1 2 3", "1 2 nan 4", "1 2 x 4", "jump", "config future 1", "status"]
    lines += ["reset"] + [" ".join(repr(float(v)) for v in f) for f in frames]
    stdout, stderr = io.StringIO(), io.StringIO()
    counts = serve_stdin(FakeReconstructor(D, 3), io.StringIO("\n".join(lines) + "\n"),
                         stdout, stderr)
    assert counts["errors"] == 4 and counts["frames"] == 15
    errors = stderr.getvalue().splitlines()
    assert errors[0] == ("gaitkit serve --stdin: one frame per line, 4 values in this order: "
                         "in0 in1 in2 in3")
    assert errors[2] == "gaitkit: stdin line 8: a frame takes 4 values, got 3"
    assert "NaN" in errors[3] and "not a number" in errors[4] and "unknown command" in errors[5]
    out = stdout.getvalue().splitlines()
    status = [line for line in out if line.startswith("# status")]
    assert len(status) == 1 and '"future": 1' in status[0]
    rows = [line.split() for line in out if not line.startswith("#")]
    expected = offline(frames[:5]) + offline(frames, future=1)
    assert len(rows) == len(expected) == 14
    for row, frame in zip(rows, expected):
        assert (int(row[0]), row[1], int(row[2])) == (frame.index, frame.label, frame.state)
        np.testing.assert_allclose([float(v) for v in row[3:]], frame.values, rtol=1e-8)


# ----------------------------------------------------------------- ownership and limits
def _status(hub, addr, *args):
    (message, _), = _decoded(hub.handle(encode_message("/gaitkit/status", list(args)), addr))
    return dict(zip(message.args[::2], message.args[1::2]))


def test_a_stream_belongs_to_its_sender_until_claimed_with_its_token():
    hub = _hub()
    frames = _frames(seed=30, n=4)
    hub.handle(encode_message("/gaitkit/frame", ["p", *frames[0]]), ADDR_A)
    for raw in (encode_message("/gaitkit/reset", ["p"]), encode_message("/gaitkit/status", ["p"]),
                encode_message("/gaitkit/config", ["p", "mapping", 0]),
                encode_message("/gaitkit/flush", ["p"]),
                encode_message("/gaitkit/frame", ["p", *frames[1]]),
                encode_message("/gaitkit/claim", ["p", "f" * 16])):
        (error,) = _errors(hub.handle(raw, ADDR_B))
        assert error[0] == "not_owner", error
    token = _status(hub, ADDR_A, "p")["stream.token"]
    assert hub.handle(encode_message("/gaitkit/claim", ["p", token]), ADDR_B) == []
    outs = _outs(hub.handle(encode_message("/gaitkit/frame", ["p", *frames[1]]), ADDR_B))
    assert outs[0].args[:2] == ("p", 1)  # the same take goes on from the new address
    (error,) = _errors(hub.handle(encode_message("/gaitkit/reset", ["p"]), ADDR_A))
    assert error[0] == "not_owner"


def test_a_secret_is_needed_on_control_messages_only():
    hub = _hub(ServerConfig(secret="s3cret-words"))
    frame = encode_message("/gaitkit/frame", [1.0] * D)
    assert _outs(hub.handle(frame, ADDR_A))
    for args in ([], ["secret", "wrong-one"]):
        (error,) = _errors(hub.handle(encode_message("/gaitkit/reset", args), ADDR_A))
        assert error[0] == "bad_secret" and "--secret" in error[1]
    assert hub.handle(encode_message("/gaitkit/reset", ["secret", "s3cret-words"]), ADDR_A) == []
    assert _outs(hub.handle(frame, ADDR_A))[0].args[0] == 0
    config = encode_message("/gaitkit/config", ["future", 1, "secret", "s3cret-words"])
    assert hub.handle(config, ADDR_A) == []
    assert _outs(hub.handle(frame, ADDR_A)) == []  # F = 1: one frame of delay now


def test_new_streams_are_limited_per_host_and_in_all():
    now = [0.0]
    hub = StreamHub(lambda: FakeReconstructor(D, 3),
                    ServerConfig(max_streams=64, new_stream_rate=2, new_stream_total=3),
                    clock=lambda: now[0])
    frame = encode_message("/gaitkit/frame", [1.0] * D)
    codes = [(_errors(hub.handle(frame, ("127.0.0.1", 1000 + k))) or [("ok",)])[0][0]
             for k in range(6)]
    assert codes == ["ok"] * 3 + ["new_stream_rate"] * 3  # the total's burst of 3
    (error,) = _errors(hub.handle(frame, ("127.0.0.2", 1)))
    assert error[0] == "new_stream_rate" and "new_stream_total" in error[1]
    now[0] = 1.0
    assert _outs(hub.handle(frame, ("127.0.0.2", 1)))  # another host, a second later


def test_a_streams_queue_and_cpu_share_are_bounded():
    hub = _hub(ServerConfig(queue=4, rate_limit=0))
    bundle = encode_bundle([encode_message("/gaitkit/frame", [1.0] * D)] * 10)
    replies = hub.receive(bundle, ADDR_A)
    assert [e[0] for e in _errors(replies)] == ["busy"] * 6
    while hub.has_work():
        replies += hub.run_one()
    assert len(_outs(replies)) == 4
    # a stream over its share of the server's time has its frames dropped
    slow = StreamHub(lambda: FakeReconstructor(D, 3, work=400),
                     ServerConfig(rate_limit=0, cpu_share=0.0005), clock=lambda: 0.0)
    frame = encode_message("/gaitkit/frame", [1.0] * D)
    results = [slow.handle(frame, ADDR_A) for _ in range(400)]
    texts = [e[1] for r in results for e in _errors(r)]
    assert slow.errors["busy"] > 100 and texts and all("cpu_share" in t for t in texts)
    assert slow.counters["frames"] + slow.errors["busy"] == 400


def test_the_default_rate_limit_follows_the_cost_of_a_frame():
    cheap = derived_limits(ServerConfig(), 0.0001, 30.0)
    assert cheap["max_streams"] == 8 and cheap["rate_limit"] == 1000.0
    dear = derived_limits(ServerConfig(), 0.0027, 30.0)  # the 2.7 ms a frame
    assert dear["rate_limit"] >= 60.0
    # the limits together fit in 80 % of the server's time
    assert dear["max_streams"] * dear["rate_limit"] * 0.0027 <= 0.8 + 1e-9
    assert dear["max_streams"] == 4
    assert derived_limits(ServerConfig(rate_limit=50), 0.0027, 30.0)["rate_limit"] == 50


def test_a_non_loopback_address_needs_send_to():
    with pytest.raises(UsageError, match="needs --send-to HOST:PORT"):
        UDPServer(_hub(), "0.0.0.0", 0)
    with UDPServer(_hub(ServerConfig(send_to=("127.0.0.1", 9))), "0.0.0.0", 0) as srv:
        assert srv.address[0] == "0.0.0.0"


def test_udp_config_is_built_aside_and_later_frames_use_it(server):
    frames = _frames(seed=31, n=6)
    with _client() as sock:
        outs = _stream_lockstep(sock, server.address, frames[:2])
        sock.sendto(encode_message("/gaitkit/config", ["mapping", 0]), server.address)
        outs += _stream_lockstep(sock, server.address, frames[2:])
    expected = offline(frames[:2]) + offline(frames[2:], mapping=False)  # a new take
    _assert_same_as_offline(outs, expected)


# ----------------------------------------------------------------- OSC and stdin parity
@pytest.mark.parametrize("line, osc", [
    ("1 2 nan 4", encode_message("/gaitkit/frame", [1.0, 2.0, float("nan"), 4.0])),
    ("1 1e300 3 4", encode_message("/gaitkit/frame", [1.0, 1e300, 3.0, 4.0], "dddd")),
    ("joints in0 1 in1 2", encode_message("/gaitkit/joints", ["in0", 1.0, "in1", 2.0])),
    ("joints in0 1 knee 2", encode_message("/gaitkit/joints", ["in0", 1.0, "knee", 2.0])),
    ("config past 1000000", encode_message("/gaitkit/config", ["past", 1000000])),
    ("config strategy fixed-lag", encode_message("/gaitkit/config", ["strategy", "fixed-lag"])),
    ("config speed 3", encode_message("/gaitkit/config", ["speed", 3])),
    ("reset 1 2", encode_message("/gaitkit/reset", [1, 2])),
])
def test_stdin_and_osc_refuse_alike(line, osc):
    stderr = io.StringIO()
    serve_stdin(lambda: FakeReconstructor(D, 3), io.StringIO(line + "\n"), io.StringIO(),
                stderr)
    (code, text), = _errors(_hub().handle(osc, ADDR_A))
    assert stderr.getvalue().splitlines()[-1] == f"gaitkit: stdin line 1: {text}", code


def test_stdin_flush_and_a_huge_frame_leave_the_take_going():
    frames = _frames(seed=32, n=5)
    lines = [" ".join(repr(float(v)) for v in f) for f in frames[:3]]
    lines += ["1e300 0 0 0"] + [" ".join(repr(float(v)) for v in f) for f in frames[3:]]
    lines += ["flush"]
    stdout, stderr = io.StringIO(), io.StringIO()
    counts = serve_stdin(lambda: FakeReconstructor(D, 3, future=2),
                         io.StringIO("config future 2\n" + "\n".join(lines) + "\n"),
                         stdout, stderr)
    assert counts["errors"] == 1 and "max_input" in stderr.getvalue()
    rows = [line.split() for line in stdout.getvalue().splitlines()]
    expected = offline(frames, future=2, flush=True)
    assert [int(r[0]) for r in rows] == [f.index for f in expected] == list(range(5))


def test_status_replies_are_within_the_reply_budget():
    now = [0.0]
    hub = StreamHub(lambda: FakeReconstructor(D, 3), ServerConfig(error_rate=5),
                    clock=lambda: now[0])
    status = encode_message("/gaitkit/status")
    answered = sum(len(hub.handle(status, ADDR_A)) for _ in range(100))
    assert answered == 5 and hub.counters["status_unanswered"] == 95
    now[0] = 1.0
    assert len(hub.handle(status, ADDR_A)) == 1
