"""Recipe step "evaluate": the reconstruction metrics table.

For every test take of a corpus, the input statics (head, torso, arms) are
streamed through the reconstructor under several conditions, and the
output statics (hips and legs) compared with the real ones:

``rot_deg``
    mean geodesic angle between true and reconstructed joint rotations of
    the output joints (degrees);
``rot_legs_deg``
    the same over the output joints but the root joint (the hips): the
    legs' error alone (UpperLeg, LowerLeg, Foot, Toes on the Bandai
    skeleton), the figure issue 13 quotes; ``rot_joint_deg`` gives each
    output joint's mean;
``pos``
    mean distance of the leg joints after forward kinematics (the
    skeleton's unit; the upper body and the root translation are the
    real ones, so only the synthesised rotations move the legs);
``jerk``
    jerk of the reconstructed leg positions over the jerk of the real ones
    (1 = as smooth as the real legs);
``style_acc``
    accuracy of a nearest-centroid style classifier trained on the real
    legs of the training takes, naming the style of the reconstructed legs.

Conditions: the reconstructor (mapping on/off, P, F, diagonal/full MLPG,
window/recursive engine, input statics only or statics and deltas) and two
frame-wise baselines (ridge regression and GMR, current frame or the last
frames stacked).
"""
from __future__ import annotations

import json
import os
import re
import warnings
from dataclasses import dataclass

import numpy as np

from gaitkit.corpus.columns import rotation_joints
from gaitkit.corpus.manifest import Manifest
from gaitkit.corpus.modeldir import ModelDir
from gaitkit.errors import GaitkitWarning, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk.param import read_param
from gaitkit.mocap import features as F
from gaitkit.mocap.skeleton import forward_kinematics
from gaitkit.recipe.baselines import GaussianMixtureRegression, RidgeRegression, stack_context
from gaitkit.recipe.metrics import geodesic_angle, jerk_ratio, position_error
from gaitkit.realtime.reconstructor import Reconstructor

__all__ = ["DEFAULT_CONDITIONS", "QUICK_CONDITIONS", "PAPER", "TakeScorer", "reconstructor_row",
           "regression_row", "evaluate", "fit_baselines", "format_table", "take_style",
           "load_takes"]

#: The paper's set-up: the exact regression, the decoder on the mapping's
#: input deciding the best partial path, no step-duration bounds.
PAPER = {"shrinkage": 0.0, "causal_deltas": "off", "decoder_input": "mapping",
         "resync": 0.0, "step_bounds": False, "variance_scale": "off", "assignment": "hard"}

#: (name, reconstructor options) -- the rows of the issue's table: the
#: recipe's defaults (no options: the decoder's recovery, the model folder's
#: cross-validated mapping), then the paper's set-up and its variations.
DEFAULT_CONDITIONS = (
    ("recipe defaults", {}),
    ("mapping P20 C1 F0 (paper)", PAPER),
    ("no mapping (state means)", {"mapping": False, "variance_scale": "off",
                                  "assignment": "hard"}),
    ("mapping F2", dict(PAPER, future=2)),
    ("mapping F5", dict(PAPER, future=5)),
    ("mapping P5", dict(PAPER, past=5)),
    ("mapping P10", dict(PAPER, past=10)),
    ("mapping P40", dict(PAPER, past=40)),
    ("mapping full-cov MLPG", dict(PAPER, covariance="full")),
    ("mapping recursive engine", dict(PAPER, engine="recursive")),
    ("mapping input statics+deltas", dict(PAPER, input_deltas=True)),
    ("mapping soft state assignment", dict(PAPER, assignment="soft")),
    ("mapping shrinkage 1", dict(PAPER, shrinkage=1.0)),
    ("mapping shrinkage 1 + input deltas", dict(PAPER, shrinkage=1.0, input_deltas=True)),
)

#: The rows of ``gaitkit demo`` and ``gaitkit evaluate --quick``: the
#: full-covariance MLPG row (a dense solve per frame) is left out.
QUICK_CONDITIONS = tuple(c for c in DEFAULT_CONDITIONS
                         if c[0] in ("recipe defaults", "mapping P20 C1 F0 (paper)",
                                     "no mapping (state means)",
                                     "mapping F2", "mapping P5", "mapping recursive engine",
                                     "mapping input statics+deltas",
                                     "mapping soft state assignment",
                                     "mapping shrinkage 1",
                                     "mapping shrinkage 1 + input deltas"))


def take_style(name: str, style=None) -> str:
    """A take's style: the manifest's, or the name without its take number
    (``dataset-1_walk_proud_002`` -> ``proud``)."""
    if style:
        return style
    base = re.sub(r"_\d+$", "", name)
    return base.split("walk_", 1)[-1] if "walk_" in base else base


def load_takes(corpus_dir, manifest: Manifest, split):
    """Static features of every take of a split of the corpus in `corpus_dir`
    (whose manifest is `manifest`): list of (name, style, statics)."""
    out = []
    for f in manifest.takes_of(split):
        data = read_param(manifest.param_path(corpus_dir, f)).data.astype(np.float64)
        out.append((f.name, take_style(f.name, f.style), data[:, :manifest.n_static]))
    return out


class TakeScorer:
    """Metrics of reconstructed output statics against the real ones, and
    the style classifier (trained on the real legs of `train_takes`)."""

    def __init__(self, manifest: Manifest, train_takes):
        self.manifest = manifest
        self.spec = manifest.features
        self.out_static = np.asarray(manifest.output_static, dtype=np.intp)
        rot = rotation_joints(manifest.output_names)
        joints = [j for j, _ in rot]
        self.rot_cols = np.array([cols for _, cols in rot], dtype=np.intp).reshape(-1, 3)
        sk = self.spec.skeleton
        root = self.spec.root_joint
        self.rot_joints = joints
        # the legs: every output rotation joint but the root joint
        self.legs = np.array([k for k, j in enumerate(joints) if j != root], dtype=np.intp)
        self.leg_idx = [sk.index(j) for j in joints if j != root]
        self.frame_time = manifest.frame_time
        self.frame_rate = manifest.frame_rate
        # style classifier: nearest centroid on standardised per-take descriptors
        desc = np.array([self._descriptor(s[:, self.out_static]) for _, _, s in train_takes])
        styles = [st for _, st, _ in train_takes]
        self.mu, self.sd = desc.mean(0), desc.std(0) + 1e-9
        self.styles = sorted(set(styles))
        z = (desc - self.mu) / self.sd
        self.centroids = np.array([z[[k for k, s in enumerate(styles) if s == st]].mean(0)
                                   for st in self.styles])

    @staticmethod
    def _descriptor(y):
        return np.concatenate([y.mean(0), y.std(0)])

    def classify(self, y) -> str:
        z = (self._descriptor(y) - self.mu) / self.sd
        return self.styles[int(np.argmin(np.sum((self.centroids - z) ** 2, axis=1)))]

    def _positions(self, statics):
        pose = F.features_to_pose(statics, self.spec, frame_time=self.frame_time)
        return forward_kinematics(self.spec.skeleton, pose)[0][:, self.leg_idx]

    def score(self, statics_true, y_pred) -> dict:
        y_true = statics_true[:, self.out_static]
        t = y_true[:, self.rot_cols]
        p = y_pred[:, self.rot_cols]
        if self.rot_cols.size:
            angles = geodesic_angle(t, p)                       # (T, joints)
            rot = float(np.mean(angles))
            per_joint = dict(zip(self.rot_joints, map(float, np.mean(angles, axis=0))))
            legs = (float(np.mean(angles[:, self.legs])) if self.legs.size
                    else float("nan"))
        else:
            rot = legs = float("nan")
            per_joint = {}
        full = statics_true.copy()
        full[:, self.out_static] = y_pred
        pos_t, pos_p = self._positions(statics_true), self._positions(full)
        return {"rot_deg": rot, "rot_legs_deg": legs, "rot_joint_deg": per_joint,
                "pos": float(np.mean(position_error(pos_t, pos_p))),
                "jerk": jerk_ratio(pos_t, pos_p, self.frame_rate)}


def reconstructor_row(name, reconstructor, takes, scorer) -> dict:
    """One table row: `reconstructor` streamed over every take of `takes`.

    Parameters
    ----------
    name : str
    reconstructor : Reconstructor
    takes : list of (name, style, statics)
        As :func:`load_takes` gives them.
    scorer : TakeScorer

    Returns
    -------
    dict
        The metrics (means over takes), style accuracy and the per-frame
        time (median, p99 us) and replay frames per second.
    """
    in_static = reconstructor.in_static
    per_take, pred, times, wall, frames = [], [], [], 0.0, 0
    for _, _, s in takes:
        res = reconstructor.replay(s[:, in_static], timed=True)
        per_take.append(scorer.score(s, res.outputs))
        pred.append(scorer.classify(res.outputs))
        times.append(res.push_seconds[:-1])
        wall += res.wall_seconds
        frames += s.shape[0]
    us = np.concatenate(times) * 1e6
    timing = {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
              "replay_fps": frames / wall}
    return _summarise(name, per_take, [st for _, st, _ in takes], pred, timing)


def regression_row(name, predict, takes, scorer, in_static) -> dict:
    """One table row of a frame-wise baseline: ``predict(input statics)``
    gives the output statics of a take."""
    per_take, pred = [], []
    for _, _, s in takes:
        y = predict(s[:, in_static])
        per_take.append(scorer.score(s, y))
        pred.append(scorer.classify(y))
    return _summarise(name, per_take, [st for _, st, _ in takes], pred)


def _summarise(name, per_take, styles_true, styles_pred, timing=None):
    row = {"condition": name, "takes": len(per_take),
           "per_take": [m["rot_deg"] for m in per_take]}
    for k in ("rot_deg", "rot_legs_deg", "pos", "jerk"):
        row[k] = float(np.mean([m[k] for m in per_take]))
    row["per_take_legs"] = [m["rot_legs_deg"] for m in per_take]
    joints = per_take[0]["rot_joint_deg"] if per_take else {}
    row["rot_joint_deg"] = {j: float(np.mean([m["rot_joint_deg"][j] for m in per_take]))
                            for j in joints}
    row["style_acc"] = float(np.mean([a == b for a, b in zip(styles_true, styles_pred)]))
    if timing:
        row.update(timing)
    return row


def _baseline_name(label, ctx):
    return f"{label} baseline, " + ("current frame" if ctx == 0 else f"{ctx + 1} frames stacked")


def _fit_baseline(label, ctx, xs, ys, gmr_components):
    """One frame-wise baseline fitted on the training takes' inputs `xs` and outputs `ys`."""
    model_cls, kwargs = ((RidgeRegression, {}) if label == "ridge" else
                         (GaussianMixtureRegression, {"n_components": gmr_components}))
    return model_cls(**kwargs).fit([stack_context(x, ctx) for x in xs], ys)


@dataclass
class _RowContext:
    """What every row of one evaluation needs (sent to each worker once)."""
    model_set: object
    trained_on: Manifest
    train_mean: object
    base: dict
    test: list
    scorer: TakeScorer
    in_static: np.ndarray
    train_inputs: list | None
    train_outputs: list | None
    gmr_components: int


def _row_task(ctx: _RowContext, task) -> dict:
    """One row of the table: a reconstructor condition or a frame-wise baseline."""
    kind, name, spec = task
    if kind == "reconstructor":
        rec = Reconstructor(ctx.model_set, ctx.trained_on, train_mean=ctx.train_mean,
                            **dict(ctx.base, **spec))
        return reconstructor_row(name, rec, ctx.test, ctx.scorer)
    if kind == "fitted":                # fitted by the caller (fit_baselines)
        model, c = spec
    else:
        label, c = spec
        model = _fit_baseline(label, c, ctx.train_inputs, ctx.train_outputs,
                              ctx.gmr_components)
    return regression_row(name, lambda x: model.predict(stack_context(x, c)), ctx.test,
                          ctx.scorer, ctx.in_static)


def fit_baselines(corpus_dir, *, context=4, gmr_components=8, progress=None) -> list:
    """The frame-wise baselines of :func:`evaluate`, fitted on the ``train``
    takes of a corpus: ``[(row name, model, frames of context)]``.

    They need the corpus only (not the models), so a caller may fit them
    while it trains (``gaitkit demo`` does, in a second thread: the fits
    are BLAS products, which release the GIL).
    """
    corpus_dir = os.fspath(corpus_dir)
    corpus = Manifest.of_corpus(corpus_dir)
    train = load_takes(corpus_dir, corpus, "train")
    if not train:
        raise UsageError(f"{corpus_dir}: the corpus has no training takes (the style "
                         f"classifier and the baselines are trained on them)")
    in_static = np.asarray(corpus.input_static, dtype=np.intp)
    out_static = np.asarray(corpus.output_static, dtype=np.intp)
    xs = [s[:, in_static] for _, _, s in train]
    ys = [s[:, out_static] for _, _, s in train]
    out = []
    for label in ("ridge", "GMR"):
        for ctx in (0, context):
            name = _baseline_name(label, ctx)
            if progress:
                progress(name)
            out.append((name, _fit_baseline(label, ctx, xs, ys, gmr_components), ctx))
    return out


def evaluate(corpus_dir, model_dir, *, conditions=DEFAULT_CONDITIONS, baselines=True,
             context=4, gmr_components=8, base_options=None, progress=None,
             mixtures=None, fitted_baselines=None, finished=None, engine=None) -> dict:
    """Run every condition on the test takes of a corpus (module doc).

    Parameters
    ----------
    corpus_dir : str or os.PathLike
        The prepared corpus: its own ``test`` takes are evaluated, the
        style classifier and the baselines trained on its ``train`` takes.
    model_dir : str or os.PathLike
        Models trained on a corpus of the same features, dimensions,
        skeleton and frame rate (checked: :meth:`Manifest.check_compatible`),
        normally this corpus' ``train`` split; a warning says when test
        takes of the corpus were among the model's training takes.
    conditions : sequence of (str, dict)
        Reconstructor options per row, over `base_options`.
    baselines : bool
        Add the ridge and GMR rows.
    context : int
        Past frames stacked for the "stacked" baselines.
    base_options : dict, optional
        Options common to every reconstructor row (e.g. the recipe's).
    progress : callable, optional
        ``progress(name)`` before each row (in process only).
    mixtures : int, optional
        The model folder's training round of this many mixture components
        per state (default: its final models).
    fitted_baselines : list, optional
        What :func:`fit_baselines` returned for this corpus (then
        `context` and `gmr_components` are its); fitted here when not given.
    finished : callable, optional
        ``finished(name)`` after each row, in the order they finish.
    engine : optional
        Where the rows run (:mod:`gaitkit.recipe.cluster`), one task per
        row; in this process, one row after another, when None.  The
        figures are the same on every engine; only the timing columns
        (``median_us``, ``p99_us``, ``replay_fps``) are measured where the
        row ran.

    Returns
    -------
    dict
        ``{"rows": [...], "chance": 1/n_styles, "test_takes": [...]}``.
    """
    corpus_dir = os.fspath(corpus_dir)
    folder = ModelDir(model_dir)
    model_set, trained_on, stats = folder.load(mixtures)
    corpus = Manifest.of_corpus(corpus_dir)
    trained_on.check_compatible(corpus, model=folder.path, corpus=corpus_dir)
    train = load_takes(corpus_dir, corpus, "train")
    test = load_takes(corpus_dir, corpus, "test")
    if not test:
        raise UsageError(f"{corpus_dir}: the corpus has no test takes to evaluate "
                         f"(prepare it with a test pattern)")
    if not train:
        raise UsageError(f"{corpus_dir}: the corpus has no training takes (the style "
                         f"classifier and the baselines are trained on them)")
    seen = {t.name for t in trained_on.takes_of("train")}
    held_in = [name for name, _, _ in test if name in seen]
    if held_in:
        warnings.warn(f"{len(held_in)} of the {len(test)} test takes of {corpus_dir} "
                      f"({', '.join(held_in[:3])}{' ...' if len(held_in) > 3 else ''}) were "
                      f"training takes of the model {folder.path}: the figures are not "
                      f"held-out", GaitkitWarning, stacklevel=2)
    scorer = TakeScorer(corpus, train)
    in_static = np.asarray(corpus.input_static, dtype=np.intp)
    out_static = scorer.out_static
    tasks = [("reconstructor", name, opts) for name, opts in conditions]
    if baselines:
        if fitted_baselines is not None:
            tasks += [("fitted", name, (model, ctx)) for name, model, ctx in fitted_baselines]
        else:
            tasks += [("baseline", _baseline_name(label, ctx), (label, ctx))
                      for label in ("ridge", "GMR") for ctx in (0, context)]
    shared = _RowContext(model_set, trained_on, stats.mean if stats is not None else None,
                         dict(base_options or {}), test, scorer, in_static,
                         [s[:, in_static] for _, _, s in train] if baselines else None,
                         [s[:, out_static] for _, _, s in train] if baselines else None,
                         gmr_components)
    if engine is None:
        rows = []
        for task in tasks:
            if progress:
                progress(task[1])
            rows.append(_row_task(shared, task))
            if finished:
                finished(task[1])
    else:
        # one task per row; the rows come back in table order whatever finished first
        rows = engine.map(_row_task, tasks, shared=(shared,), label="evaluate rows",
                          names=[f"row {t[1]!r}" for t in tasks],
                          finished=(lambda k, _: finished(tasks[k][1])) if finished else None)
    real_acc = float(np.mean([scorer.classify(s[:, out_static]) == st for _, st, s in test]))
    return {"rows": rows, "chance": 1.0 / len(scorer.styles), "styles": scorer.styles,
            "real_legs_style_acc": real_acc, "test_takes": [n for n, _, _ in test],
            "unit": "skeleton unit", "heading": scorer.spec.heading}


def format_table(result: dict) -> str:
    """The rows as a fixed-width text table."""
    head = (f"{'condition':40s} {'rot(deg)':>9s} {'legs':>6s} {'pos':>8s} {'jerk':>6s} "
            f"{'style':>6s} {'med(us)':>8s} {'p99(us)':>8s} {'replay fps':>10s}")
    lines = [head, "-" * len(head)]
    for r in result["rows"]:
        t = (f"{r['median_us']:8.1f} {r['p99_us']:8.1f} {r['replay_fps']:10.0f}"
             if "median_us" in r else f"{'':8s} {'':8s} {'':10s}")
        lines.append(f"{r['condition']:40s} {r['rot_deg']:9.2f} "
                     f"{r.get('rot_legs_deg', float('nan')):6.2f} {r['pos']:8.3f} "
                     f"{r['jerk']:6.2f} {r['style_acc']:6.2f} {t}")
    lines.append("units: rot degrees (legs: the output joints but the hips"
                 + ("; the hips in the take's heading frame, the walking direction off"
                    if result.get("heading") == "remove" else "") + "); pos the "
                 "skeleton's length unit (that of its BVH "
                 "offsets: cm for the walker and the Bandai takes); jerk reconstructed over "
                 "real (1 = as smooth); style fraction of takes recognised")
    lines.append(f"style classifier: chance {result['chance']:.2f}, on the real legs "
                 f"{result['real_legs_style_acc']:.2f} ({len(result['test_takes'])} test takes)")
    return "\n".join(lines) + "\n"


def write_results(result: dict, json_path=None, text_path=None) -> None:
    """Write the table as JSON and/or text, atomically."""
    if json_path:
        with atomic_write(json_path, "w") as f:
            json.dump(result, f, indent=1)
    if text_path:
        with atomic_write(text_path, "w") as f:
            f.write(format_table(result))
