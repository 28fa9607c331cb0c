"""HERest: embedded Baum-Welch re-estimation of a whole model set.

For every utterance the models of its label sequence are concatenated
(:class:`~gaitkit.train.forward_backward.Composite`; label times are
ignored, as HTK does), one forward-backward pass collects the statistics
of every model in the sequence into :class:`~gaitkit.train.stats.Accumulators`,
and after the last utterance :func:`~gaitkit.train.update.update_model_set`
updates the set.  The accumulators can instead be saved (``-p N``) and
merged later (``-p 0``).

HTK behaviours followed (fixtures README quirk 8 and 9): the forward
pass drops a model occurrence's statistics at frames where its best
``log alpha + log beta - log P < -10`` (``MINFORPROB``); Gaussian
statistics are not accumulated where ``log gamma < -10``; transitions are
``tran_ij / occ_i`` without renormalisation; models seen in fewer than
``-m`` (3) label instances are copied unchanged; variances are floored by
``varFloor1`` when the floor applies.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gaitkit.errors import ConvergenceError, GaitkitError
from gaitkit.train.forward_backward import (Composite, GaussianScorer, forward_backward,
                                            forward_backward_batch)
from gaitkit.train.stats import Accumulators
from gaitkit.train.update import update_model_set

__all__ = ["PreparedSet", "accumulate_utterance", "collect", "reestimate",
           "UtteranceResult", "MIN_LOG_FWD", "MIN_LOG_OCC"]

#: HERest's MINFORPROB: log beam of the forward pass around alpha*beta/P.
MIN_LOG_FWD = 10.0
#: HERest's mixture-occupancy threshold, log gamma.
MIN_LOG_OCC = -10.0
#: Frames of consecutive utterances scored and run through forward-backward
#: together by :func:`collect` (bounds the padded arrays' memory: about
#: 3 x GROUP_FRAMES x states x 8 bytes).
GROUP_FRAMES = 2048


class PreparedSet:
    """A model set made ready for scoring: its distinct Gaussians in one scorer.

    Parameters
    ----------
    model_set : ModelSet
        Every emitting state must have one stream with one Gaussian.

    Attributes
    ----------
    gaussians : list of Gaussian
        The distinct Gaussians (shared ones once).
    pdf_index : dict of str to ndarray of int
        For each model, the scorer column of each emitting state.
    scorer : GaussianScorer
    """

    def __init__(self, model_set):
        self.model_set = model_set
        self.gaussians, seen, self.pdf_index = [], {}, {}
        names = []
        for hmm in model_set:
            idx = []
            for k, state in enumerate(hmm.states):
                try:
                    g = state.gaussian
                except GaitkitError as exc:
                    raise GaitkitError(f"model {hmm.name!r} state {k + 2}: {exc}; the "
                                       "trainer handles one stream with one Gaussian "
                                       "per state") from None
                if id(g) not in seen:
                    seen[id(g)] = len(self.gaussians)
                    self.gaussians.append(g)
                    names.append(f"model {hmm.name!r} state {k + 2}")
                idx.append(seen[id(g)])
            self.pdf_index[hmm.name] = np.asarray(idx, dtype=np.intp)
        self.scorer = GaussianScorer(self.gaussians, names)
        self._composites = {}

    @property
    def state_keys(self):
        """The (model name, 0-based state) pairs, in model-set order."""
        if not hasattr(self, "_state_keys"):
            self._state_keys = [(h.name, k) for h in self.model_set
                                for k in range(len(h.states))]
            self._key_index = {key: i for i, key in enumerate(self._state_keys)}
            self.trans_layout, start = {}, 0
            for h in self.model_set:
                self.trans_layout[h.name] = (start, h.num_states)
                start += h.num_states ** 2
            self.trans_size = start
        return self._state_keys

    def pooling(self, comp) -> np.ndarray:
        """0/1 matrix (S, K) taking `comp`'s states onto :attr:`state_keys`."""
        cached = getattr(comp, "_pooling", None)
        if cached is None:
            keys = self.state_keys
            cached = np.zeros((comp.n_states, len(keys)))
            for s in range(comp.n_states):
                key = (comp.hmms[comp.state_occ[s]].name, int(comp.state_local[s]) - 2)
                cached[s, self._key_index[key]] = 1.0
            comp._pooling = cached
        return cached

    def trans_cells(self, comp) -> np.ndarray:
        """For each arc item of `comp`, its cell in the flat transition counts."""
        cached = getattr(comp, "_trans_cells", None)
        if cached is None:
            self.state_keys
            it = comp.items
            start = np.array([self.trans_layout[h.name][0] for h in comp.hmms])
            size = np.array([self.trans_layout[h.name][1] for h in comp.hmms])
            cached = start[it.occ] + it.i * size[it.occ] + it.j
            comp._trans_cells = cached
        return cached

    def composite(self, names) -> Composite:
        """The composite model of a label sequence (cached per sequence)."""
        key = tuple(names)
        comp = self._composites.get(key)
        if comp is None:
            hmms = [self.model_set[n] for n in key]
            comp = Composite(hmms, [self.pdf_index[n] for n in key])
            if len(self._composites) < 4096:
                self._composites[key] = comp
        return comp


@dataclass
class UtteranceResult:
    """One utterance's outcome: ``log P`` and its frame count (or skipped)."""
    log_prob: float
    n_frames: int
    skipped: bool = False
    beam_used: float | None = None


def accumulate_utterance(acc: Accumulators, prepared: PreparedSet, frames, names, *,
                         beam=None, min_log_fwd=MIN_LOG_FWD, min_log_occ=MIN_LOG_OCC,
                         log_pdf=None) -> UtteranceResult:
    """Add one utterance's statistics to `acc`.

    Parameters
    ----------
    acc : Accumulators
    prepared : PreparedSet
    frames : ndarray, shape (T, n)
    names : sequence of str
        The model names of the label sequence.
    beam : tuple (f, i, l), optional
        HERest ``-t``.
    min_log_fwd, min_log_occ : float or None
        See :func:`~gaitkit.train.forward_backward.forward_backward`.
    log_pdf : ndarray, shape (T, G), optional
        Precomputed output log-likelihoods.

    Returns
    -------
    UtteranceResult
        ``skipped`` when no path exists (too few frames or pruned away);
        nothing is then accumulated, as HERest skips such a file.
    """
    x = np.asarray(frames, dtype=np.float64)
    comp = prepared.composite(names)
    if log_pdf is None:
        log_pdf = prepared.scorer.log_likelihoods(x)
    log_b = log_pdf[:, comp.state_pdf]
    try:
        fb = forward_backward(comp, log_b, beam=beam, min_log_fwd=min_log_fwd)
    except ConvergenceError:
        return UtteranceResult(-math.inf, x.shape[0], skipped=True)
    return _add_group_statistics(acc, prepared, [comp], [x], [fb], min_log_occ)[0]


def _add_group_statistics(acc, prepared, comps, xs, fbs, min_log_occ):
    """Add the forward-backward results of a group of utterances to `acc`.

    The occupancies of every utterance are pooled onto the model set's
    (model, state) pairs with one small product, stacked over the group,
    and each pair's sums are then taken over all its frames of the group:
    a handful of array operations per pair and group instead of per pair
    and utterance.

    Returns
    -------
    list of UtteranceResult
        One per utterance (``skipped`` where `fbs` has None).
    """
    keys = prepared.state_keys
    n_keys = len(keys)
    results, occ_rows, w_rows, x_rows = [], [], [], []
    trans_idx, trans_w = [], []
    for comp, x, fb in zip(comps, xs, fbs):
        if fb is None:
            results.append(UtteranceResult(-math.inf, x.shape[0], skipped=True))
            continue
        pool = prepared.pooling(comp)                      # (S, K)
        gamma = fb.gamma
        g_gamma = gamma if min_log_occ is None else \
            np.where(gamma > math.exp(min_log_occ), gamma, 0.0)
        occ_rows.append(gamma @ pool)
        w_rows.append(g_gamma @ pool)
        x_rows.append(x)
        it = comp.items
        if it.arc.size:
            trans_idx.append(prepared.trans_cells(comp))
            trans_w.append(fb.arc_counts[it.arc])
        for hmm in comp.hmms:
            acc.models[hmm.name].occurrences += 1
        for cells, counts in ((comp.init_cells, fb.init_counts),
                              (comp.final_cells, fb.final_counts)):
            for s_, q, i, j in cells:
                acc.models[comp.hmms[q].name].trans[i, j] += counts[s_]
        acc.log_prob += fb.log_prob
        acc.n_frames += x.shape[0]
        acc.n_utterances += 1
        results.append(UtteranceResult(fb.log_prob, x.shape[0], beam_used=fb.beam_used))
    if not x_rows:
        return results
    if trans_idx:
        flat = np.bincount(np.concatenate(trans_idx), weights=np.concatenate(trans_w),
                           minlength=prepared.trans_size)
        for name, (start, n) in prepared.trans_layout.items():
            acc.models[name].trans += flat[start:start + n * n].reshape(n, n)
    occ, w_all, x_all = np.concatenate(occ_rows), np.concatenate(w_rows), np.concatenate(x_rows)
    for key in range(n_keys):
        name, k = keys[key]
        st = acc.models[name]
        st.occ[k] += occ[:, key].sum()
        sel = np.flatnonzero(w_all[:, key] > 0.0)
        if sel.size == 0:
            continue
        wk = w_all[sel, key]
        z = x_all[sel] - st.ref_mean[k]
        st.gauss_occ[k] += wk.sum()
        st.sum_x[k] += wk @ z
        if st.full:
            acc.add_outer(name, k, z * np.sqrt(wk)[:, None])
        else:
            st.sum_xx[k] += wk @ (z * z)
    return results


def collect(model_set, utterances, *, beam=None, min_log_fwd=MIN_LOG_FWD,
            min_log_occ=MIN_LOG_OCC, on_utterance=None) -> Accumulators:
    """The E-step of HERest over a list of utterances.

    Parameters
    ----------
    model_set : ModelSet
    utterances : iterable of (key, frames, names)
        `key` is passed back to `on_utterance`; `frames` (T, n); `names` the
        label sequence's model names.  Read lazily: memory holds one
        utterance at a time.
    on_utterance : callable(key, UtteranceResult), optional
        Called after each utterance (trace output).

    Returns
    -------
    Accumulators
    """
    prepared = PreparedSet(model_set)
    acc = Accumulators.zeros(model_set)
    group, n_frames = [], 0

    def run_group():
        # the group's frames scored in one product, its utterances through
        # one padded forward-backward; statistics added in input order
        xs = [np.asarray(frames, dtype=np.float64) for _, frames, _ in group]
        bounds = np.cumsum([0] + [x.shape[0] for x in xs])
        log_pdf = prepared.scorer.log_likelihoods(np.concatenate(xs))
        comps = [prepared.composite(names) for _, _, names in group]
        fbs = forward_backward_batch(
            comps, [log_pdf[a:b, c.state_pdf] for a, b, c in zip(bounds[:-1], bounds[1:], comps)],
            beam=beam, min_log_fwd=min_log_fwd)
        results = _add_group_statistics(acc, prepared, comps, xs, fbs, min_log_occ)
        for (key, _, _), res in zip(group, results):
            if on_utterance is not None:
                on_utterance(key, res)
        group.clear()

    for key, frames, names in utterances:
        missing = [n for n in names if n not in model_set]
        if missing:
            if group:
                run_group()
            raise GaitkitError(f"{key}: label(s) {', '.join(sorted(set(missing)))} "
                               "have no model in the model set")
        if len(frames) == 0:
            if group:
                run_group()
            res = accumulate_utterance(acc, prepared, frames, names, beam=beam,
                                       min_log_fwd=min_log_fwd, min_log_occ=min_log_occ)
            if on_utterance is not None:
                on_utterance(key, res)
            continue
        group.append((key, frames, names))
        n_frames += len(frames)
        if n_frames >= GROUP_FRAMES:
            run_group()
            n_frames = 0
    if group:
        run_group()
    return acc.flush()


def reestimate(model_set, acc, *, flags=frozenset("tmv"), min_examples=3, var_floor=None,
               tool="HERest"):
    """The M-step of HERest (see :func:`~gaitkit.train.update.update_model_set`)."""
    return update_model_set(model_set, acc, flags=flags, min_examples=min_examples,
                            var_floor=var_floor, renormalise=False, tool=tool)
