"""Reactive (streaming) MLPG: MAGE-style synthesis frame by frame.

The engines share one interface (and :class:`ReactiveSynthesiser` wires a
mapping to one of them)::

    engine.push(mean, precision)            -> ndarray (m, dim)
    engine.push_weighted(P @ mean, precision) -> ndarray (m, dim)
    engine.flush()                          -> ndarray (m, dim)  (end of a take)
    engine.reset()                                                (new take)

``mean`` and ``precision`` are one frame's model of
``[c, delta c, delta^2 c, ...]`` (window-major, ``n_windows * dim``
values; ``precision`` a vector of inverse variances, or for
``covariance="full"`` a ``(K, K)`` matrix).  ``m`` is the number of output
frames that became ready (0 or more); every frame of the stream comes out
exactly once, in order, counting :meth:`flush`.

:class:`WindowMLPG` (MAGE)
    A :class:`~gaitkit.synth.queue.StateQueue` of ``past`` (P),
    ``current`` (C) and ``future`` (F) frames.  Every C frames pushed, MLPG
    is solved over the queue's window (P + C + F frames) and the C current
    frames are output, F frames after they were pushed (the delay).
    *Edges*: the window is treated as an utterance of its own, so window
    rows reaching outside it are dropped, exactly as HMGenS drops rows at
    utterance edges: at the newest frame the delta and acceleration rows
    (which need the next frame) are unused, and so are those of the oldest
    frame.  Before the queue is full the window is the shorter history
    available (from the first frame of the take, the true edge).  At
    :meth:`flush` the frames still waiting are solved over the last window
    with the end of the take as its right edge.  The banded structure of
    the full window (P + C + F frames) is precomputed at construction, the
    shorter ones of a take's first frames on first use (then kept).
    *Cost* (diagonal covariances): a solve is two matrix products that
    write the band and right-hand side of all dimensions straight into
    LAPACK's layout, one ``dpbtrf`` for all dimensions, one forward
    ``dtbsv``, and only the tail of the backward substitution that the
    output frames need (one division per dimension for C=1, F=0); see
    :func:`~gaitkit.synth.mlpg.band_tail_solve`.  The result is that of the
    full solve bit for bit.  The factorisation is the floor: a window is a
    new system (its first rows change with every frame), and LAPACK's band
    Cholesky costs ~75 ns per column with the regression windows
    (half-bandwidth 8), so 27 dimensions x 21 frames take ~45 us
    (``tools/bench_synth.py``).  With P and F at least the take's length
    everything is solved at :meth:`flush` over the whole take: batch MLPG
    exactly.

:class:`RecursiveMLPG` (Kalman-style, after Tokuda et al.'s recursive
    MLPG and SPTK's ``mlpg -s``)
    Keeps the posterior mean and covariance of the last
    ``max(span, F) + 1`` static frames (``span`` = widest window, 2 for the
    usual set) and incorporates each window row as soon as every frame it
    reaches has arrived: a new frame enters with its static row as its
    prior (exact, no diffuse prior needed), the delta/acceleration rows of
    frame ``t - right`` follow as scalar Kalman (RLS) updates.  Frames
    leaving the state are marginalised out, which keeps all their
    information: the output is the exact fixed-lag-F smoothed estimate
    given every row that lies inside the frames pushed so far.  This is
    the limit of :class:`WindowMLPG` for an infinitely long past, with
    memory and cost independent of P.  Rows that would reach before the
    first frame are dropped (HMGenS's edge rule), and at :meth:`flush` the
    rows reaching past the last frame are dropped.  Diagonal covariances;
    the static window must be a single tap (``[1]``).

:class:`RecursiveFullMLPG`
    The same for full precision matrices, in information form: a frame's
    whole observation block is added once every frame it reaches has
    arrived (until then its rows that fit are added provisionally for the
    output solve), old frames are marginalised out by Schur complements.
    Equals :class:`WindowMLPG` (``covariance="full"``) with an infinite
    past.  This is the fast full-covariance engine: its state is
    ``max(span, F + 1)`` frames whatever P, a frame's information block is built
    from the window coefficients over the kept windows only, and a push
    costs one Schur complement and one Cholesky solve of
    ``(span + 1) * dim`` unknowns (~1-2 ms for 27 dimensions with the
    regression windows, ~0.2 ms for 24 with the HTS windows).  The
    full-covariance :class:`WindowMLPG` rebuilds and factors the whole
    window's frame-major band (half-bandwidth ``(span + 1) * dim - 1``)
    at every solve, several times that.
"""
from __future__ import annotations

import numpy as np
from scipy import linalg

from gaitkit.errors import ConvergenceError, GaitkitError
from gaitkit.synth import _jit
from gaitkit.synth.mlpg import MLPGSystem, _check_covariance, solve_banded_many
from gaitkit.synth.queue import StateQueue
from gaitkit.synth.windows import as_windows, edge_mask

__all__ = ["WindowMLPG", "RecursiveMLPG", "RecursiveFullMLPG", "ReactiveEngine",
           "ReactiveSynthesiser"]


def _recover_mean(weighted_mean, precision):
    """``mu`` from ``P mu`` and a full ``P`` (least squares if singular)."""
    weighted_mean = np.asarray(weighted_mean, dtype=np.float64)
    try:
        return np.linalg.solve(precision, weighted_mean)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(precision, weighted_mean, rcond=None)[0]


def _solve_spd(a, b):
    """Solve with a symmetric positive definite `a` (Cholesky, half the
    work of LU); `a` and `b` are overwritten.  Falls back to LU when the
    matrix is not numerically positive definite."""
    try:
        return linalg.solve(a, b, assume_a="pos", overwrite_a=True, overwrite_b=True,
                            check_finite=False)
    except linalg.LinAlgError:
        return np.linalg.solve(a, b)


class ReactiveEngine:
    """Common interface of the streaming MLPG engines (see module doc)."""

    dim: int
    vec_size: int

    def push(self, mean, precision) -> np.ndarray:
        raise NotImplementedError

    def push_weighted(self, weighted_mean, precision) -> np.ndarray:
        raise NotImplementedError

    def flush(self) -> np.ndarray:
        raise NotImplementedError

    def reset(self) -> None:
        raise NotImplementedError

    def run(self, means, precisions) -> np.ndarray:
        """Stream a whole sequence through the engine (reset, push every
        frame, flush); returns every output frame, shape (T, dim)."""
        self.reset()
        out = [self.push(m, p) for m, p in zip(means, precisions)]
        out.append(self.flush())
        return np.concatenate(out, axis=0)

    def run_weighted(self, weighted_means, precisions) -> np.ndarray:
        """:meth:`run` given ``P mu`` and ``P`` per frame (what the mapping gives)."""
        self.reset()
        out = [self.push_weighted(b, p) for b, p in zip(weighted_means, precisions)]
        out.append(self.flush())
        return np.concatenate(out, axis=0)

    def _empty(self):
        return np.zeros((0, self.dim))


#: Longest window (P + C + F frames) solved in batch by
#: :meth:`WindowMLPG.run_weighted`: the batch does every window's whole
#: system, the frame-by-frame engine only the tail it outputs, so past about
#: a dozen frames pushing is faster (measured: P5 12 vs 23 us per frame,
#: P20 67 vs 46 us, 27 dimensions, HTS windows).
_BATCH_MAX_WINDOW = 12


class WindowMLPG(ReactiveEngine):
    """MAGE-style reactive MLPG over a P/C/F state queue.

    Parameters
    ----------
    windows : sequence
        Windows (see :func:`gaitkit.synth.windows.as_windows`).
    dim : int
        Number of static output dimensions.
    past, current, future : int
        P, C, F (defaults 20, 1, 0: no added delay).
    covariance : {"diag", "full"}

    Attributes
    ----------
    queue : StateQueue
    delay : int
        Frames between a frame's push and its output (F, plus up to C - 1
        while a block of C fills).
    """

    def __init__(self, windows, dim, past=20, current=1, future=0, *, covariance="diag"):
        self.windows = as_windows(windows)
        self.dim = int(dim)
        self.n_windows = len(self.windows)
        self.vec_size = self.n_windows * self.dim
        self.covariance = _check_covariance(covariance)
        self.queue = StateQueue(past, current, future, self.dim, self.n_windows,
                                full=self.covariance == "full")
        self.past, self.current, self.future = past, current, future
        self.delay = future
        # One system per window length.  The full-capacity one is built
        # here; the shorter ones occur only in the first frames of a take
        # and are built on first use, then kept.
        self._systems = {}
        self.emitted = 0
        # diagonal covariances: the compiled information-form filters when
        # numba is installed (same values to rounding), else the queue and
        # banded solves below
        kern = _jit.kernels() if self.covariance == "diag" else None
        self._fast = None
        self._n = 0
        if kern is not None and _LagFilters.supports(self.windows):
            self._fast = _LagFilters(self.windows, self.dim, self.queue.capacity,
                                     self.current + self.future - 1)
        else:
            self._system(self.queue.capacity)

    def _system(self, n):
        system = self._systems.get(n)
        if system is None:
            system = self._systems[n] = MLPGSystem(self.windows, n, self.dim,
                                                   covariance=self.covariance)
        return system

    def reset(self):
        self.queue.reset()
        self.emitted = 0
        self._n = 0
        if self._fast is not None:
            self._fast.reset()

    def _push_fast(self, weighted_mean, precision):
        b = np.ascontiguousarray(weighted_mean, dtype=np.float64)
        p = np.ascontiguousarray(precision, dtype=np.float64)
        if b.shape != (self.vec_size,) or p.shape != (self.vec_size,):
            raise GaitkitError(f"a frame has {self.vec_size} values, got shapes {b.shape} "
                               f"and {p.shape}")
        t = self._n
        self._n = t + 1
        cap = self.queue.capacity
        fast = self._fast
        if t + 1 - self.emitted >= self.current + self.future:
            lags, out = fast.lags(t - self.emitted, self.current)
            fast.push(t, p, b, t % cap, max(0, t + 1 - cap) % cap, lags, out)
            self.emitted += self.current
            return out.copy()
        lags, out = fast.lags(0, 0)
        fast.push(t, p, b, t % cap, -1, lags, out)
        return self._empty()

    def _solve(self, n_out, n_window):
        system = self._system(n_window)
        if self.covariance == "diag":
            weighted, precisions, start = self.queue._last(n_window)
            first = self.emitted - start
            # only the frames from `first` on are solved for (the tail of
            # the backward substitution): exact, see MLPGSystem
            c = system._solve_diag_tail(weighted, precisions, first)
            self.emitted += n_out
            return c[:n_out]
        win = self.queue.window(n_window)
        c = system.solve_means(win.means, win.precisions)
        first = self.emitted - win.start
        self.emitted += n_out
        return c[first:first + n_out]

    def _ready(self):
        pushed = self.queue.pushed
        if pushed - self.emitted >= self.current + self.future:
            return self._solve(self.current, min(pushed, self.queue.capacity))
        return self._empty()

    def push(self, mean, precision) -> np.ndarray:
        """Push one frame's model; returns the frames that became ready."""
        if self._fast is not None:
            precision = np.asarray(precision, dtype=np.float64)
            return self._push_fast(np.asarray(mean, dtype=np.float64) * precision, precision)
        self.queue.push(mean, precision)
        return self._ready()

    def push_weighted(self, weighted_mean, precision) -> np.ndarray:
        """Push one frame given ``P mu`` and ``P``."""
        if self._fast is not None:
            return self._push_fast(weighted_mean, precision)
        self.queue.push_weighted(weighted_mean, precision)
        return self._ready()

    def flush(self) -> np.ndarray:
        """Output the frames still waiting, the end of the take as edge."""
        if self._fast is not None:
            left = self._n - self.emitted
            if left <= 0:
                return self._empty()
            cap = self.queue.capacity
            lags, out = self._fast.lags(left - 1, left)
            self._fast.output(self._n - 1, max(0, self._n - cap) % cap, lags, out)
            self.emitted = self._n
            return out.copy()
        pushed = self.queue.pushed
        left = pushed - self.emitted
        if left <= 0:
            return self._empty()
        n_window = min(pushed, self.queue.capacity)
        return self._solve(left, n_window)


    # ------------------------------------------------------- file replay
    def _events(self, n_frames):
        """The solves a stream of `n_frames` pushes (and a flush) makes:
        ``(window start, window length, first output in it, outputs)``."""
        events, emitted, cap = [], 0, self.queue.capacity
        wait = self.current + self.future
        for pushed in range(1, n_frames + 1):
            if pushed - emitted >= wait:
                n = min(pushed, cap)
                events.append((pushed - n, n, emitted - (pushed - n), self.current))
                emitted += self.current
        if n_frames - emitted > 0:
            n = min(n_frames, cap)
            events.append((n_frames - n, n, emitted - (n_frames - n), n_frames - emitted))
        return events

    def run_weighted(self, weighted_means, precisions) -> np.ndarray:
        """Every output of a whole stream at once: the frames that pushing
        each frame and flushing would give (for windows of up to
        ``_BATCH_MAX_WINDOW`` frames; longer ones are pushed), with all the windows' systems
        solved together by :func:`~gaitkit.synth.mlpg.solve_banded_many`
        (diagonal covariances; the full variant streams frame by frame).

        Parameters
        ----------
        weighted_means, precisions : ndarray, shape (T, n_windows * dim)

        Returns
        -------
        ndarray, shape (T, dim)
        """
        if self.covariance != "diag":
            return super().run_weighted(weighted_means, precisions)
        b = np.asarray(weighted_means, dtype=np.float64)
        p = np.asarray(precisions, dtype=np.float64)
        T = b.shape[0]
        if b.shape != (T, self.vec_size) or p.shape != (T, self.vec_size):
            raise GaitkitError(f"run_weighted takes (T, {self.vec_size}) weighted means and "
                               f"precisions, got {b.shape} and {p.shape}")
        if self._fast is not None:
            out = self._fast.run(p, b, True, self.current, self.future)
            self._n = self.emitted = T
            return out
        if self.queue.capacity > _BATCH_MAX_WINDOW:
            return super().run_weighted(b, p)
        self.reset()
        out = np.empty((T, self.dim))
        if T == 0:
            return out
        nw, d = self.n_windows, self.dim
        b = b.reshape(T, nw, d)
        p = p.reshape(T, nw, d)
        events = self._events(T)
        kd = max(w.right - w.left for w in self.windows)
        for n in sorted({e[1] for e in events}):
            group = [e for e in events if e[1] == n]
            starts = np.array([e[0] for e in group])
            idx = starts[:, None] + np.arange(n)                       # (E, n)
            keep = edge_mask(self.windows, n)[None, :, :, None]        # (1, n, nw, 1)
            # (nw, n, E, d): every slice below is a contiguous block
            pw = np.ascontiguousarray((p[idx] * keep).transpose(2, 1, 0, 3))
            bw = np.ascontiguousarray((b[idx] * keep).transpose(2, 1, 0, 3))
            E = len(group)
            ab = np.zeros((kd + 1, n, E, d))
            rhs = np.zeros((n, E, d))
            for w, win in enumerate(self.windows):
                taps = [(j, c) for j, c in zip(range(win.left, win.right + 1),
                                               win.coefficients) if c]
                for j, cj in taps:
                    lo, hi = max(0, -j), min(n, n - j)
                    if hi <= lo:
                        continue
                    rhs[lo + j:hi + j] += cj * bw[w, lo:hi]
                    for k, ck in taps:
                        if k > j:
                            continue
                        lo2 = max(lo, -k)
                        if hi <= lo2:
                            continue
                        ab[j - k, lo2 + k:hi + k] += (cj * ck) * pw[w, lo2:hi]
            x = solve_banded_many(ab.reshape(kd + 1, n, E * d),
                                  rhs.reshape(n, E * d)).reshape(n, E, d)
            for e, (start, _, first, count) in enumerate(group):
                out[start + first:start + first + count] = x[first:first + count, e]
        self.emitted = T
        return out

class _LagFilters:
    """Streaming diagonal MLPG as information-form filters (compiled kernel).

    Each filter holds, per static dimension, the Schur complement of the
    last ``span`` frames (every older frame eliminated, its information
    kept) and, for the frames already eliminated that still have to come
    out, their values as ``x_f = c + k . x_frontier`` (the Cholesky row of
    their elimination, carried forward: an RTS-style backward step in
    closed form).  A push adds the window rows the new frame completes
    (each touches only the last ``span + 1`` frames), eliminates the frame
    no later row can reach, and solves the ``span`` frontier unknowns; an
    output at lag L is then a frontier value (L < span) or one dot
    product.  Cost and memory per push are fixed whatever the stream's
    length: O(S d (span + 1)^2 + S d R span).

    ``slots`` filters with anchors one frame apart give :class:`WindowMLPG`
    (the filter anchored at the window's first frame drops the rows that
    reach before it: HMGenS's edge rule for that window); one filter
    anchored at frame 0 gives :class:`RecursiveMLPG` (infinite past).

    Parameters
    ----------
    windows : list of Window
    dim : int
    slots : int
    max_lag : int
        Largest lag asked for (F + C - 1 for the window engine, F for the
        recursive one).
    prior : float
        Precision given to a frame without static precision (0: none,
        then such a frame is an error).
    """

    def __init__(self, windows, dim, slots, max_lag, prior=0.0):
        # the kernels are looked up per call, not kept: an engine must stay
        # copyable (the server deep-copies a configured reconstructor)
        nw = len(windows)
        lo = min(w.left for w in windows)
        hi = max(w.right for w in windows)
        self.span = span = hi - lo
        width = max(w.right - w.left + 1 for w in windows)
        self.left = np.array([w.left for w in windows], dtype=np.int64)
        self.right = np.array([w.right for w in windows], dtype=np.int64)
        self.coef = np.zeros((nw, width))
        for i, w in enumerate(windows):
            self.coef[i, :w.right - w.left + 1] = w.coefficients
        self.slots = S = int(slots)
        R = max(0, max_lag - span + 1)
        d = int(dim)
        n1, H, J, pk = span + 1, hi + 1, width, max(span, 1)
        wrows = span * span + 2 * span + 2
        # one float and one int buffer hold the whole state (the kernel
        # takes them as two arguments, see _jit._views); the attributes
        # below are views into them, in the kernel's order
        sizes = [H * nw * d, H * nw * d, nw * J, S * n1 * n1 * d, S * n1 * d, S * R * d,
                 S * R * pk * d, wrows * d]
        self._fs = np.zeros(sum(sizes))
        self._ist = np.zeros(8 + 2 * nw + S, dtype=np.int64)
        self._ist[:8] = S, n1, d, nw, J, H, R, wrows
        offsets = np.cumsum([0] + sizes)
        part = [self._fs[offsets[i]:offsets[i + 1]] for i in range(len(sizes))]
        self.hist_p = part[0].reshape(H, nw, d)
        self.hist_b = part[1].reshape(H, nw, d)
        coef, self.coef = self.coef, part[2].reshape(nw, J)
        self.coef[:] = coef
        # the static dimensions innermost: the kernel's loops run over them
        self.band = part[3].reshape(S, n1, n1, d)
        self.rhs = part[4].reshape(S, n1, d)
        self.pend_c = part[5].reshape(S, R, d)
        self.pend_k = part[6].reshape(S, R, pk, d)
        self.work = part[7].reshape(wrows, d)
        self._ist[8:8 + nw] = self.left
        self._ist[8 + nw:8 + 2 * nw] = self.right
        self.left = self._ist[8:8 + nw]
        self.right = self._ist[8 + nw:8 + 2 * nw]
        self.anchors = self._ist[8 + 2 * nw:]
        self.anchors[:] = -1
        self.prior = float(prior)
        self._lags = {}
        self._outs = {}

    @staticmethod
    def supports(windows):
        """The kernel's windows: every row complete once its frame is pushed."""
        return all(w.right >= 0 for w in windows)

    def reset(self):
        self.anchors[:] = -1

    def lags(self, first, count):
        """Cached int64 array of ``count`` lags from `first` down (oldest frame first)."""
        key = (first, count)
        lags = self._lags.get(key)
        if lags is None:
            lags = self._lags[key] = np.arange(first, first - count, -1, dtype=np.int64)
            self._outs[key] = np.empty((count, self.band.shape[3]))
        return lags, self._outs[key]

    def _raise(self, bad):
        d = self.band.shape[3]
        frame = bad // (self.slots * d) - 1
        raise ConvergenceError(f"streaming MLPG: the normal equations are not positive "
                               f"definite at frame {frame}, dimension {bad % d} "
                               f"(a frame without static precision?)")

    def push(self, t, p, b, init_slot, out_slot, lags, out):
        """Frame t in (p, b: (n_windows * dim,) float64, contiguous); fills `out` (len(lags), dim)
        for filter `out_slot` (-1: no output)."""
        bad = _jit.kernels().lag_step(t, p, b, self._fs, self._ist, init_slot, out_slot, lags, out,
                                 self.prior)
        if bad >= 0:
            self._raise(bad)

    def output(self, t, slot, lags, out):
        """The values at `lags` of filter `slot` after push t (no push)."""
        bad = _jit.kernels().lag_emit(t, self._fs, self._ist, slot, lags, out)
        if bad >= 0:
            self._raise(bad)

    def run(self, precisions, weighted, window, current, future):
        """A whole stream from a reset: every output frame, shape (T, dim)."""
        T = precisions.shape[0]
        nw, d = self.hist_p.shape[1:]
        p = np.ascontiguousarray(precisions, dtype=np.float64).reshape(T, nw, d)
        b = np.ascontiguousarray(weighted, dtype=np.float64).reshape(T, nw, d)
        out = np.empty((T, d))
        self.reset()
        bad = _jit.kernels().lag_run(p, b, self.hist_p, self.hist_b, self.left, self.right,
                                self.coef, self.band, self.rhs, self.anchors, self.pend_c,
                                self.pend_k, bool(window), int(current), int(future),
                                self.prior, self.work, out)
        if bad >= 0:
            self._raise(bad)
        return out


class RecursiveMLPG(ReactiveEngine):
    """Recursive (Kalman-style) streaming MLPG, diagonal covariances.

    Parameters
    ----------
    windows : sequence
        The first window must be the static one, a single tap.
    dim : int
    future : int
        Lag F: frame ``t - F`` is output after frame ``t`` is pushed.
    diffuse_variance : float
        Prior variance of a frame whose static precision is 0 (should not
        happen with models from a trained set).
    """

    def __init__(self, windows, dim, future=0, *, diffuse_variance=1e12):
        self.windows = as_windows(windows)
        w0 = self.windows[0]
        if w0.left != 0 or w0.right != 0 or w0.coefficients[0] == 0.0:
            raise GaitkitError("the recursive engine needs a single-tap static first window, "
                               f"got {w0!r}")
        self.c0 = float(w0.coefficients[0])
        self.dim = int(dim)
        self.n_windows = len(self.windows)
        self.vec_size = self.n_windows * self.dim
        self.future = int(future)
        if self.future < 0:
            raise GaitkitError(f"future must be >= 0, got {future}")
        self.delay = self.future
        lo = min(w.left for w in self.windows)
        hi = max(w.right for w in self.windows)
        self.span = hi - lo
        self.state_len = max(self.span, self.future) + 1
        self.hist_len = hi + 1
        self.diffuse_variance = float(diffuse_variance)
        n, d = self.state_len, self.dim
        self._x = np.zeros((d, n))
        self._cov = np.zeros((d, n, n))
        # Recent frames' (weighted mean, precision) per window: rows are
        # incorporated `right` frames after their own frame.
        self._hist_b = np.zeros((self.hist_len, self.n_windows, d))
        self._hist_p = np.zeros((self.hist_len, self.n_windows, d))
        self._hist_mu = np.zeros((self.hist_len, self.n_windows, d))
        self._dyn = [(i, w.left, w.right, w.coefficients.copy())
                     for i, w in enumerate(self.windows) if i > 0]
        # Steady state (state full, every row inside the take): the rows of
        # the dynamic windows completed by a push sit at fixed places of the
        # state (see _steady_updates).
        m = len(self._dyn)
        self._hc = np.zeros((m, n))                  # row patterns over the state
        for r, (i, left, right, coef) in enumerate(self._dyn):
            a = n - 1 - right + left
            self._hc[r, a:a + coef.size] = coef
        self._steady_from = max([right - left for _, left, right, _ in self._dyn], default=0)
        # the compiled information-form filter when numba is installed
        # (same values to rounding; constant cost whatever F), else the
        # covariance-form updates below
        kern = _jit.kernels()
        self._fast = None
        if kern is not None and _LagFilters.supports(self.windows):
            self._fast = _LagFilters(self.windows, d, 1, self.future,
                                     prior=1.0 / self.diffuse_variance)
        self.reset()

    def reset(self):
        if self._fast is not None:
            self._fast.reset()
        self._x[:] = 0.0
        self._cov[:] = 0.0
        self._m = 0            # frames in the state
        self._s0 = 0           # stream index of state slot 0
        self.pushed = 0
        self.emitted = 0

    def _update(self, tau, i, left, right, coef):
        p = self._hist_p[tau % self.hist_len, i]
        b = self._hist_b[tau % self.hist_len, i]
        a = tau + left - self._s0
        z = tau + right - self._s0 + 1
        sub = self._cov[:, :, a:z]                 # (d, n, w)
        sh = sub @ coef                            # S h^T, (d, n)
        hsh = sh[:, a:z] @ coef                    # h S h^T, (d,)
        # With s = h S h^T + 1/p: gain k = S h^T / s = p S h^T / (p hSh + 1);
        # the denominator is >= 1, and p = 0 (with P mu = 0) changes nothing.
        scale = p / (hsh * p + 1.0)                # (d,)
        resid = b / np.where(p > 0, p, 1.0) - self._x[:, a:z] @ coef    # mu - h x
        self._x += sh * (scale * resid)[:, None]
        self._cov -= (sh * scale[:, None])[:, :, None] * sh[:, None, :]

    def _steady_updates(self, t):
        """The dynamic rows completed at push `t`, in the steady state.

        The same scalar Kalman (RLS) updates as :meth:`_update`, but each
        row's coefficients are laid over the whole state (zeros outside its
        reach), so every product is one BLAS matrix-vector call on the
        contiguous state arrays and the rest a few elementwise operations
        (the row means ``mu = P mu / P`` were taken once at push).
        """
        d, n = self.dim, self.state_len
        cov = self._cov
        cov2 = cov.reshape(d * n, n)
        x = self._x
        for r, (i, left, right, coef) in enumerate(self._dyn):
            h = self._hc[r]
            slot = (t - right) % self.hist_len
            p = self._hist_p[slot, i]
            sh = (cov2 @ h).reshape(d, n)                  # S h^T
            # gain S h^T p / (p h S h^T + 1): the denominator is >= 1 and
            # p = 0 changes nothing
            g = sh * (p / ((sh @ h) * p + 1.0))[:, None]
            x += g * (self._hist_mu[slot, i] - x @ h)[:, None]
            cov -= g[:, :, None] * sh[:, None, :]

    def _push(self, b, p):
        b = b.reshape(self.n_windows, self.dim)
        p = p.reshape(self.n_windows, self.dim)
        t = self.pushed
        slot = t % self.hist_len
        self._hist_b[slot] = b
        self._hist_p[slot] = p
        mu = self._hist_mu[slot]
        positive = p.min() > 0
        if positive:
            np.divide(b, p, out=mu)
        else:
            mu[...] = 0.0
            np.divide(b, p, out=mu, where=p > 0)
        n = self.state_len
        if self._m == n:                           # marginalise the oldest frame out
            self._x[:, :-1] = self._x[:, 1:]
            self._cov[:, :-1, :-1] = self._cov[:, 1:, 1:]
            self._m -= 1
            self._s0 += 1
        m = self._m
        p0 = p[0]
        if positive:
            var = 1.0 / (p0 * (self.c0 * self.c0))
            mean = mu[0] / self.c0
        else:
            safe = np.where(p0 > 0, p0, 1.0)
            var = np.where(p0 > 0, 1.0 / (safe * self.c0 * self.c0), self.diffuse_variance)
            mean = np.where(p0 > 0, b[0] / (safe * self.c0), 0.0)
        self._cov[:, m, :] = 0.0
        self._cov[:, :, m] = 0.0
        self._cov[:, m, m] = var
        self._x[:, m] = mean
        self._m = m + 1
        self.pushed = t + 1
        if self._m == n and t >= self._steady_from:
            self._steady_updates(t)
        else:
            for i, left, right, coef in self._dyn:
                tau = t - right
                if tau >= 0 and tau + left >= 0:
                    self._update(tau, i, left, right, coef)
        if t - self.future >= self.emitted:
            return self._emit(t - self.future + 1)
        return self._empty()

    def _emit(self, upto):
        a = self.emitted - self._s0
        z = upto - self._s0
        out = self._x[:, a:z].T.copy()
        self.emitted = upto
        return out

    def _push_fast(self, b, p):
        if b.shape != (self.vec_size,) or p.shape != (self.vec_size,):
            raise GaitkitError(f"a frame has {self.vec_size} values, got shapes {b.shape} "
                               f"and {p.shape}")
        t = self.pushed
        self.pushed = t + 1
        init = 0 if t == 0 else -1
        if t - self.future >= self.emitted:
            lags, out = self._fast.lags(self.future, 1)
            self._fast.push(t, p, b, init, 0, lags, out)
            self.emitted += 1
            return out.copy()
        lags, out = self._fast.lags(0, 0)
        self._fast.push(t, p, b, init, -1, lags, out)
        return self._empty()

    def push(self, mean, precision) -> np.ndarray:
        mean = np.asarray(mean, dtype=np.float64)
        precision = np.asarray(precision, dtype=np.float64)
        if self._fast is not None:
            return self._push_fast(mean * precision, precision)
        return self._push(mean * precision, precision)

    def push_weighted(self, weighted_mean, precision) -> np.ndarray:
        if self._fast is not None:
            return self._push_fast(np.ascontiguousarray(weighted_mean, dtype=np.float64),
                                   np.ascontiguousarray(precision, dtype=np.float64))
        return self._push(np.asarray(weighted_mean, dtype=np.float64),
                          np.asarray(precision, dtype=np.float64))

    def run_weighted(self, weighted_means, precisions) -> np.ndarray:
        """Every output of a whole stream (what pushing each frame and
        flushing gives), in one compiled loop when numba is installed."""
        if self._fast is None:
            return super().run_weighted(weighted_means, precisions)
        b = np.asarray(weighted_means, dtype=np.float64)
        p = np.asarray(precisions, dtype=np.float64)
        T = b.shape[0]
        if b.shape != (T, self.vec_size) or p.shape != (T, self.vec_size):
            raise GaitkitError(f"run_weighted takes (T, {self.vec_size}) weighted means and "
                               f"precisions, got {b.shape} and {p.shape}")
        out = self._fast.run(p, b, False, 1, self.future)
        self.pushed = self.emitted = T
        return out

    def flush(self) -> np.ndarray:
        if self.pushed <= self.emitted:
            return self._empty()
        if self._fast is not None:
            left = self.pushed - self.emitted
            lags, out = self._fast.lags(left - 1, left)
            self._fast.output(self.pushed - 1, 0, lags, out)
            self.emitted = self.pushed
            return out.copy()
        return self._emit(self.pushed)


class RecursiveFullMLPG(ReactiveEngine):
    """Recursive streaming MLPG for full precision matrices (information form).

    The full-covariance counterpart of :class:`RecursiveMLPG`: frame
    ``tau``'s observation block (all windows, precision ``P_tau`` coupling
    the dimensions) is added to the information matrix of the state
    frames once every frame it reaches has arrived (push ``tau + right``);
    until then its rows that already fit (the static one) are added
    provisionally for the output solve only.  Frames leaving the state are
    marginalised out by a Schur complement, keeping their information.  The
    output equals :class:`WindowMLPG` with ``covariance="full"`` and an
    infinitely long past; the window rows reaching before the first frame
    are dropped, and those reaching past the last one at :meth:`flush`.

    Parameters
    ----------
    windows : sequence
    dim : int
    future : int
        Lag F.

    Notes
    -----
    Between pushes the state holds ``max(span, F + 1)`` frames (``span``
    the widest window): the frames later rows can still reach and those
    waiting for output.  A push adds the new frame and the block its
    arrival completes, then marginalises the oldest frame, so it costs one
    block, one Schur complement and one Cholesky solve of
    ``max(span, F + 1) * dim`` unknowns, independent of how long the take
    is.
    """

    def __init__(self, windows, dim, future=0):
        self.windows = as_windows(windows)
        self.dim = d = int(dim)
        self.n_windows = nw = len(self.windows)
        self.vec_size = k = nw * d
        self.future = int(future)
        if self.future < 0:
            raise GaitkitError(f"future must be >= 0, got {future}")
        self.delay = self.future
        self._lo = lo = min(w.left for w in self.windows)
        self._hi = hi = max(w.right for w in self.windows)
        self.span = hi - lo
        # Between pushes the state holds the frames later rows can still
        # reach (the last `span`) and those waiting for output (F + 1); a
        # push adds one frame, its completed block, then marginalises.
        self.state_len = n = max(self.span, self.future + 1)
        self.hist_len = hi + 1
        # A frame's observation is H [c_{tau+lo} .. c_{tau+hi}] with
        # H = C kron I_dim, C[w, j - lo] the coefficient of window w at
        # offset j: the blocks are computed from C (see _block).
        coef = np.zeros((nw, self.span + 1))
        for i, w in enumerate(self.windows):
            for j in range(w.left, w.right + 1):
                coef[i, j - lo] = w.coef(j)
        self._coef = coef
        self._lefts = np.array([w.left for w in self.windows])
        self._rights = np.array([w.right for w in self.windows])
        self._info = np.zeros(((n + 1) * d, (n + 1) * d))
        self._eta = np.zeros((n + 1) * d)
        self._hist_mu = np.zeros((self.hist_len, k))
        self._hist_p = np.zeros((self.hist_len, k, k))
        self.reset()

    def reset(self):
        self._info[:] = 0.0
        self._eta[:] = 0.0
        self._m = 0
        self._s0 = 0
        self.pushed = 0
        self.emitted = 0

    def _block(self, tau, newest):
        """Information block of frame tau's rows that lie inside
        ``[0, newest]``: ``(H^T P' H, H^T P' mu, j0)`` over the frames
        ``tau + j0 ..`` that those rows reach, or None when none does.

        ``H = C kron I_dim`` (``C[w, j]`` the coefficient of window ``w``
        at offset ``j``), so with only the kept windows (``P'`` is ``P``
        with the rows and columns of the dropped ones zeroed, i.e. their
        rows of ``C`` dropped) the block is two small tensor contractions
        over the windows instead of products with a dense ``H``: a few
        hundred thousand multiply-adds for 27 dimensions and the
        regression windows, and much less for the provisional blocks of
        the newest frames (static rows only, or static and delta).
        """
        keep = (tau + self._lefts >= 0) & (tau + self._rights <= newest)
        kept = np.flatnonzero(keep)
        if kept.size == 0:
            return None
        slot = tau % self.hist_len
        d = self.dim
        j0 = int(self._lefts[kept].min())
        j1 = int(self._rights[kept].max())
        c = self._coef[kept, j0 - self._lo:j1 - self._lo + 1]          # (nk, J)
        J, nk = c.shape[1], kept.size
        p = self._hist_p[slot].reshape(self.n_windows, d, self.n_windows, d)
        if nk < self.n_windows:
            p = p[kept][:, :, kept]
        q = (c.T @ p.reshape(nk, d * nk * d)).reshape(J, d, nk, d)      # sum over w
        lam = np.matmul(q.transpose(0, 1, 3, 2), c)                     # (J, d, d, J): over v
        lam = lam.transpose(0, 1, 3, 2).reshape(J * d, J * d)
        mu = self._hist_mu[slot].reshape(self.n_windows, d)[kept].reshape(nk * d)
        pm = (p.reshape(nk * d, nk * d) @ mu).reshape(nk, d)
        vec = (c.T @ pm).reshape(J * d)
        return lam, vec, j0

    def _add(self, info, eta, tau, block):
        """Add a block (see :meth:`_block`), clipped to the state."""
        if block is None:
            return
        lam, vec, j0 = block
        d = self.dim
        n_frames = vec.size // d
        first = tau + j0 - self._s0                  # state slot of the block's first frame
        skip = max(0, -first)
        last = min(tau + j0 + n_frames - 1, self._s0 + self._m - 1) - self._s0
        a, z = (first + skip) * d, (last + 1) * d
        if z <= a:
            return
        o = skip * d
        info[a:z, a:z] += lam[o:o + z - a, o:o + z - a]
        eta[a:z] += vec[o:o + z - a]

    def _push(self, mu, p):
        d, n = self.dim, self.state_len
        t = self.pushed
        slot = t % self.hist_len
        self._hist_mu[slot] = mu
        self._hist_p[slot] = p
        self._m += 1
        self.pushed = t + 1
        tau = t - self._hi
        if tau >= 0:
            self._add(self._info, self._eta, tau, self._block(tau, t))
        if self._m > n:                              # marginalise the oldest frame out
            info, eta = self._info, self._eta
            l0r = info[:d, d:]
            sol = _solve_spd(info[:d, :d].copy(), np.concatenate([l0r, eta[:d, None]], axis=1))
            # both right-hand sides before either write (l0r is a view)
            new_eta = eta[d:] - l0r.T @ sol[:, -1]
            info[:-d, :-d] = info[d:, d:] - l0r.T @ sol[:, :-1]
            eta[:-d] = new_eta
            info[-d:, :] = 0.0
            info[:, -d:] = 0.0
            eta[-d:] = 0.0
            self._m -= 1
            self._s0 += 1
        if t - self.future >= self.emitted:
            return self._emit(t - self.future + 1)
        return self._empty()

    def _emit(self, upto):
        d = self.dim
        newest = self.pushed - 1
        info = self._info[:self._m * d, :self._m * d].copy()
        eta = self._eta[:self._m * d].copy()
        for tau in range(max(0, newest - self._hi + 1), newest + 1):
            self._add(info, eta, tau, self._block(tau, newest))
        a = (self.emitted - self._s0) * d
        z = (upto - self._s0) * d
        c = _solve_spd(info, eta)
        self.emitted = upto
        return c[a:z].reshape(-1, d)

    def push(self, mean, precision) -> np.ndarray:
        return self._push(np.asarray(mean, dtype=np.float64),
                          np.asarray(precision, dtype=np.float64))

    def push_weighted(self, weighted_mean, precision) -> np.ndarray:
        precision = np.asarray(precision, dtype=np.float64)
        return self._push(_recover_mean(weighted_mean, precision), precision)

    def flush(self) -> np.ndarray:
        if self.pushed <= self.emitted:
            return self._empty()
        return self._emit(self.pushed)


class ReactiveSynthesiser:
    """A mapping and a streaming MLPG engine wired together.

    Per frame: the decoded state and the observed values go in, the
    synthesised static frames that became ready come out::

        synth = ReactiveSynthesiser(mapping, windows, past=20, current=1, future=0)
        frames = synth.push(state_index, x)     # (m, dim)
        tail = synth.flush()                    # end of the take

    Parameters
    ----------
    mapping : gaitkit.synth.mapping.StateMapping
        Its ``y_dims`` are ``n_windows`` blocks of ``dim`` values
        (window-major, see :func:`~gaitkit.synth.mapping.stacked_dims`).
    windows : sequence
        The windows the model's dynamic features were made with (for HCopy
        features: :func:`~gaitkit.synth.windows.regression_windows`).
    engine : {"window", "recursive"}
    past, current, future : int
        P, C, F (the recursive engine uses only ``future``, its lag).

    Attributes
    ----------
    engine : WindowMLPG or RecursiveMLPG
    """

    def __init__(self, mapping, windows, *, engine="window", past=20, current=1, future=0):
        windows = as_windows(windows)
        nw = len(windows)
        if mapping.ny % nw:
            raise GaitkitError(f"the mapping synthesises {mapping.ny} values, not a multiple of "
                               f"{nw} windows")
        dim = mapping.ny // nw
        self.mapping = mapping
        if engine == "window":
            self.engine = WindowMLPG(windows, dim, past, current, future,
                                     covariance=mapping.covariance)
        elif engine == "recursive":
            if mapping.covariance == "diag":
                self.engine = RecursiveMLPG(windows, dim, future=future)
            else:
                self.engine = RecursiveFullMLPG(windows, dim, future=future)
        else:
            raise GaitkitError(f"engine must be 'window' or 'recursive', got {engine!r}")
        self.dim = dim
        self.delay = self.engine.delay

    def push(self, state_index, x) -> np.ndarray:
        """Map one frame through its state and push it; returns ready frames."""
        if self.mapping.covariance == "full":
            # the full engines need the mean itself: no solve per frame
            mean, precision = self.mapping.map(state_index, x)
            return self.engine.push(mean, precision)
        weighted, precision = self.mapping.map_weighted(state_index, x)
        return self.engine.push_weighted(weighted, precision)

    def flush(self) -> np.ndarray:
        return self.engine.flush()

    def reset(self) -> None:
        self.engine.reset()
