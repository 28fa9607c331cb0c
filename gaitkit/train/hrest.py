"""HRest: Baum-Welch re-estimation of one model on its isolated segments.

HTK's behaviour (fixtures README quirk 7): the segments are those of HInit
(inclusive end frame); every iteration runs forward-backward on each
segment, accumulates occupancies down to ``log gamma > -708``, and updates
the model (transition rows renormalised, variances floored by
``varFloor1``, default minimum 0); it stops after the iteration whose
average log probability per segment changed by less than ``epsilon``, or
after ``max_iter`` iterations.  Each iteration's update is kept (unlike
HInit).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gaitkit.errors import ConvergenceError, GaitkitError
from gaitkit.hmm import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream
from gaitkit.htk.args import switch
from gaitkit.htk.mmf import write_mmf
from gaitkit.train.driver import PrototypeOptions, check_covariances, flag_words, \
    load_segments, model_summary, finish_estimation, record_iteration, say_regularised, start_prototype_run, \
    update_flags_switch
from gaitkit.train.forward_backward import (Composite, FBResult, GaussianScorer,
                                            forward_backward, forward_backward_batch)
from gaitkit.train.hrest_mixture import rest_mixtures
from gaitkit.train.stats import Accumulators
from gaitkit.train.update import update_model_set

__all__ = ["HRestResult", "hrest", "state_durations", "MIN_LOG_OCC", "duration_model_set",
           "HRestOptions", "run"]

#: HTK's MINEARG: the smallest exponent HRest still exponentiates.
MIN_LOG_OCC = -708.3


def _state_names(hmm):
    """How each emitting state of `hmm` is named in error messages."""
    return [f"model {hmm.name!r} state {k + 2}" for k in range(len(hmm.states))]


@dataclass
class HRestResult:
    """The course of an HRest run (see :class:`~gaitkit.train.hinit.HInitResult`)."""
    avg_log_probs: list = field(default_factory=list)
    changes: list = field(default_factory=list)
    converged: bool = False
    iterations: int = 0
    n_used: int = 0
    regularised: list = field(default_factory=list)
    durations: np.ndarray | None = None


def state_durations(hmm, segments):
    """Mean and variance of each emitting state's duration, in frames.

    HTS's ``HRest -g``: each segment gives, under the posterior of the
    model, the expected duration ``E[d_j] = sum_t gamma_j(t)`` and the
    expected squared duration ``E[d_j^2]`` of every state (exactly: the
    probability of staying in ``j`` from ``t`` to ``t'`` summed over all
    pairs, which for a left-to-right model is the probability of being in
    ``j`` at both times); the model's duration mean is the average of
    ``E[d_j]`` and its variance the average of ``E[d_j^2]`` minus the
    squared mean.  HTS uses the final (re-estimated) model.

    Parameters
    ----------
    hmm : HMM
    segments : list of ndarray, each (L, n)

    Returns
    -------
    ndarray, shape (E, 2)
        Mean and variance per state, in frames.
    """
    e = len(hmm.states)
    scorer = GaussianScorer([s.gaussian for s in hmm.states], _state_names(hmm))
    comp = Composite([hmm], [np.arange(e)])
    log_stay = np.diag(hmm.log_trans_mat())[1:-1]
    d1, d2 = [], []
    for seg in segments:
        log_b = scorer.log_likelihoods(seg.astype(np.float64))
        try:
            fb = forward_backward(comp, log_b)
        except ConvergenceError:
            continue
        la, lbeta, lp = fb.log_alpha, fb.log_beta, fb.log_prob
        pair = np.zeros(e)
        log_s = np.full(e, -np.inf)
        for t in range(1, seg.shape[0]):
            # sum over t0 < t of alpha_j(t0) prod_{u=t0+1..t} a_jj b_j(u)
            log_s = np.logaddexp(log_s, la[t - 1]) + log_stay + log_b[t]
            with np.errstate(over="ignore"):
                pair += np.exp(log_s + lbeta[t] - lp)
        g = fb.gamma.sum(axis=0)
        d1.append(g)
        d2.append(g + 2.0 * pair)
    if not d1:
        raise GaitkitError(f"no usable segment to estimate the durations of {hmm.name!r}")
    mean = np.mean(d1, axis=0)
    var = np.mean(d2, axis=0) - mean ** 2
    return np.stack([mean, var], axis=1)


def hrest(model_set, name, segments, *, var_floor=None, max_iter=20, epsilon=1e-4,
          flags=frozenset("tmv"), min_segments=3, weight_floor=0.0, echo=None, tool="HRest",
          label=None) -> HRestResult:
    """Run HRest on the model `name` of `model_set` (updated in place).

    Parameters
    ----------
    model_set : ModelSet
    name : str
    segments : list of ndarray
    var_floor : ndarray or float, optional
        ``varFloor1``; default no floor (HRest's minimum variance 0).
    max_iter, epsilon : ``-i``, ``-e``
    flags : frozenset
        ``-u`` (``w``: the weights of mixture states; the tool's default is
        ``tmvw`` as HRest's).
    min_segments : int
        ``-m``.
    weight_floor : float
        ``-w``: the mixture weight floor in units of MINMIX (1e-5).
    echo : callable(str), optional
        Trace lines.
    label : str, optional
        The segment label, for messages.

    Raises
    ------
    GaitkitError
        Too few segments, or none usable.
    """
    hmm = model_set[name]
    if len(segments) < min_segments:
        what = f"label {label!r}" if label is not None else f"model {name!r}"
        raise GaitkitError(f"{tool}: only {len(segments)} training segments of {what} "
                           f"(at least {min_segments} needed, -m)")
    say = echo or (lambda s: None)
    single = ModelSet(model_set.options, {name: hmm}, model_set.macros)
    result = HRestResult()
    if any(len(st.streams[0].mixtures) > 1 for st in hmm.states):
        return rest_mixtures(single, name, segments, result, var_floor=var_floor,
                             max_iter=max_iter, epsilon=epsilon, flags=flags,
                             weight_floor=weight_floor, say=say, tool=tool)
    # All segments are scored in one product and run through one padded
    # forward-backward (forward_backward_batch); the statistics are then
    # matrix products over all their frames at once.
    xs = [np.asarray(seg, dtype=np.float64) for seg in segments]
    x_all = np.concatenate(xs) if xs else np.zeros((0, hmm.vec_size))
    bounds = np.cumsum([0] + [x.shape[0] for x in xs])
    old_p = None
    it = 0
    while True:
        it += 1
        e = len(hmm.states)
        comp = Composite([hmm], [np.arange(e)])
        scorer = GaussianScorer([s.gaussian for s in hmm.states], _state_names(hmm))
        acc = Accumulators.zeros(single)
        st = acc.models[name]
        log_pdf = scorer.log_likelihoods(x_all)
        fbs = forward_backward_batch([comp] * len(xs),
                                     [log_pdf[a:b] for a, b in zip(bounds[:-1], bounds[1:])],
                                     min_log_occ=MIN_LOG_OCC)
        gamma = np.zeros((x_all.shape[0], e))
        # the transition counts are linear in the arc, entry and exit counts,
        # which all segments share the layout of: summed first, turned into
        # a matrix once
        sums = [np.zeros(comp.arc_src.size), np.zeros(e), np.zeros(e)]
        # HTK adds the segments' log probabilities in single precision
        # (LogFloat): so does the sum here, so that the stopping test sees
        # HTK's rounding (tests/fixtures/README.md, HRest convergence)
        total32, used = np.float32(0.0), 0
        for fb, a, b in zip(fbs, bounds[:-1], bounds[1:]):
            if fb is None:
                say(f"Example {used + 1} skipped")
                continue
            seg_prob32 = np.float32(fb.log_prob)
            total32 = np.float32(total32 + seg_prob32)
            used += 1
            st.occurrences += 1
            for total, part in zip(sums, (fb.arc_counts, fb.init_counts, fb.final_counts)):
                total += part
            gamma[a:b] = fb.gamma
        if used:
            summed = FBResult(0.0, None, None, None, *sums)
            st.trans += summed.transition_counts(comp, [hmm.num_states])[0]
        occ = gamma.sum(axis=0)
        st.occ += occ
        st.gauss_occ += occ
        for k in range(e):
            w = gamma[:, k]
            rows = np.flatnonzero(w)
            z = x_all[rows] - st.ref_mean[k]
            w = w[rows]
            st.sum_x[k] += w @ z
            if st.full:
                zw = z * np.sqrt(w)[:, None]
                st.sum_xx[k] += zw.T @ zw          # numpy: one syrk
            else:
                st.sum_xx[k] += w @ (z * z)
        rep = update_model_set(single, acc, flags=flags, min_examples=0,
                               var_floor=var_floor, renormalise=True, tool=tool)
        result.regularised += rep.regularised
        new_p = float(np.float32(total32 / np.float32(used)))
        converged = record_iteration(result, it, new_p, used, old_p, epsilon, say)
        old_p = new_p
        if converged or it >= max_iter:
            break
    return finish_estimation(result, converged, it, say)


# ---------------------------------------------------------------- the tool

def duration_model_set(name, durations):
    """HTS's duration model of one HMM: one emitting state, E one-dim streams.

    Parameters
    ----------
    name : str
    durations : ndarray, shape (E, 2)
        Each emitting state's duration mean and variance, in frames.
    """
    e = durations.shape[0]
    streams = [Stream([Mixture(1.0, Gaussian.diagonal([m], [v]))]) for m, v in durations]
    tm = np.zeros((3, 3))
    tm[0, 1] = 1.0
    tm[1, 2] = 1.0
    hmm = HMM(name, [State(streams)], tm)
    opts = Options(vec_size=e, stream_widths=(1,) * e, parm_kind="USER", cov_kind="DIAGC",
                   msd_info=(0,) * e)
    return ModelSet(opts, {name: hmm}, {})


@dataclass(frozen=True, kw_only=True)
class HRestOptions(PrototypeOptions):
    """HRest's options: ``hrest [options] hmm dataFiles...``.

    Attributes
    ----------
    epsilon : float
        ``-e``: convergence threshold of the average log probability.
    duration_file : str, optional
        ``-g`` (HTS): write a state-duration model there.
    max_iter : int
        ``-i``: maximum iterations.
    segment_label : str, optional
        ``-l``: the label whose segments are used.
    min_segments : int
        ``-m``: minimum number of segments.
    update_flags : frozenset of str
        ``-u``: what to update (``tmvw``).
    min_variance : float, optional
        ``-v``: the variance floor without a ``~v varFloor1`` macro (None: 0).
    weight_floor : float
        ``-w``: mixture weights are floored at ``f * MINMIX`` (1e-5) and the
        others scaled to sum to one (no effect on single-Gaussian states).
    """
    TOOL = "HRest"
    USAGE = "hrest [options] hmm dataFiles..."
    epsilon: float = switch("e", 1e-4, types=(float,), low=0.0, help="convergence epsilon")
    duration_file: str | None = switch("g", help="write a state-duration model (HTS)")
    max_iter: int = switch("i", 20, types=(int,), low=1, help="maximum iterations")
    segment_label: str | None = switch("l", help="segment label")
    min_segments: int = switch("m", 3, types=(int,), low=1, help="minimum number of segments")
    # HRest's default is tmvw (the weights of mixture states are re-estimated)
    update_flags: frozenset = update_flags_switch("tmvw")
    min_variance: float | None = switch("v", types=(float,), low=0.0, help="minimum variance")
    weight_floor: float = switch("w", 0.0, types=(float,), low=0.0, high=100000.0,
                                 help="mixture weight floor, times MINMIX (0)")


def run(options: HRestOptions, out=None) -> int:
    """Run HRest on one model: its segments, Baum-Welch, the model saved.

    Parameters
    ----------
    options : HRestOptions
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
    check_covariances(files, "HRest")
    name = list(ms.hmms)[-1]
    hmm = ms.hmms[name]
    label = options.segment_label
    floor = ms.var_floor(1)
    if floor is None and options.min_variance is not None:
        floor = options.min_variance
    if sess.trace:
        model_summary(sess, "Reestimating", options.model, hmm, ms, label,
                      [f" MaxIter  :  {options.max_iter}",
                       f" Epsilon  :  {options.epsilon:f}",
                       # HRest prints this before it counts the mixtures: never MixWeights
                       f" Updating :  {flag_words(flags - {'w'}, 'hrest')}"])
    segs = load_segments(options, options.data_files, hmm, label, "HRest")
    if sess.trace and segs:
        lens = [s.shape[0] for s in segs]
        sess.say(f"{len(segs)} Examples loaded, Max length = {max(lens)}, "
                 f"Min length = {min(lens)}")
    result = hrest(ms, name, segs, var_floor=floor, max_iter=options.max_iter,
                   epsilon=options.epsilon, flags=flags, min_segments=options.min_segments,
                   weight_floor=options.weight_floor, echo=sess.say if sess.trace else None,
                   label=label)
    say_regularised(sess, result.regularised)
    files.save(options.out_dir, binary=options.binary)
    if options.duration_file is not None:
        write_mmf(options.duration_file,
                  duration_model_set(name, state_durations(hmm, segs)),
                  binary=options.binary)
    sess.finish()
    return 0
