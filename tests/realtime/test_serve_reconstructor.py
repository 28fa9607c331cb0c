"""The real reconstructor behind ``gaitkit serve``: streamed frames equal file replay.

A small model folder is written here (two step models of three full-covariance
states, seed 0, over the statics, deltas and accelerations of six feature
columns; a manifest naming them), and a take is streamed through the server
over loopback, through the ``gaitkit serve`` command in a subprocess, and
through ``--stdin``.  Every output frame must equal what
``Reconstructor.run`` (the file replay) gives for the same input frames.
"""
import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner

from gaitkit.cli.serve import replay as replay_command
from gaitkit.corpus import Manifest
from gaitkit.hmm.model import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream
from gaitkit.htk.mmf_write import write_mmf
from gaitkit.mocap.bvh import read_bvh
from gaitkit.mocap.features import make_spec
from gaitkit.mocap.joints import JointGroups
from gaitkit.realtime.reconstructor import Reconstructor
from gaitkit.realtime.replay import load_take, replay_file
from gaitkit.realtime.server import ServerConfig, StreamHub, UDPServer, model_dir_factory
from walker_bvh import bvh_text

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
COLUMNS = ["Spine.rx", "Spine.ry", "Spine.rz", "Leg.rx", "Leg.ry", "Leg.rz"]
N_FRAMES = 90


def _bvh_text(n=N_FRAMES):
    """A 3-joint skeleton swinging its spine and leg for `n` frames at 30 fps."""
    rows = []
    for k in range(n):
        phase = 2 * np.pi * k / 30
        rows.append(f"0 90 {2.0 * k:.4f} 0 0 0 "
                    f"{8 * np.sin(phase):.4f} {5 * np.cos(phase):.4f} {3 * np.sin(2 * phase):.4f} "
                    f"{4 * np.sin(phase):.4f} {25 * np.sin(phase + 0.5):.4f} 1.0\n")
    return bvh_text(rows, "0.0333333")


def _model_set(seed=0):
    rng = np.random.default_rng(seed)
    vec = 3 * len(COLUMNS)
    hmms = {}
    for name, sign in (("L", 1.0), ("R", -1.0)):
        states = []
        for _ in range(3):
            a = rng.normal(size=(vec, vec)) * 0.02
            mean = rng.normal(scale=0.01, size=vec)
            mean[0] = 0.07 * sign  # Spine.rx: L leans one way, R the other
            floor = np.full(vec, 0.01)
            floor[0] = 0.001
            gaussian = Gaussian.from_covariance(mean, a @ a.T + np.diag(floor))
            states.append(State([Stream([Mixture(1.0, gaussian)])]))
        trans = np.zeros((5, 5))
        trans[0, 1] = 1.0
        for i in range(1, 4):
            trans[i, i], trans[i, i + 1] = 0.8, 0.2
        hmms[name] = HMM(name, states, trans)
    return ModelSet(Options(vec, parm_kind="USER_D_A", cov_kind="FULLC"), hmms)


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("model")
    write_mmf(folder / "hmmdefs", _model_set())
    (folder / "walk.bvh").write_text(_bvh_text())
    motion = read_bvh(folder / "walk.bvh")
    spec = make_spec(motion, joints=["Spine", "Leg"])
    assert spec.columns == COLUMNS
    Manifest(features=spec, frame_time=motion.frame_time, parm_kind="USER_D_A",
             groups=JointGroups(("Spine",), ("Leg",), ("Hips",)), labels=("L", "R"),
             delta_window=2, acc_window=2).write(folder)
    return folder


def _file_replay(model_dir, frames, **options):
    """Reconstructor.run on the frames as the server receives them (float32)."""
    rec = Reconstructor.from_model_dir(model_dir, **options)
    assert not rec.identity_mapping
    _, out = rec.run(np.asarray(frames, dtype=np.float32).astype(np.float64))
    return out


def _same(result, expected):
    assert result.n_received == len(expected) and result.lost == 0
    for frame in expected:
        assert result.labels[frame.index] == frame.label
        assert result.states[frame.index] == frame.state
        np.testing.assert_array_equal(result.values[frame.index],
                                      frame.values.astype(np.float32))


def test_streamed_take_equals_file_replay(model_dir):
    hub = StreamHub(model_dir_factory(model_dir, future=2), ServerConfig(rate_limit=0))
    with UDPServer(hub, "127.0.0.1", 0) as server:
        thread = server.serve_in_thread()
        result = replay_file(model_dir / "walk.bvh", server.address, fast=True)
        server.stop()
        thread.join(timeout=30)
    take = load_take(model_dir / "walk.bvh", input_names=COLUMNS[:3])
    expected = _file_replay(model_dir, take.frames, future=2)
    assert len(expected) == N_FRAMES and result.delay_frames == 2
    _same(result, expected)
    assert len({f.label for f in expected}) == 2  # the decoder does move between steps


def test_two_performers_at_once_equal_their_file_replays(model_dir):
    hub = StreamHub(model_dir_factory(model_dir), ServerConfig(rate_limit=0))
    take = load_take(model_dir / "walk.bvh", input_names=COLUMNS[:3])
    other = take.frames[::-1].copy()
    from gaitkit.realtime.replay import Take, replay_streams
    with UDPServer(hub, "127.0.0.1", 0) as server:
        thread = server.serve_in_thread()
        ra, rb = replay_streams([take, Take(other, 30.0, "reversed")], server.address,
                                fast=True, window=4)
        server.stop()
        thread.join(timeout=30)
    _same(ra, _file_replay(model_dir, take.frames))
    _same(rb, _file_replay(model_dir, other))


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _gaitkit(*args, **kwargs):
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-m", "gaitkit.cli.main", *args], env=env,
                            **kwargs)


def test_serve_command_and_replay_command(model_dir, tmp_path):
    port = _free_port()
    server = _gaitkit("serve", str(model_dir), "--port", str(port), "--future", "1",
                      stderr=subprocess.PIPE, text=True)
    try:
        result = None
        for _ in range(60):  # the server imports numpy and scipy first (at most ~15 s)
            result = CliRunner().invoke(replay_command, [
                str(model_dir / "walk.bvh"), "--to", f"127.0.0.1:{port}", "--fast",
                "--timeout", "0.25", "--json", str(tmp_path / "report.json"),
                "--record", str(tmp_path / "out.txt")])
            if result.exit_code == 0 or server.poll() is not None:
                break
            time.sleep(0.25)
        assert result.exit_code == 0, result.output
    finally:
        server.send_signal(signal.SIGTERM)
        _, stderr = server.communicate(timeout=20)
    assert server.returncode == 0, stderr
    assert f"stopped after {N_FRAMES} frames, {N_FRAMES} outputs, 0 errors" in stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["lost"] == 0 and report["delay_frames"] == 1
    take = load_take(model_dir / "walk.bvh", input_names=COLUMNS[:3])
    expected = _file_replay(model_dir, take.frames, future=1)
    rows = [line.split() for line in (tmp_path / "out.txt").read_text().splitlines()]
    assert len(rows) == N_FRAMES
    for row, frame in zip(rows, expected):
        assert (int(row[0]), row[1], int(row[2])) == (frame.index, frame.label, frame.state)
        np.testing.assert_allclose([float(v) for v in row[3:]],
                                   frame.values.astype(np.float32), rtol=1e-7)


def test_serve_stdin_command_equals_file_replay(model_dir):
    take = load_take(model_dir / "walk.bvh", input_names=COLUMNS[:3])
    text = "".join(" ".join(repr(float(v)) for v in f) + "\n" for f in take.frames[:40])
    proc = _gaitkit("serve", str(model_dir), "--stdin", "--precision", "17",
                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                    text=True)
    out, err = proc.communicate(text, timeout=60)
    assert proc.returncode == 0, err
    rec = Reconstructor.from_model_dir(model_dir)
    expected = [f for x in take.frames[:40] for f in rec.push(x)]
    rows = [line.split() for line in out.splitlines()]
    assert len(rows) == len(expected) == 40
    for row, frame in zip(rows, expected):
        assert (int(row[0]), row[1], int(row[2])) == (frame.index, frame.label, frame.state)
        np.testing.assert_allclose([float(v) for v in row[3:]], frame.values, rtol=1e-15)


def test_corpus_parameter_file_with_the_manifest_sends_the_input_statics(model_dir, tmp_path):
    from gaitkit.htk.param import parse_kind, write_param

    data = np.random.default_rng(30).normal(scale=0.08, size=(40, 18)).astype(np.float32)
    path = tmp_path / "take.htk"
    write_param(path, data, 333333, parse_kind("USER_D_A"))
    hub = StreamHub(model_dir_factory(model_dir), ServerConfig(rate_limit=0))
    with UDPServer(hub, "127.0.0.1", 0) as server:
        thread = server.serve_in_thread()
        result = replay_file(path, server.address, fast=True, manifest=model_dir)
        server.stop()
        thread.join(timeout=30)
    _same(result, _file_replay(model_dir, data[:, :3]))


def test_config_over_osc_reconfigures_the_real_reconstructor(model_dir):
    from gaitkit.realtime.osc import decode_packet, encode_message

    hub = StreamHub(model_dir_factory(model_dir), ServerConfig(rate_limit=0))
    addr = ("127.0.0.1", 40000)
    assert hub.handle(encode_message("/gaitkit/config", ["future", 1.0, "mapping", 0.0,
                                                         "engine", "recursive"]), addr) == []
    take = load_take(model_dir / "walk.bvh", input_names=COLUMNS[:3])
    frames = take.frames[:30].astype(np.float32).astype(np.float64)
    replies = []
    for frame in frames:  # as Pure Data sends them: floats only
        replies += hub.handle(encode_message("/gaitkit/frame", list(frame)), addr)
    replies += hub.handle(encode_message("/gaitkit/flush"), addr)
    outs = [decode_packet(raw) for raw, _ in replies]
    rec = Reconstructor.from_model_dir(model_dir, future=1, mapping=False, engine="recursive")
    _, expected = rec.run(frames)
    assert [m.args[:3] for m in outs] == [(f.index, f.label, f.state) for f in expected]
    for message, frame in zip(outs, expected):
        np.testing.assert_array_equal(message.args[3:], frame.values.astype(np.float32))
    (status, _), = [(decode_packet(raw), d) for raw, d in
                    hub.handle(encode_message("/gaitkit/status"), addr)]
    pairs = dict(zip(status.args[::2], status.args[1::2]))
    assert pairs["stream.reconstructor.engine"] == "recursive"
    assert pairs["stream.reconstructor.mapping"] == 0 and pairs["stream.reconstructor.delay"] == 1
