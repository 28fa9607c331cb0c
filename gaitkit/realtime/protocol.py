"""The serve protocol, without transport: commands in, replies out.

One command table (:data:`COMMANDS`) serves both transports: OSC over UDP
(:mod:`gaitkit.realtime.udp`; ``/gaitkit/<command>``) and lines on stdin
(:mod:`gaitkit.realtime.stdin`; ``<command> args`` or a line of numbers).
:class:`StreamHub` keeps the streams (one reconstructor each), checks
every message against the limits of :class:`ServerConfig`, queues the
work per stream and runs it round-robin, so one stream's backlog delays
only itself.

The messages (OSC 1.0; ``[id]`` is an optional stream id, int or string;
``[secret S]``, a trailing pair, is needed on control messages when the
server has a secret):

=========================================  ========================================
received                                   meaning
=========================================  ========================================
``/gaitkit/frame [id] x1 ... xD``          one input frame, D = the model's input
                                           dimensions (``i``, ``f`` or ``d``)
``/gaitkit/joints [id] name v name v ...`` the same frame by input dimension name
``/gaitkit/reset [id]``                    start a new take (makes the stream)
``/gaitkit/flush [id]``                    end of the take: send the frames still
                                           waiting in the reconstructor's delay
``/gaitkit/config [id] key value ...``     any setting of
                                           :class:`~gaitkit.realtime.options.ReconstructorOptions`
``/gaitkit/status [id]``                   answered with ``/gaitkit/status``
``/gaitkit/claim id token``                take over stream `id` from another
                                           address (the token is in the owner's
                                           status reply, ``stream.token``)
=========================================  ========================================

Sent: ``/gaitkit/out [id] index label state v1 ... vK`` (float32 values),
``/gaitkit/status key value ...`` and ``/gaitkit/error code message``.

Ownership: a stream is named by its id when the message carries one, else
by the sender's address.  The address that created a stream owns it;
every message to it from another address is refused (``not_owner``) until
that address claims it with the stream's token.

Bounded cost: a packet carries at most ``max_bundle`` messages nested at
most ``max_depth`` bundles deep; a sender at most ``rate_limit``
messages/s; a stream at most ``queue`` waiting messages and
``cpu_share`` of the server's time; a configuration is checked against
the settings' limits, merged with the configurations queued after it
(many in a row cost one rebuild), built aside (in a thread under
:mod:`~gaitkit.realtime.udp`) and swapped in between frames, and refused
when the new reconstructor would cost more than ``max_frame_ms`` per
frame or ``max_stream_mb`` of memory.  New streams: at most
``new_stream_rate`` per second per source host and ``new_stream_total``
in all; an active stream is never evicted for a newcomer.

Error codes: :data:`ERROR_CODES`.  Every error is counted; error and
status replies to one address are rate-limited (``error_rate``), so that
a small request cannot be answered with many large replies.
"""
from __future__ import annotations

import hmac
import json
import logging
import math
import secrets
import struct
import time
from collections import OrderedDict, deque
from dataclasses import dataclass

import numpy as np

from gaitkit.errors import GaitkitError, UsageError
from gaitkit.realtime.factory import measure
from gaitkit.realtime.options import SETTINGS, parse_pairs
from gaitkit.realtime.osc import (
    OSCFormatError,
    decode_packet,
    encode_message,
    iter_messages,
    osc_string,
)

__all__ = ["ServerConfig", "StreamHub", "OSCReplies", "COMMANDS", "ERROR_CODES",
           "status_pairs", "derived_limits"]

log = logging.getLogger(__name__)

ERROR_CODES = ("malformed", "unknown_address", "bad_args", "frame_size", "non_finite",
               "out_of_range", "unknown_joint", "missing_joint", "bad_config",
               "too_many_streams", "new_stream_rate", "not_owner", "bad_secret", "flood",
               "busy", "reconstructor", "internal")

#: The commands, for OSC (``/gaitkit/<name>``) and stdin (``<name> ...``).
COMMANDS = ("frame", "joints", "reset", "flush", "config", "status", "claim")
_CONTROL = frozenset(("reset", "flush", "config", "status", "claim"))

_NUMERIC_TAGS = frozenset("ifd")
_FLOAT32_MAX = float(np.finfo(np.float32).max)
_INT32 = struct.Struct(">i")
_INT32_MIN, _INT32_MAX = -(2 ** 31), 2 ** 31 - 1

#: Reconstructor refusals in a row after which a stream's take restarts.
_WEDGED = 8

#: The budget of the server thread that streams may fill together (the
#: rest is for reading, refusing and bookkeeping).
_CAPACITY = 0.8


class _Refused(Exception):
    """A message the hub answers with an error (code, text)."""

    def __init__(self, code: str, text: str):
        super().__init__(text)
        self.code = code
        self.text = text


@dataclass(frozen=True)
class ServerConfig:
    """The limits of a :class:`StreamHub`; every one is refused with an error naming it.

    Parameters
    ----------
    max_streams : int
        Reconstructors kept at once.
    eviction : {"idle", "refuse"}
        When a new stream arrives and `max_streams` are running: drop the
        stream idle longest if it has been idle for `idle_seconds`, else
        refuse the newcomer (``"idle"``); or always refuse (``"refuse"``).
        An active stream is never evicted.
    idle_seconds : float, s
    send_to : (str, int), optional
        Where output frames, status and errors go; back to the sender when
        None.
    rate_limit : float, optional
        Messages per second from one sender address (0: no limit).  None:
        derived from the measured cost of a frame (:func:`derived_limits`).
    burst : int, optional
        Messages a sender may send at once above the rate (None: 2 s of
        the rate, at least 64).
    max_senders : int
        Sender addresses and hosts remembered (least recently seen
        forgotten first), so memory stays bounded.
    error_rate : float
        Error and status replies per second to one address at most (the
        rest are only counted).
    new_stream_rate : float
        New streams per second from one source host (burst: twice that).
    new_stream_total : float
        New streams per second from all hosts together.
    queue : int
        Messages waiting per stream (beyond: ``busy``).
    cpu_share : float, optional
        Fraction of the server's time one stream may use (0: no limit;
        None: 0.8 / max_streams).
    max_frame_ms : float, optional, ms
        A configuration whose reconstructor costs more per frame is refused
        (None: what a stream's `cpu_share` allows at the frame rate, and at
        least three times the cost of the server's own settings).
    max_stream_mb : float, MB
        A configuration whose reconstructor holds more memory (beyond the
        model every stream shares) is refused.
    max_total_mb : float, MB
        ... or that would take the streams together beyond this.
    config_rate : float
        Rebuilds per second of one stream (burst: 3); a configuration
        beyond is refused (``busy``).  The streams together: twice that.
    max_input : float
        Input values beyond +-max_input are refused (``out_of_range``), as
        NaN and infinity are (``non_finite``); the decoder's scores would
        overflow long before float64 does.
    max_bundle : int
        Messages per packet.
    max_depth : int
        Bundles nested inside bundles.
    secret : str, optional
        A shared secret every control message must end with (``secret S``).
    """

    max_streams: int = 8
    eviction: str = "idle"
    idle_seconds: float = 10.0
    send_to: tuple | None = None
    rate_limit: float | None = None
    burst: int | None = None
    max_senders: int = 1024
    error_rate: float = 20.0
    new_stream_rate: float = 2.0
    new_stream_total: float = 10.0
    queue: int = 32
    cpu_share: float | None = None
    max_frame_ms: float | None = None
    max_stream_mb: float = 16.0
    max_total_mb: float = 48.0
    config_rate: float = 1.0
    max_input: float = 1e6
    max_bundle: int = 64
    max_depth: int = 2
    secret: str | None = None

    def __post_init__(self):
        checks = [
            (self.max_streams >= 1, "max_streams must be at least 1"),
            (self.eviction in ("idle", "refuse"), "eviction must be 'idle' or 'refuse'"),
            (self.idle_seconds > 0, "idle_seconds must be > 0"),
            (self.rate_limit is None or self.rate_limit >= 0, "rate_limit must be >= 0"),
            (self.burst is None or self.burst >= 1, "burst must be >= 1"),
            (self.max_senders >= 1 and self.error_rate >= 0,
             "max_senders must be >= 1 and error_rate >= 0"),
            (self.new_stream_rate > 0 and self.new_stream_total > 0,
             "new_stream_rate and new_stream_total must be > 0"),
            (self.queue >= 1, "queue must be at least 1"),
            (self.cpu_share is None or 0 <= self.cpu_share <= 1, "cpu_share must be in 0..1"),
            ((self.max_frame_ms is None or self.max_frame_ms > 0) and self.max_stream_mb > 0
             and self.max_total_mb > 0 and self.config_rate > 0,
             "max_frame_ms, max_stream_mb, max_total_mb and config_rate must be > 0"),
            (self.max_input > 0, "max_input must be > 0"),
            (1 <= self.max_bundle <= 1024 and 0 <= self.max_depth <= 8,
             "max_bundle must be in 1..1024 and max_depth in 0..8"),
            (self.secret is None or len(self.secret) >= 8, "a secret has at least 8 characters"),
        ]
        for ok, text in checks:
            if not ok:
                raise UsageError(f"{text} ({self!r:.300})")


def derived_limits(config: ServerConfig, frame_seconds: float, frame_rate: float) -> dict:
    """The limits that follow from the measured cost of a frame.

    ``max_streams`` streams, each sending ``rate_limit`` frames/s of
    ``frame_seconds`` each, must fit in 80 % of the server thread: the
    default rate limit is that share, but at least twice the frame rate
    (a performer must be served in real time), and the number of streams
    is lowered when even that does not fit.

    The largest cost of a stream's frame (``max_frame_ms``) is what its
    share allows at the frame rate.

    Returns
    -------
    dict
        ``max_streams``, ``rate_limit``, ``burst``, ``cpu_share``,
        ``max_frame_ms`` and ``frame_ms`` (the measured cost).
    """
    cost = max(float(frame_seconds), 1e-6)
    streams = config.max_streams
    rate = config.rate_limit
    if rate is None:
        floor = 2.0 * frame_rate
        streams = max(1, min(streams, int(_CAPACITY / (cost * floor))))
        rate = float(min(1000.0, max(floor, _CAPACITY / (cost * streams))))
    burst = config.burst if config.burst is not None else int(max(64, 2 * rate))
    share = config.cpu_share if config.cpu_share is not None else _CAPACITY / streams
    frame_ms = config.max_frame_ms
    if frame_ms is None:
        frame_ms = max(1e3 * (share or _CAPACITY) / frame_rate, 3e3 * cost)
    return {"max_streams": streams, "rate_limit": rate, "burst": burst, "cpu_share": share,
            "frame_ms": cost * 1e3, "max_frame_ms": frame_ms}


class _Bucket:
    __slots__ = ("rate", "size", "tokens", "stamp")

    def __init__(self, rate: float, size: float, now: float):
        self.rate = rate
        self.size = size
        self.tokens = size
        self.stamp = now

    def refill(self, now: float) -> float:
        if self.rate > 0:
            self.tokens = min(self.size, self.tokens + (now - self.stamp) * self.rate)
        self.stamp = now
        return self.tokens

    def take(self, now: float, n: float = 1.0) -> bool:
        if self.rate <= 0:
            return True
        if self.refill(now) >= n:
            self.tokens -= n
            return True
        return False


class _Sender:
    __slots__ = ("messages", "errors")

    def __init__(self, rate, burst, error_rate, now):
        self.messages = _Bucket(rate, burst, now)
        self.errors = _Bucket(error_rate, max(1.0, error_rate), now)


class _Stream:
    __slots__ = ("key", "stream_id", "owner", "token", "reconstructor", "options", "queue",
                 "frames", "outputs", "reply_to", "last_seen", "cpu", "building", "cost",
                 "refused", "configs", "nbytes")

    def __init__(self, key, stream_id, owner, reconstructor, options, reply_to, now, cpu):
        self.key = key
        self.stream_id = stream_id
        self.owner = owner
        self.token = secrets.token_hex(8)
        self.reconstructor = reconstructor
        self.options = options
        self.queue = deque()
        self.frames = 0
        self.outputs = 0
        self.reply_to = reply_to
        self.last_seen = now
        self.cpu = cpu
        self.building = False
        self.cost = None
        self.refused = 0
        self.configs = None
        self.nbytes = 0

    def name(self) -> str:
        return str(self.stream_id) if self.stream_id is not None else \
            f"{self.key[1]}:{self.key[2]}"


def _flatten(prefix: str, value, out: list) -> None:
    """Key/value pairs of a (nested) status dict, as OSC-friendly values."""
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
        return
    if isinstance(value, (bool, np.bool_)):
        out.extend((prefix, int(bool(value))))
    elif isinstance(value, (int, np.integer)) and -(2 ** 31) <= int(value) < 2 ** 31:
        out.extend((prefix, int(value)))
    elif isinstance(value, (float, np.floating)):
        out.extend((prefix, float(value)))
    elif isinstance(value, str):
        out.extend((prefix, value))
    elif value is None:
        out.extend((prefix, "none"))
    else:
        try:
            text = json.dumps(value, default=str)
        except (TypeError, ValueError):
            text = str(value)
        out.extend((prefix, text))


def status_pairs(status: dict) -> list:
    """A status dict flattened into OSC arguments ``key, value, key, value ...``."""
    out: list = []
    _flatten("", status, out)
    return out


def _stream_id(value):
    """A stream id from an argument: an int (Pd sends floats) or a string."""
    if isinstance(value, bool) or value is None:
        raise _Refused("bad_args", f"a stream id is an int or a string, got {value!r}")
    if isinstance(value, float):
        if not (math.isfinite(value) and value == int(value)):
            raise _Refused("bad_args", f"a numeric stream id must be a whole number, "
                                       f"got {value!r}")
        value = int(value)
    if isinstance(value, int):
        if not _INT32_MIN <= value <= _INT32_MAX:
            raise _Refused("bad_args", f"a numeric stream id is an int32, got {value}")
        return value
    if isinstance(value, str) and 0 < len(value) <= 64:
        return value
    raise _Refused("bad_args", f"a stream id is an int or a string of 1 to 64 characters, "
                               f"got {value!r:.80}")


class OSCReplies:
    """Replies as OSC datagrams (the UDP transport's encoder)."""

    def __init__(self):
        self._out_tags: dict = {}
        self._labels: dict = {}

    def _out_prefix(self, stream_id, n_values: int) -> bytes:
        if stream_id is None:
            id_tag, id_bytes = "", b""
        elif isinstance(stream_id, int):
            id_tag, id_bytes = "i", _INT32.pack(stream_id)
        else:
            id_tag, id_bytes = "s", osc_string(stream_id)
        key = (id_tag, n_values)
        tags = self._out_tags.get(key)
        if tags is None:
            tags = self._out_tags[key] = osc_string("/gaitkit/out") + osc_string(
                "," + id_tag + "isi" + "f" * n_values)
        return tags + id_bytes

    def _label_bytes(self, label: str) -> bytes:
        raw = self._labels.get(label)
        if raw is None:
            raw = osc_string(label)
            if len(self._labels) < 256:  # the models' names: a handful
                self._labels[label] = raw
        return raw

    def out(self, stream_id, index, label, state, values) -> bytes:
        if not np.abs(values).max(initial=0.0) <= _FLOAT32_MAX:
            raise _Refused("reconstructor", f"output frame {index} has values "
                                            "that are NaN or beyond float32")
        return b"".join((self._out_prefix(stream_id, values.size), _INT32.pack(index),
                         self._label_bytes(label), _INT32.pack(state),
                         values.astype(">f4").tobytes()))

    def status(self, status: dict) -> bytes:
        return encode_message("/gaitkit/status", status_pairs(status))

    def error(self, code: str, text: str) -> bytes:
        return encode_message("/gaitkit/error", (code, text[:900]), "ss")


class _BuildJob:
    """New settings of one stream, to build (in a thread or a worker) and measure.

    Attributes
    ----------
    settings : ReconstructorOptions or None
        All the settings (None: the factory has no ``build``; the changes
        are then applied with ``configure`` on a fresh reconstructor).
    limit : float, s
        The cost per frame beyond which measuring stops.
    """

    def __init__(self, hub, addr, options, settings, limit):
        self.hub, self.addr, self.options = hub, addr, options
        self.settings, self.limit = settings, limit

    def result(self, outcome) -> tuple:
        """What :meth:`StreamHub.finish_build` takes."""
        return self.options, outcome, self.addr

    def run(self) -> tuple:
        """Build and measure here; :meth:`result` of that."""
        hub = self.hub
        try:
            if self.settings is not None:
                candidate = hub.factory.build(self.settings)
            else:
                candidate = hub.factory()
                candidate.configure(**self.options)
            cost, nbytes = measure(candidate, hub._probe, exclude=hub._shared,
                                   limit=self.limit)
            return self.result((candidate, cost, nbytes))
        except Exception as exc:  # noqa: BLE001 -- reported to the sender
            return self.result(exc)

    __call__ = run


class StreamHub:
    """The serve protocol: datagrams or commands in, replies out, streams in between.

    Parameters
    ----------
    factory : callable
        ``factory()`` returns a new reconstructor (the
        :class:`gaitkit.realtime.reconstructor.Reconstructor` protocol:
        ``input_dim``, ``output_dim``, ``input_names``, ``output_names``,
        ``frame_rate``, ``push``, ``reset``, ``configure``, ``describe``).
        With a ``build(options)`` method (:class:`ReconstructorFactory`) a
        configuration is built from the factory's options; else a fresh
        reconstructor is configured with the stream's changes.
    config : ServerConfig, optional
    clock : callable, optional
        Seconds, monotonic (for the rate limits); :func:`time.monotonic`.
    replies : OSCReplies, optional
        The encoder of replies (the stdin transport gives its own).

    Notes
    -----
    Memory is bounded: at most ``max_streams`` reconstructors of at most
    ``max_stream_mb`` each, ``queue`` messages per stream, ``max_senders``
    sender records.  Not thread-safe: one thread (the transport's) calls
    :meth:`receive`, :meth:`run_one` and :meth:`finish_build`; only the
    builder's work (``start_build``) runs elsewhere.
    """

    def __init__(self, factory, config: ServerConfig | None = None, clock=time.monotonic,
                 replies=None):
        self.factory = factory
        self.config = config or ServerConfig()
        self.clock = clock
        self.replies = replies if replies is not None else OSCReplies()
        template = factory()
        self.input_dim = int(template.input_dim)
        self.output_dim = int(template.output_dim)
        self.input_names = list(template.input_names)
        self.output_names = list(template.output_names)
        self.frame_rate = float(template.frame_rate)
        self.base_options = getattr(factory, "options", None)
        self._shared = factory.shared() if hasattr(factory, "shared") else []
        self._probe = np.zeros(self.input_dim)
        cost, self.stream_bytes = measure(template, self._probe, exclude=self._shared)
        self.limits = derived_limits(self.config, cost, self.frame_rate)
        self._name_index = {name: i for i, name in enumerate(self.input_names)}
        self._spare = template  # handed to the first stream, so the factory runs once less
        self._streams: OrderedDict = OrderedDict()
        self._senders: OrderedDict = OrderedDict()
        self._hosts: OrderedDict = OrderedDict()
        self._new_total = _Bucket(self.config.new_stream_total,
                                  max(1.0, self.config.new_stream_total), clock())
        self._ready: deque = deque()  # streams with work, in round-robin order
        rate = self.config.config_rate
        self._configs_total = _Bucket(2 * rate, max(3.0, 4 * rate), clock())
        #: None: configurations are built inline; else ``start_build(stream, job)``
        #: runs ``job()`` aside and the transport calls :meth:`finish_build`.
        self.start_build = None
        #: Incremented whenever the set of :meth:`owners` may have changed.
        self.owners_version = 0
        self.counters = {"packets": 0, "messages": 0, "frames": 0, "outputs": 0,
                         "streams_created": 0, "streams_evicted": 0, "rebuilds": 0,
                         "configs_merged": 0, "replies": 0, "errors_unanswered": 0,
                         "status_unanswered": 0,
                         "send_errors": 0}
        self.errors = {code: 0 for code in ERROR_CODES}

    # ------------------------------------------------------------ public
    @property
    def n_streams(self) -> int:
        """Reconstructors running now."""
        return len(self._streams)

    def has_work(self) -> bool:
        """Some stream has a message waiting (call :meth:`run_one`)."""
        return bool(self._ready)

    def owners(self) -> set:
        """The addresses that own a stream now (see :attr:`owners_version`)."""
        return {stream.owner for stream in self._streams.values()}

    def free_queue(self, addr) -> int:
        """Messages `addr`'s streams can still queue (the least of them)."""
        free = [self.config.queue - len(s.queue) for s in self._streams.values()
                if s.owner == addr]
        return min(free) if free else self.config.queue

    @property
    def n_ready(self) -> int:
        """Streams with a message waiting: one round of :meth:`run_one` calls."""
        return len(self._ready)

    def handle(self, data, addr) -> list:
        """One datagram, handled to the end (configurations built inline).

        Returns
        -------
        list of (bytes, (str, int))
            The datagrams to send, with their destinations.
        """
        replies = self.receive(data, addr)
        while self._ready:
            replies += self.run_one()
        return replies

    def receive(self, data, addr) -> list:
        """Check one datagram and queue its messages on their streams.

        Returns the replies due at once (errors); the queued work is done
        by :meth:`run_one`.
        """
        now = self.clock()
        self.counters["packets"] += 1
        sender = self._sender(addr, now)
        replies: list = []
        if not sender.messages.take(now):
            self._error(replies, sender, addr, "flood",
                        f"more than {self.limits['rate_limit']:g} messages/s from "
                        f"{addr[0]}:{addr[1]} (rate_limit)")
            return replies
        try:
            packet = decode_packet(data, source=f"OSC packet from {addr[0]}:{addr[1]}",
                                   max_depth=self.config.max_depth,
                                   max_messages=self.config.max_bundle)
        except OSCFormatError as exc:
            self._error(replies, sender, addr, "malformed",
                        f"{exc} (max_bundle {self.config.max_bundle}, "
                        f"max_depth {self.config.max_depth})"
                        if "at most" in str(exc) or "nested" in str(exc) else str(exc))
            return replies
        first = True
        for message in iter_messages(packet):
            if not first and not sender.messages.take(now):
                self._error(replies, sender, addr, "flood",
                            f"bundle over the rate limit of {self.limits['rate_limit']:g} "
                            "messages/s (rate_limit)")
                break
            first = False
            address = message.address
            command = address[9:] if address.startswith("/gaitkit/") else None
            if command not in COMMANDS:
                self.counters["messages"] += 1
                self._error(replies, sender, addr, "unknown_address",
                            f"unknown address {address[:80]!r}; known: "
                            + ", ".join(f"/gaitkit/{c}" for c in COMMANDS))
                continue
            self.submit(command, message.args, message.tags, addr, replies, sender, now)
        return replies

    def submit(self, command, args, tags, addr, replies, sender=None, now=None) -> None:
        """Check one command (from either transport) and queue it on its stream."""
        now = self.clock() if now is None else now
        sender = sender or self._sender(addr, now)
        self.counters["messages"] += 1
        try:
            self._submit(command, tuple(args), tags, addr, replies, now)
        except _Refused as exc:
            self._error(replies, sender, addr, exc.code, exc.text)
        except Exception as exc:  # noqa: BLE001 -- a bad message never stops the server
            log.warning("internal error on %s from %s: %r", command, addr, exc)
            self._error(replies, sender, addr, "internal", f"{type(exc).__name__}: {exc}")

    def run_one(self) -> list:
        """Do the next stream's oldest queued message (round-robin); its replies."""
        replies: list = []
        if not self._ready:
            return replies
        stream = self._ready.popleft()
        if self._streams.get(stream.key) is not stream or not stream.queue:
            return replies
        command, payload, addr = stream.queue.popleft()
        sender = self._sender(addr, self.clock())
        try:
            getattr(self, f"_do_{command}")(stream, payload, replies)
        except _Refused as exc:
            self._error(replies, sender, addr, exc.code, exc.text)
        except Exception as exc:  # noqa: BLE001 -- a bad stream never stops the server
            log.warning("internal error on %s for %s: %r", command, stream.name(), exc)
            self._error(replies, sender, addr, "internal", f"{type(exc).__name__}: {exc}")
        if stream.queue and not stream.building and self._streams.get(stream.key) is stream:
            self._ready.append(stream)
        return replies

    def finish_build(self, stream, result) -> list:
        """Swap in a configuration built aside (`result`: reconstructor or exception)."""
        replies: list = []
        stream.building = False
        if self._streams.get(stream.key) is not stream:
            return replies
        options, outcome, addr = result
        try:
            self._swap(stream, options, outcome)
        except _Refused as exc:
            self._error(replies, self._sender(addr, self.clock()), addr, exc.code, exc.text)
        if stream.queue:
            self._ready.append(stream)
        return replies

    def status(self, stream=None, *, owner=False) -> dict:
        """The server's counters and limits, and `stream`'s when given."""
        out = {
            "streams": len(self._streams),
            "max_streams": self.limits["max_streams"],
            "input_dim": self.input_dim,
            "output_dim": self.output_dim,
            "frame_rate": self.frame_rate,
            "input_names": " ".join(self.input_names),
            "output_names": " ".join(self.output_names),
            "rate_limit": self.limits["rate_limit"],
            "frame_ms": round(self.limits["frame_ms"], 4),
            "max_frame_ms": round(self.limits["max_frame_ms"], 4),
        }
        out.update(self.counters)
        out["errors"] = sum(self.errors.values())
        out.update({f"errors.{code}": n for code, n in self.errors.items() if n})
        if stream is not None:
            out["stream"] = stream.name()
            out["stream.frames"] = stream.frames
            out["stream.outputs"] = stream.outputs
            out["stream.flush"] = int(callable(getattr(stream.reconstructor, "flush", None)))
            if owner:
                out["stream.token"] = stream.token
            try:
                described = stream.reconstructor.describe()
            except Exception as exc:  # noqa: BLE001 -- status must answer
                described = {"error": f"{type(exc).__name__}: {exc}"}
            out["stream.reconstructor"] = described
        return out

    # ------------------------------------------------------- book-keeping
    def _sender(self, addr, now) -> _Sender:
        senders = self._senders
        sender = senders.get(addr)
        if sender is None:
            sender = _Sender(self.limits["rate_limit"], self.limits["burst"],
                             self.config.error_rate, now)
            senders[addr] = sender
            if len(senders) > self.config.max_senders:
                senders.popitem(last=False)
        else:
            senders.move_to_end(addr)
        return sender

    def _host(self, host, now) -> _Bucket:
        hosts = self._hosts
        bucket = hosts.get(host)
        if bucket is None:
            rate = self.config.new_stream_rate
            bucket = hosts[host] = _Bucket(rate, max(1.0, 2 * rate), now)
            if len(hosts) > self.config.max_senders:
                hosts.popitem(last=False)
        else:
            hosts.move_to_end(host)
        return bucket

    def _reply_to(self, addr):
        return self.config.send_to if self.config.send_to is not None else addr

    def _error(self, replies, sender, addr, code, text) -> None:
        self.errors[code] += 1
        log.debug("%s from %s: %s", code, addr, text)
        if sender.errors.take(self.clock()):
            replies.append((self.replies.error(code, text), self._reply_to(addr)))
            self.counters["replies"] += 1
        else:
            self.counters["errors_unanswered"] += 1

    def _check_secret(self, args) -> tuple:
        """`args` without a trailing ``secret S`` pair, which must match the server's."""
        secret = self.config.secret
        given = None
        if len(args) >= 2 and args[-2] == "secret" and isinstance(args[-1], str):
            given, args = args[-1], args[:-2]
        if secret is not None and (given is None or not hmac.compare_digest(
                given.encode("utf-8", "replace"), secret.encode("utf-8"))):
            raise _Refused("bad_secret", "control messages must end with 'secret S', the "
                                         "server's secret (--secret)")
        return args

    def _stream(self, stream_id, addr, now, *, create=True) -> _Stream | None:
        key = ("addr", addr[0], addr[1]) if stream_id is None else ("id", stream_id)
        streams = self._streams
        stream = streams.get(key)
        if stream is not None:
            if stream.owner != addr:
                raise _Refused("not_owner", f"stream {stream.name()!r} belongs to another "
                                            "sender; take it over with /gaitkit/claim "
                                            "<id> <token>")
            streams.move_to_end(key)
            stream.last_seen = now
            return stream
        if not create:
            return None
        if len(streams) >= self.limits["max_streams"]:
            oldest = next(iter(streams.values()))
            if (self.config.eviction == "refuse"
                    or now - oldest.last_seen < self.config.idle_seconds):
                raise _Refused("too_many_streams",
                               f"{len(streams)} streams are running (max_streams); none has "
                               f"been idle for {self.config.idle_seconds:g} s (idle_seconds), "
                               "so a new one is refused")
        host = self._host(addr[0], now)
        if host.refill(now) < 1 or self._new_total.refill(now) < 1:
            raise _Refused("new_stream_rate",
                           f"new streams are limited to {self.config.new_stream_rate:g}/s "
                           f"from one host (new_stream_rate) and "
                           f"{self.config.new_stream_total:g}/s in all (new_stream_total)")
        host.take(now)
        self._new_total.take(now)
        if len(streams) >= self.limits["max_streams"]:
            _, evicted = streams.popitem(last=False)
            evicted.queue.clear()
            self.counters["streams_evicted"] += 1
        if self._spare is not None:
            reconstructor, self._spare = self._spare, None
        else:
            reconstructor = self.factory()
        if int(reconstructor.input_dim) != self.input_dim:
            raise _Refused("internal", f"the factory made a reconstructor of "
                                       f"{reconstructor.input_dim} inputs, not {self.input_dim}")
        # the CPU bucket holds 5 s of the share: a take replayed fast fits in it
        cpu = _Bucket(self.limits["cpu_share"], 5 * self.limits["cpu_share"], now)
        stream = _Stream(key, stream_id, addr, reconstructor, {}, self._reply_to(addr), now,
                         cpu)
        stream.configs = _Bucket(self.config.config_rate, 3.0, now)
        stream.nbytes = self.stream_bytes
        streams[key] = stream
        self.owners_version += 1
        self.counters["streams_created"] += 1
        return stream

    def _enqueue(self, stream, command, payload, addr) -> None:
        if len(stream.queue) >= self.config.queue:
            raise _Refused("busy", f"stream {stream.name()!r} has {self.config.queue} "
                                   "messages waiting (queue); this one is dropped")
        was_idle = not stream.queue
        stream.queue.append((command, payload, addr))
        if was_idle and not stream.building:
            self._ready.append(stream)

    # ----------------------------------------------------- commands: checks
    def _split_id(self, command, args, tags, n_plain):
        """(stream id or None, args, tags) for a message of `n_plain` arguments without id."""
        if len(args) == n_plain + 1:
            return _stream_id(args[0]), args[1:], tags[1:]
        return None, args, tags

    def _submit(self, command, args, tags, addr, replies, now) -> None:
        if command in _CONTROL:
            args = self._check_secret(args)
            tags = tags[:len(args)]
        if command == "frame":
            n = len(args)
            if n not in (self.input_dim, self.input_dim + 1):
                raise _Refused("frame_size", f"a frame takes {self.input_dim} values "
                                             f"(or a stream id and {self.input_dim}), got {n}")
            stream_id, args, tags = self._split_id(command, args, tags, self.input_dim)
            if not _NUMERIC_TAGS.issuperset(tags):
                raise _Refused("bad_args", f"frame values must be numbers (i, f, d), "
                                           f"the type tags are {tags!r}")
            frame = self._checked(np.array(args, dtype=np.float64))
            self._enqueue(self._stream(stream_id, addr, now), "frame", frame, addr)
        elif command == "joints":
            stream_id = None
            if len(args) % 2:
                stream_id, args, tags = _stream_id(args[0]), args[1:], tags[1:]
            frame = self._checked(self._joints(args, tags))
            self._enqueue(self._stream(stream_id, addr, now), "frame", frame, addr)
        elif command == "config":
            stream_id = None
            if len(args) % 2:
                stream_id, args = _stream_id(args[0]), args[1:]
            if not args:
                raise _Refused("bad_args", "config takes key/value pairs: "
                                           + ", ".join(SETTINGS))
            try:
                changes = parse_pairs(args)
            except UsageError as exc:
                raise _Refused("bad_config", str(exc)) from None
            stream = self._stream(stream_id, addr, now)
            # each value is checked here; the settings together (a lag that the
            # strategy takes) when the stream's turn comes (_do_config)
            last = stream.queue[-1] if stream.queue else None
            if last is not None and last[0] == "config" and last[2] == addr:
                last[1].update(changes)       # coalesced: one rebuild for the lot
                self.counters["configs_merged"] += 1
            else:
                self._enqueue(stream, "config", dict(changes), addr)
        elif command == "claim":
            if len(args) != 2:
                raise _Refused("bad_args", "claim takes a stream id and its token")
            stream_id = _stream_id(args[0])
            stream = self._streams.get(("id", stream_id))
            if stream is None or not isinstance(args[1], str) or not hmac.compare_digest(
                    args[1].encode("utf-8", "replace"), stream.token.encode()):
                raise _Refused("not_owner", f"no stream {stream_id!r} with that token")
            stream.owner = addr
            self.owners_version += 1
            stream.reply_to = self._reply_to(addr)
            stream.last_seen = now
        else:  # reset, flush, status: at most a stream id
            if len(args) > 1:
                raise _Refused("bad_args", f"{command} takes at most a stream id, "
                                           f"got {len(args)} arguments")
            stream_id = _stream_id(args[0]) if args else None
            stream = self._stream(stream_id, addr, now, create=command == "reset")
            if stream is None:
                if command == "status":
                    self._status_reply(replies, addr, self.status(), now)
                return
            self._enqueue(stream, command, None, addr)

    def _checked(self, frame):
        """`frame` if every value is finite and within +-max_input (the same in both modes)."""
        bad = ~np.isfinite(frame)
        if bad.any():
            idx = np.flatnonzero(bad)
            names = ", ".join(self.input_names[i] for i in idx[:5])
            raise _Refused("non_finite", f"NaN or infinite value in {idx.size} "
                                         f"dimension(s): {names}")
        limit = self.config.max_input
        big = np.abs(frame) > limit
        if big.any():
            idx = np.flatnonzero(big)
            names = ", ".join(f"{self.input_names[i]} = {frame[i]:.3g}" for i in idx[:5])
            raise _Refused("out_of_range", f"{idx.size} value(s) beyond +-{limit:g} "
                                           f"(max_input): {names}")
        return frame

    def _joints(self, args, tags):
        frame = np.full(self.input_dim, np.nan)
        seen = np.zeros(self.input_dim, dtype=bool)
        for k in range(0, len(args), 2):
            name, value = args[k], args[k + 1]
            if tags[k] != "s" or tags[k + 1] not in _NUMERIC_TAGS:
                raise _Refused("bad_args", f"joints takes name/value pairs, "
                                           f"pair {k // 2 + 1} has tags {tags[k:k + 2]!r}")
            index = self._name_index.get(name)
            if index is None:
                raise _Refused("unknown_joint", f"unknown input dimension {name[:80]!r}")
            frame[index] = value
            seen[index] = True
        if not seen.all():
            missing = [self.input_names[i] for i in np.flatnonzero(~seen)]
            raise _Refused("missing_joint", f"{len(missing)} input dimension(s) missing: "
                                            + ", ".join(missing[:8])
                                            + (" ..." if len(missing) > 8 else ""))
        return frame

    # ----------------------------------------------------- commands: work
    def _do_frame(self, stream, frame, replies) -> None:
        now = self.clock()
        if self.limits["cpu_share"] > 0 and stream.cpu.refill(now) <= 0:
            raise _Refused("busy", f"stream {stream.name()!r} is over its share of "
                                   f"{self.limits['cpu_share']:.3g} of the server's time "
                                   "(cpu_share); frame dropped")
        start = time.perf_counter()
        try:
            ready = stream.reconstructor.push(frame)
        except (GaitkitError, ValueError, ArithmeticError) as exc:
            stream.refused += 1
            text = f"{type(exc).__name__}: {exc}"
            if stream.refused >= _WEDGED:
                # a reconstructor that refuses every frame has lost its state: a new take
                stream.reconstructor.reset()
                stream.frames = stream.outputs = stream.refused = 0
                text += f" ({_WEDGED} frames refused in a row: the take was restarted)"
            raise _Refused("reconstructor", text) from None
        finally:
            if self.limits["cpu_share"] > 0:
                stream.cpu.tokens -= time.perf_counter() - start
        stream.refused = 0
        stream.frames += 1
        self.counters["frames"] += 1
        self._send_outputs(stream, ready, replies)

    def _send_outputs(self, stream, ready, replies) -> None:
        for out in ready:
            values = np.asarray(out.values, dtype=np.float64).ravel()
            index, state = int(out.index), int(out.state)
            if not (_INT32_MIN <= index <= _INT32_MAX and _INT32_MIN <= state <= _INT32_MAX):
                raise _Refused("reconstructor", f"output frame index {index} or state "
                                                f"{state} beyond int32")
            replies.append((self.replies.out(stream.stream_id, index, str(out.label), state,
                                             values), stream.reply_to))
            stream.outputs += 1
            self.counters["outputs"] += 1

    def _do_reset(self, stream, payload, replies) -> None:
        stream.reconstructor.reset()
        stream.frames = 0
        stream.outputs = 0

    def _do_flush(self, stream, payload, replies) -> None:
        flush = getattr(stream.reconstructor, "flush", None)
        if flush is None:
            return
        try:
            ready = flush()
        except (GaitkitError, ValueError, ArithmeticError) as exc:
            raise _Refused("reconstructor", f"{type(exc).__name__}: {exc}") from None
        self._send_outputs(stream, ready, replies)

    def _do_status(self, stream, payload, replies) -> None:
        self._status_reply(replies, stream.owner, self.status(stream, owner=True),
                           self.clock())

    def _status_reply(self, replies, addr, status, now) -> None:
        """A status reply, within the address' budget of replies (error_rate)."""
        if self._sender(addr, now).errors.take(now):
            replies.append((self.replies.status(status), self._reply_to(addr)))
            self.counters["replies"] += 1
        else:
            self.counters["status_unanswered"] += 1

    def _do_config(self, stream, changes, replies) -> None:
        now = self.clock()
        if stream.configs.refill(now) < 1 or self._configs_total.refill(now) < 1:
            raise _Refused("busy", f"at most {self.config.config_rate:g} rebuilds per second "
                                   f"of one stream and {2 * self.config.config_rate:g} of all "
                                   "(config_rate); this configuration is dropped")
        stream.configs.take(now)
        self._configs_total.take(now)
        options = dict(stream.options, **changes)
        limit = self.limits["max_frame_ms"] / 1e3
        factory, base = self.factory, self.base_options
        settings = None
        if base is not None and hasattr(factory, "build"):
            try:
                settings = base.changed(**options)
            except UsageError as exc:
                raise _Refused("bad_config", str(exc)) from None
        job = _BuildJob(self, stream.owner, options, settings, limit)
        self.counters["rebuilds"] += 1
        if self.start_build is None:
            self._swap(stream, options, job.run()[1])
        else:
            stream.building = True
            self.start_build(stream, job)

    def _swap(self, stream, options, outcome) -> None:
        if isinstance(outcome, BaseException):
            raise _Refused("bad_config", f"{type(outcome).__name__}: {outcome} (the stream "
                                         "keeps its settings)")
        candidate, cost, nbytes = outcome
        if cost * 1e3 > self.limits["max_frame_ms"]:
            raise _Refused("bad_config", f"these settings cost {cost * 1e3:.1f} ms a frame, "
                                         f"over the server's {self.limits['max_frame_ms']:.3g} "
                                         "ms (max_frame_ms); the stream keeps its settings")
        if nbytes > self.config.max_stream_mb * 1e6:
            raise _Refused("bad_config", f"these settings take {nbytes / 1e6:.1f} MB, over "
                                         f"the server's {self.config.max_stream_mb:g} MB per "
                                         "stream (max_stream_mb); the stream keeps its "
                                         "settings")
        total = sum(s.nbytes for s in self._streams.values()) - stream.nbytes + nbytes
        if total > self.config.max_total_mb * 1e6:
            raise _Refused("bad_config", f"these settings would take the streams to "
                                         f"{total / 1e6:.1f} MB, over the server's "
                                         f"{self.config.max_total_mb:g} MB (max_total_mb); the "
                                         "stream keeps its settings")
        stream.nbytes = nbytes
        stream.reconstructor = candidate
        stream.options = options
        stream.cost = cost
        stream.frames = 0
        stream.outputs = 0

