#!/usr/bin/env python
"""The Bandai evaluation under other capture set-ups: transformed takes vs the original.

Every take of ``../shared/data/bandai-walk`` (``--data``) is rewritten as
another capture set-up would have recorded it, the README's Bandai route
(prepare, train, the both-splits evaluation of ``evaluate_bandai.py``) is
run on the rewritten folder with the recipe adapted as a user would adapt
it, and the figures are printed against the original's.  Skips with a
message (exit 0) when the corpus is absent.  Transforms (``--transforms``,
comma-separated; default all):

``original``     the takes as they are (the reference row)
``fps60``        resampled to 60 fps (slerp); the recipe's corpus rate (30 fps)
                 resamples them back
``fps120``       the same at 120 fps
``fps60-native`` resampled to 60 fps and prepared at 60 fps (``[corpus] fps = 60``,
                 ``[synthesis] past`` doubled to keep the state queue 0.67 s)
``fps60-native-p20`` the same with ``past`` left at 20 frames (0.33 s)
``fps120-native`` at 120 fps throughout, ``past`` x 4
``metres``       offsets and translations in metres (x 0.01); ``pos`` is then in m
``zyx``          every joint's rotation channels in Z Y X order (Bandai's are Z X Y),
                 the same rotations
``bones0.9``     every offset and translation x 0.9 (a smaller performer's skeleton)
``bones1.1``     x 1.1
``slow0.85``     the same walks 15% slower (resampled at 0.85 x the rate, played at 30 fps)
``fast1.15``     15% faster
``renamed``      every joint renamed to names no preset knows, the roles given in
                 the recipe (``[corpus] roles``) and the feature joints renamed

The units, channel order and frame-rate transforms should not change the
results beyond resampling error; the tolerance checked (``--tolerance``,
default 0.5 deg on the rotation error, 10 points on the mean step %Acc) is
printed with each row's verdict.  Bone lengths and tempo change the walks
themselves; their rows show how much the figures move.

Usage::

    python tools/evaluate_transfer.py [--data DIR] [--work DIR] [--transforms a,b]
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time

import numpy as np

from gaitkit.errors import GaitkitError
from gaitkit.fileio import atomic_write
from gaitkit.mocap import capture as C
from gaitkit.mocap import features as F
from gaitkit.mocap.bvh import Motion, read_bvh, write_bvh
from gaitkit.mocap.joints import PRESETS
from gaitkit.recipe.config import load_config

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import evaluate_bandai as EB  # noqa: E402  (the both-splits protocol, shared)

#: a renaming no preset or name pattern knows (German), for ``renamed``
RENAMED = {"joint_Root": "Wurzel", "Hips": "Becken", "Spine": "Ruecken", "Chest": "Brust",
           "Neck": "Hals", "Head": "Kopf"}
for _side, _de in (("_L", "_li"), ("_R", "_re")):
    RENAMED.update({f"Shoulder{_side}": f"Schluesselbein{_de}", f"UpperArm{_side}": f"Oberarm{_de}",
                    f"LowerArm{_side}": f"Unterarm{_de}", f"Hand{_side}": f"Greifer{_de}",
                    f"UpperLeg{_side}": f"Oberschenkel{_de}",
                    f"LowerLeg{_side}": f"Unterschenkel{_de}",
                    f"Foot{_side}": f"Knoechel{_de}", f"Toes{_side}": f"Zehen{_de}"})

TRANSFORMS = ("original", "fps60", "fps120", "fps60-native", "fps60-native-p20",
              "fps120-native", "metres", "zyx", "bones0.9", "bones1.1", "slow0.85",
              "fast1.15", "renamed")
#: set-ups whose takes are another's (only the recipe differs)
SAME_DATA = {"fps60-native": "fps60", "fps60-native-p20": "fps60", "fps120-native": "fps120"}
#: transforms that must not change the results beyond resampling error
INVARIANT = ("fps60", "fps120", "fps60-native", "fps120-native", "metres", "zyx", "renamed")


def transform_motion(motion: Motion, name: str) -> Motion:
    """`motion` as the capture set-up `name` (see the module doc) records it."""
    if name == "original":
        return motion
    if name in ("fps60", "fps60-native", "fps60-native-p20"):
        return F.resample(motion, 60.0)
    if name in ("fps120", "fps120-native"):
        return F.resample(motion, 120.0)
    if name == "metres":
        return C.rescale(motion, 0.01)
    if name == "zyx":
        return C.reorder_channels(motion, "ZYX")
    if name.startswith("bones"):
        return C.rescale(motion, float(name[len("bones"):]))
    if name.startswith(("slow", "fast")):
        return C.retime(motion, float(name[4:]))
    if name == "renamed":
        return C.rename_joints(motion, RENAMED)
    raise GaitkitError(f"unknown transform {name!r} (known: {', '.join(TRANSFORMS)})")


def transform_config(config: dict, name: str) -> dict:
    """The recipe a user of set-up `name` writes: what must change with it."""
    c = copy.deepcopy(config)
    if name.startswith(("fps60-native", "fps120-native")):
        rate = 60.0 if name.startswith("fps60") else 120.0
        c["corpus"]["fps"] = rate
        if not name.endswith("-p20"):
            # the state queue P is in frames: keep its length in seconds
            c["synthesis"]["past"] = int(round(config["synthesis"]["past"] * rate
                                               / config["corpus"]["fps"]))
    if name == "renamed":
        bandai = PRESETS["bandai"]
        c["corpus"]["joints"] = [RENAMED[j] for j in config["corpus"]["joints"]]
        c["corpus"]["roles"] = {RENAMED[j]: role for j, role in bandai.items()}
        c["corpus"]["joint_preset"] = "patterns"
    return c


def write_transformed(data: str, out: str, name: str) -> str:
    """Every BVH file of `data`, transformed, into `out` (skipped when done)."""
    out = os.path.join(os.path.dirname(out), SAME_DATA.get(name, name))
    stamp = os.path.join(out, ".done")
    if os.path.isfile(stamp):
        return out
    os.makedirs(out, exist_ok=True)
    for f in sorted(os.listdir(data)):
        if f.lower().endswith(".bvh"):
            m = read_bvh(os.path.join(data, f))
            write_bvh(os.path.join(out, f), transform_motion(m, name))
    with atomic_write(stamp, "w") as fh:
        fh.write(name + "\n")
    return out


def run_transform(args, base_config, name) -> dict:
    """Both splits on the transformed takes: per split the defaults' and
    ridge-with-history's rotation error and the step %Acc per take."""
    data = args.data if name == "original" else write_transformed(
        args.data, os.path.join(args.work, "data", name), name)
    config = transform_config(base_config, name)
    out = {}
    for title, pattern, sub in EB.SPLITS:
        work = os.path.join(args.work, name, sub)
        corpus, models = os.path.join(work, "corpus"), os.path.join(work, "models")
        seen = []
        EB.prepare(data, corpus, config, pattern)
        EB.train(corpus, models, config, seen)
        result = EB.run_evaluation(corpus, models, config, (("recipe defaults", {}),), seen)
        rows = {r["condition"]: r for r in result["rows"]}
        ridge = next(r for c, r in rows.items() if c.startswith("ridge baseline, ")
                     and "stacked" in c)
        decode = EB.decode_per_take(corpus, models, config)
        acc = [d["acc"] for d in decode.values()]
        out[sub] = {"rot_deg": rows["recipe defaults"]["rot_deg"],
                    "pos": rows["recipe defaults"]["pos"], "ridge_hist_deg": ridge["rot_deg"],
                    "acc_mean": float(np.mean(acc)), "acc_min": float(np.min(acc)),
                    "takes_90": int(sum(a >= 90.0 - 1e-9 for a in acc)), "takes": len(acc),
                    "steps_train": sum(len(f.steps) for f in
                                       EB.Manifest.of_corpus(corpus).takes_of("train"))}
    return out


def format_table(results: dict, tolerance: float, acc_tolerance: float) -> str:
    ref = results.get("original")
    head = (f"{'set-up':17s} {'rot 001/002':>11s} {'ridge':>6s} {'%Acc':>5s} {'>=90':>6s} "
            f"{'rot 002/001':>11s} {'ridge':>6s} {'%Acc':>5s} {'>=90':>6s}  verdict")
    lines = ["transformed takes against the original (defaults; rot deg; %Acc mean per take)",
             head, "-" * len(head)]
    for name, r in results.items():
        cells = []
        for _, _, sub in EB.SPLITS:
            s = r[sub]
            cells.append(f"{s['rot_deg']:11.2f} {s['ridge_hist_deg']:6.2f} {s['acc_mean']:5.1f} "
                         f"{s['takes_90']:>2d}/{s['takes']:<3d}")
        verdict = ""
        if ref is not None and name != "original":
            d_rot = max(abs(r[sub]["rot_deg"] - ref[sub]["rot_deg"]) for _, _, sub in EB.SPLITS)
            d_acc = max(abs(r[sub]["acc_mean"] - ref[sub]["acc_mean"])
                        for _, _, sub in EB.SPLITS)
            verdict = f"max |d rot| {d_rot:.2f}, |d %Acc| {d_acc:.1f}"
            if name in INVARIANT:
                ok = d_rot <= tolerance and d_acc <= acc_tolerance
                verdict += " ok" if ok else " OUTSIDE the tolerance"
        lines.append(f"{name:17s} " + " ".join(cells) + "  " + verdict)
    lines.append(f"tolerance for the set-ups that should not change the results "
                 f"({', '.join(INVARIANT)}): {tolerance} deg, {acc_tolerance} points of %Acc")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", default=EB.DEFAULT_DATA, help="the bandai-walk folder")
    p.add_argument("--config", default=EB.DEFAULT_RECIPE, help="the recipe (TOML)")
    p.add_argument("--work", default=os.path.join("out", "transfer"))
    p.add_argument("--transforms", default=",".join(TRANSFORMS))
    p.add_argument("--tolerance", type=float, default=0.5, help="degrees")
    p.add_argument("--acc-tolerance", type=float, default=10.0, help="points of %%Acc")
    args = p.parse_args(argv)
    if not os.path.isdir(args.data) or not any(f.lower().endswith(".bvh")
                                               for f in os.listdir(args.data)):
        print(f"evaluate_transfer: {args.data} is absent (or has no BVH files): skipped")
        return 0
    names = [t.strip() for t in args.transforms.split(",") if t.strip()]
    unknown = [t for t in names if t not in TRANSFORMS]
    if unknown:
        print(f"evaluate_transfer: error: unknown transform(s) {', '.join(unknown)} "
              f"(known: {', '.join(TRANSFORMS)})", file=sys.stderr)
        return 2
    try:
        config = load_config(args.config)
        os.makedirs(args.work, exist_ok=True)
        results = {}
        for name in names:
            t0 = time.perf_counter()
            print(f"[{name}]", flush=True)
            results[name] = run_transform(args, config, name)
            print(f"[{name}] {time.perf_counter() - t0:.1f} s: "
                  + ", ".join(f"{sub} {r['rot_deg']:.2f} deg, %Acc {r['acc_mean']:.1f}"
                              for sub, r in results[name].items()), flush=True)
        text = format_table(results, args.tolerance, args.acc_tolerance)
        with atomic_write(os.path.join(args.work, "transfer.txt"), "w") as f:
            f.write(text)
        with atomic_write(os.path.join(args.work, "transfer.json"), "w") as f:
            json.dump(results, f, indent=1)
        print(text)
    except GaitkitError as exc:
        print(f"evaluate_transfer: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
