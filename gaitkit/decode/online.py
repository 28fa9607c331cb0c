"""The realtime decoder: one frame in, one decision out, in constant time and memory.

:class:`OnlineDecoder` is built once from a model set's recognition network
and a mask of the observed dimensions.  The marginal Gaussians of the
observed dimensions (sub-vector of the mean, sub-block of the covariance,
its inverse's Cholesky factor and log-determinant) are computed once, in
the constructor; the per-frame path only indexes, multiplies and takes
maxima over small preallocated arrays: no Python loop over states.

Each :meth:`OnlineDecoder.push` runs, over all states at once,

* the Viterbi recursion (max over predecessors), renormalised every frame
  by subtracting its maximum, so it never drifts however long the stream;
* the forward recursion on normalised (filtered) probabilities, whose
  normaliser is the predictive likelihood ``p(x_t | x_1..x_{t-1})`` of the
  observed dimensions.

and decides with one of the strategies

``"viterbi"``
    the forward-only Viterbi decision: the state of the best partial path
    at frame t (the argmax of the partial Viterbi scores);
``"filter"``
    the argmax of the filtered state posteriors ``p(s_t | x_1..x_t)``; with
    a lag L, of the fixed-lag smoothed posteriors ``p(s_t | x_1..x_{t+L})``
    (a backward pass over the last L frames, kept in a ring);
``"fixed-lag"``
    frame t is decided at frame t + L by tracing the best partial path back
    L frames through a preallocated ring of back-pointers (L frames of
    delay).  With L >= the stream length and :meth:`OnlineDecoder.flush`
    at the end, the decisions are exactly the offline Viterbi path.

Two optional means of recovery (the reconstructor's defaults): step
duration bounds on the partial paths (``durations``), and a decision path
that moves only along the network and re-synchronises on the best state
when that is ahead by a margin (``resync``); with both, no decision stays
on one model longer than its longest step.  Three more options shape the
start of a stream and the re-synchronisation: ``resync_hold`` (before
a step's shortest duration a re-synchronisation may only go on inside it
or to the start of the next step), ``entry="occupancy"`` (start in any state, by its expected
share of the frames) and ``offset_prior`` (score the frames with the
uncertainty of a causal calibration offset added to their variances;
over the first ``offset_window`` frames each push then factorises the
widened covariances, one Cholesky factor per Gaussian).

Every decision also reports the normalised log likelihood of the observed
dimensions and the progress (0 to 1) through the current model, the
posterior-weighted position of the states of the decided model instance
(as gesture followers report it).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import solve_triangular

from gaitkit.decode import network as netmod
from gaitkit.decode._jit import kernels
from gaitkit.decode.network import WITHIN, RecognitionNetwork
from gaitkit.decode.viterbi import StateScorer, mixture_log_sum
from gaitkit.errors import GaitkitError

__all__ = ["OnlineDecoder", "FrameDecision", "STRATEGIES", "ENTRIES", "HOLDS"]

STRATEGIES = ("viterbi", "filter", "fixed-lag")
ENTRIES = ("first", "occupancy")
HOLDS = ("off", "after-first", "on")


class FrameDecision(NamedTuple):
    """The decoder's decision for one frame.

    Attributes
    ----------
    frame : int
        The frame decided (0-based; ``t - lag`` for fixed-lag decoding).
    label : str
        Model name of the decided state.
    state : int
        HTK state number (2 .. N-1) of the decided state in its model.
    index : int
        Network state instance.
    score : float
        Log of the decided state's share at its frame (<= 0): the partial
        Viterbi score normalised by the log-sum-exp over all states
        (viterbi, fixed-lag) or the log filtered posterior (filter).
    log_likelihood : float
        ``log p(x_t | x_1..x_{t-1})`` of the observed dimensions divided by
        their number (per observed dimension).
    progress : float
        Expected position, 0..1, inside the decided model instance.
    """
    frame: int
    label: str
    state: int
    index: int
    score: float
    log_likelihood: float
    progress: float


class _FrameScorer:
    """``log b`` of one frame for the distinct states, vectorised over states."""

    def __init__(self, scorer: StateScorer):
        self.n_pdfs = scorer.n_pdfs
        self.dims = scorer.dims
        self.n_dims = scorer.n_dims
        self.full_dim = scorer.full_dim
        # one stream: every component scored at once (mixture states then
        # summed per state in the log domain)
        self.simple = len(scorer.streams) == 1
        self.scorer = scorer
        if self.simple:
            cols, bank, comp_pdf, log_w, sweights, single = scorer.streams[0]
            self.comp_pdf = comp_pdf
            self.comp_weight = np.exp(log_w) if not single else np.ones(len(comp_pdf))
            self.log_w = None if single else log_w
            self.table = scorer._mix_index[0]
            self.sweights = sweights
            self.weighted = not np.all(sweights == 1.0)
            self.full = bank.full
            self.gconsts = bank.gconsts
            self.means = bank.means
            if bank.full:
                self.chol = bank.chol_prec                       # (U, n, n)
                self._diff = np.empty_like(self.means)
            else:
                self.inv_var = bank.inv_var                      # (U, n)
                self.mu_w2 = 2.0 * bank._mu_w
                self.const = bank._const

    def __call__(self, x):
        if not self.simple:
            return self.scorer.log_output(x[None])[0]
        if self.full:
            np.subtract(x, self.means, out=self._diff)
            z = np.einsum("un,unm->um", self._diff, self.chol)
            maha = np.einsum("um,um->u", z, z)
            out = -0.5 * (maha + self.gconsts)
        else:
            out = -0.5 * (self.inv_var @ (x * x) - self.mu_w2 @ x + self.const)
        if self.log_w is not None:
            out = mixture_log_sum((out + self.log_w)[None], self.table)[0]
        if self.weighted:
            out *= self.sweights
        return out

    def covariances(self):
        """Every component's covariance over the observed dimensions: shape
        (U, n, n) for full covariances, (U, n) for diagonal ones (computed
        once, read-only)."""
        cov = getattr(self, "_cov", None)
        if cov is None:
            if self.full:
                prec = np.matmul(self.chol, np.swapaxes(self.chol, 1, 2))
                cov = np.linalg.inv(prec)
                cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
            else:
                cov = 1.0 / self.inv_var
            cov.flags.writeable = False
            self._cov = cov
        return cov

    def widened(self, extra_var):
        """``(A, gconsts)`` (full: ``A A^T`` the precision) or ``(inv_var,
        gconsts)`` (diagonal) of every component with `extra_var`, shape
        (n,), added to its variances: the factors :meth:`many_with` scores
        with.  Full: one Cholesky factorisation ``L L^T`` of each widened
        covariance, ``A = L^-T``."""
        cov = self.covariances()
        n = self.n_dims
        if self.full:
            chol = np.linalg.cholesky(cov + np.diag(extra_var)[None])
            a = np.swapaxes(np.linalg.inv(chol), 1, 2)
            logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
            return a, n * np.log(2.0 * np.pi) + logdet
        var = cov + extra_var[None]
        return 1.0 / var, n * np.log(2.0 * np.pi) + np.log(var).sum(axis=1)

    def one_widened(self, x, extra_var):
        """``log b`` of one frame `x` (n,) with `extra_var` (n,) added to every
        component's variances, shape (U,): what ``many_with(x[None],
        widened(extra_var))[0]`` gives, without the inverse factors (a full
        widened covariance: its Cholesky factor ``L`` and one triangular
        solve ``L^-1 (x - mu)`` per component, a third of the inverse's
        cost: the decoder's first `offset_window` frames each take one)."""
        if not self.full:
            return self.many_with(x[None], self.widened(extra_var))[0]
        chol = np.linalg.cholesky(self.covariances() + np.diag(extra_var)[None])
        diff = x[None, :] - self.means
        maha = np.empty(chol.shape[0])
        for u in range(chol.shape[0]):
            z = solve_triangular(chol[u], diff[u], lower=True, check_finite=False)
            maha[u] = z @ z
        logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
        out = -0.5 * (maha + self.n_dims * np.log(2.0 * np.pi) + logdet)
        if self.log_w is not None:
            out = mixture_log_sum((out + self.log_w)[None], self.table)[0]
        if self.weighted:
            out *= self.sweights
        return out

    def many_with(self, x, factors):
        """:meth:`many` with the components' factors `factors` (:meth:`widened`)."""
        a, g = factors
        if self.full:
            z = np.matmul(x[None, :, :] - self.means[:, None, :], a)
            out = -0.5 * (np.einsum("utm,utm->tu", z, z) + g)
        else:
            d = x[:, None, :] - self.means[None]
            out = -0.5 * (np.einsum("tun,un->tu", d * d, a) + g)
        if self.log_w is not None:
            out = mixture_log_sum(out + self.log_w, self.table)
        if self.weighted:
            out *= self.sweights
        return out

    def many(self, x):
        """``log b`` of several frames, shape (T, U): one batched call."""
        if not self.simple:
            return self.scorer.log_output(x)
        if self.full:
            # one (T, n) x (n, n) product per state
            z = np.matmul(x[None, :, :] - self.means[:, None, :], self.chol)     # (U, T, n)
            out = -0.5 * (np.einsum("utm,utm->tu", z, z) + self.gconsts)
        else:
            out = -0.5 * ((x * x) @ self.inv_var.T - x @ self.mu_w2.T + self.const)
        if self.log_w is not None:
            out = mixture_log_sum(out + self.log_w, self.table)
        if self.weighted:
            out *= self.sweights
        return out


class OnlineDecoder:
    """Forward-only decoder over a recognition network and a dimension mask.

    Parameters
    ----------
    network : RecognitionNetwork
        E.g. :func:`gaitkit.decode.network.alternating` or
        :func:`~gaitkit.decode.network.free_loop`.
    dims : array-like of int or bool mask, optional
        Observed dimensions of the model vectors (default: all).
    strategy : {"viterbi", "filter", "fixed-lag"}
    lag : int
        L, frames of delay, for ``"fixed-lag"`` and ``"filter"`` (smoothing);
        must be 0 for ``"viterbi"``.
    durations : dict of str to (int, int), optional
        Step-duration bounds in frames, ``{model: (min, max)}`` (models
        left out are unbounded): a partial path stays in a model instance
        at most ``max`` frames and leaves it no sooner than ``min``; a
        state whose every transition the bounds forbid keeps its
        unconstrained best, so the network is never left empty.  They
        shape the Viterbi recursion (viterbi and fixed-lag decisions, not
        the forward filter).  Without them a path can stay on one broad
        state for ever (the lock-up of issue 13).
    resync : float, optional
        ``"viterbi"`` only: decide along one path through the network,
        re-synchronising on the best state when it is more than `resync`
        log units per observed dimension ahead (see :meth:`_follow`);
        None decides the best partial path's state at every frame, the
        paper's decision, which flips between near-equal hypotheses.
        :attr:`resyncs` counts the re-synchronisations since the reset.
    entry : {"first", "occupancy"}
        Where the stream may start.  ``"first"``: at the first emitting
        state of a model the network starts with (HVite's entry, right
        for a take cut at a step boundary).  ``"occupancy"``: in any
        emitting state, with the share of the stream's frames the models
        expect it to hold (its expected duration ``1 / (1 - a_ii)`` over
        the sum of all the network's states'), as a live stream starts
        anywhere inside a step; with `durations` a path entering there
        counts the frames the model expects before that state as already
        spent in the step (so the first step is neither lengthened nor
        held past its bounds), and so does the decision path.  Every frame
        is still decided at that frame.
    resync_hold : {"off", "after-first", "on"}
        With `resync` and `durations`: whether a re-synchronisation before
        the decided step's shortest duration may go only forward inside
        the step or to the first state of another step (the next step
        starts now), not into the middle of another step.  Without it the
        decision path can go A -> B -> back into A in fewer frames than
        any step lasts, which counts two inserted steps; with it a
        decision path out of phase can still catch the next step as it
        starts.  ``"after-first"`` holds every step but the take's first,
        whose start the decoder has guessed from its first frame.
    offset_prior : array-like, shape (n_dims,), frames, optional
        For an input whose offset is calibrated causally (the running mean
        of its first `offset_window` frames against the training mean,
        weighted ``n / (n + n0)``, n0 the prior): n0 per observed
        dimension, ``inf`` for a dimension with no offset (a difference
        of frames).  Each frame is then scored with the remaining
        uncertainty of the offset added to the variances: after n frames
        its posterior variance ``G n0 / ((n0 + 1) (n + n0))``, G the
        dimension's variance under the models (their states' Gaussians
        weighted by their expected share of the frames), of which
        ``G / (n0 + 1)`` is the variance of the offset across takes.  The
        first frames, whose offset is barely known, then weigh their
        statics less; from frame `offset_window` on the widening is
        constant.  No delay: frame t is still scored and decided at t.
    offset_window : int
        Frames the offset estimate averages over (default 60: 2 s at 30 fps).

    Examples
    --------
    >>> dec = OnlineDecoder(net, dims=upper_body, strategy="fixed-lag", lag=2)
    >>> for frame in stream:
    ...     d = dec.push(frame)          # None for the first `lag` frames
    >>> tail = dec.flush()               # the last `lag` decisions
    """
    def __init__(self, network: RecognitionNetwork, dims=None, strategy: str = "viterbi",
                 lag: int = 0, durations=None, resync=None, entry: str = "first",
                 resync_hold: str = "off", offset_prior=None, offset_window: int = 60):
        if strategy not in STRATEGIES:
            raise GaitkitError(f"unknown decoding strategy {strategy!r} "
                               f"(choose from {', '.join(STRATEGIES)})")
        lag = int(lag)
        if lag < 0:
            raise GaitkitError(f"lag must be >= 0, got {lag}")
        if lag and strategy == "viterbi":
            raise GaitkitError(f"strategy {strategy!r} takes no lag (got {lag}); "
                               f"use 'fixed-lag'")
        self.network = network
        self.strategy = strategy
        self.lag = lag
        net = network
        S = net.n_states
        self._scorer = _FrameScorer(StateScorer(net.pdfs, net.model_set.options.stream_widths,
                                                dims=dims))
        self.dims = self._scorer.dims
        self.n_dims = self._scorer.n_dims
        self._offset_var = self._offset_schedule(offset_prior, offset_window)
        self._offset_tail = None if self._offset_var is None else \
            self._scorer.widened(self._offset_var[-1])
        # transition structure, once
        self._pred = net.pred
        self._log_trans = net.log_trans
        self._trans_sum = np.exp(net.log_trans_sum)              # (S, K) linear
        if entry not in ENTRIES:
            raise GaitkitError(f"unknown decoder entry {entry!r} (choose from "
                               f"{', '.join(ENTRIES)})")
        self.entry = entry
        self._dur0 = np.ones(S, dtype=np.intp)         # frames spent in the step at entry
        if entry == "first":
            self._log_init = net.log_init
            self._init_sum = np.exp(net.log_init_sum - np.max(net.log_init_sum))
        else:
            share, before = self._occupancy()
            self._log_init = np.log(share)
            self._init_sum = share
            if durations is not None:
                self._dur0 = 1 + np.floor(before).astype(np.intp)
        self._log_final = net.log_final
        self._rows = np.arange(S)
        self._state_pdf = net.state_pdf
        self._labels = [str(m) for m in net.state_model]
        self._state_num = net.state_num
        self._position = net.state_position
        member = net.state_model_inst[None, :] == np.arange(net.n_models)[:, None]
        self._member = member.astype(np.float64)                 # (n_models, S)
        self._member_pos = self._member * self._position
        self._inst = net.state_model_inst
        self.durations = self._duration_bounds(durations)
        if resync is not None and not (isinstance(resync, (int, float)) and resync >= 0):
            raise GaitkitError(f"resync must be a log-score margin >= 0 or None, got {resync!r}")
        if resync is not None and strategy != "viterbi":
            raise GaitkitError(f"resync applies to the 'viterbi' strategy, not {strategy!r}")
        self.resync = None if resync is None else float(resync)
        if resync_hold not in HOLDS:
            raise GaitkitError(f"unknown resync_hold {resync_hold!r} (choose from "
                               f"{', '.join(HOLDS)})")
        self.resync_hold = resync_hold
        self._resync_margin = None if resync is None else self.resync * self._scorer.n_dims
        # the decision path: from a decided state, the states it may go to
        # next (itself and its successors), and whether that stays in the step
        succ = np.eye(S, dtype=bool)
        finite = np.isfinite(net.log_trans)
        succ[net.pred[finite], np.nonzero(finite)[0]] = True
        self._succ = succ
        self._same_inst = net.state_model_inst[:, None] == net.state_model_inst[None, :]
        num = np.asarray(net.state_num)
        # moving on inside the step (to the same or a later state of the
        # same model instance, by a transition or a re-synchronisation)
        self._onward = self._same_inst & (num[None, :] >= num[:, None])
        self._succ_within = succ & self._onward
        self._behind = self._same_inst & ~self._onward
        self._dmin_state = np.ones(S, dtype=np.intp)
        self._dmax_state = np.full(S, np.iinfo(np.intp).max, dtype=np.intp)
        if self.durations:
            for name, (d_min, d_max) in self.durations.items():
                self._dmin_state[net.state_model == name] = d_min
                self._dmax_state[net.state_model == name] = d_max
        # an entry never counts the step as long as its longest already
        np.minimum(self._dur0, np.maximum(self._dmax_state - 1, 1), out=self._dur0)
        self._allowed_next = np.empty(S, dtype=bool)
        # a re-synchronisation before the step's shortest duration: only
        # forward inside it or to the start of another step (resync_hold),
        # else anywhere but back inside it
        within = np.asarray(net.boundary == WITHIN)
        entry_state = (np.isfinite(net.log_trans) & ~within).any(axis=1)
        new_step = entry_state[None, :] & ~self._same_inst
        self._early_barred = ~self._onward & ~new_step if resync_hold != "off" \
            else self._behind
        self._hold_first = resync_hold == "on"
        # state, preallocated
        R = lag + 1
        self._ring = R
        self._back = np.zeros((R, S), dtype=np.intp)             # predecessor state
        self._delta_ring = np.zeros((R, S))
        self._post_ring = np.zeros((R, S))
        self._ll_ring = np.zeros(R)
        self._b_ring = np.zeros((R, S))                          # scaled b_t
        self._pred_flat = net.pred.ravel()
        self._beta = np.empty(S)
        self._delta = np.empty(S)
        self._post = np.empty(S)
        self._cand = np.empty(net.pred.shape)
        self._csum = np.empty(net.pred.shape)
        self._dur = np.ones(S, dtype=np.intp)
        self.reset()

    def _offset_schedule(self, offset_prior, offset_window):
        """The variances added to the observed dimensions at frames 0 ..
        `offset_window` - 1, shape (offset_window, n_dims), or None (see
        the class doc)."""
        if offset_prior is None:
            return None
        if not self._scorer.simple:
            raise GaitkitError("offset_prior needs models of one stream")
        prior = np.asarray(offset_prior, dtype=np.float64)
        if prior.shape != (self.n_dims,) or np.isnan(prior).any() or (prior < 0).any():
            raise GaitkitError(f"offset_prior must be {self.n_dims} frame counts >= 0 (inf: no "
                               f"offset), one per observed dimension; got shape {prior.shape}")
        window = int(offset_window)
        if window < 1:
            raise GaitkitError(f"offset_window must be at least 1 frame, got {offset_window!r}")
        n = np.arange(1, window + 1, dtype=np.float64)[:, None]
        across = self._model_variance() / (prior + 1.0)          # 0 where prior is inf
        with np.errstate(invalid="ignore"):
            var = np.where(np.isinf(prior), 0.0, across * prior / (n + prior))
        return var

    def _model_variance(self):
        """Each observed dimension's variance under the models, shape
        (n_dims,): the mixture of every state's components, each state
        weighted by its expected share of the frames (:meth:`_occupancy`)."""
        sc = self._scorer
        share, _ = self._occupancy()
        pdf_share = np.bincount(self.network.state_pdf, weights=share, minlength=sc.n_pdfs)
        w = pdf_share[sc.comp_pdf] * sc.comp_weight
        w = w / w.sum()
        cov = sc.covariances()
        var = np.diagonal(cov, axis1=1, axis2=2) if sc.full else cov
        mean = w @ sc.means
        return w @ (var + sc.means ** 2) - mean ** 2

    def _log_b(self, x, t0):
        """``log b`` per distinct state of the observed frames `x` (T, n_dims)
        that are frames ``t0 .. t0 + T - 1`` of the stream, shape (T, n_pdfs)."""
        if self._offset_var is None:
            return self._scorer.many(x)
        sc = self._scorer
        out = np.empty((x.shape[0], sc.n_pdfs))
        head = max(0, min(x.shape[0], self._offset_var.shape[0] - 1 - t0))
        for k in range(head):
            out[k] = sc.one_widened(x[k], self._offset_var[t0 + k])
        if head < x.shape[0]:
            out[head:] = sc.many_with(x[head:], self._offset_tail)
        return out

    def _occupancy(self):
        """Per network state: its share of the frames of an endless stream
        and the frames its model expects before it, shapes (S,), (S,).

        A state's expected duration is ``1 / (1 - a_ii)`` frames (its
        self-loop ``a_ii``); in an endless walk every model instance is
        visited as often as the others, so a state's share of the frames
        is its expected duration over the sum of all the network's.
        """
        net = self.network
        num = np.asarray(net.state_num)
        expected = np.empty(net.n_states)
        before = np.empty(net.n_states)
        for j in range(net.n_states):
            a = np.diag(np.asarray(net.model_set[str(net.state_model[j])].trans_mat,
                                   dtype=np.float64))[1:-1]
            d = 1.0 / np.maximum(1.0 - a, 1e-6)
            expected[j] = d[num[j] - 2]
            before[j] = d[:num[j] - 2].sum()
        return expected / expected.sum(), before

    def _duration_bounds(self, durations):
        """Per-predecessor step-duration bounds of `durations` (see the class doc)."""
        if durations is None:
            return None
        net = self.network
        names = {str(m) for m in net.state_model}
        unknown = sorted(set(durations) - names)
        if unknown:
            raise GaitkitError(f"duration bounds for model(s) {', '.join(unknown)} that the "
                               f"network does not use ({', '.join(sorted(names))})")
        lo = np.ones(len(net.state_model), dtype=np.intp)
        hi = np.full(len(net.state_model), np.iinfo(np.intp).max, dtype=np.intp)
        clean = {}
        for name, bounds in durations.items():
            try:
                d_min, d_max = (int(v) for v in bounds)
            except (TypeError, ValueError):
                raise GaitkitError(f"duration bounds of model {name!r} must be two whole "
                                   f"numbers of frames (min, max), got {bounds!r}") from None
            if not 1 <= d_min <= d_max:
                raise GaitkitError(f"duration bounds of model {name!r} must satisfy "
                                   f"1 <= min <= max, got ({d_min}, {d_max})")
            at = net.state_model == name
            lo[at], hi[at] = d_min, d_max
            clean[name] = (d_min, d_max)
        self._within = np.asarray(net.boundary == WITHIN)
        self._dmin_pred = lo[net.pred]
        self._dmax_pred = hi[net.pred]
        return clean

    def _follow(self, delta):
        """The viterbi strategy's decision for the newest frame.

        Without `resync`: the best partial path's state (the paper's).
        With it: the decision path moves only along the network (it stays
        or goes to a successor, and leaves a step no sooner than the
        step's shortest duration), choosing the best partial score among
        those states, unless the best state of all is more than `resync`
        log units per observed dimension ahead: then it re-synchronises
        there, though never to an earlier state of the decided step (a
        restart of its model with no other step between).  Once the
        decided step is as long as its longest, it must end, and a
        re-synchronisation may not restart the same model either.  The partial paths
        flip between near-equal hypotheses from frame to frame; following
        one path keeps a flip from counting as a step.
        """
        best = int(delta.argmax())
        if self.resync is None:
            return best
        j = self._decided
        if j < 0:
            nxt = best
        else:
            ok = self._allowed_next
            if self._decided_dur >= self._dmax_state[j]:
                np.logical_not(self._succ_within[j], out=ok)      # the step must end,
                # and a re-synchronisation may not restart it either
                best = int(np.where(self._same_inst[j], -np.inf, delta).argmax())
            else:
                long_enough = self._decided_dur >= self._dmin_state[j]
                np.logical_or(self._succ_within[j], long_enough, out=ok)
                # nor re-synchronise back inside the step: that would restart
                # the model with no other step between (in an alternating
                # network, an inserted step and a deleted one); with
                # resync_hold, nor out of a step shorter than its shortest
                held = not long_enough and (self._hold_first or not self._first_step)
                barred = self._early_barred[j] if held else self._behind[j]
                best = int(np.where(barred, -np.inf, delta).argmax())
            ok &= self._succ[j]
            local = int(np.where(ok, delta, -np.inf).argmax())
            nxt = local
            if not ok[local] or delta[best] - delta[local] > self._resync_margin:
                nxt = best
                self.resyncs += 1
        # a re-synchronisation forward inside the step does not restart its
        # count: the step still ends at its longest duration
        if j < 0:
            self._decided_dur = int(self._dur0[nxt])
        elif self._onward[j, nxt]:
            self._decided_dur += 1
        else:
            self._decided_dur = 1
            self._first_step = False
        self._decided = nxt
        return nxt

    def _best_predecessor(self, delta):
        """The predecessor column chosen for every state: the Viterbi max,
        over the transitions the step-duration bounds allow.

        Fills ``self._cand`` with the candidate scores and, with bounds,
        moves ``self._dur`` (frames the chosen path has spent in the
        state's model instance) one frame on.
        """
        cand = self._cand
        np.add(delta[self._pred], self._log_trans, out=cand)
        if self.durations is None:
            return cand.argmax(axis=1)
        dur_pred = self._dur[self._pred]
        # stay in the model while it is shorter than its longest step; leave
        # it once it is as long as its shortest
        allowed = np.where(self._within, dur_pred < self._dmax_pred,
                           dur_pred >= self._dmin_pred)
        k = np.where(allowed, cand, -np.inf).argmax(axis=1)
        # a state all of whose transitions the bounds forbid keeps its
        # unconstrained best, so that the network can never be left empty
        dead = ~(allowed[self._rows, k] & np.isfinite(cand[self._rows, k]))
        if dead.any():
            k[dead] = cand[dead].argmax(axis=1)
        np.add(dur_pred[self._rows, k], 1, out=self._dur)
        self._dur[~self._within[self._rows, k]] = 1
        return k

    @classmethod
    def from_model_set(cls, model_set, names=("L", "R"), *, network: str = "alternating",
                       dims=None, strategy: str = "viterbi", lag: int = 0,
                       first=None) -> "OnlineDecoder":
        """A decoder over the simple networks of :mod:`gaitkit.decode.network`.

        Parameters
        ----------
        model_set : ModelSet
        names : sequence of str
            The models, in cycle order for ``"alternating"``.
        network : {"alternating", "free-loop"}
        dims, strategy, lag
            As for the constructor.
        first : str, optional
            ``"alternating"`` only: the model the stream starts with.
        """
        if network == "alternating":
            net = netmod.alternating(model_set, names, first=first)
        elif network == "free-loop":
            net = netmod.free_loop(model_set, names)
        else:
            raise GaitkitError(f"unknown network {network!r} (alternating or free-loop)")
        return cls(net, dims=dims, strategy=strategy, lag=lag)

    # -- state ----------------------------------------------------------------
    def reset(self):
        """Forget the stream: the next frame is frame 0 again."""
        self.t = 0
        self._dur[:] = self._dur0
        self._decided = -1                 # the decision path's state and its
        self._decided_dur = 0              # frames in the decided step so far
        self._first_step = True            # the decided step is the take's first
        self.resyncs = 0
        self._delta.fill(-np.inf)
        self._post.fill(0.0)
        self._back.fill(0)
        self._delta_ring.fill(0.0)
        self._post_ring.fill(0.0)
        self._ll_ring.fill(0.0)
        self._b_ring.fill(0.0)

    @property
    def posteriors(self) -> np.ndarray:
        """The filtered state posteriors ``p(s_t | x_1..x_t)`` of the last frame, shape (S,)."""
        return self._post.copy()

    @property
    def arrays(self) -> dict:
        """The decoder's working arrays (their sizes never change)."""
        return {"back": self._back, "delta_ring": self._delta_ring,
                "post_ring": self._post_ring, "ll_ring": self._ll_ring,
                "b_ring": self._b_ring, "beta": self._beta,
                "delta": self._delta, "post": self._post,
                "cand": self._cand, "csum": self._csum}

    # -- per frame --------------------------------------------------------------
    def push(self, frame) -> FrameDecision | None:
        """Consume one frame; return the decision due now.

        Parameters
        ----------
        frame : array-like, shape (n_full,) or (n_dims,)
            A full model vector (the observed dimensions are taken from it)
            or just the observed dimensions, in increasing dimension order.

        Returns
        -------
        FrameDecision or None
            ``None`` while a fixed-lag decoder fills its lag.
        """
        x = np.asarray(frame, dtype=np.float64)
        if x.ndim != 1:
            raise GaitkitError(f"push takes one frame (a vector), got shape {x.shape}")
        x = self._observed(x)
        if self._offset_var is not None:
            return self._advance(self._log_b(x[None], self.t)[0][self._state_pdf])
        return self._advance(self._scorer(x)[self._state_pdf])

    def _observed(self, x):
        if x.shape[-1] != self.n_dims:
            if x.shape[-1] != self._scorer.full_dim:
                raise GaitkitError(f"frame has {x.shape[-1]} values, expected "
                                   f"{self.n_dims} observed or {self._scorer.full_dim}")
            x = x[..., self.dims]
        return x

    def push_many(self, frames) -> list:
        """:meth:`push` every row of `frames`, scoring them in one batched call.

        The same recursion as frame-by-frame pushing (the likelihoods may
        differ from :meth:`push`'s in the last bits, as they are summed in
        another order); for file replay, where all frames are known.

        Parameters
        ----------
        frames : array-like, shape (T, n_full) or (T, n_dims)

        Returns
        -------
        list of FrameDecision
            The decisions due, in frame order (a fixed-lag decoder's last
            `lag` frames come from :meth:`flush`).
        """
        x = np.asarray(frames, dtype=np.float64)
        if x.ndim != 2:
            raise GaitkitError(f"push_many takes frames of shape (T, n), got {x.shape}")
        log_b = self._log_b(self._observed(x), self.t)[:, self._state_pdf]
        out = []
        for row in log_b:
            d = self._advance(row)
            if d is not None:
                out.append(d)
        return out

    def viterbi_states(self, frames) -> np.ndarray:
        """The forward-only Viterbi decisions of a whole take, fast.

        For file replay with the ``"viterbi"`` strategy: the network state
        :meth:`push` would decide at every frame (the same recursion on the
        partial Viterbi scores, with the likelihoods scored in one batched
        call as :meth:`push_many` does), without the forward filter, the
        scores or the progress.  Starts from a reset and leaves the decoder
        reset.

        Parameters
        ----------
        frames : array-like, shape (T, n_full) or (T, n_dims)

        Returns
        -------
        ndarray of int, shape (T,)
            Network state instance decided at each frame.
        """
        if self.strategy != "viterbi":
            raise GaitkitError(f"viterbi_states decides as the 'viterbi' strategy; this "
                               f"decoder's is {self.strategy!r}")
        x = np.asarray(frames, dtype=np.float64)
        if x.ndim != 2:
            raise GaitkitError(f"viterbi_states takes frames of shape (T, n), got {x.shape}")
        log_b = self._log_b(self._observed(x), 0)[:, self._state_pdf]
        self.reset()
        out = np.empty(log_b.shape[0], dtype=np.intp)
        if not out.size:
            return out
        kern = kernels()
        if kern is not None:
            return self._viterbi_compiled(kern, log_b, out)
        delta = self._log_init + log_b[0]
        rows, cand = self._rows, self._cand
        for t in range(log_b.shape[0]):
            if t:
                k = self._best_predecessor(delta)
                delta = cand[rows, k] + log_b[t]
            best = delta.max()
            if not np.isfinite(best):
                raise GaitkitError(f"frame {t}: no state of the network can emit it "
                                   f"(all partial paths are impossible)")
            delta -= best
            out[t] = self._follow(delta)
        resyncs = self.resyncs
        self.reset()
        self.resyncs = resyncs
        return out

    def _viterbi_compiled(self, kern, log_b, out):
        """:meth:`viterbi_states`' recursion as one compiled loop
        (:mod:`gaitkit.decode._jit`): the same decisions."""
        bounded = self.durations is not None
        pred = np.ascontiguousarray(self._pred, dtype=np.int64)
        if bounded:
            within, dmin_pred, dmax_pred = self._within, self._dmin_pred, self._dmax_pred
        else:
            within = np.zeros(pred.shape, dtype=bool)
            dmin_pred = dmax_pred = np.zeros(pred.shape, dtype=np.int64)
        bad, resyncs = kern.viterbi_run(
            np.ascontiguousarray(self._log_init, dtype=np.float64),
            np.ascontiguousarray(log_b, dtype=np.float64), pred,
            np.ascontiguousarray(self._log_trans, dtype=np.float64), bounded,
            np.ascontiguousarray(within, dtype=np.bool_),
            np.ascontiguousarray(dmin_pred, dtype=np.int64),
            np.ascontiguousarray(dmax_pred, dtype=np.int64),
            self.resync is not None,
            self._resync_margin if self.resync is not None else 0.0,
            self._succ, self._succ_within, self._same_inst, self._onward, self._behind,
            np.ascontiguousarray(self._early_barred), self._hold_first,
            self._dmin_state.astype(np.int64),
            self._dmax_state.astype(np.int64), self._dur0.astype(np.int64), out)
        if bad >= 0:
            raise GaitkitError(f"frame {bad}: no state of the network can emit it "
                               f"(all partial paths are impossible)")
        self.resyncs = int(resyncs)
        return out

    def _advance(self, log_b):
        """One step of the recursions on the frame's ``log b`` per network state."""
        top = log_b.max()
        b = np.exp(log_b - top)
        slot = self.t % self._ring
        delta, post = self._delta, self._post
        if self.t == 0:
            np.add(self._log_init, log_b, out=delta)
            self._back[slot] = self._rows
            np.multiply(self._init_sum, b, out=post)
        else:
            cand = self._cand
            k = self._best_predecessor(delta)
            self._back[slot] = self._pred[self._rows, k]
            np.add(cand[self._rows, k], log_b, out=delta)
            np.multiply(post[self._pred], self._trans_sum, out=self._csum)
            np.multiply(self._csum.sum(axis=1), b, out=post)
        best = delta.max()
        if not np.isfinite(best):
            raise GaitkitError(f"frame {self.t}: no state of the network can emit it "
                               f"(all partial paths are impossible)")
        delta -= best
        c = post.sum()
        if c <= 0.0 or not np.isfinite(c):
            # the predictive likelihood underflowed: restart the filter from
            # the Viterbi scores (a rescue, so decisions stay defined)
            np.exp(delta, out=post)
            c = post.sum()
            log_c = np.log(c) + top
        else:
            log_c = np.log(c) + top
        post /= c
        self._delta_ring[slot] = delta
        self._post_ring[slot] = post
        self._ll_ring[slot] = log_c / self.n_dims
        self._b_ring[slot] = b
        self.t += 1
        if self.strategy == "viterbi":
            return self._decision(self.t - 1, self._follow(delta))
        if self.t <= self.lag:
            return None
        if self.strategy == "filter":
            return self._smoothed(self.t - 1 - self.lag)
        j = int(delta.argmax())
        t = self.t - 1
        for _ in range(self.lag):
            j = int(self._back[t % self._ring, j])
            t -= 1
        return self._decision(t, j)

    def posterior(self, frame: int) -> np.ndarray:
        """The filtered state posteriors ``p(s_frame | x_1..x_frame)``.

        Parameters
        ----------
        frame : int
            One of the last ``lag + 1`` frames pushed.

        Returns
        -------
        ndarray, shape (n_states,)
            A read-only view over the network's states (valid until the
            next :meth:`push`).
        """
        if not (self.t - self._ring <= frame < self.t) or frame < 0:
            raise GaitkitError(f"frame {frame} is not among the last {self._ring} frames "
                               f"pushed (0..{self.t - 1})")
        view = self._post_ring[frame % self._ring].view()
        view.flags.writeable = False
        return view

    def flush(self) -> list:
        """Decide the frames still pending at the end of the stream.

        For ``"fixed-lag"``, the last ``min(lag, t)`` frames are traced back
        from the best state that can end the network (HVite's final
        traceback); the other strategies have nothing pending.

        Returns
        -------
        list of FrameDecision, in frame order
        """
        if self.strategy == "viterbi" or self.t == 0:
            return []
        n = min(self.lag, self.t)
        if n == 0:
            return []
        if self.strategy == "filter":
            return [self._smoothed(u) for u in range(self.t - n, self.t)]
        final = self._delta + self._log_final
        j = int(final.argmax()) if np.isfinite(final.max()) else int(self._delta.argmax())
        t = self.t - 1
        path = [(t, j)]
        for _ in range(n - 1):
            j = int(self._back[t % self._ring, j])
            t -= 1
            path.append((t, j))
        return [self._decision(t, j) for t, j in reversed(path)]

    def _smoothed(self, u):
        """Decide frame `u` from ``p(s_u | x_1..x_t)``, t the last frame pushed."""
        beta = self._beta
        beta.fill(1.0)
        S = beta.shape[0]
        for s in range(self.t - 1, u, -1):
            w = self._trans_sum * (self._b_ring[s % self._ring] * beta)[:, None]
            beta[:] = np.bincount(self._pred_flat, weights=w.ravel(), minlength=S)
            beta /= beta.max()
        post = self._post_ring[u % self._ring] * beta
        total = post.sum()
        if total > 0:
            post /= total
        else:
            post = self._post_ring[u % self._ring]
        return self._decision(u, int(post.argmax()), filtered=True, post=post)

    def _decision(self, t, j, filtered=False, post=None):
        slot = t % self._ring
        if post is None:
            post = self._post_ring[slot]
        if filtered:
            p = post[j]
            score = float(np.log(p)) if p > 0 else -np.inf
        else:
            d = self._delta_ring[slot]
            score = float(d[j] - np.log(np.exp(d).sum()))
        inst = self._inst[j]
        den = post @ self._member[inst]
        progress = float(post @ self._member_pos[inst] / den) if den > 0 else \
            float(self._position[j])
        return FrameDecision(t, self._labels[j], int(self._state_num[j]), j, score,
                             float(self._ll_ring[slot]), progress)

    def filtered_posteriors(self, frames) -> np.ndarray:
        """The filtered state posteriors ``p(s_t | x_1..x_t)`` of every frame
        of a whole take, in one pass.

        For file replay: what :meth:`posterior` gives for each frame as the
        frames are pushed one by one (the same forward recursion, with the
        likelihoods scored in one batched call as :meth:`push_many` does,
        so they may differ from :meth:`push`'s in the last bits).  When the
        predictive likelihood of a frame underflows, the streamed filter
        restarts from the partial Viterbi scores (see :meth:`_advance`); the
        take is then run through that recursion instead.  Starts from a
        reset and leaves the decoder reset.

        Parameters
        ----------
        frames : array-like, shape (T, n_full) or (T, n_dims)

        Returns
        -------
        ndarray, shape (T, n_states)
        """
        x = np.asarray(frames, dtype=np.float64)
        if x.ndim != 2:
            raise GaitkitError(f"filtered_posteriors takes frames of shape (T, n), got {x.shape}")
        log_b = self._log_b(self._observed(x), 0)[:, self._state_pdf]
        self.reset()
        out = np.empty(log_b.shape)
        csum = self._cand.copy()
        for t, row in enumerate(log_b):
            b = np.exp(row - row.max())
            if t == 0:
                post = self._init_sum * b
            else:
                # the operations of _advance, in its order (the same bits)
                np.multiply(out[t - 1][self._pred], self._trans_sum, out=csum)
                post = csum.sum(axis=1) * b
            c = post.sum()
            if c <= 0.0 or not np.isfinite(c):
                # the rescue needs the Viterbi recursion's scores
                return self._posteriors_advanced(log_b)
            out[t] = post / c
        return out

    def _posteriors_advanced(self, log_b):
        """:meth:`filtered_posteriors` by the whole per-frame recursion
        (:meth:`_advance`), from a reset; leaves the decoder reset."""
        self.reset()
        out = np.empty(log_b.shape)
        for t, row in enumerate(log_b):
            self._advance(row)
            out[t] = self._post
        self.reset()
        return out
