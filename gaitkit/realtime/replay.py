"""``gaitkit replay``: stream a take to a ``gaitkit serve`` and measure what comes back.

A take's input frames (from a BVH file, turned into the server's input
dimensions by name, or from an HTK parameter file) are sent as
``/gaitkit/frame`` messages, at the take's frame rate or as fast as the
server answers, and every ``/gaitkit/out`` that comes back is recorded.

Figures (per stream):

* **latency** of output frame i: the time it arrived minus the time input
  frame i was sent.  It includes the reconstructor's own delay (``future``
  + ``lag`` frames) when streaming at the frame rate.
* **processing latency**: arrival of output frame i minus the sending of
  the input frame that made it ready (frame i + delay): network plus
  server time.
* **lost**: output frames that never came: all T when the server's
  reconstructor can be flushed (``/gaitkit/flush`` is sent after the last
  frame), else 0 .. T - delay - 1 (the last ``delay`` frames cannot come
  out of a causal reconstructor without a flush).

The server must answer to the socket the replay sends from: either it
replies to the sender (no ``--send-to``), or its ``--send-to`` is the
replay's ``--listen`` address.
"""
from __future__ import annotations

import math
import os
import selectors
import socket
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from gaitkit.corpus.columns import parse_column
from gaitkit.corpus.manifest import Manifest
from gaitkit.errors import UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk.param import read_param
from gaitkit.mocap.bvh import read_bvh
from gaitkit.mocap.features import extract_features, make_spec, resample
from gaitkit.realtime.osc import (
    OSCFormatError,
    decode_packet,
    encode_message,
    iter_messages,
    osc_string,
)

__all__ = [
    "Take",
    "LatencyReport",
    "load_take",
    "bvh_input_frames",
    "query_status",
    "replay",
    "replay_streams",
    "replay_file",
    "read_manifest_spec",
    "write_outputs",
]

@dataclass(frozen=True, eq=False)
class Take:
    """Input frames to stream.

    Parameters
    ----------
    frames : ndarray, shape (T, D)
        float64.
    frame_rate : float
        Frames per second.
    name : str
    """
    frames: np.ndarray
    frame_rate: float
    name: str = ""


def bvh_input_frames(motion, input_names, spec=None) -> np.ndarray:
    """The server's input dimensions of a BVH motion, by column name.

    Parameters
    ----------
    motion : gaitkit.mocap.bvh.Motion
    input_names : sequence of str
        Feature column names as :mod:`gaitkit.mocap.features` makes them:
        ``"<joint>.rx|ry|rz"`` (rotation vectors, radians) and
        ``"<root>.px|py|pz"`` or ``"<root>.height|vfwd|vside"``.
    spec : gaitkit.mocap.features.FeatureSpec, optional
        The corpus' feature spec (its manifest's ``"features"``): its branch
        references and heading axis, as in training.  Without it a spec is
        made from the take itself (frame 0 as the branch reference).

    Returns
    -------
    ndarray, shape (T, len(input_names))

    Raises
    ------
    UsageError
        For a name that is not a feature column of this skeleton.
    """
    names = list(input_names)
    if spec is not None:
        features = extract_features(motion, spec)
        column = {c: k for k, c in enumerate(spec.columns)}
        unknown = [n for n in names if n not in column]
        if unknown:
            raise UsageError(f"input dimension(s) {', '.join(unknown[:5])} are not columns "
                             "of the corpus' feature spec")
        return features[:, [column[n] for n in names]]
    joints, root_modes, root_joints = [], set(), set()
    for name in names:
        column = parse_column(name, "input dimension")
        if column.kind == "rotation":
            if column.joint not in joints:
                joints.append(column.joint)
        elif column.root_mode is not None:
            root_modes.add(column.root_mode)
            root_joints.add(column.joint)
        else:
            raise UsageError(f"input dimension {name!r}: a joint translation column needs "
                             f"the corpus' feature spec (--manifest)")
    if len(root_modes) > 1 or len(root_joints) > 1:
        raise UsageError(f"the input dimensions mix root features: {sorted(root_modes)} "
                         f"of {sorted(root_joints)}")
    missing = [j for j in joints + sorted(root_joints) if j not in motion.skeleton.names]
    if missing:
        raise UsageError(f"the take {motion.name!r} has no joint(s) {', '.join(missing)}")
    spec = make_spec(motion, joints=joints, root=root_modes.pop() if root_modes else "none",
                     root_joint=root_joints.pop() if root_joints else None)
    features = extract_features(motion, spec)
    column = {c: k for k, c in enumerate(spec.columns)}
    return features[:, [column[n] for n in names]]


def _parse_columns(text: str, width: int) -> list:
    """``"0-11,24"`` -> [0, ..., 11, 24] (0-based, inclusive ranges)."""
    out = []
    for part in str(text).split(","):
        part = part.strip()
        lo, dash, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if dash else a
        except ValueError:
            raise UsageError(f"columns are 0-based numbers and ranges like 0-11, got {part!r}") \
                from None
        if not 0 <= a <= b < width:
            raise UsageError(f"column range {part!r} is outside 0..{width - 1}")
        out.extend(range(a, b + 1))
    return out


def read_manifest_spec(path):
    """The feature spec of a corpus manifest (``manifest.json`` or a folder holding one).

    Returns
    -------
    gaitkit.mocap.features.FeatureSpec
    """
    return Manifest.read(path).features


def load_take(path, *, input_names=None, frame_rate=None, columns=None, spec=None) -> Take:
    """Read a take's input frames.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.bvh`` file, or an HTK parameter file (any other name).
    input_names : sequence of str, optional
        The server's input dimension names; needed for a BVH file.
    frame_rate : float, optional
        The server's frame rate: a BVH take at another rate is resampled
        to it.
    columns : str, optional
        For a parameter file wider than the input: the columns to send,
        0-based, e.g. ``"0-11,24-26"``.
    spec : FeatureSpec, optional
        For a BVH take: the corpus' feature spec (:func:`read_manifest_spec`).

    Returns
    -------
    Take
    """
    path = os.fspath(path)
    name = os.path.basename(path)
    if path.lower().endswith(".bvh"):
        if not input_names:
            raise UsageError("a BVH take needs the server's input dimension names")
        motion = read_bvh(path)
        # BVH frame times are printed with few digits (0.0333333 for 30 fps):
        # the same rate within 1e-4, as `gaitkit prepare` decides
        if frame_rate and abs(motion.fps - frame_rate) > 1e-4 * frame_rate:
            motion = resample(motion, frame_rate)
        return Take(bvh_input_frames(motion, input_names, spec),
                    float(frame_rate) if frame_rate else motion.fps, name)

    param = read_param(path)
    data = np.asarray(param.data, dtype=np.float64)
    if data.ndim != 2:
        raise UsageError(f"{path}: not a parameter file of float vectors")
    if columns is not None:
        data = data[:, _parse_columns(columns, data.shape[1])]
    if input_names and data.shape[1] != len(input_names):
        raise UsageError(f"{path} has {data.shape[1]} columns, the server takes "
                         f"{len(input_names)} (choose them with --columns)")
    return Take(data, 1e7 / param.samp_period, name)


def _status_dict(args) -> dict:
    return dict(zip(args[::2], args[1::2]))


def query_status(sock, to, stream_id=None, *, timeout: float = 2.0) -> dict:
    """Ask a server for its status (``/gaitkit/status``) and return it as a dict.

    Other messages arriving meanwhile are skipped.

    Raises
    ------
    UsageError
        When no status comes back within `timeout` seconds.
    """
    head = [] if stream_id is None else [stream_id]
    sock.sendto(encode_message("/gaitkit/status", head), to)
    deadline = time.monotonic() + timeout
    previous = sock.gettimeout()
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            sock.settimeout(left)
            try:
                data = sock.recv(65536)
            except (socket.timeout, BlockingIOError):
                break
            except OSError:
                continue
            try:
                packet = decode_packet(data)
            except OSCFormatError:
                continue
            for message in iter_messages(packet):
                if message.address == "/gaitkit/status":
                    return _status_dict(message.args)
    finally:
        sock.settimeout(previous)
    raise UsageError(f"no status from {to[0]}:{to[1]} within {timeout:g} s "
                     "(is `gaitkit serve` running, and does it answer to this address?)")


def _delay_of(status: dict) -> int:
    """The stream's delay in frames from a status reply (``delay``, else future + lag)."""
    if "stream.reconstructor.delay" in status:
        return int(status["stream.reconstructor.delay"])
    return int(status.get("stream.reconstructor.future", 0) or 0) + int(
        status.get("stream.reconstructor.lag", 0) or 0)


def _stats_ms(seconds: np.ndarray) -> dict:
    if seconds.size == 0:
        return {"median": None, "p99": None, "mean": None, "max": None}
    ms = seconds * 1e3
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
            "mean": float(np.mean(ms)), "max": float(np.max(ms))}


@dataclass(eq=False)
class LatencyReport:
    """What one stream sent to a ``gaitkit serve`` and got back, with the
    latencies (not a file replay's frames: that is
    :class:`gaitkit.realtime.reconstructor.ReplayResult`).

    Attributes
    ----------
    sent_at, received_at : ndarray, shape (T,)
        ``time.perf_counter()`` seconds; NaN for outputs that never came.
    values : ndarray, shape (T, K)
        The output frames received (float32 precision), NaN rows missing.
    labels : list of str or None
    states : ndarray of int, shape (T,)
        -1 where missing.
    delay_frames : int
        The reconstructor's delay as the server reported it.
    flushed : bool
        ``/gaitkit/flush`` was sent after the last frame (and the server's
        reconstructor can flush): every frame is expected back.
    errors : Counter
        ``/gaitkit/error`` codes received.
    duplicates : int
        Output frames received twice or with an index out of range.
    """
    name: str
    frame_rate: float
    fast: bool
    sent_at: np.ndarray
    received_at: np.ndarray
    values: np.ndarray | None = None
    labels: list = field(default_factory=list)
    states: np.ndarray | None = None
    delay_frames: int = 0
    flushed: bool = False
    errors: Counter = field(default_factory=Counter)
    duplicates: int = 0

    @property
    def n_sent(self) -> int:
        return int(np.count_nonzero(np.isfinite(self.sent_at)))

    @property
    def n_received(self) -> int:
        return int(np.count_nonzero(np.isfinite(self.received_at)))

    @property
    def n_expected(self) -> int:
        return self.n_sent if self.flushed else max(0, self.n_sent - self.delay_frames)

    @property
    def lost(self) -> int:
        return int(np.count_nonzero(np.isnan(self.received_at[:self.n_expected])))

    def latencies(self) -> np.ndarray:
        """Per received frame, arrival minus sending of its input frame (s)."""
        ok = np.isfinite(self.received_at)
        return self.received_at[ok] - self.sent_at[ok]

    def processing_latencies(self) -> np.ndarray:
        """Per received frame, arrival minus sending of the frame that made it ready (s)."""
        t = self.sent_at.size
        trigger = np.minimum(np.arange(t) + self.delay_frames, max(t - 1, 0))
        ok = np.isfinite(self.received_at)
        return self.received_at[ok] - self.sent_at[trigger[ok]]

    def to_dict(self) -> dict:
        """The report (JSON-ready)."""
        sent = self.sent_at[np.isfinite(self.sent_at)]
        duration = float(np.nanmax(self.received_at) - sent[0]) \
            if sent.size and self.n_received else None
        span = float(sent[-1] - sent[0]) if sent.size > 1 else 0.0
        return {
            "take": self.name,
            "mode": "fast" if self.fast else "paced",
            "frame_rate": self.frame_rate,
            "frames_sent": self.n_sent,
            "outputs_received": self.n_received,
            "outputs_expected": self.n_expected,
            "lost": self.lost,
            "duplicates": self.duplicates,
            "delay_frames": self.delay_frames,
            "flushed": self.flushed,
            "errors": dict(self.errors),
            "latency_ms": _stats_ms(self.latencies()),
            "processing_latency_ms": _stats_ms(self.processing_latencies()),
            "duration_s": duration,
            "send_rate_fps": (self.n_sent - 1) / span if span > 0 else None,
            "throughput_fps": self.n_received / duration if duration else None,
        }


class _Client:
    """One stream: a socket, its frames and what came back."""

    def __init__(self, sock, frames, stream_id, name, frame_rate, fast, record):
        self.sock = sock
        self.frames = frames
        self.stream_id = stream_id
        self.head = [] if stream_id is None else [stream_id]
        self.skip = len(self.head)
        n = frames.shape[0]
        self.next = 0
        self.highest = -1
        self.answered = 0  # outputs and errors: each frame sent gets one or the other
        self.flush_sent = False
        self.last_progress = 0.0
        self.result = LatencyReport(name, frame_rate, fast, np.full(n, np.nan), np.full(n, np.nan))
        self.record = record
        self.result.states = np.full(n, -1, dtype=np.int64)
        self.result.labels = [None] * n
        # address, tags and stream id once; per frame only the float32 values
        id_tag = "" if stream_id is None else ("i" if isinstance(stream_id, int) else "s")
        head = encode_message("/gaitkit/frame", self.head, id_tag)
        address = osc_string("/gaitkit/frame")
        self.prefix = address + osc_string("," + id_tag + "f" * frames.shape[1]) + \
            head[len(address) + len(osc_string("," + id_tag)):]

    def send_next(self, to) -> None:
        datagram = self.prefix + self.frames[self.next].astype(">f4").tobytes()
        self.result.sent_at[self.next] = time.perf_counter()
        try:
            self.sock.sendto(datagram, to)
        except OSError:
            self.result.errors["send_failed"] += 1
        self.next += 1

    def drain(self) -> int:
        got = 0
        while True:
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                return got
            except OSError:
                continue
            now = time.perf_counter()
            try:
                packet = decode_packet(data)
            except OSCFormatError:
                self.result.errors["malformed_reply"] += 1
                continue
            for message in iter_messages(packet):
                got += self._on_message(message, now)

    def _on_message(self, message, now) -> int:
        res = self.result
        if message.address == "/gaitkit/error":
            res.errors[str(message.args[0]) if message.args else "?"] += 1
            self.answered += 1
            self.last_progress = now
            return 1
        if message.address != "/gaitkit/out":
            return 0
        args = message.args
        k = self.skip
        if len(args) < k + 3 or not isinstance(args[k], int):
            res.errors["bad_output"] += 1
            return 0
        index = args[k]
        if not 0 <= index < res.received_at.size or not math.isnan(res.received_at[index]):
            res.duplicates += 1
            return 0
        res.received_at[index] = now
        self.answered += 1
        self.highest = max(self.highest, index)
        self.last_progress = now
        if self.record:
            values = np.asarray(args[k + 3:], dtype=np.float64)
            if res.values is None:
                res.values = np.full((res.received_at.size, values.size), np.nan)
            if values.size == res.values.shape[1]:
                res.values[index] = values
            res.labels[index] = args[k + 1]
            res.states[index] = args[k + 2] if isinstance(args[k + 2], int) else -1
        return 1

    def in_flight(self) -> int:
        return self.next - self.answered - self.result.delay_frames

    def done_receiving(self) -> bool:
        return self.answered >= self.result.n_expected


def replay_streams(takes, to, *, fast: bool = False, window: int = 8, stream_ids=None,
                   listen=None, timeout: float = 2.0, reset: bool = True,
                   flush: bool = True, record: bool = True) -> list:
    """Stream several takes at once (one socket each) and record the outputs.

    Parameters
    ----------
    takes : sequence of Take
        Streamed side by side, each at its own frame rate (or as fast as
        possible); frame i of every take is due at the same moment.
    to : (str, int)
        The server.
    fast : bool
        Send each stream's next frame as soon as fewer than `window` of its
        frames are unanswered, instead of at the frame rate.
    window : int
        Frames in flight per stream in fast mode.
    stream_ids : sequence of (int or str or None), optional
        One per take; streams are told apart by the sockets' addresses
        when None.
    listen : sequence of (str, int), optional
        The address each socket binds (where the server's replies go); an
        ephemeral loopback port each by default.
    timeout : float
        Seconds to wait for the status, for a stalled window, and for the
        last outputs.
    reset : bool
        Send ``/gaitkit/reset`` before streaming (the output index starts
        at 0).
    flush : bool
        Send ``/gaitkit/flush`` after the last frame, when the server says
        its reconstructor can flush, and expect every frame back.
    record : bool
        Keep the output frames' values, labels and states.

    Returns
    -------
    list of LatencyReport
    """
    takes = list(takes)
    if not takes:
        return []
    if window < 1:
        raise UsageError(f"window must be at least 1, got {window}")
    stream_ids = list(stream_ids) if stream_ids is not None else [None] * len(takes)
    listen = list(listen) if listen is not None else [("127.0.0.1", 0)] * len(takes)
    if len(stream_ids) != len(takes) or len(listen) != len(takes):
        raise UsageError("one stream id and one listen address per take")
    clients = []
    selector = selectors.DefaultSelector()
    try:
        for take, sid, addr in zip(takes, stream_ids, listen):
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            clients.append(None)
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
                sock.bind(tuple(addr))
            except OSError as exc:
                sock.close()
                raise UsageError(f"cannot listen on {addr[0]}:{addr[1]}: {exc}") from None
            frames = np.asarray(take.frames, dtype=np.float64)
            clients[-1] = _Client(sock, frames, sid, take.name, take.frame_rate, fast, record)
        for client in clients:
            head = client.head
            if reset:
                client.sock.sendto(encode_message("/gaitkit/reset", head), to)
            status = query_status(client.sock, to, client.stream_id, timeout=timeout)
            dim = status.get("input_dim")
            if dim is not None and dim != client.frames.shape[1]:
                raise UsageError(f"the server takes {dim} input dimensions, the take "
                                 f"{client.result.name!r} has {client.frames.shape[1]}")
            client.result.delay_frames = _delay_of(status)
            client.result.flushed = bool(flush and status.get("stream.flush"))
            client.sock.setblocking(False)
            selector.register(client.sock, selectors.EVENT_READ, client)
        _run(clients, selector, to, fast, window, timeout)
    finally:
        selector.close()
        for client in clients:
            if client is not None:
                client.sock.close()
    return [client.result for client in clients]


def _run(clients, selector, to, fast, window, timeout) -> None:
    start = time.perf_counter() + 0.005
    for client in clients:
        client.last_progress = start
    while True:
        now = time.perf_counter()
        pending = [c for c in clients if c.next < c.frames.shape[0]]
        for c in clients:
            if c.next == c.frames.shape[0] and c.result.flushed and not c.flush_sent:
                c.flush_sent = True
                try:
                    c.sock.sendto(encode_message("/gaitkit/flush", c.head), to)
                except OSError:
                    c.result.errors["send_failed"] += 1
        if not pending:
            break
        wait = timeout
        for c in pending:
            if fast:
                if c.in_flight() < window:
                    c.send_next(to)
                    wait = 0.0
                elif now - c.last_progress > timeout:
                    c.result.errors["stalled"] += 1  # an answer is lost: move on
                    c.last_progress = now
                    c.send_next(to)
                    wait = 0.0
                else:
                    wait = min(wait, timeout)
            else:
                due = start + c.next / c.result.frame_rate
                while c.next < c.frames.shape[0] and due <= now:
                    c.send_next(to)
                    due = start + c.next / c.result.frame_rate
                if c.next < c.frames.shape[0]:
                    wait = min(wait, max(0.0, due - time.perf_counter()))
        for key, _ in selector.select(timeout=wait):
            key.data.drain()
    deadline = time.perf_counter() + timeout
    while not all(c.done_receiving() for c in clients):
        left = deadline - time.perf_counter()
        if left <= 0:
            break
        for key, _ in selector.select(timeout=left):
            if key.data.drain():
                deadline = time.perf_counter() + timeout


def replay(take: Take, to, *, fast: bool = False, window: int = 8, stream_id=None,
           listen=("127.0.0.1", 0), timeout: float = 2.0, record: bool = True) -> LatencyReport:
    """Stream one take to a server; see :func:`replay_streams`."""
    return replay_streams([take], to, fast=fast, window=window, stream_ids=[stream_id],
                          listen=[listen], timeout=timeout, record=record)[0]


def replay_file(path, to, *, listen=("127.0.0.1", 0), fast: bool = False, window: int = 8,
                stream_id=None, columns=None, manifest=None,
                timeout: float = 2.0) -> LatencyReport:
    """Ask the server for its input dimensions, read the take, stream it.

    Parameters
    ----------
    path : str or os.PathLike
        A BVH take (its input dimensions picked by the names the server
        reports, resampled to the server's frame rate) or an HTK parameter
        file.
    to : (str, int)
    listen : (str, int)
        Where the server's replies arrive (the replay sends from there too).
    fast, window, stream_id, timeout
        As for :func:`replay_streams`.
    columns : str, optional
        As for :func:`load_take`.
    manifest : str or os.PathLike, optional
        The corpus manifest (or a folder holding ``manifest.json``), whose
        feature spec turns a BVH take into features as in training.

    Returns
    -------
    LatencyReport
    """
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        try:
            sock.bind(tuple(listen))
        except OSError as exc:
            raise UsageError(f"cannot listen on {listen[0]}:{listen[1]}: {exc}") from None
        status = query_status(sock, to, stream_id, timeout=timeout)
        bound = sock.getsockname()
    finally:
        sock.close()
    names = str(status.get("input_names", "")).split()
    spec = None
    if manifest is not None:
        corpus = Manifest.read(manifest)
        spec = corpus.features
        if columns is None and not os.fspath(path).lower().endswith(".bvh"):
            # a corpus parameter file holds every dimension: send the input statics
            columns = ",".join(str(i) for i in corpus.input_static)
    take = load_take(path, input_names=names or None, frame_rate=status.get("frame_rate"),
                     columns=columns, spec=spec)
    # the same port again, so that a server with --send-to this port answers here
    return replay(take, to, fast=fast, window=window, stream_id=stream_id,
                  listen=bound if listen[1] else listen, timeout=timeout)


def write_outputs(path, result: LatencyReport) -> None:
    """The received output frames as text lines ``index label state v1 ... vK``."""

    with atomic_write(path, "w") as f:
        for index in np.flatnonzero(np.isfinite(result.received_at)):
            values = result.values[index] if result.values is not None else ()
            f.write(f"{index} {result.labels[index]} {int(result.states[index])} "
                    + " ".join(f"{v:.9g}" for v in values) + "\n")
