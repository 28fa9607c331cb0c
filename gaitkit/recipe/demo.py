"""``gaitkit demo``: the whole recipe on the embedded synthetic corpus.

synthetic walker -> prepare -> train -> reconstruct (every test take, as
full-body BVH) -> evaluate (the metrics table) -> plots, in one folder::

    corpus/          the prepared corpus (with the takes' BVH in corpus/bvh)
    models/          the trained step models
    reconstructed/   <take>.bvh (input upper body + synthesised legs), <take>.json
    results.json, results.txt
    plots/           trajectories, states, joint errors, stick figures (PNG)
    views/           view_<take>.html: animated true, reconstructed and no-mapping legs

Every step skips what is already done and unchanged, so a second run only
redoes what its settings changed.
"""
from __future__ import annotations

import json
import os
import time
from concurrent.futures import ThreadPoolExecutor

from gaitkit.corpus.manifest import Manifest
from gaitkit.errors import GaitkitError
from gaitkit.fileio import atomic_write, read_text_or_none
from gaitkit.realtime.reconstructor import Reconstructor
from gaitkit.recipe.config import (
    config_digest,
    corpus_windows_setting,
    load_config,
    reconstructor_options,
)
from gaitkit.recipe.evaluate import (
    QUICK_CONDITIONS,
    evaluate,
    fit_baselines,
    format_table,
    write_results,
)
from gaitkit.recipe.plots import demo_plots
from gaitkit.recipe.prepare import PrepareConfig, prepare_synthetic
from gaitkit.recipe.reconstruct import reconstruct_file
from gaitkit.recipe.train import train_models
from gaitkit.recipe.view import write_test_views

__all__ = ["run_demo", "prepare_config"]


def prepare_config(config, **extra):
    """The :class:`~gaitkit.recipe.prepare.PrepareConfig` of a recipe's ``[corpus]``."""

    c = config["corpus"]
    as_tuple = (lambda v: tuple(v) if v else None)
    kwargs = dict(fps=c["fps"], joints=as_tuple(c["joints"]),
                  input_joints=as_tuple(c["input_joints"]),
                  output_joints=as_tuple(c["output_joints"]), joint_preset=c["joint_preset"],
                  roles=dict(c["roles"]) or None,
                  root=c["root"], heading=c["heading"], deltas=c["deltas"], accels=c["accels"],
                  delta_window=c["delta_window"], acc_window=c["acc_window"],
                  test_pattern=c["test_pattern"] or None,
                  windows=corpus_windows_setting(c))
    kwargs.update(extra)
    return PrepareConfig(**kwargs)


def run_demo(out_dir, config=None, *, plots=True, views=1, progress=None) -> dict:
    """Run the demo (module doc); returns a summary with its ``text``.

    `views` test takes get an animated page (:mod:`gaitkit.recipe.view`,
    no matplotlib needed) in ``views/``, beside ``plots/``."""

    config = config or load_config()
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    step = progress or (lambda stage: None)
    s = config["synthetic"]
    takes = int(s["takes"])
    styles = s["styles"] or None
    corpus = os.path.join(out_dir, "corpus")
    models = os.path.join(out_dir, "models")
    timings = {}

    # 1. prepare (skipped when the same settings made the corpus)
    t0 = time.perf_counter()
    key = config_digest(config["corpus"], s)
    stamp = os.path.join(corpus, ".recipe-key")
    if read_text_or_none(stamp) != key:
        pc = prepare_config(config, save_bvh=True,
                            test_pattern=config["corpus"]["test_pattern"] or f"*_{takes:03d}")
        prepare_synthetic(corpus, styles, takes, seed=int(s["seed"]),
                          seconds=float(s["seconds"]), fps=float(config["corpus"]["fps"]),
                          config=pc)
        with atomic_write(stamp, "w") as f:
            f.write(key)
    timings["prepare"] = time.perf_counter() - t0
    step("prepare")
    e = config["evaluate"]
    # the baselines need the corpus only: fitted in a second thread while
    # the models train (their BLAS products release the GIL, so on two
    # cores they take little of the wall time)
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gaitkit-baselines")
    try:
        fitting = (pool.submit(fit_baselines, corpus, context=e["context"],
                               gmr_components=e["gmr_components"]) if e["baselines"] else None)
        # 2. train
        t0 = time.perf_counter()
        train_report = train_models(corpus, models, config)
        timings["train"] = time.perf_counter() - t0
        step("train")
        # 3. reconstruct every test take
        t0 = time.perf_counter()
        manifest = Manifest.of_corpus(corpus)
        test = manifest.takes_of("test")
        if not test:
            raise GaitkitError("the demo corpus has no test takes")
        options = reconstructor_options(config)
        rec_dir = os.path.join(out_dir, "reconstructed")
        rec_stats = []
        # one reconstructor for every take: its set-up (the models read,
        # marginals, regressions, MLPG systems) is the same for all of them
        rec = Reconstructor.from_model_dir(models, **options)
        for f in test:
            src = os.path.join(corpus, "bvh", f.name + ".bvh")
            rec_stats.append(reconstruct_file(models, src, os.path.join(rec_dir, f.name + ".bvh"),
                                              stats_path=os.path.join(rec_dir, f.name + ".json"),
                                              reconstructor=rec))
        timings["reconstruct"] = time.perf_counter() - t0
        step("reconstruct")
        # 4. evaluate
        t0 = time.perf_counter()
        result = evaluate(corpus, models, conditions=QUICK_CONDITIONS, baselines=e["baselines"],
                          context=e["context"], gmr_components=e["gmr_components"],
                          base_options=options,
                          fitted_baselines=fitting.result() if fitting else None)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    write_results(result, os.path.join(out_dir, "results.json"),
                  os.path.join(out_dir, "results.txt"))
    timings["evaluate"] = time.perf_counter() - t0
    step("evaluate")
    # 5. plots
    t0 = time.perf_counter()
    plot_paths, plot_note = [], ""
    if plots:
        try:
            plot_paths = demo_plots(os.path.join(out_dir, "plots"), corpus, models,
                                    options=options)
        except GaitkitError as exc:
            # the plots module imports matplotlib (an optional extra) when it draws
            if "matplotlib" not in str(exc):
                raise
            plot_note = f"plots skipped: {exc}"
    view_paths = []
    if views:
        view_paths = write_test_views(os.path.join(out_dir, "views"), corpus, models, views,
                                      options=options)
    timings["plots"] = time.perf_counter() - t0
    step("plots")
    med = sorted(r["timing"]["median_us"] for r in rec_stats)[len(rec_stats) // 2]
    p99 = max(r["timing"]["p99_us"] for r in rec_stats)
    lines = [f"gaitkit demo in {out_dir}:",
             f"  corpus   {len(manifest.takes)} synthetic takes ({len(test)} test), "
             f"{manifest.vec_size} dims",
             f"  models   {models}/hmmdefs"
             + (f" (HERest log prob/frame {train_report['log_prob_per_frame']:.2f})"
                if "log_prob_per_frame" in train_report else ""),
             f"  BVH      {rec_dir}/<take>.bvh; per frame median {med:.1f} us, "
             f"worst p99 {p99:.1f} us",
             f"  results  {out_dir}/results.txt",
             (f"  plots    {len(plot_paths)} PNG in {out_dir}/plots" if plot_paths
              else f"  {plot_note}" if plot_note else "  plots    not asked for"),
             *([f"  views    {', '.join(os.path.basename(v) for v in view_paths)} in "
                f"{out_dir}/views"] if view_paths else []),
             "", format_table(result)]
    summary = {"out_dir": out_dir, "timings": timings, "results": result,
               "reconstructions": rec_stats, "plots": plot_paths, "views": view_paths}
    summary["text"] = "\n".join(lines)
    with atomic_write(os.path.join(out_dir, "summary.json"), "w") as f:
        json.dump({k: v for k, v in summary.items() if k != "text"}, f, indent=1, default=str)
    return summary
