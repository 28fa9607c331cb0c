"""Dynamic-feature windows for MLPG, as HTS defines them.

A window is a short FIR filter applied to the static trajectory: window
``w`` at frame ``t`` gives ``o_w[t] = sum_j coef_w[j] c[t + j]`` for
``j = left .. right``.  HTS reads each window from a ``.win`` file (the
number of coefficients, then the coefficients); a file of ``n`` numbers is
centred on its element ``n // 2``, so ``left = -(n // 2)`` and
``right = n // 2`` (``n // 2 - 1`` when ``n`` is even), as HTS's HGen does.

The usual set is static ``[1]``, delta ``[-0.5, 0, 0.5]`` and acceleration
``[1, -2, 1]`` (:func:`hts_windows`).  Features made by HCopy
(``DELTAWINDOW`` / ``ACCWINDOW`` regression formulas) correspond to other
windows: :func:`regression_windows` gives them (the accelerations are the
regression of the regression, a wider window).  HCopy replicates edge
frames where MLPG drops the window rows that leave the utterance, so the
first and last few frames of the two differ; inside they agree.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from gaitkit.errors import GaitkitError, HTKFormatError
from gaitkit.htk.deltas import read_window as _htk_read_window
from gaitkit.htk.deltas import regression_window_coefficients

__all__ = ["Window", "read_window", "hts_windows", "regression_windows",
           "as_windows", "max_reach", "window_matrix", "edge_mask"]


@dataclass(frozen=True, eq=False)
class Window:
    """One window: coefficients for frame offsets ``left .. right``.

    Attributes
    ----------
    coefficients : ndarray, shape (right - left + 1,)
        ``coefficients[j - left]`` multiplies ``c[t + j]``.
    left : int, <= 0
    right : int, >= 0
    """
    coefficients: np.ndarray
    left: int
    right: int

    def __post_init__(self):
        coef = np.asarray(self.coefficients, dtype=np.float64)
        object.__setattr__(self, "coefficients", coef)
        if coef.ndim != 1 or coef.size != self.right - self.left + 1:
            raise GaitkitError(f"window has {coef.size} coefficients for offsets "
                               f"{self.left}..{self.right}")
        if self.left > 0 or self.right < 0:
            raise GaitkitError(f"window offsets {self.left}..{self.right} must include 0")

    @classmethod
    def from_coefficients(cls, coefficients) -> "Window":
        """Centre `coefficients` as HTS does (element ``n // 2`` is offset 0)."""
        coef = np.asarray(coefficients, dtype=np.float64).ravel()
        n = coef.size
        if n < 1:
            raise GaitkitError("a window needs at least one coefficient")
        left = -(n // 2)
        right = n // 2 - (1 if n % 2 == 0 else 0)
        return cls(coef, left, right)

    @classmethod
    def from_offsets(cls, left: int, right: int, coefficients) -> "Window":
        """A window given as nnmnkwii does, ``(left, right, coefficients)``,
        with `left` and `right` the number of frames on each side (>= 0)."""
        return cls(np.asarray(coefficients, dtype=np.float64), -int(left), int(right))

    @property
    def width(self) -> int:
        return self.right - self.left + 1

    def coef(self, j: int) -> float:
        """The coefficient of offset `j` (0 outside the window)."""
        if j < self.left or j > self.right:
            return 0.0
        return float(self.coefficients[j - self.left])

    def __repr__(self):
        return f"Window({self.coefficients.tolist()}, left={self.left}, right={self.right})"


def read_window(path) -> Window:
    """Read an HTS ``.win`` file as a :class:`Window`.

    The file is read by :func:`gaitkit.htk.deltas.read_window` (the one
    reader of the format); a missing or unreadable file is an
    :class:`HTKFormatError` naming it.
    """
    try:
        coef = _htk_read_window(path)
    except OSError as exc:
        raise HTKFormatError(f"cannot read window file: {exc.strerror}", path) from None
    return Window.from_coefficients(coef)


def hts_windows() -> tuple:
    """The standard HTS windows: static ``[1]``, delta ``[-0.5, 0, 0.5]``,
    acceleration ``[1, -2, 1]`` (those of ``hts/win`` in the fixtures)."""
    return (Window.from_coefficients([1.0]),
            Window.from_coefficients([-0.5, 0.0, 0.5]),
            Window.from_coefficients([1.0, -2.0, 1.0]))


def regression_windows(delta_window: int = 2, acc_window: int = 2, order: int = 2) -> tuple:
    """Windows equal to HTK's regression deltas (``DELTAWINDOW``,
    ``ACCWINDOW``) inside the utterance.

    Parameters
    ----------
    delta_window, acc_window : int, frames
        HCopy's ``DELTAWINDOW`` and ``ACCWINDOW`` (both default 2).
    order : {0, 1, 2}
        How many dynamic windows after the static one.

    Returns
    -------
    tuple of Window
        Static, delta (``2 * delta_window + 1`` taps) and acceleration
        (the delta window convolved with the ``acc_window`` regression);
        the coefficients are :func:`gaitkit.htk.deltas.regression_window_coefficients`.
    """
    if delta_window < 1 or acc_window < 1:
        raise GaitkitError("regression windows need DELTAWINDOW, ACCWINDOW >= 1")
    return tuple(Window.from_coefficients(c) for c in
                 regression_window_coefficients(int(delta_window), int(acc_window), order))


def as_windows(windows) -> tuple:
    """Normalise window specifications to a tuple of :class:`Window`.

    Each entry may be a :class:`Window`, a path to an HTS ``.win`` file, a
    ``(left, right, coefficients)`` triple (frames on each side, as
    nnmnkwii / pysptk take them) or a plain coefficient sequence (centred
    as HTS does).
    """
    if windows is None:
        return hts_windows()
    out = []
    for w in windows:
        if isinstance(w, Window):
            out.append(w)
        elif isinstance(w, (str, os.PathLike)):
            out.append(read_window(w))
        elif (isinstance(w, tuple) and len(w) == 3 and np.ndim(w[0]) == 0
              and np.ndim(w[1]) == 0 and np.ndim(w[2]) == 1):
            out.append(Window.from_offsets(w[0], w[1], w[2]))
        else:
            out.append(Window.from_coefficients(w))
    if not out:
        raise GaitkitError("MLPG needs at least one window")
    return tuple(out)


def max_reach(windows) -> tuple:
    """``(left, right)``: the widest offsets over all windows (left <= 0)."""
    return (min(w.left for w in windows), max(w.right for w in windows))


def edge_mask(windows, n_frames: int, *, start: int = 0, total: int | None = None) -> np.ndarray:
    """Which window rows stay in the system (HMGenS's boundary rule).

    A row of window ``w`` at frame ``t`` is dropped (precision 0) when any
    offset of the window, ``t + left .. t + right``, falls outside the
    frames ``[0, total)``; zero coefficients count too, as in HTS.

    Parameters
    ----------
    windows : sequence of Window
    n_frames : int
    start : int
        Absolute index of the first of the `n_frames` frames.
    total : int, optional
        Number of frames in the sequence (default ``start + n_frames``).

    Returns
    -------
    ndarray of bool, shape (n_frames, n_windows)
    """
    total = start + n_frames if total is None else total
    t = np.arange(start, start + n_frames)[:, None]
    lefts = np.array([w.left for w in windows])[None, :]
    rights = np.array([w.right for w in windows])[None, :]
    return (t + lefts >= 0) & (t + rights < total)


def window_matrix(windows, n_frames: int, *, drop_edges: bool = True) -> np.ndarray:
    """The dense matrix ``W`` with ``o = W c`` for one static dimension.

    Rows are ordered frame-major, ``row = t * n_windows + w``; dropped rows
    (see :func:`edge_mask`) are zero.  For references and tests: the
    solvers never build it.

    Returns
    -------
    ndarray, shape (n_frames * n_windows, n_frames)
    """
    nw = len(windows)
    mat = np.zeros((n_frames * nw, n_frames))
    keep = edge_mask(windows, n_frames) if drop_edges else np.ones((n_frames, nw), bool)
    for t in range(n_frames):
        for i, w in enumerate(windows):
            if not keep[t, i]:
                continue
            for j in range(w.left, w.right + 1):
                if 0 <= t + j < n_frames:
                    mat[t * nw + i, t + j] += w.coef(j)
    return mat
