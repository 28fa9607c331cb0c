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
import os
import warnings
from dataclasses import dataclass

import numpy as np

from gaitkit.errors import ConvergenceError, GaitkitError, GaitkitWarning, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk.args import beam_triple, beam_values, positional, switch
from gaitkit.htk.hmmlist import read_hmm_list
from gaitkit.htk.macrofiles import MacroFiles
from gaitkit.htk.script import read_script
from gaitkit.htk.session import Session, data_files, frames_of
from gaitkit.train.driver import TrainOptions, check_covariances, check_out_dir, \
    update_flags_switch
from gaitkit.train.forward_backward import (Composite, GaussianScorer, forward_backward,
                                            forward_backward_batch)
from gaitkit.train.mixture import collect_mixtures, update_mixtures
from gaitkit.train.stats import Accumulators
from gaitkit.train.update import update_model_set
from gaitkit.train.utterance import UtteranceResult

__all__ = ["PreparedSet", "accumulate_utterance", "collect", "reestimate",
           "UtteranceResult", "MIN_LOG_FWD", "MIN_LOG_OCC", "HERestOptions", "run",
           "format_stats"]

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


# ---------------------------------------------------------------- the tool

@dataclass(frozen=True, kw_only=True)
class HERestOptions(TrainOptions):
    """HERest's options: ``herest [options] hmmList dataFiles...``.

    With ``parallel=0`` the data files are accumulator files to merge.

    Attributes
    ----------
    min_log_fwd : float
        ``-c``: forward-pass beam and Gaussian-occupancy threshold
        (statistics where ``log gamma > -f``).
    min_examples : int
        ``-m``: a model seen in fewer label instances is copied unchanged.
    parallel : int, optional
        ``-p N``: N > 0 saves this shard's accumulators as ``HER<N>.acc``
        in ``-M`` and stops; 0 merges the accumulator files and updates.
    stats_file : str, optional
        ``-s``: write the state occupation statistics.
    beam : tuple (f, i, l), optional
        ``-t f [i l]``: the backward beam, widened by i up to l.
    update_flags : frozenset of str
        ``-u`` (``tmvw``).
    min_variance : float, optional
        ``-v``: minimum variance; also turns variance flooring on.
    model_dir, out_ext, in_ext : str, optional
        ``-d``, ``-o``, ``-x``: declared so that they are refused by name
        (gaitkit loads and saves the models as MMFs).
    speaker_mask : str, optional
        ``-h``: HTK's speaker name mask.  HTK uses it only to group the
        files by speaker for adaptation transforms, which gaitkit does not
        estimate (``-u a`` is refused); without them HTK's models are the
        same with or without it, and so are gaitkit's.
    weight_floor : float, optional
        ``-w f``: mixture weights are floored at ``f * MINMIX`` (1e-5) and
        the others scaled to sum to one (no effect on single-Gaussian
        states).
    hmm_list : str
        The model list file.
    data_files : tuple of str
        Data (or accumulator) files after those of the ``-S`` scripts.
    """
    TOOL = "HERest"
    USAGE = "herest [options] hmmList dataFiles..."
    MIN_POSITIONAL = 1
    min_log_fwd: float = switch("c", MIN_LOG_FWD, types=(float,), low=0.0, high=1000.0,
                                help="forward-pass pruning threshold (10)")
    min_examples: int = switch("m", 3, types=(int,), low=0, high=1000,
                               help="minimum examples to update a model (3)")
    parallel: int | None = switch("p", types=(int,), low=0, high=500,
                                  help="parallel mode: shard number, 0 = merge")
    stats_file: str | None = switch("s", help="write state occupation statistics")
    beam: tuple | None = switch("t", types=(float, float, float), min_values=1, low=0.0,
                                help="pruning f [i l]", convert=beam_triple,
                                to_text=beam_values)
    update_flags: frozenset = update_flags_switch("tmvw")
    min_variance: float | None = switch("v", types=(float,), low=0.0, high=10.0,
                                        help="minimum variance")
    weight_floor: float | None = switch("w", types=(float,), low=0.0, high=100000.0,
                                        help="mixture weight floor, times MINMIX (0)")
    model_dir: str | None = switch("d", help="refused: load models as MMFs with -H")
    out_ext: str | None = switch("o", help="refused: models are saved as MMFs in -M")
    in_ext: str | None = switch("x", help="refused: load models as MMFs with -H")
    speaker_mask: str | None = switch("h", help="speaker name mask (adaptation only: "
                                           "no effect on the models)")
    hmm_list: str = positional()
    data_files: tuple = positional(rest=True)


#: HERest's switches for single-model files, which gaitkit refuses by name
#: (field, switch, why).
_REFUSED = (
    ("model_dir", "d", "gaitkit loads the models from MMFs given with -H"),
    ("out_ext", "o", "gaitkit saves the models as MMFs in -M (no per-model files)"),
    ("in_ext", "x", "gaitkit loads the models from MMFs given with -H"),
)

_FLAG_NAMES = (("t", "Transitions"), ("m", "Means"), ("v", "Variances"),
               ("w", "MixWeights"))


def format_stats(model_set, acc) -> str:
    """HERest's ``-s`` file: index, name, occurrences, each state's occupancy."""
    lines = []
    for k, hmm in enumerate(model_set, start=1):
        st = acc.models[hmm.name]
        occ = "".join(f" {np.float32(v):10f}" for v in st.occ)
        lines.append(f"{k:4d} {chr(34) + hmm.name + chr(34):>14s} {st.occurrences:4d} {occ}")
    return "\n".join(lines) + "\n"


def _has_mixtures(ms):
    return any(len(st.streams[0].mixtures) > 1 for h in ms for st in h.states)


def _merged_accumulators(options, sess, ms):
    """``-p 0``: the sum of the accumulator files, checked against the models."""
    accs = list(options.data_files)
    for path in options.scripts:
        accs += [e.physical for e in read_script(path)]
    if not accs:
        raise UsageError("HERest: -p 0 needs accumulator files")
    acc = None
    for path in accs:
        part = Accumulators.load(path)
        acc = part if acc is None else acc + part
        if sess.trace:
            sess.say(f" Loading accumulators from {path}")
    if list(acc.models) != list(ms.hmms):
        raise GaitkitError("HERest: the accumulators are of models "
                           f"{list(acc.models)}, the model list has {list(ms.hmms)}")
    for name, st in acc.models.items():
        ref = np.stack([s.gaussian.mean for s in ms.hmms[name].states])
        if not np.allclose(st.ref_mean, ref, rtol=0, atol=0):
            raise GaitkitError(f"HERest: accumulators of {name!r} were collected with "
                               "other models than the -H files given")
    return acc


def _collected(options, sess, ms, e_step=None):
    """The E-step over the data files (:func:`collect`, or `e_step`), with HERest's trace."""
    entries = data_files(options.scripts, options.data_files)
    if not entries:
        raise UsageError("HERest: no data files (-S or arguments)")
    labels = options.labels()

    def utterances():
        for entry in entries:
            frames, _ = frames_of(entry)
            names = [lab.name for lab in labels.transcription(entry).labels]
            missing = sorted({n for n in names if n not in ms})
            if missing:
                raise GaitkitError(f"HERest: {entry.logical}: label(s) {', '.join(missing)} "
                                   "have no model")
            if frames.shape[1] != ms.options.vec_size:
                raise GaitkitError(f"HERest: {entry.physical} has {frames.shape[1]} dims, "
                                   f"the models {ms.options.vec_size}")
            yield entry, frames, names

    def on_utterance(entry, res):
        if sess.trace:
            lab_name = os.path.splitext(os.path.basename(entry.logical))[0] + "." + \
                (options.label_ext or "lab")
            sess.say(f" Processing Data: {os.path.basename(entry.logical)}; "
                     f"Label {lab_name}")
            if res.skipped:
                sess.say(f" Utterance skipped: no path (beam {options.beam})")
            else:
                sess.say(f" Utterance prob per frame = {res.log_prob / res.n_frames:e}")
        if res.skipped:
            warnings.warn(f"HERest: {entry.logical}: no path through the labels; "
                          "file skipped", GaitkitWarning, stacklevel=2)

    if e_step is not None:
        items = []
        for entry in entries:
            names = [lab.name for lab in labels.transcription(entry).labels]
            missing = sorted({n for n in names if n not in ms})
            if missing:
                raise GaitkitError(f"HERest: {entry.logical}: label(s) {', '.join(missing)} "
                                   "have no model")
            items.append((entry.logical, entry.physical, names, entry.start, entry.end))
        acc, results = e_step(ms, items, beam=options.beam, min_log_fwd=options.min_log_fwd,
                              min_log_occ=-options.min_log_fwd)
        for entry, res in zip(entries, results):
            on_utterance(entry, res)
        return acc
    e_step_here = collect_mixtures if _has_mixtures(ms) else collect
    return e_step_here(ms, utterances(), beam=options.beam, min_log_fwd=options.min_log_fwd,
                       min_log_occ=-options.min_log_fwd, on_utterance=on_utterance)


def run(options: HERestOptions, out=None, *, e_step=None) -> int:
    """Run HERest: embedded re-estimation of the model set (or one ``-p`` shard).

    Parameters
    ----------
    options : HERestOptions
    out : file, optional
        Where the trace goes (standard output).
    e_step : callable, optional
        ``e_step(model_set, items, beam=, min_log_fwd=, min_log_occ=)`` returning
        ``(Accumulators, [UtteranceResult per item])``, where each item is
        ``(logical, physical, model names, start, end)``: the E-step run
        elsewhere (e.g. over fixed shards on a cluster,
        :func:`gaitkit.train.shards.sharded_e_step`).  Default: :func:`collect`
        over the list, in this process.

    Returns
    -------
    int
        0.
    """
    if options.hmm_list is None:
        raise UsageError(f"HERest: no model list given; usage: {options.USAGE}")
    for attr, letter, why in _REFUSED:
        if getattr(options, attr) is not None:
            raise UsageError(f"HERest: -{letter} is not supported by gaitkit: {why}")
    sess = Session(options, out)
    flags = options.update_flags
    out_dir = check_out_dir(options.out_dir, "HERest")
    hmm_list = read_hmm_list(options.hmm_list)
    if not options.macro_files:
        raise UsageError("HERest: no model files (-H)")
    files = MacroFiles(options.macro_files, hmm_list)
    ms = files.model_set
    check_covariances(files, "HERest")
    apply_vfloor = sess.get_bool("APPLYVFLOOR", False) or options.min_variance is not None
    floor = ms.var_floor(1)
    if floor is None and options.min_variance is not None:
        floor = np.full(ms.options.vec_size, float(options.min_variance))
    var_floor = floor if apply_vfloor else None
    beam = options.beam

    if sess.trace:
        sess.say("HMM:")
        upd = "".join(f"{name} " for k, name in _FLAG_NAMES
                      if k in flags and (k != "w" or _has_mixtures(ms)))
        sess.say(f"HERest  ML Updating: {upd}")
        sess.say(" System is PLAIN")
        sess.say(f"{len(ms.hmms)} Logical/{len(ms.hmms)} Physical Models Loaded, "
                 f"VecSize={ms.options.vec_size}")
        sess.say(f"{len(files.paths)} MMF input files")
        sess.say("")
        if beam is None:
            sess.say("Pruning-Off")
        else:
            sess.say(f"Pruning-On[{beam[0]:.1f} {beam[1]:.1f} {beam[2]:.1f}]")
        sess.say("")

    mixtures = _has_mixtures(ms)
    if mixtures and (options.parallel is not None or e_step is not None):
        raise UsageError("HERest: gaitkit re-estimates mixture models in one process only "
                         "(-p and sharded E-steps are for single-Gaussian states)")
    if options.parallel == 0:
        acc = _merged_accumulators(options, sess, ms)
    else:
        acc = _collected(options, sess, ms, e_step)
        if options.parallel is not None:
            target = os.path.join(out_dir or ".", f"HER{options.parallel}.acc")
            acc.save(target)
            if sess.trace:
                sess.say(f"Saving accumulators to {target}")
            sess.finish()
            return 0

    if mixtures:
        report = update_mixtures(ms, acc, flags=flags, min_examples=options.min_examples,
                                 var_floor=var_floor, weight_floor=options.weight_floor)
    else:
        report = reestimate(ms, acc, flags=flags, min_examples=options.min_examples,
                            var_floor=var_floor)
    index = {name: k for k, name in enumerate(ms.hmms, start=1)}
    for name, n in report.copied:
        warnings.warn(f"HERest: UpdateModels: {name}[{index[name]}] copied: only {n} egs",
                      GaitkitWarning, stacklevel=2)
    if report.floored_elements and sess.trace:
        sess.say(f"Total {report.floored_elements} floored variance elements in "
                 f"{report.floored_mixes} different mixes")
    if options.stats_file is not None:
        with atomic_write(options.stats_file, "w") as f:
            f.write(format_stats(ms, acc))
    if sess.trace:
        sess.say(f"Saving hmm's to dir {out_dir if out_dir else 'Current'}")
    files.save(out_dir, binary=options.binary)
    if sess.trace:
        avg = acc.log_prob / acc.n_frames if acc.n_frames else -math.inf
        sess.say(f"Reestimation complete - average log prob per frame = {avg:e}")
        sess.say(f"     - total frames seen          = {float(acc.n_frames):e}")
    sess.finish()
    return 0
