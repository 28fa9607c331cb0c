"""HRest on a model with mixture states, in HTK 3.4.1's arithmetic.

Baum-Welch on mixtures amplifies small differences: components that
share frames move along directions of almost flat likelihood, so a
1e-5 relative difference in one iteration's statistics grows to several
1e-4 of the global standard deviation in the means after 20 iterations.
HTK's HRest does much of its work in single precision, and this module
follows it step by step (HRest.c, learnt from its behaviour and source):

* the component log densities ``log N`` are float32 in HTK's order
  (:func:`~gaitkit.train.mixture.htk_log_likelihoods`); a state's output
  is the float32 running total of HTK's LAdd over its live components
  (weight above MINMIX) of ``log w + log N`` (``log w`` in double);
* the transitions are held as float32 logs; forward and backward are in
  double with LAdd in HTK's order (terms below ``log 1e-10`` of the
  running total dropped);
* the segment's log probability ``P`` is the float32 mean of the forward
  and backward ones: every occupancy of the segment is scaled by the
  rounding of ``P`` (half a float32 ulp, ~1.2e-4 relative at 3500);
* a component's occupancy at frame t is
  ``exp(sum_i alpha_i(t-1) a_ij + float32(log N_m + float32 log w_m)
  + beta_j(t) - P)`` (``a_1j`` at the first frame), counted where its
  log is above MINEARG; a state with one component uses
  ``alpha_j(t) beta_j(t) / P``;
* every accumulator (state and component occupancies, the sums of
  ``x - mu`` and of their squares or products around the old mean, the
  transition counts) is float32, added to frame by frame, segment by
  segment, in HTK's order, each addition made in double and rounded;
* the update is HRest's, in float32: transition rows renormalised,
  weights ``occ_m / occ`` (0 at MINMIX or below), then each live
  component's mean and covariance (a variance below 0 after the floor
  makes the component defunct: weight 0, with a warning), the weights
  of a state with several components floored (``-w``, FloorMixes), and
  the GCONSTs recomputed as HTK's FixAllGConsts does.

With this, the 20-iteration references of ``tests/fixtures/hrest_mix``
are matched to a few float32 ulps.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from gaitkit.errors import GaitkitError, GaitkitWarning
from gaitkit.train.covariance import invert_covariance, regularised_message
from gaitkit.train.driver import finish_estimation, record_iteration
from gaitkit.train.hinit import _round_as_htk
from gaitkit.train.mixture import MINMIX, floor_mixes, htk_log_likelihoods

__all__ = ["rest_mixtures"]

_F32 = np.float32
#: HTK's LZERO and LSMALL (log of zero, and the threshold below which a log
#: is taken as zero); they stand for -inf inside HTK's own arithmetic only.
_LZERO = -1.0e10
_LSMALL = -0.5e10
#: LAdd drops the smaller term when it is more than log(1e10) below.
_MIN_LOG_EXP = -math.log(1.0e10)
#: HTK's MINEARG: the smallest exponent HRest exponentiates.
_MIN_EARG = -708.3


def _log_add(x, y):
    """HTK's LAdd element by element (float64): ``x + log(1 + e^(y - x))``
    for the larger `x`, the smaller term dropped below ``log 1e-10``."""
    hi, lo = np.maximum(x, y), np.minimum(x, y)
    diff = lo - hi
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        out = hi + np.log(1.0 + np.exp(diff))
    dropped = np.where(hi < _LSMALL, _LZERO, hi)
    return np.where(diff < _MIN_LOG_EXP, dropped, out)


def _add32(acc, inc):
    """``acc += inc`` as C does it for a float accumulator and a double
    increment: the sum in double, rounded to float32."""
    return (acc.astype(np.float64) + inc).astype(_F32)


def _log_trans32(trans_mat):
    """The float32 log transitions HTK holds (LZERO for a zero)."""
    p = np.asarray(trans_mat, dtype=np.float64).astype(_F32).astype(np.float64)
    with np.errstate(divide="ignore"):
        log_p = np.where(p > 0, np.log(np.where(p > 0, p, 1.0)), _LZERO)
    return log_p.astype(_F32).astype(np.float64)


class _Layout:
    """The components of a model's states, in HTK's order.

    Attributes
    ----------
    comps : list of (int, int)
        (state, component) of every column of the component arrays, state
        by state, component by component (0-based).
    live : ndarray of bool, shape (G,)
        Weight above MINMIX (scored and re-estimated).
    n_mix : list of int
        Components of each emitting state.
    """

    def __init__(self, hmm, tool):
        self.comps, live, self.n_mix = [], [], []
        seen = {}
        for k, state in enumerate(hmm.states):
            if len(state.streams) != 1:
                raise GaitkitError(f"{tool}: model {hmm.name!r} state {k + 2}: "
                                   f"{len(state.streams)} streams; the trainer handles one")
            mixes = state.streams[0].mixtures
            self.n_mix.append(len(mixes))
            if not any(float(_F32(m.weight)) > MINMIX for m in mixes):
                raise GaitkitError(f"{tool}: model {hmm.name!r} state {k + 2}: every "
                                   "mixture component is defunct (weight <= 1e-5)")
            for m, mix in enumerate(mixes):
                where = seen.setdefault(id(mix.gaussian), (k, m))
                if where != (k, m):
                    raise GaitkitError(
                        f"{tool}: model {hmm.name!r}: state {k + 2} mix {m + 1} shares its "
                        f"Gaussian with state {where[0] + 2} mix {where[1] + 1}; HRest on "
                        "mixture states re-estimates untied components only")
                self.comps.append((k, m))
                live.append(float(_F32(mix.weight)) > MINMIX)
        self.live = np.asarray(live, dtype=bool)


def _forward_backward(log_b, lengths, log_trans):
    """HRest's SetAlpha and SetBeta on a batch of padded segments.

    Parameters
    ----------
    log_b : ndarray, shape (S, L, E)
        The float32 state outputs (padding beyond each length unused).
    lengths : ndarray of int, shape (S,)
    log_trans : ndarray, shape (E + 2, E + 2)
        Float32 log transitions (LZERO for none).

    Returns
    -------
    log_alpha, log_beta, log_pred : ndarray, shape (S, L, E)
        ``log_pred[:, t, j]`` is ``log sum_i alpha_i(t-1) a_ij`` (``log a_1j``
        at t = 0): the forward recursion before the output.
    log_fwd, log_bwd : ndarray, shape (S,)
        The segment's log probability from each pass.
    """
    s_n, l_max, e = log_b.shape
    a = log_trans
    inner = a[1:-1, 1:-1]
    arcs = inner > _LSMALL
    log_alpha = np.full((s_n, l_max, e), _LZERO)
    log_pred = np.full((s_n, l_max, e), _LZERO)
    log_pred[:, 0] = a[0, 1:-1]
    log_alpha[:, 0] = np.where(a[0, 1:-1] < _LSMALL, _LZERO, a[0, 1:-1] + log_b[:, 0])
    for t in range(1, l_max):
        x = np.full((s_n, e), _LZERO)
        for i in range(e):
            term = log_alpha[:, t - 1, i][:, None] + inner[i][None, :]
            x = np.where(arcs[i][None, :], _log_add(x, term), x)
        log_pred[:, t] = x
        log_alpha[:, t] = x + log_b[:, t]
    last = lengths - 1
    rows = np.arange(s_n)
    log_fwd = np.full(s_n, _LZERO)
    for i in range(e):
        if a[i + 1, -1] > _LSMALL:
            log_fwd = _log_add(log_fwd, log_alpha[rows, last, i] + a[i + 1, -1])
    log_beta = np.full((s_n, l_max, e), _LZERO)
    log_beta[rows, last] = a[1:-1, -1]
    for t in range(l_max - 2, -1, -1):
        active = t < last
        if not active.any():
            continue
        new = np.full((s_n, e), _LZERO)
        for j in range(e):
            x = log_b[:, t + 1, j] + log_beta[:, t + 1, j]
            term = x[:, None] + inner[:, j][None, :]
            new = np.where(arcs[:, j][None, :], _log_add(new, term), new)
        log_beta[:, t] = np.where(active[:, None], new, log_beta[:, t])
    log_bwd = np.full(s_n, _LZERO)
    for j in range(e):
        if a[0, j + 1] > _LSMALL:
            log_bwd = _log_add(log_bwd, log_beta[:, 0, j] + a[0, j + 1] + log_b[:, 0, j])
    return log_alpha, log_beta, log_pred, log_fwd, log_bwd


class _Batch:
    """The segments, stacked and padded once for all iterations."""

    def __init__(self, segments):
        self.lengths = np.array([s.shape[0] for s in segments], dtype=np.intp)
        self.x32 = np.concatenate([np.asarray(s).astype(_F32) for s in segments])
        self.starts = np.concatenate([[0], np.cumsum(self.lengths)[:-1]])
        l_max = int(self.lengths.max())
        # (segment, frame) of every frame of the concatenation, and the padded index
        self.seg_of = np.repeat(np.arange(len(segments)), self.lengths)
        self.t_of = np.arange(self.x32.shape[0]) - self.starts[self.seg_of]
        self.valid = np.arange(l_max)[None, :] < self.lengths[:, None]

    def pad(self, values):
        """(T_all, ...) frame values -> (S, L, ...) padded with 0."""
        out = np.zeros(self.valid.shape + values.shape[1:])
        out[self.seg_of, self.t_of] = values
        return out


def _state_outputs(hmm, log_comp):
    """SetOutP: each state's float32 output from its live components.

    Returns
    -------
    ndarray, shape (T, E)
    """
    t_len = log_comp.shape[0]
    log_b = np.empty((t_len, len(hmm.states)))
    col = 0
    for k, state in enumerate(hmm.states):
        total = np.full(t_len, _LZERO)
        for mix in state.streams[0].mixtures:
            w = float(_F32(mix.weight))
            if w > MINMIX:
                total = _log_add(total, math.log(w) + log_comp[:, col]).astype(_F32) \
                    .astype(np.float64)
            col += 1
        log_b[:, k] = total
    return log_b


def _occupancies(hmm, layout, batch, log_comp, fb, log_prob):
    """Each live component's occupancy at every frame (UpStreamCounts).

    Returns
    -------
    ndarray, shape (T_all, G)
        0 where HTK adds nothing (dead component, log below MINEARG).
    """
    log_alpha, log_beta, log_pred = fb
    seg, t = batch.seg_of, batch.t_of
    pr = log_prob[seg]
    occ = np.zeros((batch.x32.shape[0], len(layout.comps)))
    for g, (k, m) in enumerate(layout.comps):
        if not layout.live[g]:
            continue
        if layout.n_mix[k] == 1:
            log_r = log_alpha[seg, t, k] + log_beta[seg, t, k] - pr
        else:
            w32 = _F32(math.log(float(_F32(hmm.states[k].streams[0].mixtures[m].weight))))
            term = (log_comp[:, g].astype(_F32) + w32).astype(np.float64)
            pred = log_pred[seg, t, k]
            log_r = np.where(pred > _LSMALL, pred + ((term + log_beta[seg, t, k]) - pr), pred)
        with np.errstate(under="ignore"):
            occ[:, g] = np.where(log_r > _MIN_EARG, np.exp(log_r), 0.0)
    return occ


def _transition_counts(batch, log_b, fb, log_prob, log_trans):
    """SetOccr and UpTranCounts of every segment.

    Returns
    -------
    state_occ : ndarray, shape (S, E)
        Float32 occupancy of each state in each segment.
    entry : ndarray, shape (S, E)
        Counts of the entry arcs (0 where there is none).
    inner : ndarray, shape (S, E, E)
    exit_ : ndarray, shape (S, E)
    """
    log_alpha, log_beta, _ = fb
    a = log_trans
    s_n, l_max, e = log_b.shape
    lengths = batch.lengths
    rows = np.arange(s_n)
    pr = log_prob
    total = np.full((s_n, e), _LZERO)
    for t in range(l_max):
        here = (t < lengths)[:, None]
        total = np.where(here, _log_add(total, log_alpha[:, t] + log_beta[:, t]), total)
    x = total - pr[:, None]
    with np.errstate(under="ignore"):
        state_occ = np.where(x > _MIN_EARG, np.exp(x), 0.0).astype(_F32)
    x = a[0, 1:-1][None, :] + log_b[:, 0] + log_beta[:, 0] - pr[:, None]
    with np.errstate(under="ignore"):
        entry = np.where((a[0, 1:-1][None, :] > _LSMALL) & (x > _MIN_EARG), np.exp(x), 0.0)
    inner_a = a[1:-1, 1:-1]
    arcs = inner_a > _LSMALL
    acc = np.full((s_n, e, e), _LZERO)
    for t in range(l_max - 1):
        here = (t < lengths - 1)[:, None, None]
        term = (log_alpha[:, t][:, :, None] + inner_a[None]) + log_b[:, t + 1][:, None, :] \
            + log_beta[:, t + 1][:, None, :]
        acc = np.where(here, _log_add(acc, term), acc)
    x = acc - pr[:, None, None]
    with np.errstate(under="ignore"):
        inner = np.where(arcs[None] & (x > _MIN_EARG), np.exp(x), 0.0)
    x = a[1:-1, -1][None, :] + log_alpha[rows, lengths - 1] - pr[:, None]
    with np.errstate(under="ignore"):
        exit_ = np.where((a[1:-1, -1][None, :] > _LSMALL) & (x > _MIN_EARG), np.exp(x), 0.0)
    return state_occ, entry, inner, exit_


def _accumulate(layout, batch, means32, occ, full, flags):
    """The float32 component accumulators, frame by frame in HTK's order.

    Returns
    -------
    comp_occ : ndarray, shape (G,)
    sum_x : ndarray, shape (G, n)
    sum_xx : ndarray, shape (G, n) or (G, n (n + 1) / 2) (lower triangle,
        row-major)
    """
    g_n = len(layout.comps)
    n = batch.x32.shape[1]
    comp_occ = np.zeros(g_n, dtype=_F32)
    sum_x = np.zeros((g_n, n), dtype=_F32)
    rows, cols = np.tril_indices(n)
    sum_xx = np.zeros((g_n, rows.size if full else n), dtype=_F32)
    used = np.flatnonzero(occ.any(axis=1))
    for f in used:
        y = occ[f]
        z = batch.x32[f][None, :] - means32                       # float32, (G, n)
        comp_occ = _add32(comp_occ, y)
        if "m" in flags:
            sum_x = _add32(sum_x, z * y[:, None])
        if "v" in flags:
            zz = z[:, rows] * z[:, cols] if full else z * z        # float32 products
            sum_xx = _add32(sum_xx, zz * y[:, None])
    return comp_occ, sum_x, sum_xx


def _weight_occupancy(layout, batch, occ):
    """Each state's float32 weight divisor: its components' occupancies
    added segment by segment, component by component, frame by frame."""
    e = len(layout.n_mix)
    total = np.zeros(e, dtype=_F32)
    state_of = np.array([k for k, _ in layout.comps])
    for a, length in zip(batch.starts, batch.lengths):
        block = occ[a:a + length]
        for g in range(len(layout.comps)):
            k = state_of[g]
            for y in block[:, g]:
                if y != 0.0:
                    total[k] = _F32(float(total[k]) + float(y))
    return total


def _rest_transitions(hmm, tran32, occ32, tool):
    """RestTransP in float32: each row's counts over its occupancy, renormalised."""
    n = hmm.num_states
    new = np.zeros((n, n))
    for i in range(n - 1):
        occ_i = occ32[i]
        if occ_i == 0.0:
            raise GaitkitError(f"{tool}: {hmm.name}: zero occupation count of state {i + 1} "
                               "(HRest's RestTransP)")
        x = (tran32[i, 1:] / occ_i).astype(_F32)
        total = _F32(0.0)
        for v in x:
            total = _F32(total + v)
        new[i, 1:] = (x / total).astype(_F32)
    hmm.trans_mat = new


def _rest_component(g, where, mean32, sum_x, sum_xx, occ32, *, flags, var_floor, tool,
                    report):
    """RestMean and RestCoVar of one component in float32.

    Returns
    -------
    bool
        False when a variance fell below zero (HTK's defunct mixture).
    """
    n = mean32.size
    new = (mean32 + (sum_x / occ32).astype(_F32)).astype(_F32) if "m" in flags else mean32
    if "v" in flags:
        d = (new - mean32).astype(_F32)
        floor = np.zeros(n, dtype=_F32) if var_floor is None else np.broadcast_to(
            np.asarray(var_floor, dtype=np.float64).astype(_F32), (n,))
        if g.is_full:
            rows, cols = np.tril_indices(n)
            cov = np.zeros((n, n), dtype=_F32)
            cov[rows, cols] = ((sum_xx / occ32).astype(_F32)
                               - (d[rows] * d[cols]).astype(_F32)).astype(_F32)
            cov[cols, rows] = cov[rows, cols]
            diag = np.diag(cov).copy()
            cov[np.diag_indices(n)] = np.where(diag < floor, floor, diag)
            try:
                inv, ridge = invert_covariance(cov.astype(np.float64),
                                               None if var_floor is None
                                               else floor.astype(np.float64))
            except np.linalg.LinAlgError:
                raise GaitkitError(f"{tool}: {where}: the covariance cannot be inverted "
                                   "even when regularised") from None
            if ridge:
                report.append((where, ridge))
                warnings.warn(regularised_message(tool, where, ridge,
                                                  floor_given=var_floor is not None),
                              GaitkitWarning, stacklevel=4)
            g.inv_covar = inv
        else:
            var = ((sum_xx / occ32).astype(_F32) - (d * d).astype(_F32)).astype(_F32)
            var = np.where(var < floor, floor, var)
            bad = np.flatnonzero(var < 0.0)
            if bad.size:
                # HTK stops at the first negative variance: those before it are kept
                kept = g.variance.copy()
                kept[:bad[0]] = var[:bad[0]]
                g.variance = kept
                g.mean = new.astype(np.float64)
                return False
            g.variance = var.astype(np.float64)
    g.mean = new.astype(np.float64)
    return True


def rest_mixtures(model_set, name, segments, result, *, var_floor=None, max_iter=20,
                  epsilon=1e-4, flags=frozenset("tmv"), weight_floor=None, say=None,
                  tool="HRest"):
    """HRest's Baum-Welch iterations on one model with mixture states (in place).

    HTK's float32 arithmetic and order are followed (module notes); the
    average log probability per example and the stopping test are those
    of :func:`gaitkit.train.hrest.hrest`.

    Parameters
    ----------
    model_set : ModelSet
        Holding the model `name` (and its macros).
    name : str
    segments : list of ndarray, shape (T_k, n)
    result : HRestResult
        Filled in and returned.
    var_floor : ndarray, shape (n,), or float, optional
        ``varFloor1`` (default none: the minimum variance 0).
    max_iter, epsilon : ``-i``, ``-e``
    flags : frozenset of str
        ``-u``: ``t m v w``.
    weight_floor : float, optional
        HRest ``-w``, in units of MINMIX.
    say : callable(str), optional
        Trace lines.

    Returns
    -------
    HRestResult

    Raises
    ------
    GaitkitError
        No usable segment, a zero occupation count (HTK stops there too),
        tied components, or more than one stream.
    """
    say = say or (lambda s: None)
    hmm = model_set[name]
    layout = _Layout(hmm, tool)
    batch = _Batch(segments)
    full = any(m.gaussian.is_full for st in hmm.states for m in st.streams[0].mixtures)
    floor32 = float(_F32(MINMIX * (weight_floor or 0.0)))
    gaussians = [hmm.states[k].streams[0].mixtures[m].gaussian for k, m in layout.comps]
    old_p, it, converged = None, 0, False
    while True:
        it += 1
        log_trans = _log_trans32(hmm.trans_mat)
        log_comp = np.full((batch.x32.shape[0], len(gaussians)), _LZERO)
        live = np.flatnonzero(layout.live)
        log_comp[:, live] = htk_log_likelihoods([gaussians[g] for g in live], batch.x32)
        log_b = _state_outputs(hmm, log_comp)
        log_b_pad = batch.pad(log_b)
        log_alpha, log_beta, log_pred, log_fwd, log_bwd = _forward_backward(
            log_b_pad, batch.lengths, log_trans)
        usable = log_fwd > _LSMALL
        # HTK keeps the segment's probability in float32 (LogFloat)
        log_prob = ((log_fwd + log_bwd) / 2.0).astype(_F32).astype(np.float64)
        total32, used = _F32(0.0), 0
        for s in range(len(segments)):
            if usable[s]:
                total32 = _F32(total32 + _F32(log_prob[s]))
                used += 1
            else:
                say(f"Example {s + 1} skipped")
        if used == 0:
            raise GaitkitError(f"{tool}: no usable training examples of {name!r}")
        fb = (log_alpha, log_beta, log_pred)
        occ = _occupancies(hmm, layout, batch, log_comp, fb, log_prob)
        occ[~usable[batch.seg_of]] = 0.0
        means32 = np.stack([g.mean for g in gaussians]).astype(_F32)
        comp_occ, sum_x, sum_xx = _accumulate(layout, batch, means32, occ, full, flags)
        regularised = []
        if "t" in flags:
            state_occ, entry, inner, exit_ = _transition_counts(batch, log_b_pad, fb,
                                                                log_prob, log_trans)
            n = hmm.num_states
            tran32 = np.zeros((n, n), dtype=_F32)
            occ32 = np.zeros(n, dtype=_F32)
            for s in np.flatnonzero(usable):
                occ32[1:-1] = (occ32[1:-1] + state_occ[s]).astype(_F32)
                for j in range(n - 2):
                    if entry[s, j] != 0.0:
                        tran32[0, j + 1] = _F32(float(tran32[0, j + 1]) + entry[s, j])
                        occ32[0] = _F32(float(occ32[0]) + entry[s, j])
                tran32[1:-1, 1:-1] = _add32(tran32[1:-1, 1:-1], inner[s])
                tran32[1:-1, -1] = _add32(tran32[1:-1, -1], exit_[s])
            _rest_transitions(hmm, tran32, occ32, tool)
        weight_occ = _weight_occupancy(layout, batch, occ) if "w" in flags else None
        col = 0
        # HRest's RestStream (and so its FloorMixes) runs only with m, v or w
        for k, state in enumerate(hmm.states if {"m", "v", "w"} & flags else ()):
            mixes = state.streams[0].mixtures
            cols = range(col, col + len(mixes))
            col += len(mixes)
            if "w" in flags:
                if not weight_occ[k] > 0:
                    raise GaitkitError(f"{tool}: {name}[{k + 2}]: zero weight occupation "
                                       "count (HRest's RestMixWeights)")
                for mix, g in zip(mixes, cols):
                    x = _F32(comp_occ[g] / weight_occ[k])
                    if x > 1.0:
                        raise GaitkitError(f"{tool}: {name}[{k + 2}] mix {g - cols[0] + 1}: "
                                           f"a mixture weight came out above 1 ({x:.5f})")
                    mix.weight = float(x) if x > MINMIX else 0.0
            for mix, g in zip(mixes, cols):
                if not (mix.weight > MINMIX and {"m", "v"} & flags):
                    continue
                where = f"{name}[{k + 2}] mix {g - cols[0] + 1}"
                if comp_occ[g] == 0.0:
                    raise GaitkitError(f"{tool}: {where}: zero occupation count (HRest's "
                                       "RestMean)")
                ok = _rest_component(mix.gaussian, where, means32[g], sum_x[g], sum_xx[g],
                                     comp_occ[g], flags=flags, var_floor=var_floor, tool=tool,
                                     report=regularised)
                if not ok:
                    if len(mixes) == 1:
                        raise GaitkitError(f"{tool}: {where}: a variance came out negative "
                                           "(zero covariance; give a variance floor)")
                    warnings.warn(f"{tool}: {where}: a variance came out negative; the "
                                  "component is defunct (weight 0)", GaitkitWarning,
                                  stacklevel=2)
                    mix.weight = 0.0
            if len(mixes) > 1:
                # HRest floors (and renormalises) every such state, -w or not
                floored = floor_mixes([mx.weight for mx in mixes], floor32, tool=tool)
                for mix, value in zip(mixes, floored):
                    mix.weight = float(value)
        # HTK holds the parameters in float32; with "v", FixAllGConsts gives
        # every live component the GCONST of its new (co)variance
        for k, state in enumerate(hmm.states):
            for mix in state.streams[0].mixtures:
                g = mix.gaussian
                if "v" in flags and mix.weight > MINMIX:
                    _round_as_htk(g)
                else:
                    g.mean = g.mean.astype(_F32).astype(np.float64)
        layout.live = np.array([float(_F32(hmm.states[k].streams[0].mixtures[m].weight))
                                > MINMIX for k, m in layout.comps])
        result.regularised += regularised
        new_p = float(_F32(total32 / _F32(used)))
        converged = record_iteration(result, it, new_p, used, old_p, epsilon, say)
        old_p = new_p
        if converged or it >= max_iter:
            break
    return finish_estimation(result, converged, it, say)
