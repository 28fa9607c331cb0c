"""Open Sound Control 1.0 packets: messages and bundles, encoded and decoded.

A small codec of our own rather than python-osc: gaitkit's runtime
dependencies stay numpy, scipy and click; the server needs every malformed
datagram to end in one error type that names the byte offset (python-osc's
decoder raises several exception types, some of them bare struct or index
errors, on damaged packets); and the per-frame path packs a whole vector of
float32 values in one call.

The format (OSC 1.0 specification):

* every item is padded with zero bytes to a multiple of 4 bytes;
* a *message* is an address (an OSC-string starting with ``/``), a type tag
  string (an OSC-string starting with ``,``) and one argument per tag;
* a *bundle* is the OSC-string ``#bundle``, a 64-bit NTP time tag, then
  elements, each an int32 size (a multiple of 4) followed by a message or a
  bundle of that many bytes.

Type tags supported: ``i`` int32, ``f`` float32, ``d`` float64, ``s``
string, ``b`` blob, ``T`` true, ``F`` false, ``N`` nil (all big-endian).
Any other tag is refused with :class:`OSCFormatError`.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Iterator, Union

import numpy as np

from gaitkit.errors import HTKFormatError, UsageError

__all__ = [
    "OSCFormatError",
    "OSCMessage",
    "OSCBundle",
    "IMMEDIATELY",
    "SUPPORTED_TAGS",
    "encode_message",
    "encode_bundle",
    "encode_packet",
    "encode_float_message",
    "osc_string",
    "decode_packet",
    "decode_message",
    "iter_messages",
]

#: The NTP time tag meaning "process on arrival".
IMMEDIATELY = 1

#: The argument type tags this codec reads and writes.
SUPPORTED_TAGS = frozenset("ifdsbTFN")

#: Bundles nested deeper than this are refused (a hostile packet could
#: otherwise exhaust the interpreter's recursion limit).
MAX_BUNDLE_DEPTH = 8

_BUNDLE_HEAD = b"#bundle\x00"
_INT32_MIN, _INT32_MAX = -(2 ** 31), 2 ** 31 - 1
_FLOAT32_MAX = float(np.finfo(np.float32).max)
_FIXED = {"i": (">i", 4), "f": (">f", 4), "d": (">d", 8)}
_NO_DATA = {"T": True, "F": False, "N": None}


class OSCFormatError(HTKFormatError):
    """A datagram that is not a valid OSC 1.0 packet.

    The ``path`` names where the packet came from (``"OSC packet"`` when
    unknown) and ``offset`` the byte where decoding failed.
    """

    def __init__(self, message, path="OSC packet", *, offset=None):
        super().__init__(message, path, offset=offset)


@dataclass(frozen=True)
class OSCMessage:
    """One OSC message.

    Parameters
    ----------
    address : str
        The address pattern, starting with ``/``.
    args : tuple
        The arguments as Python values (int, float, str, bytes, bool, None).
    tags : str
        One type tag per argument (without the leading comma).
    """

    address: str
    args: tuple = ()
    tags: str = ""


@dataclass(frozen=True)
class OSCBundle:
    """An OSC bundle: a time tag and its elements (messages or bundles).

    Parameters
    ----------
    timetag : int
        64-bit NTP time tag (seconds since 1900 in the high 32 bits, the
        fraction in the low 32); :data:`IMMEDIATELY` (1) means "now".
    elements : tuple of OSCMessage or OSCBundle
    """

    timetag: int = IMMEDIATELY
    elements: tuple = ()


Packet = Union[OSCMessage, OSCBundle]


# ----------------------------------------------------------------- encoding

def _pad(n: int) -> int:
    """Bytes of zero padding that bring `n` to a multiple of 4."""
    return -n % 4


def _osc_string(text: str) -> bytes:
    raw = text.encode("utf-8")
    if b"\x00" in raw:
        raise UsageError(f"OSC strings cannot contain NUL characters: {text!r}")
    return raw + b"\x00" * (4 - len(raw) % 4)


def osc_string(text: str) -> bytes:
    """`text` as an OSC-string: UTF-8, NUL-terminated, padded to 4 bytes."""
    return _osc_string(text)


def _infer_tag(value) -> str:
    # bool before int: True is an int in Python
    if value is True:
        return "T"
    if value is False:
        return "F"
    if value is None:
        return "N"
    if isinstance(value, (bool, np.bool_)):
        return "T" if value else "F"
    if isinstance(value, (int, np.integer)):
        return "i"
    if isinstance(value, (float, np.floating)):
        return "f"
    if isinstance(value, str):
        return "s"
    if isinstance(value, (bytes, bytearray, memoryview)):
        return "b"
    raise UsageError(f"cannot send a {type(value).__name__} in an OSC message: {value!r}")


def _encode_arg(tag: str, value) -> bytes:
    if tag == "i":
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise UsageError(f"OSC tag 'i' needs an int, got {value!r}")
        if not _INT32_MIN <= int(value) <= _INT32_MAX:
            raise UsageError(f"OSC tag 'i' holds int32 values, {value} is out of range")
        return struct.pack(">i", int(value))
    if tag in "fd":
        if isinstance(value, (str, bytes, bool, np.bool_)) or value is None:
            raise UsageError(f"OSC tag {tag!r} needs a number, got {value!r}")
        value = float(value)
        if tag == "f" and math.isfinite(value) and abs(value) > _FLOAT32_MAX:
            raise UsageError(f"{value!r} does not fit an OSC float32 ('f'); use tag 'd'")
        return struct.pack(">" + tag, value)
    if tag == "s":
        if not isinstance(value, str):
            raise UsageError(f"OSC tag 's' needs a str, got {value!r}")
        return _osc_string(value)
    if tag == "b":
        if not isinstance(value, (bytes, bytearray, memoryview)):
            raise UsageError(f"OSC tag 'b' needs bytes, got {value!r}")
        raw = bytes(value)
        return struct.pack(">i", len(raw)) + raw + b"\x00" * _pad(len(raw))
    if tag in _NO_DATA:
        expected = _NO_DATA[tag]
        ok = value is None if tag == "N" else (
            isinstance(value, (bool, np.bool_)) and bool(value) is expected)
        if not ok:
            raise UsageError(f"OSC tag {tag!r} stands for {_NO_DATA[tag]!r}, got {value!r}")
        return b""
    raise UsageError(f"unsupported OSC type tag {tag!r} (supported: {''.join(sorted(SUPPORTED_TAGS))})")


def encode_message(address: str, args=(), tags: str | None = None) -> bytes:
    """Encode one OSC message.

    Parameters
    ----------
    address : str
        Starts with ``/``.
    args : sequence
        Argument values.  Without `tags`, each type is inferred: bool ->
        ``T``/``F``, None -> ``N``, int -> ``i``, float -> ``f``, str ->
        ``s``, bytes -> ``b``.
    tags : str, optional
        One tag per argument (no leading comma), e.g. ``"sid"`` to send a
        float64 last.

    Returns
    -------
    bytes
        The datagram, a multiple of 4 bytes long.

    Raises
    ------
    UsageError
        For an address not starting with ``/``, a value the tag cannot hold
        (e.g. an int beyond int32) or an unsupported tag.
    """
    if not isinstance(address, str) or not address.startswith("/"):
        raise UsageError(f"an OSC address starts with '/', got {address!r}")
    args = tuple(args)
    if tags is None:
        tags = "".join(_infer_tag(a) for a in args)
    elif len(tags) != len(args):
        raise UsageError(f"{len(tags)} OSC type tags for {len(args)} arguments")
    parts = [_osc_string(address), _osc_string("," + tags)]
    parts.extend(_encode_arg(t, a) for t, a in zip(tags, args))
    return b"".join(parts)


def encode_float_message(address: str, head=(), values=(), head_tags: str | None = None) -> bytes:
    """Encode a message whose arguments end in a vector of float32 values.

    The server's per-frame path: the vector is packed in one numpy call.

    Parameters
    ----------
    address : str
    head : sequence
        Leading arguments (e.g. index, label, state), tags inferred unless
        `head_tags` is given.
    values : array-like, shape (n,)
        Sent as ``f`` (float32, big-endian).
    head_tags : str, optional

    Returns
    -------
    bytes
    """
    if not isinstance(address, str) or not address.startswith("/"):
        raise UsageError(f"an OSC address starts with '/', got {address!r}")
    values = np.asarray(values, dtype=np.float64).ravel()
    head = tuple(head)
    if head_tags is None:
        head_tags = "".join(_infer_tag(a) for a in head)
    elif len(head_tags) != len(head):
        raise UsageError(f"{len(head_tags)} OSC type tags for {len(head)} arguments")
    largest = np.abs(values).max(initial=0.0)
    if not largest <= _FLOAT32_MAX and np.any(np.abs(values[np.isfinite(values)]) > _FLOAT32_MAX):
        raise UsageError("a value does not fit an OSC float32 ('f')")
    parts = [_osc_string(address), _osc_string("," + head_tags + "f" * values.size)]
    parts.extend(_encode_arg(t, a) for t, a in zip(head_tags, head))
    parts.append(values.astype(">f4").tobytes())
    return b"".join(parts)


def encode_bundle(elements, timetag: int = IMMEDIATELY) -> bytes:
    """Encode an OSC bundle.

    Parameters
    ----------
    elements : sequence of OSCMessage, OSCBundle or bytes
        Each element, as an object or as an already encoded packet.
    timetag : int
        64-bit NTP time tag; :data:`IMMEDIATELY` by default.

    Returns
    -------
    bytes
    """
    if not 0 <= int(timetag) < 2 ** 64:
        raise UsageError(f"an OSC time tag is an unsigned 64-bit int, got {timetag!r}")
    parts = [_BUNDLE_HEAD, struct.pack(">Q", int(timetag))]
    for element in elements:
        raw = element if isinstance(element, (bytes, bytearray)) else encode_packet(element)
        if len(raw) % 4 or not raw:
            raise UsageError(f"a bundle element must be a non-empty multiple of 4 bytes, got {len(raw)}")
        parts.append(struct.pack(">i", len(raw)))
        parts.append(bytes(raw))
    return b"".join(parts)


def encode_packet(packet: Packet) -> bytes:
    """Encode an :class:`OSCMessage` or :class:`OSCBundle`."""
    if isinstance(packet, OSCMessage):
        return encode_message(packet.address, packet.args, packet.tags or None)
    if isinstance(packet, OSCBundle):
        return encode_bundle(packet.elements, packet.timetag)
    raise UsageError(f"not an OSC packet: {packet!r}")


# ----------------------------------------------------------------- decoding

def _read_string(data: bytes, offset: int, end: int, what: str, source: str) -> tuple[str, int]:
    """One OSC-string at `offset`; returns it and the offset after its padding."""
    nul = data.find(b"\x00", offset, end)
    if nul < 0:
        raise OSCFormatError(f"{what} has no terminating NUL before the end of the packet",
                             source, offset=offset)
    after = nul + 1 + _pad(nul + 1 - offset)
    if after > end:
        raise OSCFormatError(f"{what} is not padded to a multiple of 4 bytes",
                             source, offset=offset)
    try:
        text = data[offset:nul].decode("utf-8")
    except UnicodeDecodeError:
        raise OSCFormatError(f"{what} is not valid UTF-8 text", source, offset=offset) from None
    return text, after


def _decode_message(data: bytes, offset: int, end: int, source: str) -> OSCMessage:
    address, pos = _read_string(data, offset, end, "the address", source)
    if not address.startswith("/"):
        raise OSCFormatError(f"an OSC address starts with '/', found {address[:40]!r}",
                             source, offset=offset)
    if pos >= end:
        raise OSCFormatError("the message has no type tag string", source, offset=pos)
    tag_offset = pos
    tag_string, pos = _read_string(data, pos, end, "the type tag string", source)
    if not tag_string.startswith(","):
        raise OSCFormatError(f"a type tag string starts with ',', found {tag_string[:40]!r}",
                             source, offset=tag_offset)
    tags = tag_string[1:]
    args = []
    i = 0
    n_tags = len(tags)
    while i < n_tags:
        tag = tags[i]
        if tag in _FIXED:
            # one struct call for each run of the same fixed-size tag
            j = i + 1
            while j < n_tags and tags[j] == tag:
                j += 1
            fmt, size = _FIXED[tag]
            nbytes = size * (j - i)
            if pos + nbytes > end:
                raise OSCFormatError(
                    f"argument {i + 1} ('{tag}') runs past the end of the packet "
                    f"({end - pos} bytes left, {nbytes} needed)", source, offset=pos)
            args.extend(struct.unpack_from(f">{j - i}{fmt[1]}", data, pos))
            pos += nbytes
            i = j
            continue
        if tag == "s":
            value, pos = _read_string(data, pos, end, f"string argument {i + 1}", source)
            args.append(value)
        elif tag == "b":
            if pos + 4 > end:
                raise OSCFormatError(f"blob argument {i + 1} has no size", source, offset=pos)
            (size,) = struct.unpack_from(">i", data, pos)
            if size < 0 or pos + 4 + size + _pad(size) > end:
                raise OSCFormatError(f"blob argument {i + 1} claims {size} bytes, "
                                     f"{end - pos - 4} left in the packet", source, offset=pos)
            args.append(bytes(data[pos + 4:pos + 4 + size]))
            pos += 4 + size + _pad(size)
        elif tag in _NO_DATA:
            args.append(_NO_DATA[tag])
        else:
            raise OSCFormatError(
                f"unsupported type tag {tag!r} (argument {i + 1}); supported: "
                f"{''.join(sorted(SUPPORTED_TAGS))}", source, offset=tag_offset)
        i += 1
    if pos != end:
        raise OSCFormatError(f"{end - pos} bytes after the last argument", source, offset=pos)
    return OSCMessage(address, tuple(args), tags)


def _decode(data: bytes, offset: int, end: int, source: str, depth: int,
            limits=(MAX_BUNDLE_DEPTH, None), count=None) -> Packet:
    if end - offset < 4 or (end - offset) % 4:
        raise OSCFormatError(f"an OSC packet is a non-empty multiple of 4 bytes, "
                             f"this one is {end - offset}", source, offset=offset)
    first = data[offset:offset + 1]
    if first == b"/":
        if count is not None:
            count[0] += 1
            if count[0] > limits[1]:
                raise OSCFormatError(f"a packet carries at most {limits[1]} messages",
                                     source, offset=offset)
        return _decode_message(data, offset, end, source)
    if first != b"#":
        raise OSCFormatError(f"an OSC packet starts with '/' (message) or '#bundle', "
                             f"found byte {data[offset]:#04x}", source, offset=offset)
    if data[offset:offset + 8] != _BUNDLE_HEAD or end - offset < 16:
        raise OSCFormatError("a bundle starts with '#bundle\\0' and an 8-byte time tag",
                             source, offset=offset)
    if depth >= limits[0]:
        raise OSCFormatError(f"bundles nested more than {limits[0]} deep",
                             source, offset=offset)
    (timetag,) = struct.unpack_from(">Q", data, offset + 8)
    pos = offset + 16
    elements = []
    while pos < end:
        if pos + 4 > end:
            raise OSCFormatError("a bundle element has no size", source, offset=pos)
        (size,) = struct.unpack_from(">i", data, pos)
        if size <= 0 or size % 4 or pos + 4 + size > end:
            raise OSCFormatError(f"bundle element size {size} is not a positive multiple of 4 "
                                 f"within the {end - pos - 4} bytes left", source, offset=pos)
        elements.append(_decode(data, pos + 4, pos + 4 + size, source, depth + 1, limits,
                                count))
        pos += 4 + size
    return OSCBundle(timetag, tuple(elements))


def decode_packet(data, source: str = "OSC packet", *, max_depth: int = MAX_BUNDLE_DEPTH,
                  max_messages: int | None = None) -> Packet:
    """Decode one datagram into an :class:`OSCMessage` or :class:`OSCBundle`.

    Parameters
    ----------
    data : bytes-like
    source : str
        Named in errors (e.g. the sender's address).
    max_depth : int
        Bundles nested deeper are refused (at most :data:`MAX_BUNDLE_DEPTH`).
    max_messages : int, optional
        Packets carrying more messages are refused, before the rest is
        decoded (a server's bound on the work one datagram asks for).

    Raises
    ------
    OSCFormatError
        For anything that is not a valid OSC 1.0 packet of the supported
        tags, naming the byte offset.  No other exception escapes.
    """
    data = bytes(data)
    limits = (min(int(max_depth), MAX_BUNDLE_DEPTH), max_messages)
    return _decode(data, 0, len(data), source, 0, limits,
                   None if max_messages is None else [0])


def decode_message(data, source: str = "OSC packet") -> OSCMessage:
    """Decode a datagram that must be a single message (not a bundle)."""
    packet = decode_packet(data, source)
    if not isinstance(packet, OSCMessage):
        raise OSCFormatError("expected an OSC message, found a bundle", source, offset=0)
    return packet


def iter_messages(packet: Packet) -> Iterator[OSCMessage]:
    """The messages of a packet in order, bundles flattened depth-first."""
    if isinstance(packet, OSCMessage):
        yield packet
        return
    for element in packet.elements:
        yield from iter_messages(element)
