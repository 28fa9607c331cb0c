"""Replay client and the serve/replay commands, on loopback, with the fake reconstructor."""
import json
import os
import signal
import socket
import threading

import numpy as np
import pytest
from click.testing import CliRunner

from gaitkit.cli.serve import replay as replay_command, serve as serve_command
from gaitkit.errors import UsageError
from gaitkit.realtime.osc import decode_packet, encode_message
from gaitkit.realtime.replay import (Take, bvh_input_frames, load_take, query_status, replay,
                                     replay_streams)
from gaitkit.realtime.server import ServerConfig, StreamHub, UDPServer
from serve_fakes import FakeReconstructor, offline
from walker_bvh import bvh_text

# A 3-joint skeleton walking 12 frames at 60 fps (written for these tests).
SMALL_BVH = bvh_text(
    (f"0 {90 + np.sin(k / 2):.4f} {2.0 * k:.4f} {5 * np.sin(k / 3):.4f} 0 {k:.4f} "
     f"{10 * np.cos(k / 2):.4f} {3 * k:.4f} 1 {-20 * np.sin(k / 2):.4f} 2 0\n" for k in range(12)),
    "0.0166667")

SPINE_NAMES = ["Spine.rx", "Spine.ry", "Spine.rz", "Hips.height"]


def _f32(a):
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def _frames(seed, n):
    return _f32(np.random.default_rng(seed).normal(size=(n, 4)))


@pytest.fixture
def running():
    """Start a loopback server around a fake; yields a function making one."""
    started = []

    def start(config=None, **fake):
        dim = len(fake.get("input_names", ())) or 4
        hub = StreamHub(lambda: FakeReconstructor(dim, 3, **fake),
                        config or ServerConfig(rate_limit=0))
        server = UDPServer(hub, "127.0.0.1", 0)
        started.append((server, server.serve_in_thread()))
        return server

    yield start
    for server, thread in started:
        server.stop()
        thread.join(timeout=30)
        server.close()


def _check(result, expected):
    """Received frames equal `expected` (offline fake outputs), values at float32."""
    assert result.n_received == len(expected) and result.lost == 0
    for frame in expected:
        assert result.labels[frame.index] == frame.label
        assert result.states[frame.index] == frame.state
        np.testing.assert_array_equal(result.values[frame.index], _f32(frame.values))


def test_paced_replay_gets_the_offline_frames_and_their_delay(running):
    server = running(future=2)
    frames = _frames(seed=21, n=40)
    result = replay(Take(frames, 400.0, "t"), server.address)
    _check(result, offline(frames, future=2, flush=True))
    report = result.to_dict()
    assert report["delay_frames"] == 2 and report["flushed"] is True
    assert report["outputs_expected"] == 40
    assert report["mode"] == "paced" and report["errors"] == {}
    # output i can only come once input i + 2 has been sent
    assert np.all(result.received_at[:38] > result.sent_at[2:])
    assert 0 < report["processing_latency_ms"]["median"] <= report["latency_ms"]["median"]


def test_without_flush_the_delayed_tail_is_not_expected(running):
    server = running(future=3)
    frames = _frames(seed=29, n=20)
    result = replay_streams([Take(frames, 30.0)], server.address, fast=True, flush=False)[0]
    _check(result, offline(frames, future=3))
    assert result.n_expected == 17 and not result.flushed


def test_fast_replay_of_two_streams_with_ids(running):
    server = running()
    fa, fb = _frames(seed=22, n=300), _frames(seed=23, n=300)
    ra, rb = replay_streams([Take(fa, 30.0, "a"), Take(fb, 30.0, "b")], server.address,
                            fast=True, window=4, stream_ids=[1, "two"])
    _check(ra, offline(fa))
    _check(rb, offline(fb))
    assert ra.to_dict()["mode"] == "fast" and server.hub.n_streams == 2


def test_lost_frames_are_counted_with_the_servers_errors(running):
    class Dropping(FakeReconstructor):
        def push(self, frame):
            if frame[0] > 1.0:
                raise UsageError("refused")
            return super().push(frame)

    hub = StreamHub(lambda: Dropping(4, 3), ServerConfig(rate_limit=0))
    server = UDPServer(hub, "127.0.0.1", 0)
    thread = server.serve_in_thread()
    try:
        frames = _frames(seed=24, n=60)
        n_refused = int(np.sum(frames[:, 0] > 1.0))
        result = replay(Take(frames, 30.0), server.address, fast=True, timeout=0.3)
    finally:
        server.stop()
        thread.join(timeout=30)
        server.close()
    assert n_refused > 0
    # refused frames never enter the reconstructor: the later indices shift down
    assert result.errors["reconstructor"] == n_refused
    assert result.n_received == 60 - n_refused and result.lost == n_refused


def test_query_status_times_out_without_a_server():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as quiet, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        quiet.bind(("127.0.0.1", 0))
        sock.bind(("127.0.0.1", 0))
        with pytest.raises(UsageError, match="no status from 127.0.0.1"):
            query_status(sock, quiet.getsockname(), timeout=0.2)


def test_input_dimensions_must_match(running):
    server = running()
    with pytest.raises(UsageError, match="takes 4 input dimensions"):
        replay(Take(np.zeros((3, 5)), 30.0, "wide"), server.address)


# ------------------------------------------------------------------ takes
def test_param_file_take(tmp_path):
    from gaitkit.htk.param import parse_kind, write_param

    data = np.random.default_rng(25).normal(size=(20, 6)).astype(np.float32)
    path = tmp_path / "take.htk"
    write_param(path, data, 333333, parse_kind("USER"))
    take = load_take(path, input_names=["a", "b", "c", "d", "e", "f"])
    np.testing.assert_array_equal(take.frames, data)
    assert take.frame_rate == pytest.approx(30.0, rel=1e-5)
    picked = load_take(path, input_names=["a", "b", "c"], columns="0,3-4")
    np.testing.assert_array_equal(picked.frames, data[:, [0, 3, 4]])
    with pytest.raises(UsageError, match="has 6 columns, the server takes 4"):
        load_take(path, input_names=["a", "b", "c", "d"])
    with pytest.raises(UsageError, match="outside 0..5"):
        load_take(path, columns="4-9")


def test_bvh_take_by_input_names(tmp_path):
    from gaitkit.mocap.bvh import read_bvh
    from gaitkit.mocap.features import extract_features, make_spec

    path = tmp_path / "walk.bvh"
    path.write_text(SMALL_BVH)
    take = load_take(path, input_names=SPINE_NAMES)
    motion = read_bvh(path)
    spec = make_spec(motion, joints=["Spine"], root="height_velocity", root_joint="Hips")
    full = extract_features(motion, spec)
    np.testing.assert_allclose(take.frames, full[:, [0, 1, 2, 3]], atol=1e-12)
    assert take.frames.shape == (12, 4) and take.frame_rate == pytest.approx(60.0, rel=1e-4)
    with pytest.raises(UsageError, match="no joint"):
        bvh_input_frames(motion, ["Arm.rx"])
    with pytest.raises(UsageError, match="unknown axis 'q'"):
        bvh_input_frames(motion, ["Spine.q"])


def test_bvh_take_is_resampled_to_the_servers_rate(tmp_path):
    path = tmp_path / "walk.bvh"
    path.write_text(SMALL_BVH)
    take = load_take(path, input_names=SPINE_NAMES, frame_rate=30.0)
    assert take.frame_rate == pytest.approx(30.0) and take.frames.shape == (6, 4)


def test_a_real_take_through_serve_equals_the_offline_reconstructor(running, bandai_dir):
    """A Bandai-Namco walk streamed over loopback gives the fake's offline frames."""
    names = ["Spine.rx", "Spine.ry", "Spine.rz", "UpperArm_L.rx", "UpperArm_L.ry",
             "UpperArm_L.rz", "Hips.height", "Hips.vfwd"]
    server = running(input_names=names, future=1)
    take = load_take(bandai_dir / "dataset-1_walk_active_002.bvh", input_names=names,
                     frame_rate=30.0)
    result = replay(take, server.address, fast=True)
    _check(result, offline(_f32(take.frames), future=1, input_names=names, flush=True))
    assert result.n_received == take.frames.shape[0]


# ------------------------------------------------------------------ commands
def _fake_factory(model_dir, options):
    kwargs = {k: getattr(options, k) for k in ("past", "future", "lag", "mapping", "strategy")}
    return lambda: FakeReconstructor(4, 3, **kwargs)


def test_serve_stdin_command(monkeypatch, tmp_path):
    monkeypatch.setattr("gaitkit.realtime.server.model_dir_factory", _fake_factory)
    frames = _frames(seed=26, n=6)
    text = "\n".join(" ".join(repr(float(v)) for v in f) for f in frames) + "\n"
    result = CliRunner().invoke(serve_command, [str(tmp_path), "--stdin", "--future", "1"],
                                input=text)
    assert result.exit_code == 0, result.output
    rows = [line.split() for line in result.stdout.splitlines()]
    expected = offline(frames, future=1)
    assert len(rows) == len(expected) == 5
    for row, frame in zip(rows, expected):
        np.testing.assert_allclose([float(v) for v in row[3:]], frame.values, rtol=1e-8)


def test_serve_stdin_command_fails_on_bad_lines(monkeypatch, tmp_path):
    monkeypatch.setattr("gaitkit.realtime.server.model_dir_factory", _fake_factory)
    result = CliRunner().invoke(serve_command, [str(tmp_path), "--stdin"],
                                input="1 2 3 4\n1 2\n")
    assert result.exit_code == 1
    assert "1 of 2 input lines were refused" in result.output


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_serve_command_over_udp_stops_on_sigterm(monkeypatch, tmp_path):
    monkeypatch.setattr("gaitkit.realtime.server.model_dir_factory", _fake_factory)
    port = _free_port()
    frames = _frames(seed=27, n=30)
    got = {}

    def client():
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(("127.0.0.1", 0))
            try:
                for _ in range(50):  # wait for the server to come up (at most 5 s)
                    try:
                        got["status"] = query_status(sock, ("127.0.0.1", port), timeout=0.1)
                        break
                    except UsageError:
                        continue
                sock.settimeout(5)
                outs = []
                for frame in frames:
                    sock.sendto(encode_message("/gaitkit/frame", list(frame)), ("127.0.0.1", port))
                    outs.append(decode_packet(sock.recv(65536)))
                got["outs"] = outs
            finally:
                os.kill(os.getpid(), signal.SIGTERM)

    thread = threading.Thread(target=client)
    thread.start()
    result = CliRunner().invoke(serve_command, [str(tmp_path), "--port", str(port)])
    thread.join(timeout=10)
    assert result.exit_code == 0, result.output
    assert got["status"]["input_dim"] == 4
    for message, frame in zip(got["outs"], offline(frames)):
        assert message.args[0] == frame.index
        np.testing.assert_array_equal(message.args[3:], _f32(frame.values))
    assert len(got["outs"]) == 30
    assert "stopped after 30 frames, 30 outputs, 0 errors" in result.output


def test_replay_command_writes_the_report(running, tmp_path):
    from gaitkit.htk.param import parse_kind, write_param

    server = running()
    data = _frames(seed=28, n=50).astype(np.float32)
    take = tmp_path / "take.htk"
    write_param(take, data, 333333, parse_kind("USER"))
    host, port = server.address
    result = CliRunner().invoke(replay_command, [
        str(take), "--to", f"{host}:{port}", "--fast", "--json", str(tmp_path / "r.json"),
        "--record", str(tmp_path / "out.txt")])
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["frames_sent"] == 50 and report["lost"] == 0
    assert report["latency_ms"]["p99"] >= report["latency_ms"]["median"] > 0
    assert "lost 0" in result.output
    rows = (tmp_path / "out.txt").read_text().splitlines()
    expected = offline(_f32(data))
    assert len(rows) == 50
    np.testing.assert_allclose([float(v) for v in rows[-1].split()[3:]],
                               _f32(expected[-1].values), rtol=1e-7)


def test_replay_command_refuses_a_bad_address(tmp_path):
    take = tmp_path / "t.htk"
    take.write_bytes(b"")
    result = CliRunner().invoke(replay_command, [str(take), "--to", "nowhere"])
    assert result.exit_code == 2 and "expected HOST:PORT" in result.output


def test_bvh_take_with_the_corpus_manifest_spec(tmp_path):
    from gaitkit.mocap.bvh import read_bvh
    from gaitkit.mocap.features import extract_features, make_spec
    from gaitkit.corpus import Manifest
    from gaitkit.mocap.joints import JointGroups
    from gaitkit.realtime.replay import read_manifest_spec

    path = tmp_path / "walk.bvh"
    path.write_text(SMALL_BVH)
    motion = read_bvh(path)
    # a reference branch a full turn away from frame 0's, as a corpus could have
    spec = make_spec(motion, joints=["Spine", "Leg"], root="height_velocity",
                     root_joint="Hips", reference={"Spine": [0.0, 0.0, 6.0]})
    Manifest(features=spec, frame_time=motion.frame_time, parm_kind="USER",
             groups=JointGroups(("Spine",), ("Leg",), ("Hips",)),
             labels=("L", "R")).write(tmp_path)
    read = read_manifest_spec(tmp_path)
    take = load_take(path, input_names=["Leg.rz", "Spine.rz"], spec=read)
    full = extract_features(motion, spec)
    np.testing.assert_allclose(take.frames, full[:, [5, 2]], atol=1e-12)
    with pytest.raises(UsageError, match="not columns of the corpus"):
        load_take(path, input_names=["Arm.rx"], spec=read)
    (tmp_path / "bad.json").write_text('{"features": 3')
    with pytest.raises(ValueError, match=r"bad.json:1:\d+: not JSON"):
        read_manifest_spec(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text('{"columns": []}')
    with pytest.raises(ValueError, match=r"other.json: not a gaitkit corpus manifest: "
                                         r"key 'format' is missing"):
        read_manifest_spec(tmp_path / "other.json")
    (tmp_path / "list.json").write_text('[1]')
    with pytest.raises(ValueError, match="list.json: expected a JSON object, found a list"):
        read_manifest_spec(tmp_path / "list.json")
