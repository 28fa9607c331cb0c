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
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from gaitkit.errors import GaitkitError, GaitkitWarning
from gaitkit.hmm import ModelSet
from gaitkit.htk.args import switch
from gaitkit.train.driver import PrototypeOptions, check_covariances, flag_words, \
    load_segments, model_summary, say_regularised, start_prototype_run, update_flags_switch
from gaitkit.train.forward_backward import GaussianScorer, viterbi
from gaitkit.train.stats import Accumulators
from gaitkit.train.covariance import invert_covariance, regularised_message
from gaitkit.train.update import update_model_set

__all__ = ["HInitResult", "uniform_states", "uniform_segmentation", "hinit",
           "DEFAULT_MIN_VAR", "HInitOptions", "run"]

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
    """
    avg_log_probs: list = field(default_factory=list)
    changes: list = field(default_factory=list)
    converged: bool = False
    iterations: int = 1
    updates: int = 0
    regularised: list = field(default_factory=list)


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


def hinit(model_set, name, segments, *, var_floor=None, max_iter=20, epsilon=1e-4,
          flags=frozenset("tmvw"), min_segments=3, uniform=True, echo=None,
          tool="HInit", label=None) -> HInitResult:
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
    if var_floor is None:
        var_floor = DEFAULT_MIN_VAR
    if len(segments) < min_segments:
        what = f"label {label!r}" if label is not None else f"model {name!r}"
        raise GaitkitError(f"{tool}: only {len(segments)} training segments of {what} "
                           f"(at least {min_segments} needed, -m)")
    say = echo or (lambda s: None)
    result = HInitResult()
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
        delta = None if total_p is None else float(np.float32(new_p) - np.float32(total_p))
        converged = it > 1 and abs(delta) < epsilon
        if not converged:
            rep = update_model_set(single, acc, flags=flags, min_examples=0,
                                   var_floor=var_floor, renormalise=True, tool=tool)
            result.regularised += rep.regularised
            result.updates += 1
        total_p = new_p
        result.avg_log_probs.append(new_p)
        if delta is None:
            say(f"Iteration {it}: Average LogP ={new_p:12.5f}")
        else:
            result.changes.append(delta)
            say(f"Iteration {it}: Average LogP ={new_p:12.5f}  Change ={delta:12.5f}")
        it += 1
    result.converged = converged
    result.iterations = it
    say(f"Estimation {'converged' if converged else 'aborted'} at iteration {it}")
    return result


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
                   uniform=options.uniform, echo=sess.say if sess.trace else None,
                   label=label)
    say_regularised(sess, result.regularised)
    run_.save_renamed(name, options.output_name)
    sess.finish()
    return 0
