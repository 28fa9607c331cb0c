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

Each shrinkage is tried with the input statics alone and with their
causal first differences as the input deltas (no delay).   Only choices
that add no delay are candidates by default: the input's central deltas
need the next frame, so with ``allow_delay=True`` they are tried as well
and the table says how many frames each row delays.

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
from gaitkit.synth.mapping import state_gaussian
from gaitkit.train.mixture import MINMIX

__all__ = ["SHRINKAGE_GRID", "choose_shrinkage", "fold_model_set"]

#: Candidate shrinkages (x the input variances).
SHRINKAGE_GRID = (0.0, 0.1, 0.3, 1.0, 3.0)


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


def _fold_error(fold, train_mean, shrink, deltas):
    """The held-out take's error (deg) of one fold ``(models, manifest, scorer,
    statics)`` with one candidate."""
    models, manifest, scorer, statics = fold
    rec = Reconstructor(models, manifest, train_mean=train_mean, shrinkage=shrink,
                        input_deltas=deltas is True,
                        causal_deltas="on" if deltas == "causal" else "off")
    outputs = rec.replay(statics[:, manifest.input_static]).outputs
    return scorer.score(statics, outputs)["rot_deg"]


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


def choose_shrinkage(model_set, manifest, corpus_dir, *, grid=SHRINKAGE_GRID,
                     allow_delay=False, train_mean=None, progress=None) -> dict:
    """Leave-one-take-out choice of the mapping's shrinkage (module doc).

    Parameters
    ----------
    model_set : ModelSet
    manifest : Manifest
        The corpus manifest (its ``train`` takes are used).
    corpus_dir : str or os.PathLike
    grid : sequence of float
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
        causal first differences, no delay) or True (central deltas, one
        frame of delay), "delay_frames": int,
        "error_deg": e, "calibration_prior_frames": [n0 per input
        dimension], "table": [{"shrinkage", "input_deltas",
        "delay_frames", "error_deg", "per_take"}...], "takes": [...]}``.
    """
    corpus_dir = os.fspath(corpus_dir)
    files = manifest.takes_of("train")
    if len(files) < 2:
        raise UsageError(f"{corpus_dir}: leave-one-take-out needs two training takes or "
                         f"more, the corpus has {len(files)}")
    grid = [float(g) for g in grid]
    if not grid or min(grid) < 0:
        raise UsageError(f"the shrinkage grid must be numbers >= 0, got {grid!r}")
    n_static = manifest.n_static
    takes = [read_param(manifest.param_path(corpus_dir, f)).data.astype(np.float64)
             for f in files]
    alignments = _alignments(model_set, manifest, takes)
    sums = _StateSums(takes, _state_frames(takes, alignments))
    in_static = manifest.input_static
    candidates = [(s, False) for s in grid]
    if manifest.vec_size // n_static >= 2:
        candidates += [(s, "causal") for s in grid]
        if allow_delay:
            candidates += [(s, True) for s in grid]
    errors = np.zeros((len(candidates), len(files)))
    for k, f in enumerate(files):
        if progress:
            progress(f.name)
        fold = fold_model_set(model_set, takes, alignments, k, sums=sums)
        others = [(g.name, take_style(g.name, g.style), takes[i][:, :n_static])
                  for i, g in enumerate(files) if i != k]
        scorer = TakeScorer(manifest, others)
        statics = takes[k][:, :n_static]
        prior = calibration_prior([s[:, in_static] for _, _, s in others]) if len(others) > 1 \
            else None
        fold_manifest = dataclasses.replace(manifest, extra={
            **manifest.extra, "tuning": {} if prior is None else
            {"calibration_prior_frames": prior.tolist()}})
        for c, (shrink, deltas) in enumerate(candidates):
            errors[c, k] = _fold_error((fold, fold_manifest, scorer, statics), train_mean,
                                       shrink, deltas)
    mean = errors.mean(axis=1)
    best = int(np.argmin(mean))
    table = [{"shrinkage": s, "input_deltas": d, "delay_frames": 1 if d is True else 0,
              "error_deg": float(mean[c]), "per_take": [float(e) for e in errors[c]]}
             for c, (s, d) in enumerate(candidates)]
    return {"shrinkage": candidates[best][0], "input_deltas": candidates[best][1],
            "delay_frames": 1 if candidates[best][1] is True else 0,
            "error_deg": float(mean[best]),
            "calibration_prior_frames": calibration_prior(
                [x[:, :n_static][:, in_static] for x in takes]).tolist(),
            "criterion": "mean geodesic angle of the output joints (deg), "
                         "leave one training take out",
            "table": table, "takes": [f.name for f in files]}
