"""Dynamic features: HCopy's regression deltas and HTS windows.

Two ways of appending dynamic features, each reproducing its tool:

* HCopy (HTK's ``HParm``): regression coefficients over
  ``DELTAWINDOW``/``ACCWINDOW``/``THIRDWINDOW`` frames, computed in
  **float32** exactly as HTK does (accumulation in float32 in the order of
  the window offsets, division by the float32 ``2 sum theta^2``), with the
  first and last frame replicated at the edges.  Accelerations are the
  regression of the float32 deltas, third differentials that of the
  accelerations.  Computing in float64 and rounding once differs from
  HCopy's files by an ulp or more in many values.
* HTS (``.win`` files): arbitrary FIR windows, evaluated in float64 with
  the edge frames replicated, as the HTS demo scripts make ``.cmp`` files.

:func:`convert_kind` turns one kind of USER-style data into another the
way HCopy's ``SOURCEKIND -> TARGETKIND`` conversion does (removing or
adding ``_D _A _T``, ``_E``/``_0`` removal, ``_Z``, ``_N``).
"""
from __future__ import annotations

import re

import numpy as np

from gaitkit.errors import HTKFormatError
from gaitkit.htk import param as P

__all__ = ["regression_deltas", "append_deltas", "zero_mean", "read_window",
           "apply_windows", "convert_kind", "saved_kind", "MAX_REGRESSION_WINDOW"]

#: The widest regression half-width accepted, frames.  The regression
#: costs one pass over the frames per offset; HTK takes any width, gaitkit
#: stops here (8 s at 120 frames/s, far wider than any window in use)
#: so that a typing error fails at once instead of running for minutes.
MAX_REGRESSION_WINDOW = 1000


def regression_deltas(c, window: int, *, simple: bool = False) -> np.ndarray:
    """HCopy's regression coefficients of `c`, in float32.

    ``d_t = sum_{k=1..K} k (c_{t+k} - c_{t-k}) / (2 sum_{k=1..K} k^2)``
    with frame indices clamped to ``[0, T-1]``; the sum is accumulated in
    float32 for k = 1, 2, ..., K.  With `simple` (HTK's
    ``SIMPLEDIFFS = T``): ``d_t = (c_{t+K} - c_{t-K}) / (2K)``.

    Parameters
    ----------
    c : array_like, shape (T, n)
    window : int
        K, the half-width (HTK's DELTAWINDOW/ACCWINDOW/THIRDWINDOW), in
        1..:data:`MAX_REGRESSION_WINDOW`.
    simple : bool

    Returns
    -------
    ndarray, shape (T, n), float32
    """
    if int(window) != window or not 1 <= window <= MAX_REGRESSION_WINDOW:
        raise ValueError(f"regression window must be an integer in 1..{MAX_REGRESSION_WINDOW}, "
                         f"got {window!r}")
    window = int(window)
    x = np.asarray(c, dtype=np.float32)
    if x.ndim != 2:
        raise ValueError(f"c must have shape (frames, dims), got {x.shape}")
    T = x.shape[0]
    if T == 0:
        return x.copy()
    t = np.arange(T)
    if simple:
        fwd = x[np.minimum(t + window, T - 1)]
        back = x[np.maximum(t - window, 0)]
        return ((fwd - back) / np.float32(2 * window)).astype(np.float32)
    acc = np.zeros_like(x)
    for k in range(1, window + 1):
        diff = x[np.minimum(t + k, T - 1)] - x[np.maximum(t - k, 0)]
        acc = acc + np.float32(k) * diff
    denom = np.float32(2 * sum(k * k for k in range(1, window + 1)))
    return (acc / denom).astype(np.float32)


def append_deltas(c, parm_kind, delta_window: int = 2, acc_window: int = 2,
                  third_window: int = 2, simple: bool = False) -> np.ndarray:
    """Append the differentials that `parm_kind` asks for to statics `c`.

    Parameters
    ----------
    c : array_like, shape (T, n)
        Static coefficients.
    parm_kind : int or str
        The target kind; its ``_D``, ``_A``, ``_T`` bits decide the blocks.
    delta_window, acc_window, third_window : int
    simple : bool
        HTK's SIMPLEDIFFS.

    Returns
    -------
    ndarray, shape (T, n * blocks), float32
        ``[c, delta, acc, third]`` (as many blocks as the kind has).
    """
    kind = P.parse_kind(parm_kind) if isinstance(parm_kind, str) else int(parm_kind)
    blocks = [np.asarray(c, dtype=np.float32)]
    if kind & P.HASDELTA:
        blocks.append(regression_deltas(blocks[-1], delta_window, simple=simple))
        if kind & P.HASACCS:
            blocks.append(regression_deltas(blocks[-1], acc_window, simple=simple))
            if kind & P.HASTHIRD:
                blocks.append(regression_deltas(blocks[-1], third_window, simple=simple))
    elif kind & (P.HASACCS | P.HASTHIRD):
        raise ValueError(f"{P.kind_name(kind)}: _A and _T need _D")
    return np.concatenate(blocks, axis=1)


def zero_mean(c) -> np.ndarray:
    """HCopy's ``_Z``: subtract each column's mean over the file.

    The mean is accumulated in double, rounded to float32, and subtracted
    in float32.

    Parameters
    ----------
    c : array_like, shape (T, n)

    Returns
    -------
    ndarray, shape (T, n), float32
    """
    x = np.asarray(c, dtype=np.float32)
    mean = (x.astype(np.float64).sum(axis=0) / max(x.shape[0], 1)).astype(np.float32)
    return (x - mean).astype(np.float32)


# ---------------------------------------------------------------- kinds

def _blocks(kind: int) -> int:
    n = 1
    if kind & P.HASDELTA:
        n += 1
        if kind & P.HASACCS:
            n += 1
            if kind & P.HASTHIRD:
                n += 1
    return n


def saved_kind(kind: int, *, compress: bool, crc: bool) -> int:
    """The kind HCopy writes: `kind` with ``_C``/``_K`` set as saved."""
    kind = int(kind) & ~(P.HASCOMPX | P.HASCRCC)
    return kind | (P.HASCOMPX if compress else 0) | (P.HASCRCC if crc else 0)


def convert_kind(data, source_kind, target_kind, *, delta_window: int = 2,
                 acc_window: int = 2, third_window: int = 2,
                 simple: bool = False):
    """Convert parameter data from one kind to another as HCopy does.

    Only the qualifiers change (the base kinds must be equal, as HCopy
    requires for USER data).  In HTK's order: differentials that the
    target does not keep are removed (accelerations, then deltas; thirds
    with them), then ``_E``/``_0`` columns the target drops; missing
    differentials are added (float32 regression, see
    :func:`regression_deltas`); ``_Z`` zero-means the statics (and C0)
    after the differentials are computed; ``_N`` drops the static energy.
    ``_C`` and ``_K`` are storage qualifiers and are ignored here (see
    :func:`saved_kind`).

    Parameters
    ----------
    data : array_like, shape (T, n)
    source_kind, target_kind : int or str

    Returns
    -------
    data : ndarray, shape (T, m), float32
    kind : int
        The target kind without ``_C``/``_K``.

    Raises
    ------
    ValueError
        A conversion HCopy cannot do.
    """
    src = P.parse_kind(source_kind) if isinstance(source_kind, str) else int(source_kind)
    tgt = P.parse_kind(target_kind) if isinstance(target_kind, str) else int(target_kind)
    storage = P.HASCOMPX | P.HASCRCC
    src &= ~storage
    tgt &= ~storage
    x = np.asarray(data, dtype=np.float32)
    if x.ndim != 2:
        raise ValueError(f"data must have shape (frames, dims), got {x.shape}")
    sname, tname = P.kind_name(src), P.kind_name(tgt)
    if src & P.BASEMASK != tgt & P.BASEMASK:
        raise ValueError(f"cannot convert {sname} to {tname}: gaitkit's HCopy keeps the "
                         "base kind (only qualifiers change)")
    for problem in (P.check_kind(src), P.check_kind(tgt)):
        if problem is not None:
            raise ValueError(f"cannot convert {sname} to {tname}: {problem}")
    if tgt & P.HASENERGY and not src & P.HASENERGY:
        raise ValueError(f"cannot convert {sname} to {tname}: no energy in the source")
    if tgt & P.HASZEROC and not src & P.HASZEROC:
        raise ValueError(f"cannot convert {sname} to {tname}: no C0 in the source")
    if src & P.HASNULLE:
        if (src & ~P.HASZEROM) != (tgt & ~P.HASZEROM):
            raise ValueError(f"cannot convert {sname} to {tname}: the static energy of "
                             "an _N source is gone")
        if tgt & P.HASZEROM and not src & P.HASZEROM:
            raise ValueError(f"cannot convert {sname} to {tname}: _Z of an _N source")
        return x.copy(), tgt
    n = x.shape[1]
    nb = _blocks(src)
    if n % nb:
        raise ValueError(f"{n} columns cannot be split into the {nb} blocks of {sname}")
    width = n // nb
    blocks = [x[:, i * width:(i + 1) * width] for i in range(nb)]
    cur = src
    statics_change = bool((src & P.HASENERGY and not tgt & P.HASENERGY)
                          or (src & P.HASZEROC and not tgt & P.HASZEROC))
    # remove differentials the target does not keep (or whose statics change)
    if cur & P.HASTHIRD and (statics_change or not tgt & P.HASTHIRD):
        blocks = blocks[:3]
        cur &= ~P.HASTHIRD
    if cur & P.HASACCS and (statics_change or not tgt & P.HASACCS):
        blocks = blocks[:2]
        cur &= ~(P.HASACCS | P.HASTHIRD)
    if cur & P.HASDELTA and (statics_change or not tgt & P.HASDELTA):
        blocks = blocks[:1]
        cur &= ~(P.HASDELTA | P.HASACCS | P.HASTHIRD)
    # static layout: coefficients [C0] [E]
    statics = blocks[0]
    has0, hasE = bool(cur & P.HASZEROC), bool(cur & P.HASENERGY)
    e_col = statics.shape[1] - 1 if hasE else None
    c0_col = statics.shape[1] - 1 - (1 if hasE else 0) if has0 else None
    drop = []
    if hasE and not tgt & P.HASENERGY:
        drop.append(e_col)
        cur &= ~P.HASENERGY
    if has0 and not tgt & P.HASZEROC:
        drop.append(c0_col)
        cur &= ~P.HASZEROC
    if drop:
        statics = np.delete(statics, drop, axis=1)
        blocks = [statics]
    if cur & P.HASZEROM and not tgt & P.HASZEROM:
        raise ValueError(f"cannot convert {sname} to {tname}: the mean removed by _Z "
                         "cannot be restored")
    # add missing differentials
    windows = (delta_window, acc_window, third_window)
    bits = (P.HASDELTA, P.HASACCS, P.HASTHIRD)
    for level, (bit, win) in enumerate(zip(bits, windows)):
        if tgt & bit and not cur & bit:
            if len(blocks) != level + 1:    # pragma: no cover - guarded by check_kind
                raise ValueError(f"cannot convert {sname} to {tname}")
            blocks.append(regression_deltas(blocks[-1], win, simple=simple))
            cur |= bit
    out = np.concatenate(blocks, axis=1).astype(np.float32)
    if tgt & P.HASZEROM and not cur & P.HASZEROM:
        width = blocks[0].shape[1]
        nz = width - (1 if cur & P.HASENERGY else 0)   # statics and C0, not energy
        out[:, :nz] = zero_mean(out[:, :nz])
        cur |= P.HASZEROM
    if tgt & P.HASNULLE:
        out = np.delete(out, blocks[0].shape[1] - 1, axis=1)
        cur |= P.HASNULLE
    return out, cur


# ---------------------------------------------------------------- HTS windows

_NUMBER = re.compile(r"\S+")


def read_window(path) -> np.ndarray:
    """Read an HTS window file (``3 -0.5 0.0 0.5``).

    The first number is the count of coefficients, the coefficients
    follow (any whitespace, any number of lines).  The window is centred,
    so the count must be odd.

    Returns
    -------
    ndarray, shape (L,), float64

    Raises
    ------
    HTKFormatError
        Empty file, a count that is not a positive odd integer, a
        coefficient that is not a number, too few or too many numbers.
    """
    with open(path, encoding="utf-8", errors="replace") as f:
        text = f.read()
    tokens = []
    for line_no, line in enumerate(text.splitlines(), start=1):
        for m in _NUMBER.finditer(line):
            tokens.append((m.group(), line_no, m.start() + 1))
    if not tokens:
        raise HTKFormatError("empty window file: expected a coefficient count", path, line=1)
    count_text, line, col = tokens[0]
    try:
        count = int(count_text)
    except ValueError:
        raise HTKFormatError(f"window coefficient count {count_text!r} is not an integer",
                             path, line=line, column=col) from None
    if count < 1 or count % 2 == 0:
        raise HTKFormatError(f"window has {count} coefficients; a centred window needs an "
                             "odd count >= 1", path, line=line, column=col)
    values = []
    for tok, line, col in tokens[1:]:
        try:
            v = float(tok)
        except ValueError:
            raise HTKFormatError(f"window coefficient {tok!r} is not a number",
                                 path, line=line, column=col) from None
        if not np.isfinite(v):
            raise HTKFormatError(f"window coefficient {tok!r} is not finite",
                                 path, line=line, column=col)
        values.append(v)
    if len(values) != count:
        tok, line, col = tokens[-1]
        raise HTKFormatError(f"window declares {count} coefficients but has {len(values)}",
                             path, line=line, column=col)
    return np.array(values, dtype=np.float64)


def apply_windows(c, windows) -> np.ndarray:
    """Apply HTS windows to statics, edges replicated, in float64.

    ``o_t^(w) = sum_j w[j] c_{clamp(t + j - L//2)}``, summed over j in
    order.  (HMGenS instead drops window rows that leave the utterance;
    this is how the training ``.cmp`` files are made.)

    Parameters
    ----------
    c : array_like, shape (T, n)
    windows : sequence of array_like
        Each of odd length L.

    Returns
    -------
    ndarray, shape (T, n * len(windows)), float64
        Window-major: ``[c*w0, c*w1, ...]``, n columns each.
    """
    x = np.asarray(c, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"c must have shape (frames, dims), got {x.shape}")
    T = x.shape[0]
    t = np.arange(T)
    out = []
    for w in windows:
        w = np.asarray(w, dtype=np.float64)
        if w.ndim != 1 or w.size % 2 == 0:
            raise ValueError(f"a window must be 1-D of odd length, got shape {w.shape}")
        half = w.size // 2
        acc = np.zeros_like(x)
        for j, coef in enumerate(w):
            acc = acc + coef * x[np.clip(t + j - half, 0, max(T - 1, 0))]
        out.append(acc)
    return np.concatenate(out, axis=1) if out else np.zeros((T, 0))
