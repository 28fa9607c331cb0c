"""Leave one style out: a model per held-out style, and the mean table.

For every style of a prepared corpus, a *fold*: a corpus whose test takes
are that style's and whose training takes are all the others'
(:func:`fold_corpus`: the same parameter files, linked, with its own lists
and manifest), models trained on it with the recipe's settings
(:func:`gaitkit.recipe.train.train_models`) and the evaluation table
(:func:`gaitkit.recipe.evaluate.evaluate`).  The folds are independent, so
an engine (:mod:`gaitkit.recipe.cluster`) runs one task per fold; the
summary is made on the caller's side in the order of the styles, so it is
the same on every engine (only the timing columns and ``fold_seconds``
are measured where each fold ran).

The fold folders, under the work folder::

    <style>/corpus/    the fold's corpus (param/ and labels/lab/ link to the corpus')
    <style>/models/    its models (train's stages, reused when unchanged)
    <style>/results.json, results.txt

and ``results.json`` / ``results.txt`` for the mean over folds.  The
style-accuracy column is left out of the mean: the held-out style is
unknown to the classifier (trained on the real legs of the training
styles), so it is 0 by construction.
"""
from __future__ import annotations

import dataclasses
import json
import os
import time
import warnings
from dataclasses import dataclass

import numpy as np

from gaitkit.corpus.manifest import MANIFEST_NAME, CorpusTake, Manifest
from gaitkit.errors import GaitkitWarning, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.recipe.evaluate import DEFAULT_CONDITIONS, evaluate, take_style, write_results
from gaitkit.recipe.prepare import write_corpus_lists
from gaitkit.recipe.train import train_models

__all__ = ["corpus_styles", "fold_corpus", "leave_one_style_out", "loso_summary",
           "format_loso", "TIMING_KEYS"]

#: The figures that are measured where a row or fold ran, not computed from
#: the data: they differ from run to run on any engine.
TIMING_KEYS = ("median_us", "p99_us", "replay_fps", "fold_seconds", "wall_seconds")

#: The folders a fold corpus shares with its corpus (linked, not copied).
_SHARED_DIRS = ("param", os.path.join("labels", "lab"))


def corpus_styles(manifest: Manifest) -> dict:
    """``{style: [take names]}`` of every take of a corpus, styles sorted.

    A take's style is its manifest's (synthetic corpora) or its name without
    the take number (:func:`gaitkit.recipe.evaluate.take_style`).
    """
    out: dict = {}
    for t in manifest.takes:
        out.setdefault(take_style(t.name, t.style), []).append(t.name)
    return {s: out[s] for s in sorted(out)}


def fold_corpus(corpus_dir, out_dir, test_takes) -> Manifest:
    """A corpus whose test takes are `test_takes` and training takes the rest.

    Parameters
    ----------
    corpus_dir : str or os.PathLike
        A prepared corpus.
    out_dir : str or os.PathLike
        The fold's corpus folder (created; its ``param`` and ``labels/lab``
        are relative links to the corpus', its lists and manifest its own).
    test_takes : collection of str
        Take names.

    Returns
    -------
    Manifest
        The fold's manifest (also written).
    """
    corpus_dir, out_dir = os.fspath(corpus_dir), os.fspath(out_dir)
    manifest = Manifest.of_corpus(corpus_dir)
    test_takes = set(test_takes)
    unknown = test_takes - {t.name for t in manifest.takes}
    if unknown:
        raise UsageError(f"{corpus_dir}: no take(s) {', '.join(sorted(unknown))} in the corpus")
    takes = []
    for t in manifest.takes:
        fields = {f.name: getattr(t, f.name) for f in dataclasses.fields(CorpusTake)}
        fields.update(split="test" if t.name in test_takes else "train", extra=dict(t.extra))
        takes.append(CorpusTake(**fields))
    fold = dataclasses.replace(manifest, takes=tuple(takes), path=None)
    for sub in _SHARED_DIRS:
        link = os.path.join(out_dir, sub)
        target = os.path.relpath(os.path.join(corpus_dir, sub), os.path.dirname(link))
        if os.path.islink(link) and os.readlink(link) == target:
            continue
        if os.path.lexists(link):
            raise UsageError(f"{link} exists and is not a link to {target}: not a fold "
                             f"folder of {corpus_dir}")
        os.makedirs(os.path.dirname(link), exist_ok=True)
        os.symlink(target, link, target_is_directory=True)
    write_corpus_lists(fold, out_dir)
    fold.write(os.path.join(out_dir, MANIFEST_NAME))
    return fold


@dataclass(frozen=True)
class _FoldSettings:
    """What every fold's task needs (sent to each worker once)."""
    corpus_dir: str
    work_dir: str
    config: dict
    conditions: tuple
    evaluate_options: dict
    force: bool


def _run_fold(settings: _FoldSettings, task) -> dict:
    """One fold: its corpus, its models, its table (written atomically)."""
    style, test_takes = task
    t0 = time.perf_counter()
    fold = os.path.join(settings.work_dir, style)
    corpus, models = os.path.join(fold, "corpus"), os.path.join(fold, "models")
    seen = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GaitkitWarning)
        fold_corpus(settings.corpus_dir, corpus, test_takes)
        train_models(corpus, models, settings.config, force=settings.force)
        result = evaluate(corpus, models, conditions=settings.conditions,
                          **settings.evaluate_options)
    for w in caught:
        if issubclass(w.category, GaitkitWarning) and str(w.message) not in seen:
            seen.append(str(w.message))
    result["warnings"] = seen
    write_results(result, os.path.join(fold, "results.json"), os.path.join(fold, "results.txt"))
    result["fold_seconds"] = time.perf_counter() - t0
    return result


def leave_one_style_out(corpus_dir, work_dir, config, *, conditions=DEFAULT_CONDITIONS,
                        styles=None, baselines=True, context=4, gmr_components=8,
                        base_options=None, mixtures=None, engine=None, finished=None,
                        force=False) -> dict:
    """Train and evaluate one fold per held-out style (module doc).

    Parameters
    ----------
    corpus_dir : str or os.PathLike
        A prepared corpus with at least two styles.
    work_dir : str or os.PathLike
        Where the folds and the summary are written.
    config : dict
        Recipe settings for training (:func:`gaitkit.recipe.config.load_config`).
    conditions, baselines, context, gmr_components, base_options, mixtures
        As for :func:`gaitkit.recipe.evaluate.evaluate` (`mixtures`: the
        folds' training round evaluated, when the recipe trains several).
    styles : sequence of str, optional
        Only these held-out styles (default all).
    engine : optional
        Where the folds run, one task each; in this process when None.
        Workers write the fold folders: `work_dir` must be a path they
        all see (on a LocalCluster, this machine's).
    finished : callable, optional
        ``finished(style)`` after each fold, in the order they finish.
    force : bool
        Rerun every training stage of every fold.

    Returns
    -------
    dict
        The summary (:func:`loso_summary`), also written as
        ``results.json`` and ``results.txt`` in `work_dir`.
    """
    corpus_dir, work_dir = os.fspath(corpus_dir), os.fspath(work_dir)
    by_style = corpus_styles(Manifest.of_corpus(corpus_dir))
    if styles:
        unknown = [s for s in styles if s not in by_style]
        if unknown:
            raise UsageError(f"unknown style(s) {', '.join(unknown)} (known: "
                             f"{', '.join(by_style)})")
        chosen = list(styles)
    else:
        chosen = list(by_style)
    if len(by_style) < 2:
        raise UsageError(f"{corpus_dir}: leaving one style out needs at least two styles "
                         f"(found {', '.join(by_style) or 'none'})")
    settings = _FoldSettings(
        os.path.abspath(corpus_dir), os.path.abspath(work_dir), config, tuple(conditions),
        dict(baselines=baselines, context=context, gmr_components=gmr_components,
             base_options=dict(base_options or {}), mixtures=mixtures), force)
    tasks = [(s, tuple(by_style[s])) for s in chosen]
    os.makedirs(work_dir, exist_ok=True)
    if engine is None:
        folds = []
        for task in tasks:
            folds.append(_run_fold(settings, task))
            if finished:
                finished(task[0])
    else:
        folds = engine.map(_run_fold, tasks, shared=(settings,), label="folds",
                           names=[f"fold {s!r}" for s, _ in tasks],
                           finished=(lambda k, _: finished(tasks[k][0])) if finished else None)
    summary = loso_summary(list(zip(chosen, folds)))
    with atomic_write(os.path.join(work_dir, "results.json"), "w") as f:
        json.dump(summary, f, indent=1)
        f.write("\n")
    with atomic_write(os.path.join(work_dir, "results.txt"), "w") as f:
        f.write(format_loso(summary))
    return summary


def loso_summary(folds) -> dict:
    """Mean over folds (each fold weighs the same) of every row's figures.

    Parameters
    ----------
    folds : sequence of (style, evaluate result)
        In the order of the styles.
    """
    rows = []
    for name in [r["condition"] for r in folds[0][1]["rows"]]:
        per = [next(r for r in res["rows"] if r["condition"] == name) for _, res in folds]
        row = {"condition": name, "folds": len(per)}
        for key in ("rot_deg", "rot_legs_deg", "pos", "jerk", "median_us", "p99_us",
                    "replay_fps"):
            vals = [r[key] for r in per if key in r]
            if vals:
                row[key] = float(np.mean(vals))
                if key in ("rot_deg", "rot_legs_deg", "pos"):
                    row[key + "_sd"] = float(np.std(vals))
        rows.append(row)
    warned = []
    for _, res in folds:
        warned += [w for w in res.get("warnings", ()) if w not in warned]
    return {"rows": rows, "folds": [s for s, _ in folds],
            "per_fold": {s: [{k: r[k] for k in ("condition", "rot_deg", "pos", "jerk")}
                             for r in res["rows"]] for s, res in folds},
            "fold_seconds": {s: res["fold_seconds"] for s, res in folds},
            "warnings": warned}


def format_loso(summary) -> str:
    """The mean over folds as a fixed-width text table (no timing columns:
    they are measured, and would differ from run to run)."""
    head = (f"{'condition':40s} {'rot(deg)':>9s} {'+-sd':>5s} {'legs':>6s} {'pos':>7s} "
            f"{'+-sd':>5s} {'jerk':>6s}")
    lines = [f"leave one style out: mean over {len(summary['folds'])} folds "
             f"({', '.join(summary['folds'])})", head, "-" * len(head)]
    for r in summary["rows"]:
        lines.append(f"{r['condition']:40s} {r['rot_deg']:9.2f} {r['rot_deg_sd']:5.2f} "
                     f"{r.get('rot_legs_deg', float('nan')):6.2f} "
                     f"{r['pos']:7.3f} {r['pos_sd']:5.2f} {r['jerk']:6.2f}")
    lines.append("units: rot degrees (legs: the output joints but the hips); pos the skeleton's length unit; jerk reconstructed "
                 "over real (1 = as smooth); the style column is left out (the held-out "
                 "style is unknown to the classifier)")
    return "\n".join(lines) + "\n"
