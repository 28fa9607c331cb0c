#!/usr/bin/env python
"""Gaussian mixtures per state on the Bandai-Namco walking corpus.

The protocol of ``tools/evaluate_bandai.py`` (train on the ``*_001`` takes,
test on ``*_002``; the recipe ``recipes/gait-reconstruction/bandai.toml``;
the ridge and GMR baselines), with models of 1, 2 and 4 components per
state (``--mixtures``):

1. the recipe trains the single-Gaussian models (``models/mix1``, the
   model folder of ``gaitkit train``);
2. each further size is grown from the previous one as the HTK recipe
   does: ``HHEd MU K {*.state[2-N].mix}`` (:mod:`gaitkit.htk.hhed`), then
   ``--herest-rounds`` rounds of ``HERest -u tmvw`` (:mod:`gaitkit.train.herest`,
   the recipe's configuration, pruning and ``-m``), in ``models/mixK``
   (``mu/`` and ``hmm1`` .. ``hmmR`` kept, the last installed as the
   final ``hmmdefs``).  Full covariances re-estimated from few frames per
   component are regularised by the trainer
   (:func:`gaitkit.train.covariance.invert_covariance`: the smallest
   ridge ``lambda x`` the variance floor that keeps the written inverse
   positive definite); every regularisation is counted in the results;
3. every model size is evaluated with the mixture mapping
   (:class:`gaitkit.synth.mixmap.MixtureMapping`) fed to MLPG as the
   moment-matched Gaussian or as the best component, and with HMGenS's
   reduction (the heaviest component, whatever the input), each with the
   exact regression (shrinkage 0) and with the shrinkage the single
   Gaussian models' leave-one-take-out tuning chose; the moment-matched
   Gaussian with the full-covariance MLPG; and the recipe's defaults (the
   single Gaussian models' tuning, copied into every mixture folder);
4. per model size, the recipe decoder's steps against the automatic
   labels (HResults %Corr / %Acc) and the mapping's own per-frame cost
   (``map_weighted``, median and p99 in microseconds; the whole
   reconstructor's cost per frame is in the table's med/p99 columns and
   in ``tools/bench_reconstructor.py --mixture-mapping``).
5. the single-Gaussian models' decoder with each mixture size's mapping
   (the paper's set-up): what the mixtures do to the mapping alone.

Tables printed and written under ``--work`` (default
``out/bandai-mixtures``): ``results.json`` / ``results.txt``.  Skips with
a message (exit 0) when the corpus is absent.

Usage::

    python tools/evaluate_mixtures.py [--work DIR] [--mixtures 1,2,4] [--herest-rounds 3]
                                      [--test-pattern '*_001' (the reverse split)]
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import evaluate_bandai as EB  # noqa: E402  (the Bandai protocol's helpers)

from gaitkit.corpus import Manifest  # noqa: E402
from gaitkit.corpus.modeldir import ModelDir  # noqa: E402
from gaitkit.errors import GaitkitError, UsageError  # noqa: E402
from gaitkit.fileio import atomic_write  # noqa: E402
from gaitkit.htk.hhed import HHEdOptions  # noqa: E402
from gaitkit.htk.mmf import read_mmf  # noqa: E402
from gaitkit.recipe import evaluate as E  # noqa: E402
from gaitkit.recipe.config import load_config  # noqa: E402
from gaitkit.recipe.train import Backend  # noqa: E402
from gaitkit.realtime.reconstructor import phase_features  # noqa: E402
from gaitkit.synth.mixmap import mapping_of_model_set  # noqa: E402
from gaitkit.htk.args import beam_triple  # noqa: E402
from gaitkit.train.herest import HERestOptions  # noqa: E402

log = EB.log

#: files of the single-Gaussian model folder that a mixture folder shares
SHARED_FILES = (ModelDir.MANIFEST, ModelDir.TRAIN_STATS, ModelDir.MODELS_LIST, "tuning.json")


def components_per_state(model_set) -> list:
    """Components of every emitting state (first stream), model order."""
    return [len(state.streams[0].mixtures) for _, _, state in model_set.emitting_states()]


def grow(corpus_dir, source_dir, target_dir, n_mix, config, rounds, seen) -> dict:
    """``MU n_mix`` on `source_dir`'s final models, then `rounds` HERest rounds.

    Returns
    -------
    dict
        Seconds of each step, the HERest log probability per frame after
        each round and the trainer's regularisation warnings of each round.
    """
    src, dst = ModelDir(source_dir), ModelDir(target_dir)
    with open(src.hmmdefs, "rb") as f:
        key = hashlib.sha256(f.read() + f"MU {n_mix}, {rounds} rounds".encode()).hexdigest()
    record = dst.join("grow.json")
    if os.path.isfile(record) and os.path.isfile(dst.hmmdefs):
        with open(record, encoding="utf-8") as f:
            done = json.load(f)
        if done.get("key") == key:
            return dict(done["report"], skipped=True)
    dst.create()
    for name in SHARED_FILES:
        if os.path.isfile(src.join(name)):
            shutil.copyfile(src.join(name), dst.join(name))
    os.makedirs(os.path.dirname(dst.train_scp), exist_ok=True)
    shutil.copyfile(src.train_scp, dst.train_scp)
    manifest = Manifest.of_corpus(corpus_dir)
    tc = config["train"]
    n_states = int(tc["states"])
    backend = Backend("gaitkit")
    std = dict(echo_command=True, show_config=True, trace=1)
    cfg = manifest.list_path(corpus_dir, "config")
    mlf = manifest.list_path(corpus_dir, "mlf")
    report = {"n_mix": n_mix, "rounds": []}
    os.makedirs(dst.join("mu"), exist_ok=True)
    script = dst.join("mu", "mu.hed")
    with atomic_write(script, "w") as f:
        f.write(f"MU {n_mix} {{*.state[2-{n_states + 1}].mix}}\n")
    t0 = time.perf_counter()
    backend.run(HHEdOptions(**std, macro_files=(src.hmmdefs,), out_file=dst.join("mu", "hmmdefs"),
                            edit_script=script, hmm_list=src.models_list),
                dst.join("mu", "hhed.log"))
    report["mu_seconds"] = time.perf_counter() - t0
    prune = tuple(float(v) for v in tc["pruning"])
    beam = beam_triple(prune, "HERest") if prune else None
    previous = dst.join("mu", "hmmdefs")
    for i in range(1, rounds + 1):
        d = dst.hmm_dir(i)
        os.makedirs(d, exist_ok=True)
        options = HERestOptions(**std, configs=(cfg,), beam=beam,
                                min_examples=int(tc["min_examples"]),
                                update_flags=frozenset("tmvw"), scripts=(src.train_scp,),
                                mlfs=(mlf,), stats_file=os.path.join(d, "stats"),
                                macro_files=(previous,), out_dir=d, hmm_list=src.models_list)
        notes = []
        t0 = time.perf_counter()
        with EB.collect_warnings(notes):
            backend.run(options, os.path.join(d, "herest.log"))
        seen.extend(n for n in notes if n not in seen)
        entry = {"seconds": time.perf_counter() - t0, "regularised": notes}
        ridges = []
        with open(os.path.join(d, "herest.log"), encoding="utf-8") as f:
            for line in f:
                if "average log prob per frame" in line.lower():
                    entry["log_prob_per_frame"] = float(line.split("=")[-1].split()[0])
                elif "regularised with " in line:
                    # one line per component: "... regularised with 0.02 x variance floor"
                    ridges.append(float(line.split("regularised with ")[1].split()[0]))
        entry["n_regularised"] = len(ridges)
        entry["ridges"] = sorted(set(ridges))
        report["rounds"].append(entry)
        previous = dst.hmm(i)
    dst.install_final(rounds)
    ms = read_mmf([dst.hmmdefs])
    report["components"] = components_per_state(ms)
    EB.write_json(record, {"key": key, "report": report})
    return report


def conditions(tuned_shrinkage, n_mix) -> list:
    """(name, reconstructor options) of one model size's rows.

    The paper's set-up (:data:`gaitkit.recipe.evaluate.PAPER`: exact
    regression, decoder on the mapping's input) with each way of feeding
    the mixture to MLPG, then with the tuned shrinkage, then the recipe's
    defaults.  A single-Gaussian model has one way only.
    """
    ways = ("moment", "best", "heaviest") if n_mix > 1 else ("moment",)
    rows = []
    for shrink, tag in ((0.0, "exact"), (tuned_shrinkage, f"shrinkage {tuned_shrinkage:g}")):
        for way in ways:
            name = f"mix{n_mix} {way if n_mix > 1 else 'single'}, {tag}"
            rows.append((name, dict(E.PAPER, shrinkage=shrink, mixture_mapping=way)))
    rows.append((f"mix{n_mix} {ways[0] if n_mix > 1 else 'single'}, shrinkage "
                 f"{tuned_shrinkage:g}, full-cov MLPG",
                 dict(E.PAPER, shrinkage=tuned_shrinkage, mixture_mapping=ways[0],
                      covariance="full")))
    rows.append((f"mix{n_mix} recipe defaults", {"mixture_mapping": ways[0]}))
    return rows


def mapping_cost(model_dir, corpus_dir, config, feeds) -> dict:
    """Median and 99th percentile (us) of one frame's ``map_weighted`` per feed:
    the recipe's reconstructor's mapping, the observed dimensions of the test
    takes' frames, the states taken in turn (every state of a model size has
    the same number of components)."""
    model_set, manifest, stats = EB.load_model_dir(model_dir)
    takes = E.load_takes(corpus_dir, manifest, "test")
    out = {}
    clock = time.perf_counter
    for feed in feeds:
        rec = EB.Reconstructor(model_set, manifest, train_mean=stats.mean,
                               **dict(EB.base_options(config), mixture_mapping=feed))
        m, times = rec.mapping, []
        obs = np.concatenate([s[:, manifest.input_static] for _, _, s in takes])
        if m.nx == 2 * obs.shape[1]:
            obs = phase_features(obs)           # the statics and their causal differences
        for t, x in enumerate(obs):
            j = t % m.n_states
            t0 = clock()
            m.map_weighted(j, x)
            times.append(clock() - t0)
        us = np.array(times) * 1e6
        out[feed] = {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99))}
    return out


def hybrid_rows(corpus_dir, folders, config, tuned_shrinkage) -> list:
    """The single-Gaussian models' decoder with each mixture size's mapping.

    Separates what the mixtures do to the mapping from what they do to the
    decoder: the reconstructor of ``mix1`` (the recipe's options, the
    paper's set-up, shrinkage 0 and the tuned one) with its mapping
    replaced by the mixture models' (the same states, labelled
    ``(model, state number)``, so the decoded states index it as before).
    """
    model_set, manifest, stats = EB.load_model_dir(folders[1])
    train_takes = E.load_takes(corpus_dir, manifest, "train")
    test_takes = E.load_takes(corpus_dir, manifest, "test")
    scorer = E.TakeScorer(manifest, train_takes)
    rows = []
    for k in sorted(folders):
        if k == 1:
            continue
        mixed = EB.load_model_dir(folders[k])[0]
        plan = [(f"mix1 decoder + mix{k} {feed} mapping, shrinkage {shrink:g}",
                 dict(E.PAPER, shrinkage=shrink), feed)
                for shrink in (0.0, tuned_shrinkage) for feed in ("moment", "best")]
        plan.append((f"mix1 recipe defaults + mix{k} moment mapping", {}, "moment"))
        for name, options, feed in plan:
            log(f"  row: {name}")
            rec = EB.Reconstructor(model_set, manifest, train_mean=stats.mean,
                                   **dict(EB.base_options(config), **options))
            rec.mapping = mapping_of_model_set(
                mixed, rec.mapping.x_dims, rec.y_dims, feed=feed,
                covariance=rec.mapping.covariance, shrinkage=rec.shrinkage)
            rec._mixture = True
            rows.append(E.reconstructor_row(name, rec, test_takes, scorer))
    return rows


def uptime() -> str:
    """``uptime``'s load averages (the machine may be shared)."""
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def summary_lines(train_report, decoded, cost) -> str:
    """Per model size: training log probability, regularised covariances and
    the recipe decoder's steps (HResults %Corr / %Acc, mean over test takes)."""
    lines = ["", f"{'models':8s} {'log p/frame':>12s} {'regularised':>12s} "
                 f"{'steps %Corr':>12s} {'%Acc':>6s}  mapping us/frame (median, p99)"]
    for k in sorted(decoded):
        rep = train_report[k]
        if k == 1:
            lp, reg = rep.get("log_prob_per_frame", float("nan")), "-"
        else:
            last = rep["rounds"][-1]
            lp = last.get("log_prob_per_frame", float("nan"))
            n_comp = len(rep["components"]) * k
            reg = f"{last['n_regularised']}/{n_comp}"
        d = decoded[k].values()
        lines.append(f"mix{k:<5d} {lp:12.2f} {reg!s:>12s} "
                     f"{np.mean([v['corr'] for v in d]):12.1f} "
                     f"{np.mean([v['acc'] for v in d]):6.1f}  "
                     + ", ".join(f"{f} {c['median_us']:.1f} {c['p99_us']:.1f}"
                                 for f, c in cost[k].items()))
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", default=EB.DEFAULT_DATA, help="the bandai-walk folder")
    p.add_argument("--config", default=EB.DEFAULT_RECIPE, help="the recipe (TOML)")
    p.add_argument("--work", default=os.path.join("out", "bandai-mixtures"),
                   help="work folder (default out/bandai-mixtures)")
    p.add_argument("--mixtures", default="1,2,4",
                   help="components per state, each a multiple of the previous (1,2,4)")
    p.add_argument("--herest-rounds", type=int, default=None,
                   help="HERest rounds after each MU (default: the recipe's herest_iterations)")
    p.add_argument("--test-pattern", default=None,
                   help="test takes (default the recipe's, *_002; *_001 for the reverse split)")
    p.add_argument("--train-only", action="store_true", help="grow the models, evaluate nothing")
    p.add_argument("--unit", default="cm", help="the skeleton's length unit (Bandai: cm)")
    args = p.parse_args(argv)
    if not os.path.isdir(args.data) or not any(f.lower().endswith(".bvh")
                                               for f in os.listdir(args.data)):
        print(f"evaluate_mixtures: {args.data} is absent (or has no BVH files): skipped")
        return 0
    try:
        sizes = [int(s) for s in args.mixtures.split(",") if s.strip()]
        if not sizes or sizes[0] != 1 or any(b % a or b <= a for a, b in zip(sizes, sizes[1:])):
            raise UsageError(f"--mixtures must start at 1 and grow by whole factors, "
                             f"got {args.mixtures!r}")
        config = load_config(args.config)
        rounds = int(config["train"]["herest_iterations"]) if args.herest_rounds is None \
            else args.herest_rounds
        if rounds < 1:
            raise UsageError("--herest-rounds must be at least 1")
        work = args.work
        os.makedirs(work, exist_ok=True)
        corpus = os.path.join(work, "corpus")
        seen = []
        t_all = time.perf_counter()
        load_before = uptime()
        log(f"[mixtures] prepare {args.data} -> {corpus}")
        EB.prepare(args.data, corpus, config, args.test_pattern or
                   config["corpus"]["test_pattern"])
        folders = {1: os.path.join(work, "models", "mix1")}
        log("[mixtures] train mix1 (the recipe)")
        train_report = {1: EB.train(corpus, folders[1], config, seen)}
        for prev, k in zip(sizes, sizes[1:]):
            folders[k] = os.path.join(work, "models", f"mix{k}")
            log(f"[mixtures] MU {k} + {rounds} HERest rounds -> {folders[k]}")
            train_report[k] = grow(corpus, folders[prev], folders[k], k, config, rounds, seen)
            log(f"  {json.dumps({r: v for r, v in train_report[k].items() if r != 'components'})}")
        if args.train_only:
            return 0
        with open(os.path.join(folders[1], "tuning.json"), encoding="utf-8") as f:
            tuned = float(json.load(f)["shrinkage"])
        if tuned <= 0:
            tuned = 1.0
        rows, baselines, decoded, cost = [], None, {}, {}
        for k in sizes:
            log(f"[mixtures] evaluate mix{k}")
            with EB.collect_warnings(seen):
                result = E.evaluate(corpus, folders[k], conditions=conditions(tuned, k),
                                    baselines=k == sizes[0],
                                    context=config["evaluate"]["context"],
                                    gmr_components=config["evaluate"]["gmr_components"],
                                    base_options=EB.base_options(config),
                                    progress=lambda name: log(f"  row: {name}"))
            rows += result["rows"]
            if baselines is None:
                baselines = result
            # the recipe's decoder on these models: steps against the automatic labels
            decoded[k] = EB.decode_per_take(corpus, folders[k], config)
            cost[k] = mapping_cost(folders[k], corpus, config,
                                   ("moment", "best", "heaviest") if k > 1 else ("moment",))
        log("[mixtures] the single-Gaussian decoder with the mixtures' mapping")
        rows += hybrid_rows(corpus, folders, config, tuned)
        baselines["rows"] = rows
        baselines.update(unit=args.unit, train_report=train_report, warnings=seen,
                         tuned_shrinkage=tuned, herest_rounds=rounds, decode=decoded,
                         mapping_cost=cost, load=[load_before, uptime()],
                         wall_seconds=time.perf_counter() - t_all)
        E.write_results(baselines, os.path.join(work, "results.json"), None)
        text = (E.format_table(baselines) + summary_lines(train_report, decoded, cost)
                + f"load: before {load_before}; after {baselines['load'][1]}\n")
        with atomic_write(os.path.join(work, "results.txt"), "w") as f:
            f.write(text)
        log(text)
        EB._print_warnings(seen)
    except GaitkitError as exc:
        print(f"evaluate_mixtures: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
