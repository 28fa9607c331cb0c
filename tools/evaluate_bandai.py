#!/usr/bin/env python
"""The reconstruction evaluation on the Bandai-Namco walking corpus.

Reads ``../shared/data/bandai-walk`` (relative to the project root; give
another folder with ``--data``) and the recipe
``recipes/gait-reconstruction/bandai.toml``; skips with a message (exit 0)
when the corpus is absent.  Three experiments, tables printed and written
under the work folder (``--work``, default ``out/bandai``):

default
    prepare the corpus (test takes ``*_002``), train on the ``*_001`` takes,
    evaluate every condition of
    :data:`gaitkit.recipe.evaluate.DEFAULT_CONDITIONS` (``--quick``:
    ``QUICK_CONDITIONS``) and the ridge and GMR baselines:
    ``results.json`` / ``results.txt``.
``--loso``
    leave one style out: for each style (``--styles`` for a subset), a
    corpus whose test takes are that style's two takes, models trained on
    the other styles' takes (both takes of each), the same evaluation;
    the mean over folds of every row in ``loso/results.json|txt``, each
    fold's table in ``loso/<style>/results.txt``.  The style-accuracy
    column is left out of the mean: the held-out style is unknown to the
    classifier (trained on the real legs of the training styles), so it
    is 0 by construction.
``--both-splits``
    train on ``*_001`` / test on ``*_002`` and the reverse, each with the
    recipe's defaults (no flags), the paper's exact set-up, no mapping and
    the baselines; a per-take table (rotation error of each row, the
    defaults over ridge-with-history, the decoded steps against the
    automatic labels): ``<split>/results.*`` and ``both-splits.txt|json``.
``--calibration``
    a new performer: the models of the default experiment are tested on
    the ``*_002`` takes whose input has been shifted by a constant rest
    angle -- each joint of ``--shift-joints`` (default the left shoulder)
    is carried ``--shift-deg`` degrees (default 20) higher: a constant
    rotation, in the parent joint's frame, about the axis that turns the
    joint's bone towards the parent's "up" (the Chest -> Neck direction),
    composed with the joint's rotation, the exponential map recomputed
    (on the branch continuous with the original).  Rows: calibration none
    on the unshifted input, and none / offset / adaptive on the shifted
    input (also offset on the unshifted input: what calibration costs when
    nothing is wrong), plus the ridge baseline on both inputs:
    ``calibration/results.json|txt``.

Usage::

    python tools/evaluate_bandai.py [--work DIR] [--quick] [--both-splits] [--loso [--styles a,b]]
                                    [--calibration [--shift-deg 20] [--shift-joints Shoulder_L]]
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from gaitkit.corpus import Manifest
from gaitkit.errors import GaitkitError, GaitkitWarning, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.mocap import features as F
from gaitkit.recipe import evaluate as E
from gaitkit.recipe.config import config_digest, load_config
from gaitkit.recipe.demo import prepare_config
from gaitkit.recipe.loso import loso_summary
from gaitkit.recipe.prepare import prepare_corpus
from gaitkit.recipe.train import train_models
from gaitkit.realtime.reconstructor import Reconstructor, load_model_dir

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_DATA = os.path.join(ROOT, "..", "shared", "data", "bandai-walk")
DEFAULT_RECIPE = os.path.join(ROOT, "recipes", "gait-reconstruction", "bandai.toml")
#: rows of the leave-one-style-out summary that the issue asks for first
MAIN_ROWS = ("recipe defaults", "mapping P20 C1 F0 (paper)", "no mapping (state means)")


def log(msg):
    print(msg, flush=True)


def base_options(config) -> dict:
    """Reconstructor options of the recipe's [synthesis] and [decode]."""
    s, d = config["synthesis"], config["decode"]
    return dict(strategy=d["strategy"], lag=d["lag"], network=d["network"], past=s["past"],
                current=s["current"], future=s["future"], mapping=s["mapping"],
                engine=s["engine"], covariance=s["covariance"], input_deltas=s["input_deltas"],
                calibration=s["calibration"], calibration_seconds=s["calibration_seconds"])


@contextlib.contextmanager
def collect_warnings(sink):
    """Record gaitkit's warnings (the regularisation notes) into `sink`, once each."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GaitkitWarning)
        yield
    for w in caught:
        if issubclass(w.category, GaitkitWarning):
            text = str(w.message)
            if text not in sink:
                sink.append(text)


def prepare(data, corpus_dir, config, test_pattern):
    """Prepare a corpus unless the same settings already made it."""
    key = config_digest(config["corpus"], test_pattern, sorted(os.listdir(data)))
    stamp = os.path.join(corpus_dir, ".recipe-key")
    if os.path.isfile(stamp) and open(stamp, encoding="utf-8").read() == key:
        return Manifest.of_corpus(corpus_dir), "skipped"
    t0 = time.perf_counter()
    manifest = prepare_corpus([data], corpus_dir, prepare_config(config,
                                                                  test_pattern=test_pattern))
    with atomic_write(stamp, "w") as f:
        f.write(key)
    return manifest, time.perf_counter() - t0


def train(corpus_dir, model_dir, config, warnings_seen):
    t0 = time.perf_counter()
    with collect_warnings(warnings_seen):
        report = train_models(corpus_dir, model_dir, config)
    report["wall_seconds"] = time.perf_counter() - t0
    return report


def run_evaluation(corpus_dir, model_dir, config, conditions, warnings_seen):
    e = config["evaluate"]
    t0 = time.perf_counter()
    with collect_warnings(warnings_seen):
        result = E.evaluate(corpus_dir, model_dir, conditions=conditions,
                            baselines=e["baselines"], context=e["context"],
                            gmr_components=e["gmr_components"], base_options=base_options(config),
                            progress=lambda name: log(f"  row: {name}"))
    result["wall_seconds"] = time.perf_counter() - t0
    return result


def corpus_note(manifest) -> dict:
    train, test = manifest.takes_of("train"), manifest.takes_of("test")
    joints = list(manifest.joints)
    return {"n_static": manifest.n_static, "vec_size": manifest.vec_size,
            "joints": joints, "input_joints": [j for j in joints if j in manifest.groups.input],
            "output_joints": [j for j in joints if j in manifest.groups.output],
            "train_takes": len(train), "test_takes": len(test),
            "train_frames": sum(f.frames for f in train),
            "excluded": [e.to_dict() for e in manifest.excluded]}


def write_json(path, obj):
    with atomic_write(path, "w") as f:
        json.dump(obj, f, indent=1, default=float)
        f.write("\n")


# ---------------------------------------------------------------- (a) 001 / 002
def experiment_main(args, config):
    work = args.work
    corpus, models = os.path.join(work, "corpus"), os.path.join(work, "models")
    seen = []
    log(f"[main] prepare {args.data} -> {corpus}")
    manifest, t_prep = prepare(args.data, corpus, config, config["corpus"]["test_pattern"])
    log(f"[main] train -> {models}")
    report = train(corpus, models, config, seen)
    log(f"[main] evaluate ({'quick' if args.quick else 'all'} conditions)")
    conditions = E.QUICK_CONDITIONS if args.quick else E.DEFAULT_CONDITIONS
    result = run_evaluation(corpus, models, config, conditions, seen)
    result["unit"] = args.unit
    result.update(corpus=corpus_note(manifest), train_report=report, warnings=seen,
                  wall_seconds={"prepare": t_prep, "train": report["wall_seconds"],
                                "evaluate": result["wall_seconds"]})
    E.write_results(result, os.path.join(work, "results.json"),
                    os.path.join(work, "results.txt"))
    log(E.format_table(result))
    _print_warnings(seen)
    return result


def _print_warnings(seen):
    log(f"{len(seen)} distinct gaitkit warnings" + (":" if seen else ""))
    for w in seen[:20]:
        log("  " + w)


# ---------------------------------------------------------------- (d) both splits
#: the rows of --both-splits: the recipe's defaults, the paper's exact set-up
#: (no decoder recovery, exact regression) and the average walk; the ridge
#: and GMR baselines are added by the evaluation
BOTH_CONDITIONS = (
    ("recipe defaults", {}),
    ("paper (exact mapping, plain forward Viterbi)", E.PAPER),
    ("no mapping (state means)", {"mapping": False, "variance_scale": "off",
                                  "assignment": "hard"}),
)
SPLITS = (("train 001 / test 002", "*_002", "split-001-002"),
          ("train 002 / test 001", "*_001", "split-002-001"))


def splits_of(patterns=None):
    """The two splits: :data:`SPLITS`, or for another corpus (``--splits
    '*_01,*_02'``) the two test patterns, each split training on the rest."""
    if not patterns:
        return SPLITS
    pats = [p.strip() for p in patterns.split(",") if p.strip()]
    if len(pats) != 2:
        raise UsageError(f"--splits needs two test patterns, comma-separated, got {patterns!r}")
    return tuple((f"test {p}, train the rest", p,
                  "split-test-" + "".join(ch if ch.isalnum() else "_" for ch in p).strip("_"))
                 for p in pats)


def decode_per_take(corpus_dir, model_dir, config):
    """Per test take: the default reconstructor's steps against the automatic
    labels (HResults %Corr / %Acc) and its longest run on one model."""
    from gaitkit.decode.results import Scorer
    from gaitkit.recipe.decode import runs_to_labels

    model_set, manifest, stats = load_model_dir(model_dir)
    rec = Reconstructor(model_set, manifest, train_mean=None if stats is None else stats.mean,
                        **base_options(config))
    in_static = manifest.input_static
    out = {}
    for name, _, s in E.load_takes(corpus_dir, manifest, "test"):
        res = rec.replay(s[:, in_static])
        labels, states = res.labels, res.states
        steps = runs_to_labels(labels, states, 1)
        ref = [lab for _, _, lab in manifest.take(name).steps]
        c = Scorer(list(manifest.labels)).add(name, ref, [lab.name for lab in steps])
        out[name] = {"steps_ref": len(ref), "steps_rec": len(steps),
                     "hits": c.hits, "ins": c.ins, "n": c.n,
                     "corr": c.percent_correct(), "acc": c.percent_accuracy(),
                     "longest_run_s": max(lab.end - lab.start for lab in steps)
                     / manifest.frame_rate}
    return out


def experiment_both(args, config):
    """Both Bandai splits with the recipe's defaults, the baselines and a per-take table."""
    summary, texts = {}, []
    for title, pattern, sub in splits_of(args.splits):
        work = os.path.join(args.work, sub)
        corpus, models = os.path.join(work, "corpus"), os.path.join(work, "models")
        seen = []
        log(f"[{sub}] prepare ({title})")
        prepare(args.data, corpus, config, pattern)
        report = train(corpus, models, config, seen)
        log(f"[{sub}] evaluate")
        result = run_evaluation(corpus, models, config, BOTH_CONDITIONS, seen)
        result["unit"] = args.unit
        with open(os.path.join(models, "manifest.json"), encoding="utf-8") as f:
            result["tuning"] = json.load(f).get("tuning")
        result["train_report"] = report
        result["decode"] = decode_per_take(corpus, models, config)
        E.write_results(result, os.path.join(work, "results.json"),
                        os.path.join(work, "results.txt"))
        text = f"{title}\n" + E.format_table(result) + format_per_take(result)
        texts.append(text)
        log(text)
        summary[sub] = result
    text = "\n".join(texts)
    with atomic_write(os.path.join(args.work, "both-splits.txt"), "w") as f:
        f.write(text)
    write_json(os.path.join(args.work, "both-splits.json"), summary)
    return summary


def accurate_enough(decoded, percent=90) -> bool:
    """Whether a take's step %Acc is at least `percent`, from the scorer's
    integer counts: ``100 (H - I) >= percent N``.  The float %Acc is a
    float32 ratio (as HResults prints it), so 9 of 10 is 89.99999...
    and a float test would count it below 90."""
    return 100 * (decoded["hits"] - decoded["ins"]) >= percent * decoded["n"]


def format_per_take(result) -> str:
    """Per test take: rotation error of the defaults, the paper's set-up and the
    ridge baselines, the defaults over ridge-with-history, the decoded steps."""
    rows = {r["condition"]: r for r in result["rows"]}
    cols = [("defaults", "recipe defaults"),
            ("paper", "paper (exact mapping, plain forward Viterbi)"),
            ("no map", "no mapping (state means)"),
            ("ridge t", "ridge baseline, current frame"),
            ("ridge t-4", next(c for c in rows if c.startswith("ridge baseline, ")
                               and "stacked" in c)),
            ("GMR t", "GMR baseline, current frame")]
    head = (f"{'take':34s}" + "".join(f"{h:>10s}" for h, _ in cols)
            + f"{'x ridge':>8s} {'steps':>7s} {'%Corr':>6s} {'%Acc':>6s} {'run(s)':>6s}")
    lines = ["per take: rot (deg)", head, "-" * len(head)]
    tuning = result.get("tuning") or {}
    for k, name in enumerate(result["test_takes"]):
        vals = [rows[c]["per_take"][k] for _, c in cols]
        d = result["decode"][name]
        lines.append(f"{name:34s}" + "".join(f"{v:10.2f}" for v in vals)
                     + f"{vals[0] / vals[4]:8.2f} {d['steps_rec']:3d}/{d['steps_ref']:<3d} "
                       f"{d['corr']:6.1f} {d['acc']:6.1f} {d['longest_run_s']:6.2f}")
    lines.append(f"{'mean':34s}" + "".join(f"{rows[c]['rot_deg']:10.2f}" for _, c in cols))
    lines.append(f"{'mean, legs only (no hips)':34s}"
                 + "".join(f"{rows[c].get('rot_legs_deg', float('nan')):10.2f}"
                           for _, c in cols))
    decoded = list(result["decode"].values())
    acc = [d["acc"] for d in decoded]
    lines.append(f"steps %Acc per take: min {min(acc):.1f}, mean {np.mean(acc):.1f}, "
                 f"{sum(map(accurate_enough, decoded))} of {len(acc)} takes at 90 or more; "
                 f"shrinkage chosen by leave-one-take-out: {tuning.get('shrinkage')} "
                 f"(input deltas {tuning.get('input_deltas')}, CV error "
                 f"{tuning.get('error_deg', float('nan')):.2f} deg)")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- (b) leave one style out
def experiment_loso(args, config):
    work = os.path.join(args.work, "loso")
    # the styles: from the file names of the corpus folder
    names = sorted(os.path.splitext(f)[0] for f in os.listdir(args.data)
                   if f.lower().endswith(".bvh"))
    styles = sorted({E.take_style(n) for n in names})
    if args.styles:
        wanted = [s.strip() for s in args.styles.split(",") if s.strip()]
        unknown = [s for s in wanted if s not in styles]
        if unknown:
            raise UsageError(f"unknown style(s) {', '.join(unknown)} (known: {', '.join(styles)})")
        styles = wanted
    conditions = E.QUICK_CONDITIONS if args.quick else E.DEFAULT_CONDITIONS
    folds, seen = [], []
    for k, style in enumerate(styles, 1):
        t0 = time.perf_counter()
        fold = os.path.join(work, style)
        log(f"[loso {k}/{len(styles)}] held-out style {style}")
        # the style's takes by name (a glob of the exact names: any naming)
        manifest, _ = prepare(args.data, os.path.join(fold, "corpus"), config,
                              ",".join(n for n in names if E.take_style(n) == style))
        train(os.path.join(fold, "corpus"), os.path.join(fold, "models"), config, seen)
        result = run_evaluation(os.path.join(fold, "corpus"), os.path.join(fold, "models"),
                                config, conditions, seen)
        result["unit"] = args.unit
        E.write_results(result, os.path.join(fold, "results.json"),
                        os.path.join(fold, "results.txt"))
        result["fold_seconds"] = time.perf_counter() - t0
        log(f"  fold {style}: {result['fold_seconds']:.1f} s, "
            + ", ".join(f"{r['condition']}: {r['rot_deg']:.2f} deg"
                        for r in result["rows"] if r["condition"] in MAIN_ROWS))
        folds.append((style, result))
    summary = loso_summary(folds)
    summary.update(unit=args.unit, warnings=seen, quick=bool(args.quick))
    write_json(os.path.join(work, "results.json"), summary)
    text = format_loso(summary)
    with atomic_write(os.path.join(work, "results.txt"), "w") as f:
        f.write(text)
    log(text)
    _print_warnings(seen)
    return summary


def format_loso(summary) -> str:
    head = (f"{'condition':40s} {'rot(deg)':>9s} {'+-sd':>5s} {'legs':>6s} {'pos':>7s} "
            f"{'+-sd':>5s} {'jerk':>6s} {'med(us)':>8s} {'p99(us)':>8s} {'replay fps':>10s}")
    lines = [f"leave one style out: mean over {len(summary['folds'])} folds "
             f"({', '.join(summary['folds'])}); pos in {summary.get('unit', '')}", head,
             "-" * len(head)]
    for r in summary["rows"]:
        t = (f"{r['median_us']:8.1f} {r['p99_us']:8.1f} {r['replay_fps']:10.0f}"
             if "median_us" in r else "")
        lines.append(f"{r['condition']:40s} {r['rot_deg']:9.2f} {r['rot_deg_sd']:5.2f} "
                     f"{r.get('rot_legs_deg', float('nan')):6.2f} "
                     f"{r['pos']:7.3f} {r['pos_sd']:5.2f} {r['jerk']:6.2f} {t}")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- (c) calibration
def shift_rotations(statics, columns, spec, joint_names, degrees, reference_statics):
    """Carry each joint `degrees` higher: a constant rotation in its parent's frame.

    Parameters
    ----------
    statics : ndarray, shape (T, n_static)
        A take's static features (exponential maps, radians).
    columns : list of str
        The manifest's column names.
    spec : FeatureSpec
    joint_names : sequence of str
    degrees : float
    reference_statics : ndarray, shape (T', n_static)
        Frames (the training takes) whose mean joint rotation defines the
        joint's bone direction in its parent's frame.

    Returns
    -------
    shifted : ndarray, shape (T, n_static)
    axes : dict
        ``{joint: rotation axis in the parent's frame}``.
    """
    sk = spec.skeleton
    out = statics.copy()
    axes = {}
    for joint in joint_names:
        try:
            cols = [columns.index(f"{joint}.{a}") for a in ("rx", "ry", "rz")]
        except ValueError:
            raise UsageError(f"joint {joint!r} is not a feature joint "
                             f"(features: {', '.join(spec.joints)})") from None
        j = sk.index(joint)
        parent = int(sk.parents[j])
        kids = sk.children(j)
        if parent < 0 or not kids:
            raise UsageError(f"joint {joint!r} needs a parent and a child to be shifted")
        bone = np.array(sk.offsets[kids[0]], dtype=np.float64)
        # the parent's "up": its child on the spine (Chest -> Neck) or its own bone
        up_kids = [k for k in sk.children(parent) if not sk.children(k) or
                   sk.names[k].lower().startswith(("neck", "head", "spine", "chest"))]
        up = np.array(sk.offsets[up_kids[0]] if up_kids else sk.offsets[j], dtype=np.float64)
        mean_rot = Rotation.from_rotvec(reference_statics[:, cols]).mean()
        b = mean_rot.apply(bone)                          # bone in the parent's frame
        axis = np.cross(b, up)
        norm = np.linalg.norm(axis)
        if norm < 1e-9:
            raise GaitkitError(f"joint {joint!r}: its bone is parallel to the parent's up "
                               f"direction; no elevation axis")
        axis /= norm
        q = Rotation.from_rotvec(np.radians(degrees) * axis)
        rv = (q * Rotation.from_rotvec(statics[:, cols])).as_rotvec()
        out[:, cols] = F.continuous_rotvec(rv, reference=statics[0, cols])
        axes[joint] = axis.tolist()
    return out, axes


def experiment_calibration(args, config):
    work = os.path.join(args.work, "calibration")
    corpus, models = os.path.join(args.work, "corpus"), os.path.join(args.work, "models")
    seen = []
    log(f"[calibration] models of the main experiment ({models})")
    prepare(args.data, corpus, config, config["corpus"]["test_pattern"])
    train(corpus, models, config, seen)
    model_set, manifest, stats = load_model_dir(models)
    manifest.check_compatible(Manifest.of_corpus(corpus), model=models, corpus=corpus)
    train_takes = E.load_takes(corpus, manifest, "train")
    test_takes = E.load_takes(corpus, manifest, "test")
    scorer = E.TakeScorer(manifest, train_takes)
    spec = manifest.features
    in_static = manifest.input_static
    joints = [s.strip() for s in args.shift_joints.split(",") if s.strip()]
    ref = np.concatenate([s for _, _, s in train_takes])
    shifted, axes = [], {}
    for name, style, s in test_takes:
        s2, axes = shift_rotations(s, list(manifest.columns), spec, joints, args.shift_deg, ref)
        shifted.append((name, style, s2))
    moved = np.concatenate([s2 - s for (_, _, s), (_, _, s2) in zip(test_takes, shifted)])
    cols = [manifest.columns.index(f"{j}.{a}") for j in joints for a in ("rx", "ry", "rz")]
    log(f"  shift {args.shift_deg} deg on {', '.join(joints)}; mean exp-map change "
        f"{np.round(moved[:, cols].mean(0), 3).tolist()} rad")
    base = base_options(config)
    seconds = config["synthesis"]["calibration_seconds"]
    rows = []
    plan = (("calibration none, unshifted input", test_takes, "none"),
            ("calibration offset, unshifted input", test_takes, "offset"),
            ("calibration none, shifted input", shifted, "none"),
            ("calibration offset, shifted input", shifted, "offset"),
            ("calibration adaptive, shifted input", shifted, "adaptive"))
    for label, takes, mode in plan:
        log(f"  row: {label}")
        rec = Reconstructor(model_set, manifest,
                            train_mean=stats.mean if stats is not None else None,
                            **dict(base, calibration=mode, calibration_seconds=seconds))
        rows.append(E.reconstructor_row(label, rec, takes, scorer))
    # the ridge baseline (current frame) on both inputs, for scale
    from gaitkit.recipe.baselines import RidgeRegression
    out_static = scorer.out_static
    ridge = RidgeRegression().fit([s[:, in_static] for _, _, s in train_takes],
                                  [s[:, out_static] for _, _, s in train_takes])
    for label, takes in (("ridge baseline, unshifted input", test_takes),
                         ("ridge baseline, shifted input", shifted)):
        rows.append(E.regression_row(label, ridge.predict, takes, scorer, in_static))
    result = {"rows": rows, "chance": 1.0 / len(scorer.styles), "styles": scorer.styles,
              "real_legs_style_acc": float(np.mean([scorer.classify(s[:, out_static]) == st
                                                    for _, st, s in test_takes])),
              "test_takes": [n for n, _, _ in test_takes], "unit": args.unit,
              "shift": {"joints": joints, "degrees": args.shift_deg,
                        "axes_in_parent_frame": axes,
                        "how": "constant rotation about the elevation axis in the parent "
                               "frame, composed before the joint's rotation"},
              "calibration_seconds": seconds, "warnings": seen}
    E.write_results(result, os.path.join(work, "results.json"),
                    os.path.join(work, "results.txt"))
    log(E.format_table(result))
    return result


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", default=DEFAULT_DATA,
                   help="the bandai-walk folder, or another performer's (with --config, --splits)")
    p.add_argument("--config", default=DEFAULT_RECIPE, help="the recipe (TOML)")
    p.add_argument("--work", default=os.path.join("out", "bandai"),
                   help="work folder (default out/bandai)")
    p.add_argument("--quick", action="store_true", help="QUICK_CONDITIONS only")
    p.add_argument("--loso", action="store_true", help="leave one style out")
    p.add_argument("--styles", help="with --loso: only these held-out styles (comma-separated)")
    p.add_argument("--calibration", action="store_true",
                   help="the new-performer experiment (shifted input)")
    p.add_argument("--shift-deg", type=float, default=20.0)
    p.add_argument("--shift-joints", default="Shoulder_L")
    p.add_argument("--both-splits", action="store_true",
                   help="train 001/test 002 and the reverse: defaults, baselines, per-take table")
    p.add_argument("--main", action="store_true",
                   help="also run the train-001/test-002 table with --loso/--calibration")
    p.add_argument("--splits", default=None,
                   help="with --both-splits: the two splits' test patterns for another corpus, "
                        "e.g. '*_01,*_02' (default the Bandai takes' '*_002,*_001')")
    p.add_argument("--unit", default="cm", help="the skeleton's length unit (Bandai: cm)")
    args = p.parse_args(argv)
    if not os.path.isdir(args.data) or not any(f.lower().endswith(".bvh")
                                               for f in os.listdir(args.data)):
        print(f"evaluate_bandai: {args.data} is absent (or has no BVH files): skipped")
        return 0
    try:
        config = load_config(args.config)
        os.makedirs(args.work, exist_ok=True)
        t0 = time.perf_counter()
        if args.both_splits:
            t = time.perf_counter()
            experiment_both(args, config)
            log(f"[both splits] wall time {time.perf_counter() - t:.1f} s")
        if args.main or not (args.loso or args.calibration or args.both_splits):
            t = time.perf_counter()
            experiment_main(args, config)
            log(f"[main] wall time {time.perf_counter() - t:.1f} s")
        if args.loso:
            t = time.perf_counter()
            experiment_loso(args, config)
            log(f"[loso] wall time {time.perf_counter() - t:.1f} s")
        if args.calibration:
            t = time.perf_counter()
            experiment_calibration(args, config)
            log(f"[calibration] wall time {time.perf_counter() - t:.1f} s")
        log(f"total wall time {time.perf_counter() - t0:.1f} s")
    except GaitkitError as exc:
        print(f"evaluate_bandai: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
