"""HInit: initialise one model from the segments labelled with its name.

The algorithm (HTK's, fixtures README quirks 5 and 6):

1. *Uniform segmentation*: in a segment of L frames, frame ``j`` (1-based)
   goes to emitting state ``(int)((float)(j - 1) / ((float)L / (float)E)) + 2``
   (float32 arithmetic); each state's mean and covariance are the ML
   estimates of its frames, variances floored by the variance floor.  The
   transitions are left as the prototype's.
2. Up to ``max_iter`` iterations of *segmental k-means*: every segment is
   Viterbi-aligned with the current model (ties to the lower previous
   state), the aligned frames are counted, and the model updated (means,
   variances, transition counts renormalised per row) -- unless the
   float32 average log probability per segment changed by less than
   ``epsilon`` (absolute), in which case the previous model is kept and
   the iterations stop.

The default minimum variance, without a ``varFloor1`` macro, is 1e-2
(HInit's ``-v``).

A model whose states have several mixture components (one stream) is
trained as HTK 3.4.1's HInit does (:func:`uniform_mixtures` and the
iterations of ``_hinit_mixtures``):

* the uniform segmentation's frames of a state are split by HTK's linear
  clustering (:mod:`gaitkit.train.kmeans`) into one cluster per
  component: weights ``size / frames``, the cluster means and
  covariances (a full covariance's floor lands on the diagonal of its
  *inverse*, as in HTK); the weights are then floored (``-w``) and
  renormalised;
* each iteration Viterbi-aligns the segments with the mixture output
  ``log sum_m w_m N_m`` (components of weight above MINMIX) and gives
  every frame to the component of its state with the highest ``log N``
  (weights not counted, zero-weight components included), computed in
  float32 in HTK's order (:func:`~gaitkit.train.mixture.htk_log_likelihoods`);
* the update: weights ``frames of m / frames of the state`` (no MINMIX
  rounding), floored at ``-w`` times MINMIX; means and covariances of the
  components that got frames (a component with none keeps them, weight
  0; :attr:`HInitResult.empty`); transitions renormalised per row.

HTK's float32 arithmetic is followed throughout (the Viterbi scores and
their average, the state outputs' LAdd, the frame-by-frame float32
accumulators, UpMeans/UpVars, parameters held in float32, a full
GCONST from the Cholesky factor HTK inverts), so that the frames' hard
decisions are HTK's: on the fixtures of ``tests/fixtures/hinit_mix`` the
MMFs written are byte-identical to HTK's.

A state with no frame aligned is an error (HTK's "UpWeights: zero occ"),
so is a state whose frames cannot make clusters of three frames each, and
a full-covariance component with no more frames than dimensions (its
covariance is singular; HTK stops with "CovInvert: not invertible").  A
covariance from more frames that is too ill-conditioned to be written
is regularised, as for single Gaussians (HTK stops there as well).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from gaitkit.errors import GaitkitError, GaitkitWarning
from gaitkit.hmm import ModelSet
from gaitkit.hmm.model import LOG_2PI
from gaitkit.htk.args import switch
from gaitkit.train.driver import PrototypeOptions, check_covariances, finish_estimation, \
    flag_words, load_segments, model_summary, say_regularised, start_prototype_run, \
    update_flags_switch
from gaitkit.train.forward_backward import GaussianScorer, viterbi
from gaitkit.train.kmeans import flat_cluster
from gaitkit.train.mixture import MINMIX, floor_mixes, htk_log_likelihoods
from gaitkit.train.stats import Accumulators
from gaitkit.train.covariance import invert_covariance, regularised_message
from gaitkit.train.update import UpdateReport, update_model_set, update_transitions

__all__ = ["HInitResult", "uniform_states", "uniform_segmentation", "uniform_mixtures",
           "hinit", "DEFAULT_MIN_VAR", "HInitOptions", "run"]

#: HInit's default minimum variance (``-v``) when no varFloor1 is loaded.
DEFAULT_MIN_VAR = 1e-2


def _state_names(hmm):
    """How each emitting state of `hmm` is named in error messages."""
    return [f"model {hmm.name!r} state {k + 2}" for k in range(len(hmm.states))]


@dataclass
class HInitResult:
    """The course of an HInit run.

    Attributes
    ----------
    avg_log_probs : list of float
        Average (over segments) best-path log probability of each iteration,
        float32 like HTK's log.
    changes : list of float
    converged : bool
    iterations : int
        The iteration counter HTK prints in "converged/aborted at iteration N".
    updates : int
        Parameter updates applied (the uniform segmentation not counted).
    regularised : list of (str, float)
        Full covariances that needed a ridge, with its scale.
    empty : list of (int, str)
        Mixture components that were no frame's best component in an
        update (the update's number, the component): left unchanged, and
        weight 0 with ``w``.
    """
    avg_log_probs: list = field(default_factory=list)
    changes: list = field(default_factory=list)
    converged: bool = False
    iterations: int = 1
    updates: int = 0
    regularised: list = field(default_factory=list)
    empty: list = field(default_factory=list)


def uniform_states(length: int, n_emitting: int) -> np.ndarray:
    """HInit's uniform state assignment of a segment (0-based emitting states).

    Parameters
    ----------
    length : int
        Frames in the segment (>= n_emitting).
    n_emitting : int

    Returns
    -------
    ndarray of int, shape (length,)
    """
    per_state = np.float32(np.float32(length) / np.float32(n_emitting))
    j = np.arange(length, dtype=np.float32)
    return (j / per_state).astype(np.int64)


def _single_set(model_set, hmm):
    return ModelSet(model_set.options, {hmm.name: hmm}, model_set.macros)


def uniform_segmentation(hmm, segments, *, var_floor, flags=frozenset("mvt"),
                         tool="HInit"):
    """Step 1 of HInit: per-state ML estimates from a uniform segmentation.

    Updates `hmm` in place (means if ``"m"`` in `flags`, covariances if
    ``"v"``).  Returns the list of regularised states (full covariance).
    """
    e = len(hmm.states)
    buckets = [[] for _ in range(e)]
    for seg in segments:
        st = uniform_states(seg.shape[0], e)
        for k in range(e):
            buckets[k].append(seg[st == k])
    regularised = []
    for k, state in enumerate(hmm.states):
        g = state.gaussian
        x = np.concatenate(buckets[k]).astype(np.float64)
        if x.shape[0] == 0:
            warnings.warn(f"{tool}: state {k + 2} of {hmm.name!r} got no frames; left unchanged",
                          GaitkitWarning, stacklevel=3)
            continue
        mean = x.mean(axis=0)
        z = x - mean
        floor = None if var_floor is None else np.broadcast_to(
            np.asarray(var_floor, dtype=np.float64), (g.dim,))
        if "v" in flags:
            if g.is_full:
                cov = z.T @ z / x.shape[0]
                if floor is not None:
                    d = np.diag(cov).copy()
                    cov[np.diag_indices_from(cov)] = np.maximum(d, floor)
                try:
                    inv, ridge = invert_covariance(cov, floor)
                except np.linalg.LinAlgError:
                    warnings.warn(f"{tool}: {hmm.name}[{k + 2}]: covariance from "
                                  f"{x.shape[0]} frames cannot be inverted even when "
                                  "regularised; left unchanged", GaitkitWarning, stacklevel=3)
                    inv, ridge = g.inv_covar, 0.0
                if ridge:
                    regularised.append((f"{hmm.name}[{k + 2}]", ridge))
                    warnings.warn(regularised_message(tool, f"{hmm.name}[{k + 2}]", ridge,
                                                      floor_given=floor is not None,
                                                      frames=x.shape[0], dims=g.dim),
                                  GaitkitWarning, stacklevel=3)
                g.inv_covar = inv
            else:
                var = np.mean(z * z, axis=0)
                if floor is not None:
                    var = np.maximum(var, floor)
                if not np.all(var > 0):
                    warnings.warn(f"{tool}: {hmm.name}[{k + 2}]: zero variance and no floor; "
                                  "variances left unchanged", GaitkitWarning, stacklevel=3)
                else:
                    g.variance = var
        if "m" in flags:
            g.mean = mean
        g.gconst = None
        g.gconst = g.compute_gconst()
    return regularised


def _iteration_change(it, new_p, total_p, epsilon):
    """The change of the average log probability, in single precision as
    HInit keeps it (None at the first iteration), and the stopping test."""
    delta = None if total_p is None else float(np.float32(new_p) - np.float32(total_p))
    return delta, it > 1 and abs(delta) < epsilon


def _say_iteration(result, it, new_p, delta, say):
    """HInit's trace line of iteration `it`; the figures kept in `result`."""
    result.avg_log_probs.append(new_p)
    line = f"Iteration {it}: Average LogP ={new_p:12.5f}"
    if delta is not None:
        result.changes.append(delta)
        line += f"  Change ={delta:12.5f}"
    say(line)


def hinit(model_set, name, segments, *, var_floor=None, max_iter=20, epsilon=1e-4,
          flags=frozenset("tmvw"), min_segments=3, uniform=True, weight_floor=0.0,
          echo=None, tool="HInit", label=None) -> HInitResult:
    """Run HInit on the single model `name` of `model_set` (updated in place).

    Parameters
    ----------
    model_set : ModelSet
    name : str
    segments : list of ndarray, each (L, n)
        From :func:`~gaitkit.train.segments.extract_segments`.
    var_floor : ndarray (n,) or float, optional
        ``varFloor1``; defaults to :data:`DEFAULT_MIN_VAR`.
    max_iter : int
        ``-i``.
    epsilon : float
        ``-e``.
    flags : frozenset
        ``-u``.
    min_segments : int
        ``-m``: fewer segments is an error, as in HTK.
    uniform : bool
        Start with the uniform segmentation (HInit does for a new model).
    weight_floor : float
        ``-w``: the mixture weight floor in units of MINMIX (1e-5).
    echo : callable(str), optional
        Receives the trace lines (HTK's ``-T 1`` output).
    label : str, optional
        The segment label, for messages.

    Raises
    ------
    GaitkitError
        Fewer than `min_segments` segments.
    """
    hmm = model_set[name]
    mixtures = _has_mixtures(hmm)
    if mixtures:
        _check_mixture_model(hmm, tool)
    if var_floor is None:
        var_floor = DEFAULT_MIN_VAR
    if len(segments) < min_segments:
        what = f"label {label!r}" if label is not None else f"model {name!r}"
        raise GaitkitError(f"{tool}: only {len(segments)} training segments of {what} "
                           f"(at least {min_segments} needed, -m)")
    say = echo or (lambda s: None)
    result = HInitResult()
    if mixtures:
        # HTK holds the floor in float32: MINMIX * f
        floor32 = float(np.float32(MINMIX * weight_floor))
        return _hinit_mixtures(hmm, segments, result, var_floor=var_floor, max_iter=max_iter,
                               epsilon=epsilon, flags=flags, weight_floor=floor32,
                               uniform=uniform, say=say, tool=tool)
    if uniform:
        result.regularised += uniform_segmentation(hmm, segments, var_floor=var_floor,
                                                   flags=flags, tool=tool)
    single = _single_set(model_set, hmm)
    e = len(hmm.states)
    total_p = None
    it = 1
    converged = False
    while not converged and it <= max_iter:
        scorer = GaussianScorer([s.gaussian for s in hmm.states], _state_names(hmm))
        log_tm = hmm.log_trans_mat()
        acc = Accumulators.zeros(single)
        st = acc.models[name]
        new_p = 0.0
        for seg in segments:
            x = seg.astype(np.float64)
            lp, states = viterbi(scorer.log_likelihoods(x), log_tm)
            new_p += lp
            for k in range(e):
                sel = states == k
                if not sel.any():
                    continue
                z = x[sel] - st.ref_mean[k]
                st.occ[k] += sel.sum()
                st.gauss_occ[k] += sel.sum()
                st.sum_x[k] += z.sum(axis=0)
                st.sum_xx[k] += (z.T @ z) if st.full else np.sum(z * z, axis=0)
            st.trans[0, states[0] + 1] += 1.0
            np.add.at(st.trans, (states[:-1] + 1, states[1:] + 1), 1.0)
            st.trans[states[-1] + 1, e + 1] += 1.0
            st.occurrences += 1
        new_p = float(np.float32(new_p / len(segments)))
        delta, converged = _iteration_change(it, new_p, total_p, epsilon)
        if not converged:
            rep = update_model_set(single, acc, flags=flags, min_examples=0,
                                   var_floor=var_floor, renormalise=True, tool=tool)
            result.regularised += rep.regularised
            result.updates += 1
        total_p = new_p
        _say_iteration(result, it, new_p, delta, say)
        it += 1
    return finish_estimation(result, converged, it, say)


# ------------------------------------------------------------ mixture states

def _has_mixtures(hmm) -> bool:
    return any(len(stream.mixtures) > 1 for state in hmm.states for stream in state.streams)


def _check_mixture_model(hmm, tool):
    """One stream per state and one covariance kind within each state (HTK 2123)."""
    for k, state in enumerate(hmm.states):
        if len(state.streams) != 1:
            raise GaitkitError(f"{tool}: model {hmm.name!r} state {k + 2} has "
                               f"{len(state.streams)} streams; gaitkit's {tool} trains "
                               "one stream")
        kinds = {mix.gaussian.is_full for mix in state.streams[0].mixtures}
        if len(kinds) != 1:
            raise GaitkitError(f"{tool}: model {hmm.name!r} state {k + 2} mixes diagonal "
                               "and full-covariance components")


def _check_full_frames(frames, dim, part, tool):
    """A full covariance from no more frames than dimensions is singular: stop."""
    if frames <= dim:
        raise GaitkitError(
            f"{tool}: {part}: {frames} frames for a {dim}-dim full covariance, which is "
            "therefore singular (HTK's HInit stops here too: 'CovInvert: not "
            "invertible'); use fewer mixture components or diagonal covariances, or grow "
            "the mixtures with HHEd MU and HERest")


def _round_as_htk(g, cov=None):
    """Hold `g`'s parameters in float32 as HTK does between iterations.

    A full Gaussian's GCONST is HTK's: ``n log(2 pi)`` plus the float32
    log determinant from the Cholesky factor of the covariance HTK
    inverted (`cov`, after an update: CovInvert), or minus that of the
    inverse (after the uniform segmentation: CovDet).
    """
    f32 = np.float32
    g.mean = g.mean.astype(f32).astype(np.float64)
    g.gconst = None
    if not g.is_full:
        g.variance = g.variance.astype(f32).astype(np.float64)
        g.gconst = g.compute_gconst()
        return
    g.inv_covar = g.inv_covar.astype(f32).astype(np.float64)
    source, sign = (g.inv_covar, -1.0) if cov is None else (cov, 1.0)
    try:
        chol = np.linalg.cholesky(source)
    except np.linalg.LinAlgError:
        g.gconst = g.compute_gconst()
        return
    log_det = f32(2.0 * np.sum(np.log(np.diag(chol))))
    g.gconst = float(f32(g.dim * LOG_2PI + sign * float(log_det)))


def uniform_mixtures(hmm, segments, *, var_floor, flags=frozenset("mvwt"), weight_floor=0.0,
                     tool="HInit"):
    """Step 1 of HInit for a model with mixture states (in place).

    Each state's frames of the uniform segmentation (segment by segment, in
    frame order) are split into as many clusters as the state has
    components by HTK's linear clustering
    (:func:`~gaitkit.train.kmeans.flat_cluster`); component ``m`` takes cluster ``m``'s share of the
    frames as its weight (``w``), its centre as mean (``m``) and its
    covariance (``v``): diagonal variances floored by `var_floor`; a full
    covariance is inverted and, as HTK does here, the floor is applied to
    the diagonal of the *inverse*.  The weights are then floored
    (:func:`~gaitkit.train.mixture.floor_mixes`, `weight_floor` already
    times MINMIX).

    Returns the list of regularised components (full covariance).

    Raises
    ------
    GaitkitError
        A state with fewer frames than components, or whose frames cannot
        be split into clusters of at least 3 frames, or a full-covariance
        component with no more frames than dimensions (HTK fails on each).
    """
    e = len(hmm.states)
    pools = [[] for _ in range(e)]
    for seg in segments:
        st = uniform_states(seg.shape[0], e)
        for k in range(e):
            pools[k].append(seg[st == k])
    regularised = []
    for k, state in enumerate(hmm.states):
        mixes = state.streams[0].mixtures
        x = np.concatenate(pools[k]).astype(np.float64)
        full = mixes[0].gaussian.is_full
        where = f"{hmm.name}[{k + 2}]"
        clusters = flat_cluster(x, len(mixes), full=full, where=f"{tool}: {where}")
        floor = None if var_floor is None else np.broadcast_to(
            np.asarray(var_floor, dtype=np.float64), (x.shape[1],))
        for m, mix in enumerate(mixes):
            g = mix.gaussian
            if "w" in flags:
                mix.weight = float(np.float32(clusters.sizes[m] / x.shape[0]))
            if "m" in flags:
                g.mean = clusters.centres[m].copy()
            if "v" in flags:
                cov = clusters.covariances[m]
                if full:
                    part = f"{where} mix {m + 1}"
                    _check_full_frames(int(clusters.sizes[m]), g.dim, part, tool)
                    try:
                        inv, ridge = invert_covariance(cov, floor)
                    except np.linalg.LinAlgError:
                        raise GaitkitError(
                            f"{tool}: {part}: the covariance of {clusters.sizes[m]} frames "
                            "cannot be inverted even when regularised") from None
                    if ridge:
                        regularised.append((part, ridge))
                        warnings.warn(regularised_message(
                            tool, part, ridge, floor_given=floor is not None,
                            frames=int(clusters.sizes[m]), dims=g.dim),
                            GaitkitWarning, stacklevel=3)
                    if floor is not None:
                        d = np.diag(inv).copy()
                        inv[np.diag_indices_from(inv)] = np.where(d < floor, floor, d)
                    g.inv_covar = inv
                else:
                    g.variance = cov if floor is None else np.where(cov < floor, floor, cov)
            _round_as_htk(g)
        for mix, w in zip(mixes, floor_mixes([mix.weight for mix in mixes], weight_floor)):
            mix.weight = float(w)
    return regularised


class _MixtureScorer:
    """The components and states of one model, scored as HTK's HInit does.

    Every component (defunct ones too) is scored with
    :func:`~gaitkit.train.mixture.htk_log_likelihoods`; a state's output is
    ``log sum w_m N_m`` over its components with weight above MINMIX (a
    single-component state: ``log N``, its weight unused).
    """

    def __init__(self, hmm):
        self.gaussians, self.cols, self.log_w = [], [], []
        for state in hmm.states:
            mixes = state.streams[0].mixtures
            cols = []
            for mix in mixes:
                cols.append(len(self.gaussians))
                self.gaussians.append(mix.gaussian)
            self.cols.append(np.asarray(cols, dtype=np.intp))
            if len(mixes) == 1:
                self.log_w.append(np.zeros(1))
            else:
                w = np.array([np.float32(mix.weight) for mix in mixes], dtype=np.float64)
                self.log_w.append(np.where(w > MINMIX, np.log(np.maximum(w, MINMIX)),
                                           -np.inf))

    def score(self, x):
        """Component and state log-likelihoods, as HTK's SOutP computes them.

        A state's output starts at LZERO and adds, component by component,
        the float32 ``log w + log N`` with HTK's LAdd (float64, terms more
        than ``log(1e10)`` below the running total dropped); the result is
        rounded to float32.

        Returns
        -------
        log_comp : ndarray, shape (T, G)
        log_b : ndarray, shape (T, E)
        """
        f32 = np.float32
        log_comp = htk_log_likelihoods(self.gaussians, x)
        log_b = np.empty((x.shape[0], len(self.cols)))
        for k, (cols, log_w) in enumerate(zip(self.cols, self.log_w)):
            if cols.size == 1:
                log_b[:, k] = log_comp[:, cols[0]]
                continue
            total = np.full(x.shape[0], _LZERO)
            for col, lw in zip(cols, log_w):
                if not np.isfinite(lw):
                    continue                      # defunct: not scored
                term = (f32(lw) + log_comp[:, col].astype(f32)).astype(np.float64)
                total = _log_add(total, term)
            log_b[:, k] = total.astype(f32)
        return log_comp, log_b


#: HTK's LZERO, and LAdd's cut-off ``-log(-LZERO)``.
_LZERO = -1.0e10
_MIN_LOG_EXP = -np.log(1.0e10)


def _log_add(x, y):
    """HTK's LAdd, element by element: ``log(e^x + e^y)`` in float64, the
    smaller term dropped when more than ``log(1e10)`` below the larger."""
    hi, lo = np.maximum(x, y), np.minimum(x, y)
    diff = lo - hi
    with np.errstate(over="ignore", under="ignore"):
        out = hi + np.log1p(np.exp(diff))
    out = np.where(diff < _MIN_LOG_EXP, hi, out)
    return np.where(out < -0.5e10, _LZERO, out)


def _viterbi_float32(log_b, log_trans):
    """HInit's ViterbiAlign in float32 (HTK's LogFloat): log probability and
    0-based state sequence of the best path, ties to the lower previous
    state (see :func:`~gaitkit.train.forward_backward.viterbi`)."""
    f32 = np.float32
    lb = np.asarray(log_b).astype(f32)
    lt = np.asarray(log_trans).astype(f32)
    lt = np.where(lt < -0.5e10, f32(-np.inf), lt)
    t_len, e = lb.shape
    inner = lt[1:-1, 1:-1]
    delta = lt[0, 1:-1] + lb[0]
    back = np.zeros((t_len, e), dtype=np.intp)
    cols = np.arange(e)
    for t in range(1, t_len):
        cand = delta[:, None] + inner
        back[t] = np.argmax(cand, axis=0)
        delta = cand[back[t], cols] + lb[t]
    final = delta + lt[1:-1, -1]
    last = int(np.argmax(final))
    if not np.isfinite(final[last]):
        raise GaitkitError("HInit: no Viterbi path through a segment (HTK: ViterbiAlign: "
                           "No path found)")
    states = np.empty(t_len, dtype=np.intp)
    states[-1] = last
    for t in range(t_len - 1, 0, -1):
        states[t - 1] = back[t, states[t]]
    return final[last], states


@dataclass
class _MixtureCounts:
    """Hard counts of one iteration: frames per state and component, sums."""
    trans: np.ndarray
    state_occ: np.ndarray
    comp_occ: list
    ref_mean: list
    sum_x: list
    sum_xx: list

    @classmethod
    def zeros(cls, hmm):
        comp_occ, ref, sx, sxx = [], [], [], []
        for state in hmm.states:
            mixes = state.streams[0].mixtures
            means = np.stack([mix.gaussian.mean for mix in mixes]).astype(np.float64)
            m_n, n = means.shape
            full = mixes[0].gaussian.is_full
            comp_occ.append(np.zeros(m_n))
            ref.append(means)
            sx.append(np.zeros((m_n, n)))
            sxx.append(np.zeros((m_n, n, n)) if full else np.zeros((m_n, n)))
        n_states = hmm.num_states
        return cls(np.zeros((n_states, n_states)), np.zeros(len(hmm.states)),
                   comp_occ, ref, sx, sxx)


def _count_frames(counts, x, states, log_comp, scorer):
    """Add the aligned frames: each to its state and its best component.

    The best component is the one of highest ``log N`` (weights not
    counted, defunct components included; the first of equal ones), as
    HInit's FindBestMixes chooses it.

    Parameters
    ----------
    counts : _MixtureCounts
    x : ndarray, shape (T, n)
        The frames of all segments.
    states : ndarray of int, shape (T,)
        Their aligned emitting state (0-based).
    log_comp : ndarray, shape (T, G)
    scorer : _MixtureScorer
    """
    for k, cols in enumerate(scorer.cols):
        sel = np.flatnonzero(states == k)
        if sel.size == 0:
            continue
        counts.state_occ[k] += sel.size
        best = np.argmax(log_comp[np.ix_(sel, cols)], axis=1) if cols.size > 1 \
            else np.zeros(sel.size, dtype=np.intp)
        for m in np.unique(best):
            rows = x[sel[best == m]]
            # HTK's accumulators are float32, added to frame by frame
            z = rows.astype(np.float32) - counts.ref_mean[k][m].astype(np.float32)
            counts.comp_occ[k][m] += rows.shape[0]
            counts.sum_x[k][m] += _sum_float32(z)
            if counts.sum_xx[k].ndim == 3:
                counts.sum_xx[k][m] += _sum_outer_float32(z)
            else:
                counts.sum_xx[k][m] += _sum_float32(z * z)


def _sum_float32(rows):
    """The float32 running sum of `rows` over the first axis, in order."""
    total = np.zeros(rows.shape[1:], dtype=np.float32)
    for row in rows:
        total += row
    return total.astype(np.float64)


def _sum_outer_float32(rows):
    """The float32 running sum of the outer products of `rows`, in order
    (one (n, n) product at a time: no (T, n, n) array)."""
    n = rows.shape[1]
    total = np.zeros((n, n), dtype=np.float32)
    product = np.empty((n, n), dtype=np.float32)
    for row in rows:
        np.multiply(row[:, None], row[None, :], out=product)
        total += product
    return total.astype(np.float64)


def _count_transitions(counts, states):
    """Add one segment's state sequence (entry, steps, exit) to the counts."""
    e = len(counts.state_occ)
    counts.trans[0, states[0] + 1] += 1.0
    np.add.at(counts.trans, (states[:-1] + 1, states[1:] + 1), 1.0)
    counts.trans[states[-1] + 1, e + 1] += 1.0


class _TransStats:
    """What :func:`~gaitkit.train.update.update_transitions` reads."""

    def __init__(self, trans, occ):
        self.trans, self.occ = trans, occ


def _update_component(g, where, ref, occ, sx, sxx, *, flags, var_floor, report, tool):
    """HInit's UpMeans and UpVars for one component, in float32 as HTK.

    ``mu = ref + sx / occ``; ``var = sxx / occ - (mu - ref)^2`` (outer
    products for a full covariance), its diagonal floored by `var_floor`;
    a full covariance is then inverted (regularised, with a warning, when
    it would not stay positive definite once written; see
    :func:`~gaitkit.train.covariance.invert_covariance`).  `ref` is the
    mean the sums were taken around.

    Returns the float32 full covariance that was inverted (None when
    regularised, diagonal, or not updated): HTK's GCONST comes from it.
    """
    f32 = np.float32
    occ32 = f32(occ)
    old = ref.astype(f32)
    new = (old + (sx.astype(f32) / occ32)).astype(f32) if "m" in flags else old
    if "v" in flags:
        d = (new - old).astype(f32)
        floor = None if var_floor is None else np.broadcast_to(
            np.asarray(var_floor, dtype=np.float64).astype(f32), (g.dim,))
        if g.is_full:
            cov = ((sxx.astype(f32) / occ32) - np.outer(d, d).astype(f32)).astype(f32)
            if floor is not None:
                diag = np.diag(cov).copy()
                cov[np.diag_indices_from(cov)] = np.where(diag < floor, floor, diag)
            try:
                inv, ridge = invert_covariance(cov.astype(np.float64),
                                               None if floor is None else floor.astype(np.float64))
            except np.linalg.LinAlgError:
                raise GaitkitError(f"{tool}: {where}: the covariance of {int(occ)} frames "
                                   "cannot be inverted even when regularised") from None
            if ridge:
                report.regularised.append((where, ridge))
                warnings.warn(regularised_message(tool, where, ridge,
                                                  floor_given=floor is not None),
                              GaitkitWarning, stacklevel=5)
            g.inv_covar = inv
            g.mean = new.astype(np.float64)
            return None if ridge else cov.astype(np.float64)
        else:
            var = ((sxx.astype(f32) / occ32) - d * d).astype(f32)
            if floor is not None:
                var = np.where(var < floor, floor, var)
            if not np.all(var > 0):
                raise GaitkitError(f"{tool}: {where}: a variance is zero or negative and "
                                   "there is no variance floor")
            g.variance = var.astype(np.float64)
    g.mean = new.astype(np.float64)
    return None


def _update_mixture_model(hmm, counts, *, flags, var_floor, weight_floor, tool, result):
    """HInit's UpdateParameters for a model with mixture states (in place).

    Weights (``w``, states with several components): frames of the
    component over frames of the state, then floored with ``-w``; the
    means and covariances (``m``, ``v``) of every component that got
    frames (:func:`_update_component`);
    a component that got none keeps its mean and covariance and (with
    ``w``) gets weight 0, which takes it out of the state's output until
    it is again some frame's best component.  Transitions (``t``): the
    counts renormalised per row.
    """
    report = UpdateReport()
    seen = set()
    for k, state in enumerate(hmm.states):
        mixes = state.streams[0].mixtures
        if len(mixes) > 1 and "w" in flags:
            occ32 = np.float32(counts.state_occ[k])
            if not occ32 > 0:
                raise GaitkitError(f"{tool}: {hmm.name}[{k + 2}]: no frame was aligned to "
                                   "the state; its mixture weights cannot be updated "
                                   "(HTK: UpWeights: zero occ)")
            x = (counts.comp_occ[k].astype(np.float32) / occ32).astype(np.float32)
            if weight_floor > 0.0:
                x = floor_mixes(x, weight_floor)
            for mix, value in zip(mixes, x):
                mix.weight = float(value)
        if not ({"m", "v"} & flags):
            continue
        for m, mix in enumerate(mixes):
            g = mix.gaussian
            if id(g) in seen:
                continue
            seen.add(id(g))
            where = f"{hmm.name}[{k + 2}] mix {m + 1}"
            if counts.comp_occ[k][m] <= 0.0:
                result.empty.append((result.updates + 1, where))
                continue
            if g.is_full and "v" in flags:
                _check_full_frames(int(counts.comp_occ[k][m]), g.dim, where, tool)
            cov = _update_component(g, where, counts.ref_mean[k][m], counts.comp_occ[k][m],
                                    counts.sum_x[k][m], counts.sum_xx[k][m], flags=flags,
                                    var_floor=var_floor, report=report, tool=tool)
            _round_as_htk(g, cov)
    if "t" in flags:
        update_transitions([(hmm, _TransStats(counts.trans, counts.state_occ))],
                           renormalise=True, report=report, tool=tool, stacklevel=4)
    result.regularised += report.regularised


def _hinit_mixtures(hmm, segments, result, *, var_floor, max_iter, epsilon, flags,
                    weight_floor, uniform, say, tool):
    """HInit's segmental k-means on a model with mixture states (in place)."""
    if uniform:
        result.regularised += uniform_mixtures(hmm, segments, var_floor=var_floor,
                                               flags=flags, weight_floor=weight_floor,
                                               tool=tool)
    total_p = None
    it = 1
    converged = False
    # all segments scored in one call per iteration, then split
    frames = np.concatenate([seg.astype(np.float64) for seg in segments])
    bounds = np.cumsum([0] + [seg.shape[0] for seg in segments])
    while not converged and it <= max_iter:
        scorer = _MixtureScorer(hmm)
        log_tm = hmm.log_trans_mat()
        counts = _MixtureCounts.zeros(hmm)
        # HTK sums and divides the segments' float32 scores in float32
        new_p = np.float32(0.0)
        log_comp, log_b = scorer.score(frames)
        states = np.empty(frames.shape[0], dtype=np.intp)
        for a, b in zip(bounds[:-1], bounds[1:]):
            lp, states[a:b] = _viterbi_float32(log_b[a:b], log_tm)
            new_p = np.float32(new_p + lp)
            _count_transitions(counts, states[a:b])
        _count_frames(counts, frames, states, log_comp, scorer)
        new_p = float(np.float32(new_p / np.float32(len(segments))))
        delta, converged = _iteration_change(it, new_p, total_p, epsilon)
        if not converged:
            _update_mixture_model(hmm, counts, flags=flags, var_floor=var_floor,
                                  weight_floor=weight_floor, tool=tool, result=result)
            result.updates += 1
        total_p = new_p
        _say_iteration(result, it, new_p, delta, say)
        it += 1
    return finish_estimation(result, converged, it, say)


# ---------------------------------------------------------------- the tool

@dataclass(frozen=True, kw_only=True)
class HInitOptions(PrototypeOptions):
    """HInit's options: ``hinit [options] hmm dataFiles...``.

    Attributes
    ----------
    epsilon : float
        ``-e``: convergence threshold of the average log probability.
    max_iter : int
        ``-i``: maximum iterations.
    segment_label : str, optional
        ``-l``: the label whose segments are used (None: whole files).
    min_segments : int
        ``-m``: minimum number of segments.
    uniform : bool
        False with ``-n``: update the loaded model without uniform
        segmentation.
    output_name : str, optional
        ``-o``: the output model's name.
    update_flags : frozenset of str
        ``-u``: what to update (``tmvw``).
    min_variance : float
        ``-v``: the variance floor without a ``~v varFloor1`` macro.
    weight_floor : float
        ``-w``: mixture weights are floored at ``f * MINMIX`` (1e-5) and the
        others scaled to sum to one (no effect on single-Gaussian states).
    """
    TOOL = "HInit"
    USAGE = "hinit [options] hmm dataFiles..."
    epsilon: float = switch("e", 1e-4, types=(float,), low=0.0, help="convergence epsilon")
    max_iter: int = switch("i", 20, types=(int,), low=0, help="maximum iterations")
    segment_label: str | None = switch("l", help="segment label")
    min_segments: int = switch("m", 3, types=(int,), low=1, help="minimum number of segments")
    uniform: bool = switch("n", True, types=(),
                           help="update the model without uniform segmentation",
                           convert=lambda value, tool: not value)
    output_name: str | None = switch("o", help="output model name")
    update_flags: frozenset = update_flags_switch("tmvw")
    min_variance: float = switch("v", DEFAULT_MIN_VAR, types=(float,), low=0.0,
                                 help="minimum variance")
    weight_floor: float = switch("w", 0.0, types=(float,), low=0.0, high=100000.0,
                                 help="mixture weight floor, times MINMIX (0)")


def run(options: HInitOptions, out=None) -> int:
    """Run HInit on one model: its segments, Viterbi training, the model saved.

    Parameters
    ----------
    options : HInitOptions
    out : file, optional
        Where the trace goes (standard output).

    Returns
    -------
    int
        0.
    """
    run_ = start_prototype_run(options, out)
    sess, files = run_.session, run_.files
    flags = options.update_flags
    ms = files.model_set
    if not options.uniform or "v" not in flags:
        check_covariances(files, "HInit")
    name = list(ms.hmms)[-1]
    label = options.segment_label
    hmm = ms.hmms[name]
    floor = ms.var_floor(1)
    if floor is None:
        floor = options.min_variance
    if sess.trace:
        model_summary(sess, "Initialising ", options.model, hmm, ms, label,
                      [f" maxIter  :  {options.max_iter}",
                       f" epsilon  :  {options.epsilon:f}",
                       f" minSeg   :  {options.min_segments}",
                       f" Updating :  {flag_words(flags, 'hinit')}"])
    segs = load_segments(options, options.data_files, hmm, label, "HInit")
    if sess.trace:
        sess.say(f"{len(segs)} Observation Sequences Loaded")
        sess.say("Starting Estimation Process")
    result = hinit(ms, name, segs, var_floor=floor, max_iter=options.max_iter,
                   epsilon=options.epsilon, flags=flags, min_segments=options.min_segments,
                   uniform=options.uniform, weight_floor=options.weight_floor,
                   echo=sess.say if sess.trace else None, label=label)
    say_regularised(sess, result.regularised)
    run_.save_renamed(name, options.output_name)
    sess.finish()
    return 0
