"""HERest on states with Gaussian mixtures: the E-step and M-step per component.

The single-Gaussian trainer (:mod:`gaitkit.train.herest`) is unchanged;
this module is used when a state of the model set has more than one
component.  HTK's rules (HFB.c ``UpMixParms``, HERest ``UpdateWeights``):

* a state's output is ``log sum_m w_m N_m(x)`` over its live components
  (weight above MINMIX, 1e-5); a defunct component is neither scored
  nor re-estimated;
* a component's occupancy at frame t, for each occurrence of the state in
  the composite model, is ``gamma_j(t) w_m N_m(x_t) / b_j(x_t)``; it is
  counted only where its log exceeds ``-c`` (MINFORPROB, 10), per
  occurrence, as HERest does;
* new weights are ``occ_m / sum_m occ_m`` (the sum of the counted
  component occupancies, in float32), a weight of MINMIX or less becomes
  0 (defunct); ``-w f`` then floors every weight at ``f * MINMIX`` and
  scales the others so that the weights sum to one;
* the weights are updated first; then the variances and means of the
  components whose new weight is above MINMIX, by the single-Gaussian
  rules (:func:`gaitkit.train.update.update_gaussian`);
* transitions and the state occupancies (``-s``) are as for one Gaussian.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from gaitkit.errors import ConvergenceError, GaitkitError, GaitkitWarning
from gaitkit.train.forward_backward import Composite, GaussianScorer, forward_backward
from gaitkit.train.update import UpdateReport, update_gaussian, update_transitions, \
    updatable_models
from gaitkit.train.utterance import UtteranceResult

__all__ = ["MixturePreparedSet", "MixtureStats", "MixtureAccumulators",
           "accumulate_mixture_utterance", "collect_mixtures", "update_mixtures",
           "MINMIX", "htk_log_likelihoods", "floor_mixes"]

#: HTK's MINMIX: a component with this weight or less is defunct.
MINMIX = 1.0e-5


class MixturePreparedSet:
    """A model set with mixture states made ready for scoring.

    Parameters
    ----------
    model_set : ModelSet
        One stream per state; any number of components.

    Attributes
    ----------
    streams : list of Stream
        The distinct streams (a tied state's once): the composite's output
        columns.
    pdf_index : dict of str to ndarray of int
        For each model, the column of each emitting state.
    live : list of ndarray of int
        For each column, the components (0-based) with weight above MINMIX.
    gauss_col : list of ndarray of int
        For each column, the scorer column of each live component.
    log_weight : list of ndarray
        For each column, ``log w`` of each live component.
    scorer : GaussianScorer
        Every distinct Gaussian of a live component.
    """

    def __init__(self, model_set):
        self.model_set = model_set
        self.streams, self.pdf_index = [], {}
        self.live, self.gauss_col, self.log_weight = [], [], []
        gaussians, g_seen, s_seen, names = [], {}, {}, []
        for hmm in model_set:
            cols = []
            for k, state in enumerate(hmm.states):
                if len(state.streams) != 1:
                    raise GaitkitError(f"model {hmm.name!r} state {k + 2}: "
                                       f"{len(state.streams)} streams; the trainer handles "
                                       "one stream")
                stream = state.streams[0]
                if id(stream) not in s_seen:
                    s_seen[id(stream)] = len(self.streams)
                    self.streams.append(stream)
                    live, g_cols, log_w = [], [], []
                    for m, mix in enumerate(stream.mixtures):
                        w = float(np.float32(mix.weight))
                        if not w > MINMIX:
                            continue
                        g = mix.gaussian
                        if id(g) not in g_seen:
                            g_seen[id(g)] = len(gaussians)
                            gaussians.append(g)
                            names.append(f"model {hmm.name!r} state {k + 2} mix {m + 1}")
                        live.append(m)
                        g_cols.append(g_seen[id(g)])
                        log_w.append(math.log(w))
                    if not live:
                        raise GaitkitError(f"model {hmm.name!r} state {k + 2}: every "
                                           "mixture component is defunct (weight <= 1e-5)")
                    self.live.append(np.asarray(live, dtype=np.intp))
                    self.gauss_col.append(np.asarray(g_cols, dtype=np.intp))
                    self.log_weight.append(np.asarray(log_w))
                cols.append(s_seen[id(stream)])
            self.pdf_index[hmm.name] = np.asarray(cols, dtype=np.intp)
        self.gaussians = gaussians
        self.scorer = GaussianScorer(gaussians, names)
        self._composites = {}

    def composite(self, names) -> Composite:
        """The composite model of a label sequence (cached per sequence)."""
        key = tuple(names)
        comp = self._composites.get(key)
        if comp is None:
            comp = Composite([self.model_set[n] for n in key],
                             [self.pdf_index[n] for n in key])
            if len(self._composites) < 4096:
                self._composites[key] = comp
        return comp

    def log_likelihoods(self, x):
        """Component and state log-likelihoods of every frame.

        Parameters
        ----------
        x : ndarray, shape (T, n)

        Returns
        -------
        log_comp : ndarray, shape (T, G)
            ``log N`` of each distinct Gaussian.
        log_state : ndarray, shape (T, S)
            ``log sum_m w_m N_m`` of each column.
        """
        if self.scorer.full:
            log_comp = _htk_full_log_likelihoods(self.gaussians, x)
        else:
            log_comp = self.scorer.log_likelihoods(x)
        log_state = np.empty((x.shape[0], len(self.streams)))
        for c, (g_cols, log_w) in enumerate(zip(self.gauss_col, self.log_weight)):
            a = log_comp[:, g_cols] + log_w
            top = a.max(axis=1)
            log_state[:, c] = top + np.log(np.exp(a - top[:, None]).sum(axis=1))
        return log_comp, log_state


def _htk_full_log_likelihoods(gaussians, x, chunk=256):
    """Full-covariance ``log N`` as HTK's MOutP computes it, in float32.

    HTK sums the off-diagonal products column by column, doubles them,
    adds the diagonal terms and then GCONST, all in float32.  The order
    matters for mixtures: component posteriors of nearly equal components
    move with the last digits of each ``log N`` (the float64 scorer leaves
    the re-estimated covariances up to 5e-3 away from HERest's).

    Parameters
    ----------
    gaussians : sequence of Gaussian (full), length G
    x : ndarray, shape (T, n)

    Returns
    -------
    ndarray, shape (T, G)
    """
    f32 = np.float32
    x32 = x.astype(f32)
    t_len, n = x32.shape
    j, i = np.triu_indices(n, k=1)       # j < i, j-major: HTK's loop order
    out = np.empty((t_len, len(gaussians)))
    for g_col, g in enumerate(gaussians):
        mean = g.mean.astype(f32)
        inv = g.inv_covar.astype(f32)
        inv_pairs, inv_diag = inv[i, j], np.diag(inv)
        gconst = f32(g.log_norm())
        for a in range(0, t_len, chunk):
            xmm = x32[a:a + chunk] - mean
            terms = (xmm[:, i] * xmm[:, j]) * inv_pairs
            off = np.add.accumulate(terms, axis=1, dtype=f32)[:, -1] * f32(2)
            seq = np.concatenate([off[:, None], (xmm * xmm) * inv_diag], axis=1)
            total = np.add.accumulate(seq, axis=1, dtype=f32)[:, -1] + gconst
            out[a:a + chunk, g_col] = (-0.5 * total.astype(np.float64)).astype(f32)
    return out


def htk_log_likelihoods(gaussians, x, chunk=4096):
    """``log N`` of every Gaussian as HTK's ``MOutP`` computes it, in float32.

    Diagonal (``DOutP``): starting from GCONST, ``(x - mu)^2 / var`` is
    added element by element.  Full (``FOutP``): the off-diagonal products
    ``(x_i - mu_i)(x_j - mu_j) P_ij`` are added column by column
    (``j < i``, ``j`` outer), the sum is doubled, GCONST added, then the
    diagonal terms.  Every operation is float32, on float32 parameters,
    in HTK's order, so that decisions HTK takes on these values (HInit's
    best component of a frame) are taken on the same numbers.

    Parameters
    ----------
    gaussians : sequence of Gaussian, length G (all diagonal or all full)
    x : ndarray, shape (T, n)

    Returns
    -------
    ndarray, shape (T, G)
    """
    f32 = np.float32
    # frames along the last axis: each running float32 sum, in HTK's order,
    # is a sequence of in-place vector additions (faster than accumulate)
    x32_t = np.ascontiguousarray(np.asarray(x).astype(f32).T)      # (n, T)
    n, t_len = x32_t.shape
    out = np.empty((t_len, len(gaussians)))
    for g_col, g in enumerate(gaussians):
        mean = g.mean.astype(f32)[:, None]
        gconst = f32(g.log_norm())
        if g.is_full:
            inv = g.inv_covar.astype(f32)
        else:
            var = g.variance.astype(f32)[:, None]
        for a in range(0, t_len, chunk):
            xmm = x32_t[:, a:a + chunk] - mean                          # (n, t)
            if g.is_full:
                total = np.zeros(xmm.shape[1], dtype=f32)
                for col in range(n - 1):
                    block = (xmm[col + 1:] * xmm[col]) * inv[col + 1:, col][:, None]
                    for row in block:
                        total += row
                total *= f32(2)
                total += gconst
                for row in (xmm * xmm) * np.diag(inv)[:, None]:
                    total += row
            else:
                total = np.full(xmm.shape[1], gconst, dtype=f32)
                for row in (xmm * xmm) / var:
                    total += row
            out[a:a + chunk, g_col] = -0.5 * total.astype(np.float64)
    return out


@dataclass
class MixtureStats:
    """The statistics of one model with mixture states.

    Attributes
    ----------
    name : str
    occurrences : int
    trans : ndarray, shape (N, N)
    occ : ndarray, shape (E,)
        State occupancies (HERest's ``-s`` figures).
    weight_occ : ndarray, shape (E,)
        The sum of the counted component occupancies (the weights' divisor).
    comp_occ : list of ndarray, shape (M_k,)
        Counted occupancy of each component of each state.
    ref_mean : list of ndarray, shape (M_k, n)
    sum_x : list of ndarray, shape (M_k, n)
    sum_xx : list of ndarray, shape (M_k, n) or (M_k, n, n)
    """
    name: str
    occurrences: int
    trans: np.ndarray
    occ: np.ndarray
    weight_occ: np.ndarray
    comp_occ: list
    ref_mean: list
    sum_x: list
    sum_xx: list

    @classmethod
    def zeros(cls, hmm, full: bool) -> "MixtureStats":
        e = len(hmm.states)
        comp_occ, ref, sx, sxx = [], [], [], []
        for state in hmm.states:
            mixes = state.streams[0].mixtures
            means = np.stack([m.gaussian.mean for m in mixes]).astype(np.float64)
            m_n, n = means.shape
            comp_occ.append(np.zeros(m_n))
            ref.append(means)
            sx.append(np.zeros((m_n, n)))
            sxx.append(np.zeros((m_n, n, n)) if full else np.zeros((m_n, n)))
        return cls(hmm.name, 0, np.zeros((hmm.num_states, hmm.num_states)), np.zeros(e),
                   np.zeros(e), comp_occ, ref, sx, sxx)


@dataclass
class MixtureAccumulators:
    """The statistics of a model set with mixtures over some data.

    Attributes
    ----------
    models : dict of str to MixtureStats
    log_prob : float
    n_frames, n_utterances : int
    """
    models: dict = field(default_factory=dict)
    log_prob: float = 0.0
    n_frames: int = 0
    n_utterances: int = 0

    @classmethod
    def zeros(cls, model_set) -> "MixtureAccumulators":
        full = model_set.options.cov_kind == "FULLC"
        return cls({h.name: MixtureStats.zeros(h, full) for h in model_set})


def accumulate_mixture_utterance(acc, prepared, frames, names, *, beam=None,
                                 min_log_fwd=10.0, min_log_occ=-10.0):
    """Add one utterance's statistics to `acc` (a :class:`MixtureAccumulators`).

    Parameters
    ----------
    acc : MixtureAccumulators
    prepared : MixturePreparedSet
    frames : ndarray, shape (T, n)
    names : sequence of str
    beam, min_log_fwd
        As :func:`gaitkit.train.herest.accumulate_utterance`.
    min_log_occ : float or None
        A component's occupancy counts where its log is above this.

    Returns
    -------
    UtteranceResult
    """
    x = np.asarray(frames, dtype=np.float64)
    comp = prepared.composite(names)
    log_comp, log_state = prepared.log_likelihoods(x)
    try:
        fb = forward_backward(comp, log_state[:, comp.state_pdf], beam=beam,
                              min_log_fwd=min_log_fwd)
    except ConvergenceError:
        return UtteranceResult(-math.inf, x.shape[0], skipped=True)
    gamma = fb.gamma
    trans = fb.transition_counts(comp, [h.num_states for h in comp.hmms])
    for q, hmm in enumerate(comp.hmms):
        st = acc.models[hmm.name]
        st.occurrences += 1
        st.trans += trans[q]
    threshold = 0.0 if min_log_occ is None else math.exp(min_log_occ)
    by_model = {}
    for s in range(comp.n_states):
        key = (comp.hmms[comp.state_occ[s]].name, comp.state_local[s] - 2)
        by_model.setdefault(key, []).append(s)
    for (name, k), cols in by_model.items():
        st = acc.models[name]
        g_state = gamma[:, cols]                                      # (T, Q)
        st.occ[k] += g_state.sum()
        c = prepared.pdf_index[name][k]
        # posterior of each live component given the state
        post = np.exp(log_comp[:, prepared.gauss_col[c]] + prepared.log_weight[c]
                      - log_state[:, c][:, None])                     # (T, M)
        per_occ = g_state[:, :, None] * post[:, None, :]              # (T, Q, M)
        counted = np.where(per_occ > threshold, per_occ, 0.0).sum(axis=1)   # (T, M)
        st.weight_occ[k] += counted.sum()
        for i, m in enumerate(prepared.live[c]):
            w = counted[:, i]
            sel = np.flatnonzero(w > 0.0)
            if sel.size == 0:
                continue
            wk = w[sel]
            z = x[sel] - st.ref_mean[k][m]
            st.comp_occ[k][m] += wk.sum()
            st.sum_x[k][m] += wk @ z
            if st.sum_xx[k].ndim == 3:
                st.sum_xx[k][m] += (z * wk[:, None]).T @ z
            else:
                st.sum_xx[k][m] += wk @ (z * z)
    acc.log_prob += fb.log_prob
    acc.n_frames += x.shape[0]
    acc.n_utterances += 1
    return UtteranceResult(fb.log_prob, x.shape[0], beam_used=fb.beam_used)


def collect_mixtures(model_set, utterances, *, beam=None, min_log_fwd=10.0,
                     min_log_occ=-10.0, on_utterance=None) -> MixtureAccumulators:
    """The E-step of HERest with mixtures (see :func:`gaitkit.train.herest.collect`)."""
    prepared = MixturePreparedSet(model_set)
    acc = MixtureAccumulators.zeros(model_set)
    for key, frames, names in utterances:
        missing = [n for n in names if n not in model_set]
        if missing:
            raise GaitkitError(f"{key}: label(s) {', '.join(sorted(set(missing)))} "
                               "have no model in the model set")
        res = accumulate_mixture_utterance(acc, prepared, frames, names, beam=beam,
                                           min_log_fwd=min_log_fwd, min_log_occ=min_log_occ)
        if on_utterance is not None:
            on_utterance(key, res)
    return acc


def floor_mixes(weights, floor, tool="HInit"):
    """HInit's and HRest's FloorMixes: weights at or below `floor` raised to
    it, the others scaled so that all sum to one (float32, as HTK holds them).

    With a zero floor this only renormalises (HInit applies it after the
    uniform segmentation, HRest after every update of a state with several
    components, whatever ``-w`` is).

    Parameters
    ----------
    weights : sequence of float, length M
    floor : float
        Already times MINMIX (``-w f`` gives ``f * 1e-5``).
    tool : str
        Named in the error.

    Returns
    -------
    ndarray, shape (M,)

    Raises
    ------
    GaitkitError
        The floors alone sum to more than one.
    """
    w = np.asarray(weights, dtype=np.float64).astype(np.float32)
    floor32 = np.float32(floor)
    low = ~(w > floor32)
    f_sum = np.float32(0.0)
    total = np.float32(0.0)
    for m in range(w.size):                       # HTK's float32 running sums
        if low[m]:
            f_sum = np.float32(f_sum + floor32)
        else:
            total = np.float32(total + w[m])
    if float(f_sum) > 1.0:
        raise GaitkitError(f"{tool} -w: the weight floor {float(floor32):g} times "
                           f"{int(low.sum())} components is more than 1")
    w[low] = floor32
    if total > 0:
        scale = np.float32((1.0 - float(f_sum)) / float(total))
        w[~low] = (w[~low] * scale).astype(np.float32)
    return w.astype(np.float64)


def _floor_weights(weights, floor):
    """HERest's FloorMixes: weights at or below `floor` raised to it, the rest scaled."""
    w = weights.astype(np.float32)
    low = ~(w > np.float32(floor))
    f_sum = np.float32(floor) * np.float32(low.sum())
    if f_sum > 1.0:
        raise GaitkitError(f"HERest -w: the weight floor {floor:g} times {int(low.sum())} "
                           "components is more than 1")
    if f_sum == 0.0:
        return w.astype(np.float64)
    total = np.float32(w[~low].sum(dtype=np.float32))
    if total == 0.0:
        raise GaitkitError("HERest -w: no mixture weight above the floor")
    scale = np.float32((np.float32(1.0) - f_sum) / total)
    out = np.where(low, np.float32(floor), w * scale).astype(np.float32)
    return out.astype(np.float64)


def update_mixtures(model_set, acc, *, flags=frozenset("tmvw"), min_examples=3,
                    var_floor=None, weight_floor=None, tool="HERest") -> UpdateReport:
    """The M-step of HERest with mixtures (in place; HTK's order, see the module notes).

    Parameters
    ----------
    model_set : ModelSet
    acc : MixtureAccumulators
        Collected with `model_set`.
    flags : frozenset of str
        ``t m v w``.
    min_examples : int
        ``-m``.
    var_floor : ndarray, shape (n,), optional
    weight_floor : float, optional
        ``-w``: floor of the weights in units of MINMIX.

    Returns
    -------
    UpdateReport
    """
    report = UpdateReport()
    updatable = updatable_models(model_set, acc, min_examples, report)
    if "t" in flags:
        update_transitions(updatable, renormalise=False, report=report, tool=tool,
                           stacklevel=3)
    # weights, pooled over tied streams
    streams = {}
    for hmm, st in updatable:
        for k, state in enumerate(hmm.states):
            stream = state.streams[0]
            e = streams.setdefault(id(stream), [stream, f"{hmm.name}[{k + 2}]", 0.0, 0.0])
            e[2] = e[2] + st.comp_occ[k]
            e[3] = e[3] + st.weight_occ[k]
    if "w" in flags and any(len(s.mixtures) > 1 for s, *_ in streams.values()):
        for stream, where, comp_occ, total in streams.values():
            total32 = np.float32(total)
            if not total32 > 0:
                report.unchanged.append(where)
                warnings.warn(f"{tool}: {where}: no use of mixtures; weights left unchanged",
                              GaitkitWarning, stacklevel=2)
                continue
            x = (np.asarray(comp_occ).astype(np.float32) / total32).astype(np.float32)
            if np.any(x > 1.001):
                raise GaitkitError(f"{tool}: {where}: a mixture weight came out above 1 "
                                   f"({float(x.max()):.5f})")
            x = np.minimum(x, np.float32(1.0))
            w = np.where(x > MINMIX, x, 0.0).astype(np.float64)
            if weight_floor:
                w = _floor_weights(w, MINMIX * weight_floor)
            for mix, value in zip(stream.mixtures, w):
                mix.weight = float(value)
    if not ({"m", "v"} & flags):
        return report
    # Gaussians of live components, pooled over the states that share them
    pools = {}
    for hmm, st in updatable:
        for k, state in enumerate(hmm.states):
            for m, mix in enumerate(state.streams[0].mixtures):
                if not mix.weight > MINMIX:
                    continue
                g = mix.gaussian
                pool = pools.get(id(g))
                if pool is None:
                    pools[id(g)] = pool = [g, f"{hmm.name}[{k + 2}] mix {m + 1}",
                                           st.ref_mean[k][m], 0.0, 0.0, 0.0]
                pool[3] = pool[3] + st.comp_occ[k][m]
                pool[4] = pool[4] + st.sum_x[k][m]
                pool[5] = pool[5] + st.sum_xx[k][m]
    for g, where, ref, occ, sx, sxx in pools.values():
        update_gaussian(g, where, ref, occ, sx, sxx, flags=flags, var_floor=var_floor,
                        report=report, tool=tool, stacklevel=3)
    return report
