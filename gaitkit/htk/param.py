"""HTK parameter files: header, kinds, float32 data, ``_C`` and ``_K``.

An HTK parameter file is a 12-byte header followed by the samples::

    int32 nSamples     number of samples (frames)
    int32 sampPeriod   sample period in 100 ns units
    int16 sampSize     bytes per sample
    int16 parmKind     base kind (low 6 bits) | qualifier bits (octal)

and, for a CRC-checked file (``_K``), a 16-bit checksum after the data.
HTK writes big-endian on every host; with the configuration variables
``NATURALREADORDER`` / ``NATURALWRITEORDER`` it uses the machine's own
order instead (``byte_order="native"`` here).

Float kinds hold float32 vectors.  A compressed file (``_C``) holds, per
column, a float32 scale ``A`` and offset ``B`` (stored as the first 4
"samples", so ``nSamples`` = frames + 4 and ``sampSize`` = 2 x dim),
then int16 values; a value is decoded as ``(short + B) / A`` in float32.
``WAVEFORM`` files hold int16 samples (``sampSize`` = 2), ``IREFC``
int16 reflection coefficients scaled by 32767, ``DISCRETE`` int16 VQ
indices.

The compression and the checksum are computed exactly as HTK 3.4.1's
HCopy does (see ``../shared/fixtures/htk/README.md`` section 3): files
written here are byte-identical to HCopy's.
"""
from __future__ import annotations

import functools
import os
import sys
import warnings
from dataclasses import dataclass

import numpy as np

from gaitkit.errors import GaitkitWarning, HTKFormatError, UsageError
from gaitkit.fileio import atomic_write

__all__ = [
    "WAVEFORM", "LPC", "LPREFC", "LPCEPSTRA", "LPDELCEP", "IREFC", "MFCC",
    "FBANK", "MELSPEC", "USER", "DISCRETE", "PLP", "ANON",
    "HASENERGY", "HASNULLE", "HASDELTA", "HASACCS", "HASCOMPX", "HASZEROM",
    "HASCRCC", "HASZEROC", "HASVQ", "HASTHIRD", "BASEMASK",
    "BASE_NAMES", "QUALIFIERS", "HEADER_SIZE", "CRC_MODULUS",
    "ParamHeader", "ParamFile",
    "parse_kind", "kind_name", "base_kind", "check_kind",
    "unpack_header", "pack_header", "read_header", "read_param", "parse_param",
    "write_param",
    "crc_checksum", "compress_columns", "decompress_columns", "numpy_byte_order",
]

# Base kinds, in HTK's numbering.
WAVEFORM, LPC, LPREFC, LPCEPSTRA, LPDELCEP, IREFC = 0, 1, 2, 3, 4, 5
MFCC, FBANK, MELSPEC, USER, DISCRETE, PLP, ANON = 6, 7, 8, 9, 10, 11, 12
BASE_NAMES = ("WAVEFORM", "LPC", "LPREFC", "LPCEPSTRA", "LPDELCEP", "IREFC",
              "MFCC", "FBANK", "MELSPEC", "USER", "DISCRETE", "PLP", "ANON")
BASEMASK = 0o77

# Qualifier bits (octal, as in HTK).
HASENERGY = 0o100     # _E log energy
HASNULLE = 0o200      # _N absolute energy suppressed
HASDELTA = 0o400      # _D first differentials
HASACCS = 0o1000      # _A second differentials
HASCOMPX = 0o2000     # _C compressed
HASZEROM = 0o4000     # _Z zero mean
HASCRCC = 0o10000     # _K CRC checksum
HASZEROC = 0o20000    # _0 cepstral C0
HASVQ = 0o40000       # _V VQ data
HASTHIRD = 0o100000   # _T third differentials

#: (letter, bit) in the order HTK spells a kind (``USER_D_A_C_K``).
QUALIFIERS = (("E", HASENERGY), ("D", HASDELTA), ("N", HASNULLE),
              ("A", HASACCS), ("T", HASTHIRD), ("C", HASCOMPX),
              ("K", HASCRCC), ("Z", HASZEROM), ("0", HASZEROC), ("V", HASVQ))
_QUALIFIER_BITS = dict(QUALIFIERS)

HEADER_SIZE = 12
CRC_MODULUS = 36897
#: HTK 3.4.1 refuses headers outside these limits ("not an HTK file").
MAX_SAMP_SIZE = 5000
MAX_SAMP_PERIOD = 1_000_000
#: gaitkit's own limit on sampPeriod, 100 ns: 10 s a frame.  HTK's 0.1 s
#: (10 frames/s) is a speech limit; motion is captured or resampled below
#: it (a 5 fps take is 2000000), so gaitkit writes and reads such files
#: (with a warning on writing: HTK's own tools refuse them).  The bound
#: still catches a byte-swapped header (333333 swapped is 353764608).
GAITKIT_MAX_SAMP_PERIOD = 100_000_000
_INT16_KINDS = (WAVEFORM, IREFC, DISCRETE)


# ---------------------------------------------------------------- kinds

def parse_kind(text: str) -> int:
    """Parse an HTK parameter kind name into its integer code.

    Qualifiers are read from the end as HTK's ``Str2ParmKind`` does, in
    any order; ``LPDELCEP`` is HTK's old name for ``LPCEPSTRA_D``.

    Parameters
    ----------
    text : str
        e.g. ``"USER_D_A"`` (case-sensitive, as in HTK).

    Returns
    -------
    int
        e.g. ``parse_kind("USER_D_A") == 0o1411 == 777``.

    Raises
    ------
    ValueError
        Unknown base kind or qualifier.
    """
    if not isinstance(text, str):
        raise TypeError(f"parameter kind must be a string, got {type(text).__name__}")
    base = text
    bits = 0
    while len(base) > 2 and base[-2] == "_":
        letter = base[-1]
        if letter not in _QUALIFIER_BITS:
            raise ValueError(f"unknown parameter kind qualifier _{letter} in {text!r} "
                             f"(HTK's are {' '.join('_' + q for q, _ in QUALIFIERS)})")
        bits |= _QUALIFIER_BITS[letter]
        base = base[:-2]
    if base not in BASE_NAMES:
        raise ValueError(f"unknown parameter kind {text!r}: base kind {base!r} is not one of "
                         f"{', '.join(BASE_NAMES)}")
    code = BASE_NAMES.index(base)
    if code == LPDELCEP:
        code = LPCEPSTRA | HASDELTA
    return code | bits


def base_kind(kind: int) -> int:
    """The base kind of `kind` (its low 6 bits)."""
    return int(kind) & BASEMASK


def kind_name(kind: int) -> str:
    """HTK's spelling of a parameter kind code (``777 -> "USER_D_A"``).

    Raises
    ------
    ValueError
        The base kind code is not one HTK defines.
    """
    kind = int(kind)
    if not 0 <= kind <= 0xFFFF:
        raise ValueError(f"parameter kind {kind} does not fit HTK's 16-bit field")
    base = kind & BASEMASK
    if base >= len(BASE_NAMES):
        raise ValueError(f"parameter kind {kind} (0o{kind:o}) has base kind {base}; "
                         f"HTK's base kinds are 0..{len(BASE_NAMES) - 1}")
    return BASE_NAMES[base] + "".join("_" + q for q, bit in QUALIFIERS if kind & bit)


def check_kind(kind: int) -> str | None:
    """Return what is wrong with the qualifiers of `kind`, or None.

    HTK refuses to make ``_A`` without ``_D``, ``_T`` without ``_A``,
    ``_N`` without ``_E``/``_0`` and ``_D``, and compressed or
    differentiated integer kinds (WAVEFORM, IREFC, DISCRETE).
    """
    kind = int(kind)
    base = kind & BASEMASK
    if base >= len(BASE_NAMES):
        return f"base kind {base} is not one of HTK's 0..{len(BASE_NAMES) - 1}"
    name = BASE_NAMES[base]
    if kind & HASACCS and not kind & HASDELTA:
        return "qualifier _A needs _D"
    if kind & HASTHIRD and not kind & HASACCS:
        return "qualifier _T needs _A"
    if kind & HASNULLE and not (kind & (HASENERGY | HASZEROC) and kind & HASDELTA):
        return "qualifier _N needs _E or _0, and _D"
    if base in _INT16_KINDS and kind & (HASCOMPX | HASDELTA | HASENERGY | HASZEROC):
        return f"{name} data cannot carry _C, _D, _E or _0"
    return None


def _static_multiplier(kind: int) -> int:
    """How many equal blocks (statics, deltas, accs, thirds) a vector has."""
    n = 1
    if kind & HASDELTA:
        n += 1
        if kind & HASACCS:
            n += 1
            if kind & HASTHIRD:
                n += 1
    return n


# ---------------------------------------------------------------- header

def numpy_byte_order(byte_order: str) -> str:
    """``"big"``/``"little"``/``"native"`` -> numpy's ``">"``/``"<"``."""
    if byte_order == "native":
        byte_order = sys.byteorder
    if byte_order == "big":
        return ">"
    if byte_order == "little":
        return "<"
    raise ValueError(f"byte_order must be 'big', 'little' or 'native', got {byte_order!r}")


@dataclass(frozen=True)
class ParamHeader:
    """The 12-byte header of an HTK parameter file, as stored.

    Attributes
    ----------
    n_samples : int
        Samples in the file (for ``_C``: frames + 4, counting A and B).
    samp_period : int, 100 ns
    samp_size : int, bytes per sample
    parm_kind : int
        Base kind | qualifier bits (unsigned 16-bit).
    """
    n_samples: int
    samp_period: int
    samp_size: int
    parm_kind: int

    @property
    def kind_name(self) -> str:
        return kind_name(self.parm_kind)

    @property
    def compressed(self) -> bool:
        return bool(self.parm_kind & HASCOMPX)

    @property
    def has_crc(self) -> bool:
        return bool(self.parm_kind & HASCRCC)

    @property
    def n_frames(self) -> int:
        """Frames of data (``n_samples`` without the 4 A/B rows of ``_C``)."""
        return self.n_samples - 4 if self.compressed else self.n_samples

    @property
    def dim(self) -> int:
        """Components per frame."""
        if self.compressed or (self.parm_kind & BASEMASK) in _INT16_KINDS:
            return self.samp_size // 2
        return self.samp_size // 4

    @property
    def data_bytes(self) -> int:
        return self.n_samples * self.samp_size

    @property
    def file_size(self) -> int:
        """Bytes the whole file must have."""
        return HEADER_SIZE + self.data_bytes + (2 if self.has_crc else 0)


_HEADER_DTYPE = {
    ">": np.dtype([("n", ">i4"), ("p", ">i4"), ("s", ">i2"), ("k", ">u2")]),
    "<": np.dtype([("n", "<i4"), ("p", "<i4"), ("s", "<i2"), ("k", "<u2")]),
}


def unpack_header(raw: bytes, *, byte_order: str = "big", path=None) -> ParamHeader:
    """Decode and check the 12 header bytes.

    Raises
    ------
    HTKFormatError
        Fewer than 12 bytes; a field HTK refuses (nSamples <= 0, sampSize
        outside 1..5000) or gaitkit does (sampPeriod outside
        1..:data:`GAITKIT_MAX_SAMP_PERIOD`; HTK stops at 1000000); an
        unknown base kind; qualifiers that contradict each other; a
        sampSize that does not fit the kind.
    """
    if len(raw) < HEADER_SIZE:
        raise HTKFormatError(f"truncated header: {len(raw)} of {HEADER_SIZE} bytes",
                             path, offset=len(raw))
    rec = np.frombuffer(raw[:HEADER_SIZE], dtype=_HEADER_DTYPE[numpy_byte_order(byte_order)])[0]
    header = ParamHeader(int(rec["n"]), int(rec["p"]), int(rec["s"]), int(rec["k"]))
    _check_header(header, path)
    return header


def _check_header(h: ParamHeader, path) -> None:
    if h.n_samples <= 0:
        raise HTKFormatError(f"nSamples is {h.n_samples}; HTK needs at least 1 "
                             "(wrong byte order or not an HTK file?)", path, offset=0)
    if h.samp_period <= 0 or h.samp_period > GAITKIT_MAX_SAMP_PERIOD:
        raise HTKFormatError(f"sampPeriod is {h.samp_period} x 100 ns; gaitkit accepts 1.."
                             f"{GAITKIT_MAX_SAMP_PERIOD} (HTK 1..{MAX_SAMP_PERIOD}) "
                             "(wrong byte order or not an HTK file?)",
                             path, offset=4)
    if h.samp_size <= 0 or h.samp_size > MAX_SAMP_SIZE:
        raise HTKFormatError(f"sampSize is {h.samp_size} bytes; HTK accepts 1.."
                             f"{MAX_SAMP_SIZE} (wrong byte order or not an HTK file?)",
                             path, offset=8)
    problem = check_kind(h.parm_kind)
    if problem is not None:
        raise HTKFormatError(f"bad parmKind {h.parm_kind} (0o{h.parm_kind:o}): {problem}",
                             path, offset=10)
    kind = h.parm_kind
    base = kind & BASEMASK
    name = kind_name(kind)
    if base == WAVEFORM and h.samp_size != 2:
        raise HTKFormatError(f"sampSize is {h.samp_size} bytes; WAVEFORM samples are 2 bytes",
                             path, offset=8)
    unit = 2 if (kind & HASCOMPX or base in _INT16_KINDS) else 4
    if h.samp_size % unit:
        raise HTKFormatError(f"sampSize {h.samp_size} is not a multiple of {unit} bytes, "
                             f"as {name} needs", path, offset=8)
    if kind & HASCOMPX and h.n_samples < 5:
        raise HTKFormatError(f"nSamples is {h.n_samples}; a compressed file needs 4 rows "
                             "of A/B plus at least one frame", path, offset=0)
    dim = h.samp_size // unit
    total = dim + (1 if kind & HASNULLE else 0)
    blocks = _static_multiplier(kind)
    if total % blocks:
        raise HTKFormatError(f"sampSize {h.samp_size} gives {dim} components, which "
                             f"{name} cannot split into {blocks} equal blocks",
                             path, offset=8)


def pack_header(header: ParamHeader, *, byte_order: str = "big") -> bytes:
    """Encode a header as its 12 bytes."""
    rec = np.zeros((), dtype=_HEADER_DTYPE[numpy_byte_order(byte_order)])
    rec["n"], rec["p"], rec["s"], rec["k"] = (header.n_samples, header.samp_period,
                                              header.samp_size, header.parm_kind)
    return rec.tobytes()


def read_header(path, *, byte_order: str = "big") -> ParamHeader:
    """Read and check only the header of a parameter file."""
    with open(path, "rb") as f:
        return unpack_header(f.read(HEADER_SIZE), byte_order=byte_order, path=path)


# ---------------------------------------------------------------- _K and _C

_CRC_BLOCK = 1 << 16


@functools.lru_cache(maxsize=1)
def _crc_weights() -> np.ndarray:
    """``65536^(B-1-i) mod 36897`` for i = 0..B-1 (B = 65536), as float64 (read-only)."""
    r = 65536 % CRC_MODULUS
    acc = np.array([1], dtype=np.int64)          # r^(len-1) .. r^0
    while acc.size < _CRC_BLOCK:
        acc = np.concatenate([acc * pow(r, acc.size, CRC_MODULUS) % CRC_MODULUS, acc])
    weights = acc.astype(np.float64)
    weights.flags.writeable = False
    return weights


def crc_checksum(words, initial: int = 0) -> int:
    """HTK's ``_K`` checksum of a sequence of unsigned 16-bit words.

    ``crc = 0; for w in words: crc = (crc * 65536 + w) % 36897``,
    i.e. the words read as one base-65536 number, modulo 36897.  Computed
    in blocks: each block's value is an exact float64 dot product with
    the powers of 65536 (every partial sum stays below 2**53).

    Parameters
    ----------
    words : ndarray of uint16, shape (n,)
    initial : int
        The checksum of the words before these (to checksum a file in
        parts).

    Returns
    -------
    int in [0, 36897)
    """
    words = np.asarray(words)
    n = words.size
    if n == 0:
        return int(initial) % CRC_MODULUS
    block = _CRC_BLOCK
    weights = _crc_weights()
    r = 65536 % CRC_MODULUS
    block_weight = pow(r, block, CRC_MODULUS)
    head = n % block
    # the earlier words' value is shifted by r^head here and by R per full block below
    crc = int(initial) * pow(r, head, CRC_MODULUS) % CRC_MODULUS
    if head:
        # leading words: a partial block, weighted by the tail of the weights
        s = int(np.dot(words[:head].astype(np.float64), weights[block - head:]))
        crc = (crc + s) % CRC_MODULUS
    rest = words[head:]
    chunk_blocks = 64
    for start in range(0, rest.size, block * chunk_blocks):
        part = rest[start:start + block * chunk_blocks].astype(np.float64)
        sums = part.reshape(-1, block) @ weights
        for s in sums.astype(np.int64) % CRC_MODULUS:
            crc = (crc * block_weight + int(s)) % CRC_MODULUS
    return crc


def compress_columns(data):
    """HTK's ``_C`` compression of float32 frames.

    Per column: ``A = 2*32767/(max-min)``, ``B = (max+min)*32767/(max-min)``
    (``max-min`` and ``max+min`` in float32, the rest in double, stored as
    float32; a constant column gets ``A = 1, B = value``), and
    ``short = trunc(x*A - B +/- 0.5)`` with ``x*A - B`` in float32 and the
    sign of the 0.5 that of ``x*A - B``.

    Parameters
    ----------
    data : ndarray, shape (T, n), float32

    Returns
    -------
    A, B : ndarray, shape (n,), float32
    shorts : ndarray, shape (T, n), int16
    """
    x = np.asarray(data, dtype=np.float32)
    xmax = x.max(axis=0)
    xmin = x.min(axis=0)
    rng = (xmax - xmin).astype(np.float32)
    mid = (xmax + xmin).astype(np.float32)
    const = rng == 0
    safe = np.where(const, np.float32(1), rng).astype(np.float64)
    A = np.where(const, np.float32(1), (2 * 32767.0 / safe).astype(np.float32)).astype(np.float32)
    B = np.where(const, xmax, (mid.astype(np.float64) * 32767.0 / safe).astype(np.float32))
    B = B.astype(np.float32)
    # x*A - B in float32; +-0.5 and truncation are exact in float32 here
    # (|t| <= 32767.x has ulp <= 2**-9), so no float64 temporaries are needed.
    t = x * A
    t -= B
    t += np.copysign(np.float32(0.5), t)
    np.clip(t, -32768, 32767, out=t)
    shorts = t.astype(np.int16)     # truncation towards zero
    return A, B, shorts


def decompress_columns(A, B, shorts):
    """Decode ``_C`` values: ``(short + B) / A`` in float32, shape (T, n)."""
    A = np.asarray(A, dtype=np.float32)
    B = np.asarray(B, dtype=np.float32)
    with np.errstate(over="ignore", invalid="ignore"):   # damaged A/B give inf, as in HTK
        return ((np.asarray(shorts).astype(np.float32) + B) / A).astype(np.float32)


# ---------------------------------------------------------------- files

@dataclass(frozen=True, eq=False)
class ParamFile:
    """A parameter file as read.

    Attributes
    ----------
    header : ParamHeader
        As stored (``n_samples`` counts the A/B rows of ``_C``).
    data : ndarray, shape (T, n)
        float32, decompressed; int16 for WAVEFORM and DISCRETE.
    compression : tuple of ndarray or None
        ``(A, B)`` float32 of a ``_C`` file.
    crc : int or None
        The stored (and verified) checksum of a ``_K`` file.
    """
    header: ParamHeader
    data: np.ndarray
    compression: tuple | None = None
    crc: int | None = None

    @property
    def samp_period(self) -> int:
        return self.header.samp_period

    @property
    def parm_kind(self) -> int:
        return self.header.parm_kind

    @property
    def kind_name(self) -> str:
        return kind_name(self.header.parm_kind)

    @property
    def n_frames(self) -> int:
        return self.data.shape[0]

    @property
    def dim(self) -> int:
        return self.data.shape[1]


def read_param(path, *, byte_order: str = "big", verify_crc: bool = True) -> ParamFile:
    """Read an HTK parameter file.

    The data are read with one ``np.fromfile`` call.

    Parameters
    ----------
    path : str or os.PathLike
    byte_order : {"big", "little", "native"}
        HTK's default is big-endian; ``"native"`` is what
        ``NATURALREADORDER = T`` means.
    verify_crc : bool
        Check the ``_K`` checksum.

    Returns
    -------
    ParamFile

    Raises
    ------
    HTKFormatError
        Bad header (see :func:`unpack_header`), a file shorter or longer
        than the header says, or a wrong checksum.
    """
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        header = unpack_header(f.read(HEADER_SIZE), byte_order=byte_order, path=path)
        _check_size(header, size, path)
        body = np.fromfile(f, dtype=np.uint8, count=header.file_size - HEADER_SIZE)
    _check_size(header, HEADER_SIZE + body.size, path)    # the file changed under us
    return _decode(header, body, byte_order, path, verify_crc)


def parse_param(raw, *, byte_order: str = "big", verify_crc: bool = True,
                path=None) -> ParamFile:
    """Decode a parameter file held in memory (bytes); as :func:`read_param`.

    `path` only names the source in error messages.
    """
    buf = np.frombuffer(raw, dtype=np.uint8)
    header = unpack_header(bytes(buf[:HEADER_SIZE]), byte_order=byte_order, path=path)
    _check_size(header, buf.size, path)
    return _decode(header, buf[HEADER_SIZE:], byte_order, path, verify_crc)


def _check_size(header: ParamHeader, size: int, path) -> None:
    expected = header.file_size
    if size < expected:
        _raise_truncated(header, size, path)
    if size > expected:
        raise HTKFormatError(
            f"file has {size} bytes but the header ({header.n_samples} samples of "
            f"{header.samp_size} bytes{' + 2-byte CRC' if header.has_crc else ''}) "
            f"accounts for {expected}: {size - expected} extra bytes from byte {expected}",
            path, offset=expected)


def _decode(header: ParamHeader, body, byte_order: str, path, verify_crc: bool) -> ParamFile:
    """Turn the bytes after the header into a ParamFile."""
    order = numpy_byte_order(byte_order)
    crc = None
    payload = body[:header.data_bytes]
    if header.has_crc:
        crc = int(body[header.data_bytes:header.data_bytes + 2].view(order + "u2")[0])
        if verify_crc:
            found = crc_checksum(payload.view(order + "u2"))
            if found != crc:
                raise HTKFormatError(f"bad CRC: stored {crc}, data give {found}",
                                     path, offset=HEADER_SIZE + header.data_bytes)
    base = header.parm_kind & BASEMASK
    dim = header.dim
    compression = None
    if header.compressed:
        ab = payload[:8 * dim].view(order + "f4").astype(np.float32)
        A, B = ab[:dim], ab[dim:]
        bad = np.flatnonzero(~np.isfinite(A) | (A == 0))
        if bad.size:
            raise HTKFormatError(f"compression scale A[{bad[0]}] is {A[bad[0]]}; "
                                 "it must be finite and non-zero",
                                 path, offset=HEADER_SIZE + 4 * int(bad[0]))
        shorts = payload[8 * dim:].view(order + "i2").reshape(header.n_frames, dim)
        data = decompress_columns(A, B, shorts)
        compression = (A, B)
    elif base in (WAVEFORM, DISCRETE):
        data = payload.view(order + "i2").reshape(header.n_frames, dim).astype(np.int16)
    elif base == IREFC:
        data = (payload.view(order + "i2").reshape(header.n_frames, dim).astype(np.float32)
                / np.float32(32767))
    else:
        data = payload.view(order + "f4").reshape(header.n_frames, dim).astype(np.float32)
    if data.dtype.kind == "f":
        _check_finite(data, header, path)
    return ParamFile(header, data, compression, crc)


def _check_finite(data, header: ParamHeader, path) -> None:
    """Refuse NaN and infinite values, naming the first frame that has one.

    HTK reads them silently and trains NaN models from them (or a full
    covariance that no longer inverts); every reader of gaitkit (the
    training tools, decoding, evaluation) comes through here, so they
    stop at the file and frame instead.
    """
    bad = ~np.isfinite(data)
    if not bad.any():
        return
    frame, comp = (int(v) for v in np.argwhere(bad)[0])
    if header.compressed:
        # the value comes from the column's A/B and the frame's short
        offset = HEADER_SIZE + header.samp_size * (4 + frame) + 2 * comp
    else:
        offset = HEADER_SIZE + header.samp_size * frame + (header.samp_size // data.shape[1]) * comp
    raise HTKFormatError(f"component {comp} is {data[frame, comp]}; parameter files must "
                         f"hold finite numbers ({int(bad.any(axis=1).sum())} frame(s) do not)",
                         path, offset=offset, frame=frame)


def _raise_truncated(header: ParamHeader, size: int, path):
    data_end = HEADER_SIZE + header.data_bytes
    if size >= data_end:    # only the CRC is (partly) missing
        raise HTKFormatError(f"truncated file: {size} bytes, the 2-byte CRC at byte "
                             f"{data_end} is missing (expected {header.file_size} bytes)",
                             path, offset=size)
    sample = (size - HEADER_SIZE) // header.samp_size
    frame = sample - 4 if header.compressed else sample
    where = (f"inside the A/B rows (sample {sample})" if frame < 0 else f"in frame {frame}")
    raise HTKFormatError(
        f"truncated file: {size} bytes, ends {where}; the header says {header.n_samples} "
        f"samples of {header.samp_size} bytes{' + 2-byte CRC' if header.has_crc else ''} "
        f"= {header.file_size} bytes", path, offset=size,
        frame=frame if frame >= 0 else None)


def write_param(path, data, samp_period: int, parm_kind, *, compress: bool = False,
                crc: bool = False, byte_order: str = "big") -> ParamHeader:
    """Write an HTK parameter file (atomically).

    Parameters
    ----------
    path : str or os.PathLike
    data : array_like, shape (T, n)
        Frames; stored as float32 (int16 for WAVEFORM, DISCRETE; IREFC
        values are scaled by 32767).
    samp_period : int, 100 ns
    parm_kind : int or str
        e.g. ``"USER_D_A"``; ``_C``/``_K`` in it mean the same as
        `compress`/`crc`.
    compress : bool
        Write ``_C`` (HTK's ``SAVECOMPRESSED``).
    crc : bool
        Append the ``_K`` checksum (HTK's ``SAVEWITHCRC``).
    byte_order : {"big", "little", "native"}

    Returns
    -------
    ParamHeader
        The header written.

    Raises
    ------
    UsageError
        A sample period outside 1..:data:`GAITKIT_MAX_SAMP_PERIOD`.
    ValueError
        Data or kind that HTK could not read back.

    Warns
    -----
    GaitkitWarning
        A sample period above HTK's :data:`MAX_SAMP_PERIOD` (below 10
        frames/s): gaitkit reads the file, HTK's tools do not.
    """
    order = numpy_byte_order(byte_order)
    kind = parse_kind(parm_kind) if isinstance(parm_kind, str) else int(parm_kind)
    if compress:
        kind |= HASCOMPX
    if crc:
        kind |= HASCRCC
    problem = check_kind(kind)
    if problem is not None:
        raise ValueError(f"cannot write parameter kind {kind}: {problem}")
    base = kind & BASEMASK
    samp_period = int(samp_period)
    if not 0 < samp_period <= GAITKIT_MAX_SAMP_PERIOD:
        raise UsageError(f"{os.fspath(path)}: sample period {samp_period} x 100 ns is outside "
                         f"1..{GAITKIT_MAX_SAMP_PERIOD} (10 s a frame)")
    arr = np.asarray(data)
    if arr.ndim == 1 and base == WAVEFORM:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"data must have shape (frames, dims), got {arr.shape}")
    n_frames, dim = arr.shape
    if n_frames < 1 or dim < 1:
        raise ValueError(f"data of shape {arr.shape}: HTK needs at least one frame and one dim")
    if base == WAVEFORM and dim != 1:
        raise ValueError(f"WAVEFORM data must have one column, got {dim}")
    total = dim + (1 if kind & HASNULLE else 0)
    if total % _static_multiplier(kind):
        raise ValueError(f"{dim} columns cannot be split into the "
                         f"{_static_multiplier(kind)} blocks of {kind_name(kind)}")
    with np.errstate(over="ignore"):        # beyond float32's range is inf, refused
        bad = ~np.isfinite(np.asarray(arr, dtype=np.float32))
    if bad.any():
        # a file gaitkit's reader would refuse (and _C or int16 could not hold)
        frame, comp = (int(v) for v in np.argwhere(bad)[0])
        raise UsageError(f"{os.fspath(path)}: cannot write NaN or infinite values "
                         f"(frame {frame}, component {comp} is {arr[frame, comp]})")
    if kind & HASCOMPX:
        values = arr.astype(np.float32)
        A, B, shorts = compress_columns(values)
        payload = [np.concatenate([A, B]).astype(order + "f4"), shorts.astype(order + "i2")]
        samp_size, n_samples = 2 * dim, n_frames + 4
    elif base in (WAVEFORM, DISCRETE):
        payload = [_to_int16(arr).astype(order + "i2")]
        samp_size, n_samples = 2 * dim, n_frames
    elif base == IREFC:
        scaled = np.asarray(arr, dtype=np.float64) * 32767.0
        payload = [_to_int16(np.round(scaled)).astype(order + "i2")]
        samp_size, n_samples = 2 * dim, n_frames
    else:
        payload = [np.ascontiguousarray(arr, dtype=order + "f4")]
        samp_size, n_samples = 4 * dim, n_frames
    if samp_size > MAX_SAMP_SIZE:
        raise ValueError(f"{dim} columns make {samp_size}-byte samples; HTK reads at most "
                         f"{MAX_SAMP_SIZE}")
    if samp_period > MAX_SAMP_PERIOD:
        warnings.warn(f"sample period above {MAX_SAMP_PERIOD} x 100 ns (below 10 frames/s): "
                      "gaitkit reads these parameter files, HTK 3.4.1's tools refuse them",
                      GaitkitWarning, stacklevel=2)
    header = ParamHeader(n_samples, samp_period, samp_size, kind)
    with atomic_write(path, "wb") as f:
        f.write(pack_header(header, byte_order=byte_order))
        value = 0
        for part in payload:
            raw = np.ascontiguousarray(part).reshape(-1).view(np.uint8)
            f.write(memoryview(raw))
            if kind & HASCRCC:
                value = crc_checksum(raw.view(order + "u2"), value)
        if kind & HASCRCC:
            f.write(np.array([value], dtype=order + "u2").tobytes())
    return header


def _to_int16(arr):
    values = np.asarray(arr)
    if values.size and (values.min() < -32768 or values.max() > 32767):
        raise ValueError("integer samples must lie in -32768..32767")
    return values.astype(np.int16)
