"""Recipe stage "tune": the mapping's shrinkage chosen by leave-one-take-out.

The exact per-state regression ``S_yx S_xx^-1`` overfits when a state has
a few hundred frames; how much to shrink it depends on the corpus.  For
every training take in turn, each state's Gaussian (mean and full
covariance) is re-estimated from the frames the trained models align to
that state in the *other* training takes (the offline all-dimension
Viterbi alignment; the alignment itself is kept, the models are not
retrained), the held-out take is reconstructed with the default
reconstructor at every candidate shrinkage, and its output error scored
as the evaluation scores it (mean geodesic angle of the output joints,
degrees).  The shrinkage of lowest mean error over the held-out takes is
the choice.

The candidates are searched in stages, each at the best of the stages
before it (the table keeps every row and its stage; the choice is the row
of lowest mean error, so each stage is taken only where it wins):

1. every input set of :data:`INPUT_SETS` at every shrinkage of the grid
   (ridge, towards zero): the input statics alone, with their causal first
   differences as the input deltas, with the causal difference over two
   frames ``(x_t - x_(t-2)) / 2`` instead, and with the first and the
   second causal differences (deltas and accelerations;
   :func:`gaitkit.realtime.reconstructor.causal_inputs`), none of which
   adds delay.  With ``allow_delay=True`` the input's central deltas (one
   frame of delay: they need the next frame) are tried as well and the
   table says how many frames each row delays;
2. the shrinkage's target (:data:`~gaitkit.synth.mapping.SHRINK_TARGETS`:
   zero, the regression pooled over the states of the state's model, or
   pooled over every state, itself ridge-shrunk by each value of
   :data:`POOL_SHRINKAGE_GRID`) and the conditional covariance (the
   shrunk predictor's residual covariance instead of ``S_yy - A S_xy``);
3. the mapped variances scaled by the held-out residual variance over the
   model's, per synthesised dimension (the residuals of the mapped means
   on the held-out take's frames, with the states the decoder decides;
   each fold's ratio from the *other* takes' held-out residuals);
4. the weights of the deltas' and accelerations' variances in MLPG
   (:data:`DYNAMIC_VARIANCE_GRID`);
5. the soft state assignment (every state weighted by the decoder's
   posteriors).

Models with mixture states are mapped with a mixture of regressions,
which shrinks towards zero with the ridge covariance only: stages 2 and 3
are left out for them.  The fold statistics are the accumulators of all
the takes minus the held-out take's (:class:`_StateSums`): no model is
refitted per fold.

Each fold's held-out take is decoded once per input set (the decoder's
decisions and filtered posteriors do not depend on the mapping) and each
candidate only builds its mapping and runs MLPG over the take
(:class:`_FoldReplay`, :meth:`Reconstructor.map_take`): the errors are
those of building every candidate's reconstructor and replaying the take
(``tests/recipe/test_tune_fast.py`` compares the two).

The decoder's calibration prior (:func:`gaitkit.realtime.reconstructor.calibration_prior`,
per input dimension, from the training takes; in each fold from the other
takes) is recorded with the choice, as ``calibration_prior_frames``.

The choice and the table go into the model folder (``tuning.json``, and
the ``tuning`` entry of its ``manifest.json`` that the reconstructor reads).
"""
from __future__ import annotations

import dataclasses
import os

import numpy as np

from gaitkit.decode.network import alternating
from gaitkit.decode.viterbi import decode as viterbi_decode
from gaitkit.errors import UsageError
from gaitkit.hmm.model import HMM, Gaussian, Mixture, ModelSet, State, Stream
from gaitkit.htk.param import read_param
from gaitkit.realtime.reconstructor import Reconstructor, calibration_prior
from gaitkit.recipe.evaluate import TakeScorer, take_style
from gaitkit.recipe.metrics import geodesic_angle
from gaitkit.synth.mapping import SHRINK_TARGETS, state_gaussian
from gaitkit.synth.mixmap import mapping_of_model_set
from gaitkit.train.mixture import MINMIX

__all__ = ["SHRINKAGE_GRID", "POOL_SHRINKAGE_GRID", "DYNAMIC_VARIANCE_GRID", "INPUT_SETS", "TUNING_KEYS", "choose_shrinkage",
           "fold_model_set"]

#: Candidate shrinkages (x the input variances).
SHRINKAGE_GRID = (0.0, 0.1, 0.3, 1.0, 3.0, 10.0)

#: The mapping's candidate inputs without delay: ``(input_deltas, causal_span,
#: causal_accels)``; False: the statics alone; "causal": the causal
#: difference over `causal_span` frames as the deltas, and with
#: `causal_accels` the causal second difference as the accelerations.
INPUT_SETS = ((False, 1, False), ("causal", 1, False), ("causal", 2, False),
              ("causal", 1, True))

#: Candidate shrinkages of the pooled target regression (lam_0 of
#: :func:`gaitkit.synth.mapping.shrunk_regressions`).
POOL_SHRINKAGE_GRID = (0.3, 1.0, 3.0)

#: Candidate weights of the mapped deltas' and accelerations' variances
#: (times), relative to the statics'.
DYNAMIC_VARIANCE_GRID = ((2.0, 1.0), (4.0, 1.0), (2.0, 2.0), (0.5, 1.0), (1.0, 0.5),
                         (1.0, 2.0))

#: The entries of the choice the model folder's manifest keeps (its
#: ``tuning``; the reconstructor reads them).
TUNING_KEYS = ("shrinkage", "input_deltas", "causal_span", "causal_accels", "shrink_to",
               "pool_shrinkage", "conditional_covariance", "heldout_variance",
               "dynamic_variance", "variance_scale", "assignment", "delay_frames", "error_deg", "calibration_prior_frames")


def _alignments(model_set, manifest, takes):
    """Per take, per frame the (model, state number) of the offline alignment."""
    net = alternating(model_set, list(manifest.labels))
    out = []
    for full in takes:
        path = viterbi_decode(net, full).states
        out.append([(str(net.state_model[j]), int(net.state_num[j])) for j in path])
    return out


def _state_frames(takes, alignments):
    """Per take, ``{(model, HTK state number): frame indices}``."""
    out = []
    for x, al in zip(takes, alignments):
        rows = {}
        for t, key in enumerate(al):
            rows.setdefault(key, []).append(t)
        out.append({key: np.asarray(r, dtype=np.intp) for key, r in rows.items()})
    return out


class _StateSums:
    """Every state's frame count, sum and scatter over all the takes, and
    the accumulators of one take to subtract from them: a fold's Gaussians
    without going through the other takes' frames again.

    The sums are taken about each state's mean over all the takes (the
    reference ``ref``), so that the subtraction ``scatter - n m m^T``
    cancels no large terms.
    """

    def __init__(self, takes, frames):
        self.takes, self.frames = takes, frames
        keys = {key for rows in frames for key in rows}
        self.ref, self.total, self._trained = {}, {}, {}
        for key in keys:
            parts = [x[rows[key]] for x, rows in zip(takes, frames) if key in rows]
            n = sum(p.shape[0] for p in parts)
            ref = sum(p.sum(axis=0) for p in parts) / n
            self.ref[key] = ref
            self.total[key] = self._sums(parts, ref)

    @staticmethod
    def _sums(parts, ref):
        d = [p - ref for p in parts]
        return (sum(p.shape[0] for p in d), sum(p.sum(axis=0) for p in d),
                sum(p.T @ p for p in d))

    def trained_variance(self, key, gaussian):
        """The variances of a state's trained Gaussian (inverted once for
        every fold)."""
        var = self._trained.get(key)
        if var is None:
            var = self._trained[key] = np.diag(gaussian.covariance()).copy()
        return var

    def frames_without(self, key, held_out):
        """A state's frames outside take `held_out`, shape (n, vec_size)."""
        parts = [x[rows[key]] for k, (x, rows) in enumerate(zip(self.takes, self.frames))
                 if k != held_out and key in rows]
        return np.concatenate(parts) if parts else np.zeros((0, self.takes[0].shape[1]))

    def without(self, key, held_out):
        """``(n, mean, covariance)`` of a state's frames outside take
        `held_out` (the covariance as ``np.cov`` computes it, n - 1 in the
        denominator), or ``(n, None, None)`` for fewer than 2 frames."""
        n, s1, s2 = self.total.get(key, (0, None, None))
        rows = self.frames[held_out].get(key)
        if rows is not None and rows.size:
            k, k1, k2 = self._sums([self.takes[held_out][rows]], self.ref[key])
            n, s1, s2 = n - k, s1 - k1, s2 - k2
        if n < 2:
            return n, None, None
        m = s1 / n
        cov = (s2 - n * np.outer(m, m)) / (n - 1)
        return n, self.ref[key] + m, 0.5 * (cov + cov.T)


def fold_model_set(model_set, takes, alignments, held_out, *, min_frames=None,
                   sums=None):
    """The models with every state's Gaussian re-estimated without one take.

    Parameters
    ----------
    model_set : ModelSet
        Single-stream models (full covariance), of one Gaussian or a
        mixture per state (each component re-estimated from its share of
        the frames: :func:`_fold_components`).
    takes : list of ndarray, shape (T_i, vec_size)
    alignments : list of list of (str, int)
        Per take, per frame, the (model, HTK state number).
    held_out : int
        The take left out.
    min_frames : int, optional
        A state with fewer frames than this (default ``vec_size + 1``, a
        full covariance's minimum) keeps its trained Gaussian.
    sums : _StateSums, optional
        The accumulators of `takes` and `alignments` (made here when not
        given; :func:`choose_shrinkage` makes them once for every fold).

    Returns
    -------
    ModelSet
    """
    vec = model_set.options.vec_size
    need = vec + 1 if min_frames is None else int(min_frames)
    if sums is None:
        sums = _StateSums(takes, _state_frames(takes, alignments))
    hmms = {}
    for hmm in model_set:
        states = []
        for i, state in enumerate(hmm.states):
            if len(state.streams) == 1 and len(state.streams[0].mixtures) > 1:
                rows = sums.frames_without((hmm.name, i + 2), held_out)
                states.append(State([Stream(_fold_components(state.streams[0].mixtures,
                                                             rows, need))]))
                continue
            g = state_gaussian(state)
            n, mean, cov = sums.without((hmm.name, i + 2), held_out)
            if n >= max(need, 2):
                # the trained variance floor's share keeps it positive definite
                cov += np.diag(1e-3 * sums.trained_variance((hmm.name, i + 2), g))
                g = Gaussian.from_covariance(mean, cov)
            states.append(State([Stream([Mixture(1.0, g)])]))
        hmms[hmm.name] = HMM(hmm.name, states, np.asarray(hmm.trans_mat))
    return ModelSet(model_set.options, hmms)


def _variance_scale(candidate, heldout, n_out, n_windows):
    """The mapped variances' scale of a candidate, shape (n_windows * n_out,),
    or None for none: the held-out residual variance ratio `heldout` (when
    the candidate takes it) times the candidate's weights of the deltas'
    and the accelerations' variances."""
    blocks = np.ones(n_windows)
    blocks[1:] = candidate["dynamic_variance"][:n_windows - 1]
    if not candidate["heldout_variance"] and np.all(blocks == 1):
        return None
    scale = np.repeat(blocks, n_out)
    return scale * np.asarray(heldout) if candidate["heldout_variance"] else scale


def _reconstructor(fold, train_mean, candidate, heldout=None):
    """The default reconstructor of one fold ``(models, manifest, scorer, take)``
    with one candidate (a row of the table without its errors); `heldout`
    (shape (ny,)): the fold's held-out residual variance ratio, for a
    candidate that takes it."""
    models, manifest = fold[0], fold[1]
    scale = _variance_scale(candidate, heldout, manifest.output_static.size,
                            len(manifest.blocks))
    if scale is not None:
        manifest = dataclasses.replace(manifest, extra={**manifest.extra, "tuning": {
            **manifest.extra.get("tuning", {}), "variance_scale": scale.tolist()}})
    deltas = candidate["input_deltas"]
    return Reconstructor(models, manifest, train_mean=train_mean,
                         shrinkage=candidate["shrinkage"], input_deltas=deltas is True,
                         causal_deltas="on" if deltas == "causal" else "off",
                         causal_span=candidate["causal_span"],
                         causal_accels="on" if candidate["causal_accels"] else "off",
                         shrink_to=candidate["shrink_to"],
                         pool_shrinkage=candidate["pool_shrinkage"],
                         conditional_covariance=candidate["conditional_covariance"],
                         variance_scale="off" if scale is None else "auto",
                         assignment=candidate["assignment"])


def _fold_error(fold, train_mean, candidate, heldout=None):
    """The held-out take's error (deg) of one fold with one candidate
    (:func:`_reconstructor`): the reconstructor built and the take
    replayed, decoder included (what :class:`_FoldReplay` computes without
    decoding again)."""
    rec = _reconstructor(fold, train_mean, candidate, heldout)
    scorer, full = fold[2], fold[3]
    statics = full[:, :rec.n_static]
    outputs = rec.replay(statics[:, rec.in_static]).outputs
    return _rot_error(scorer, statics, outputs)


def _rot_error(scorer, statics, outputs):
    """The mean geodesic angle (deg) of the output joints: the ``rot_deg``
    of :meth:`TakeScorer.score`, without its positions and jerk."""
    if not scorer.rot_cols.size:
        return float("nan")
    true = statics[:, scorer.out_static][:, scorer.rot_cols]
    return float(np.mean(geodesic_angle(true, outputs[:, scorer.rot_cols])))


class _FoldReplay:
    """One fold's held-out take, decoded once and mapped per candidate.

    The decoder's decisions and filtered posteriors depend on the fold's
    models, the decoder's input and its settings, none of which a
    candidate changes but its input set (the decoder observes the mapping's
    input unless its input is the phase features): the take is decoded
    once per input set (:meth:`Reconstructor.decided_take`), and each
    candidate only builds its mapping (cached per distinct mapping
    settings) and runs MLPG (:meth:`Reconstructor.map_take`).  The same
    outputs as :func:`_fold_error`'s replay (the tests compare them).
    """

    def __init__(self, fold, train_mean):
        self.fold, self.train_mean = fold, train_mean
        self._decoded, self._mappings = {}, {}

    def _decoding(self, candidate):
        key = _inputs_of(candidate)
        got = self._decoded.get(key)
        if got is None:
            # soft: the decided take then carries the posteriors as well
            rec = _reconstructor(self.fold, self.train_mean, dict(candidate, assignment="soft",
                                                                        heldout_variance=False))
            x = self.fold[3][:, :rec.n_static][:, rec.in_static]
            got = self._decoded[key] = (rec, *rec.decided_take(x))
            if not candidate["heldout_variance"]:
                # rec's own mapping is this candidate's: built once
                self._mappings[self._mapping_key(rec, candidate, None)[0]] = rec.mapping
        return got

    @staticmethod
    def _mapping_key(rec, candidate, heldout):
        """``(cache key, variance scale or None)`` of a candidate's mapping."""
        scale = _variance_scale(candidate, heldout, rec.output_dim, len(rec.manifest.blocks))
        return (_inputs_of(candidate), candidate["shrinkage"], candidate["shrink_to"],
                candidate["pool_shrinkage"], candidate["conditional_covariance"],
                None if scale is None else tuple(scale.tolist())), scale

    def _mapping(self, rec, candidate, heldout):
        key, scale = self._mapping_key(rec, candidate, heldout)
        m = self._mappings.get(key)
        if m is None:
            # the arguments the reconstructor gives it (rec's input set is
            # the candidate's, its mapping settings are resolved)
            m = self._mappings[key] = mapping_of_model_set(
                self.fold[0], rec.x_dims if rec.options["mapping"] else rec.x_dims[:0],
                rec.y_dims, feed=rec.settings.mixture_mapping,
                covariance=rec.settings.covariance, warn=False,
                shrinkage=candidate["shrinkage"], shrink_to=candidate["shrink_to"],
                conditional_covariance=candidate["conditional_covariance"],
                pool_shrinkage=candidate["pool_shrinkage"], variance_scale=scale)
        return m

    def error(self, candidate, heldout=None):
        """The held-out take's error (deg) with one candidate."""
        rec, net_states, obs, post = self._decoding(candidate)
        outputs = rec.map_take(net_states, obs, mapping=self._mapping(rec, candidate, heldout),
                               posteriors=post if candidate["assignment"] == "soft" else None)
        full = self.fold[3]
        return _rot_error(self.fold[2], full[:, :rec.n_static], outputs)


def _residual_sums(fold, train_mean, candidate):
    """The held-out take's squared residuals of the mapped means and the
    mapped variances, each summed over its frames per synthesised
    dimension, shapes (ny,), (ny,): the states are those the decoder
    decides (the run-time situation, its errors included)."""
    rec = _reconstructor(fold, train_mean, candidate)
    full = fold[3]
    _, means, variances = rec.mapped_take(full[:, rec.in_static])
    resid = full[:, rec.y_dims] - means
    return np.sum(resid ** 2, axis=0), np.sum(variances, axis=0)


def _fold_components(mixtures, rows, need):
    """A mixture state's components re-estimated from its aligned frames `rows`.

    Each frame is shared among the components by the trained posterior
    (one E-step: the component weights times their likelihoods); a
    component whose share of the frames reaches `need` gets the weighted
    mean and covariance, the others keep their trained Gaussian.  The
    weights stay the trained ones (the mapping regresses with the means
    and covariances).
    """
    if len(rows) == 0:
        return [Mixture(m.weight, m.gaussian) for m in mixtures]
    y = np.asarray(rows)
    # a defunct component (weight <= MINMIX) takes no frame and keeps its placeholder
    log_p = np.stack([np.log(m.weight) + m.gaussian.log_likelihood(y) if m.weight > MINMIX
                      else np.full(len(y), -np.inf) for m in mixtures], axis=1)
    log_p -= log_p.max(axis=1, keepdims=True)
    post = np.exp(log_p)
    post /= post.sum(axis=1, keepdims=True)
    out = []
    for k, m in enumerate(mixtures):
        g = m.gaussian
        share = post[:, k]
        if share.sum() >= need:
            mean = share @ y / share.sum()
            cov = np.cov(y, rowvar=False, aweights=share)
            cov += np.diag(1e-3 * np.diag(g.covariance()))
            g = Gaussian.from_covariance(mean, cov)
        out.append(Mixture(m.weight, g))
    return out


def _candidate(stage, lam, inputs, target="zero", pool=0.0, form="ridge"):
    deltas, span, accels = inputs
    return {"stage": stage, "shrinkage": float(lam), "input_deltas": deltas,
            "causal_span": int(span), "causal_accels": bool(accels), "shrink_to": target,
            "pool_shrinkage": float(pool), "conditional_covariance": form,
            "heldout_variance": False, "dynamic_variance": [1.0, 1.0], "assignment": "hard",
            "delay_frames": 1 if deltas is True else 0}


def _inputs_of(row):
    return row["input_deltas"], row["causal_span"], row["causal_accels"]


def _mapping_candidates(grid, inputs, targets, pool_grid):
    """Stage 2's rows at the input set `inputs` (module doc): every shrinkage
    above 0 towards zero with the residual covariance, and towards each
    pooled target at every pooled shrinkage."""
    out = []
    for lam in (g for g in grid if g > 0):
        out.append(_candidate(2, lam, inputs, form="residual"))
        for target in (t for t in targets if t != "zero"):
            out += [_candidate(2, lam, inputs, target, pool, "residual") for pool in pool_grid]
    return out


def choose_shrinkage(model_set, manifest, corpus_dir, *, grid=SHRINKAGE_GRID,
                     inputs=INPUT_SETS, targets=SHRINK_TARGETS, allow_delay=False,
                     train_mean=None, progress=None) -> dict:
    """Leave-one-take-out choice of the mapping's shrinkage (module doc).

    Parameters
    ----------
    model_set : ModelSet
    manifest : Manifest
        The corpus manifest (its ``train`` takes are used).
    corpus_dir : str or os.PathLike
    grid : sequence of float
    inputs : sequence of (input_deltas, causal_span, causal_accels)
        The input sets (:data:`INPUT_SETS`); those the corpus cannot give
        (deltas or accelerations it has not) are left out.
    targets : sequence of str
        The shrinkage targets tried (:data:`~gaitkit.synth.mapping.SHRINK_TARGETS`).
    allow_delay : bool
        Also try the input's central deltas (one frame of delay).
    train_mean : array-like, optional
        Training mean of every dimension (the decoder's calibration).
    progress : callable, optional
        ``progress(take_name)`` before each fold.

    Returns
    -------
    dict
        ``{"shrinkage": s, "input_deltas": False, "causal" (the input's
        causal differences, no delay) or True (central deltas, one frame
        of delay), "causal_span": k, "causal_accels": bool, "shrink_to":
        target, "conditional_covariance": form, "delay_frames": int,
        "error_deg": e, "calibration_prior_frames": [n0 per input
        dimension], "table": [{the same entries, "per_take"}...],
        "takes": [...]}``.
    """
    corpus_dir = os.fspath(corpus_dir)
    files = manifest.takes_of("train")
    if len(files) < 2:
        raise UsageError(f"{corpus_dir}: leave-one-take-out needs two training takes or "
                         f"more, the corpus has {len(files)}")
    grid = [float(g) for g in grid]
    if not grid or min(grid) < 0:
        raise UsageError(f"the shrinkage grid must be numbers >= 0, got {grid!r}")
    unknown = sorted(set(targets) - set(SHRINK_TARGETS))
    if unknown or not targets:
        raise UsageError(f"shrinkage targets must be among {', '.join(SHRINK_TARGETS)}, "
                         f"got {list(targets)!r}")
    n_static = manifest.n_static
    takes = [read_param(manifest.param_path(corpus_dir, f)).data.astype(np.float64)
             for f in files]
    alignments = _alignments(model_set, manifest, takes)
    sums = _StateSums(takes, _state_frames(takes, alignments))
    in_static = manifest.input_static
    n_windows = manifest.vec_size // n_static
    inputs = [tuple(i) for i in inputs] + ([(True, 1, False)] if allow_delay else [])
    inputs = [i for i in inputs if (not i[0] or n_windows >= 2) and (not i[2] or n_windows >= 3)]
    single = all(len(sm.mixtures) == 1 for _, _, st in model_set.emitting_states()
                 for sm in st.streams)
    folds = []
    for k, f in enumerate(files):
        if progress:
            progress(f.name)
        fold = fold_model_set(model_set, takes, alignments, k, sums=sums)
        others = [(g.name, take_style(g.name, g.style), takes[i][:, :n_static])
                  for i, g in enumerate(files) if i != k]
        prior = calibration_prior([s[:, in_static] for _, _, s in others]) if len(others) > 1 \
            else None
        fold_manifest = dataclasses.replace(manifest, extra={
            **manifest.extra, "tuning": {} if prior is None else
            {"calibration_prior_frames": prior.tolist()}})
        folds.append((fold, fold_manifest, TakeScorer(manifest, others), takes[k]))
    table = []

    replays = [_FoldReplay(fold, train_mean) for fold in folds]

    def run(candidates, heldout=None):
        for c in candidates:
            errors = [replay.error(c, None if heldout is None else heldout[k])
                      for k, replay in enumerate(replays)]
            table.append(dict(c, error_deg=float(np.mean(errors)),
                              per_take=[float(e) for e in errors]))
        # the first of the lowest: the stages' order (simplest input, least
        # shrinkage, zero target first) breaks ties
        return min(table, key=lambda row: row["error_deg"])

    def settings(row):
        return {k: v for k, v in row.items() if k not in ("error_deg", "per_take")}

    # stage 1: the input set and the ridge shrinkage (towards zero)
    best = run([_candidate(1, lam, i) for i in inputs for lam in grid])
    heldout = ratio = None
    if single:
        # stage 2: at that input set, the target and the covariance form
        best = run(_mapping_candidates(grid, _inputs_of(best), tuple(targets),
                                       POOL_SHRINKAGE_GRID))
        # stage 3: the held-out residual variance (each fold's ratio from
        # the other takes' held-out residuals: no take scores its own)
        sums2 = np.array([_residual_sums(fold, train_mean, settings(best)) for fold in folds])
        r2, var = sums2[:, 0], sums2[:, 1]
        heldout = [(r2.sum(0) - r2[k]) / (var.sum(0) - var[k]) for k in range(len(folds))]
        ratio = r2.sum(0) / var.sum(0)
        best = run([dict(settings(best), stage=3, heldout_variance=True)], heldout)
    # stage 4: the weights of the dynamic features' variances in MLPG
    if len(manifest.blocks) >= 2:
        best = run([dict(settings(best), stage=4, dynamic_variance=list(w))
                    for w in DYNAMIC_VARIANCE_GRID], heldout)
    # stage 5: every state weighted by the decoder's posteriors
    best = run([dict(settings(best), stage=5, assignment="soft")], heldout)
    chosen = {k: v for k, v in best.items() if k not in ("per_take", "stage")}
    scale = _variance_scale(chosen, ratio, manifest.output_static.size, len(manifest.blocks))
    chosen["variance_scale"] = None if scale is None else scale.tolist()
    chosen["heldout_ratio"] = None if ratio is None else ratio.tolist()
    return {**chosen,
            "calibration_prior_frames": calibration_prior(
                [x[:, :n_static][:, in_static] for x in takes]).tolist(),
            "criterion": "mean geodesic angle of the output joints (deg), "
                         "leave one training take out",
            "table": table, "takes": [f.name for f in files]}
