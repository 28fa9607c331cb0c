"""The recipe's commands: ``train``, ``decode``, ``synthesise``,
``reconstruct``, ``evaluate`` and ``demo``.

Each parses its options (over the recipe file given with ``--config``)
and calls one function of :mod:`gaitkit.recipe`.
"""
from __future__ import annotations

import json
import os
import time

import click

from gaitkit.cli.options import cli_values, click_options
from gaitkit.cli.progress import Progress
from gaitkit.errors import UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk.label import read_lab
from gaitkit.realtime.options import SETTINGS
from gaitkit.corpus.manifest import Manifest
from gaitkit.recipe.cluster import InProcessEngine, open_engine
from gaitkit.recipe.config import default_config, load_config, reconstructor_options
from gaitkit.recipe.decode import decode_corpus
from gaitkit.recipe.demo import run_demo
from gaitkit.recipe.evaluate import (
    DEFAULT_CONDITIONS,
    QUICK_CONDITIONS,
    format_table,
    write_results,
)
from gaitkit.recipe.evaluate import evaluate as run
from gaitkit.recipe.loso import corpus_styles, format_loso, leave_one_style_out
from gaitkit.recipe.reconstruct import reconstruct_file
from gaitkit.recipe.synthesise import synthesise_labels
from gaitkit.recipe.train import mixture_iterations, train_models
from gaitkit.recipe.view import output_format, view_reconstruction, write_test_views

__all__ = ["train", "decode", "synthesise", "reconstruct", "evaluate", "demo"]

_config_option = click.option(
    "--config", "config_path", type=click.Path(exists=True, dir_okay=False),
    help="Recipe file (TOML); see recipes/gait-reconstruction/config.toml.")


_mixtures_option = click.option(
    "--mixtures", "mixtures", type=click.IntRange(1, 64), default=None, metavar="N",
    show_default="the final round",
    help="Use the model folder's training round of N mixture components per state "
         "(the recipe's mixtures = [1, 2, 4] keeps every round). The tuned shrinkage "
         "is the final round's: set the recipe's [synthesis] shrinkage to compare "
         "rounds.")


def _mixture_counts(ctx, param, value):
    """``--mixtures 1,2,4`` as a list of whole numbers (checked by the recipe)."""
    if value is None:
        return None
    try:
        return [int(v) for v in value.replace(" ", "").split(",") if v]
    except ValueError:
        raise click.BadParameter(f"expected whole numbers separated by commas, got "
                                 f"{value!r}") from None


def _recipe_default(section, key):
    """A recipe setting's default, as ``--help`` shows it (``[default: ...]``)."""
    value = default_config()[section][key]
    return f"{value}, or the recipe file's {section}.{key}"


def _config(config_path, **sections):
    return load_config(config_path, overrides=sections)


def _quiet():
    ctx = click.get_current_context()
    root = ctx.find_root()
    return bool(root.obj and root.obj.get("quiet"))


#: What each evaluate row costs, relative to the paper's row: measured on the
#: Bandai-Namco corpus of recipes/gait-reconstruction/bandai.toml (15 test
#: takes; load average 11 on 2 cores, other agents running): the paper row
#: 1.4 s, full-covariance MLPG 11 s, GMR on 5 stacked frames 23 s.  Rows not
#: named cost 1.  The bar's share and ETA follow these weights.
_ROW_COST = {
    "mapping P5": 0.7,
    "mapping P10": 0.7,
    "mapping full-cov MLPG": 8.0,
    "ridge baseline, current frame": 0.3,
    "ridge baseline, 5 frames stacked": 1.2,
    "GMR baseline, current frame": 6.0,
    "GMR baseline, 5 frames stacked": 16.0,
}


def _row_cost(name):
    return _ROW_COST.get(name, 1.0)


def _baseline_rows(context):
    """The names of evaluate's baseline rows (as gaitkit.recipe.evaluate makes them)."""
    return [f"{label} baseline, " + ("current frame" if ctx == 0 else f"{ctx + 1} frames stacked")
            for label in ("ridge", "GMR") for ctx in (0, context)]


class _StageTimes:
    """``progress(stage)`` after each stage: one line on stderr with its time."""

    def __init__(self, prefix):
        self.prefix = prefix
        self.last = time.perf_counter()

    def __call__(self, stage):
        now = time.perf_counter()
        if not _quiet():
            click.echo(f"{self.prefix}: {stage} {now - self.last:.1f} s", err=True)
        self.last = now


def _check_order(command, model_dir, corpus_dir):
    """Refuse a corpus given where the model folder goes (and the other way), with a hint.

    A model folder has ``hmmdefs``; a prepared corpus has ``manifest.json``
    and no ``hmmdefs``.
    """
    def kind(folder):
        if os.path.isfile(os.path.join(folder, "hmmdefs")):
            return "model"
        return "corpus" if os.path.isfile(os.path.join(folder, "manifest.json")) else None
    if kind(model_dir) == "corpus" and kind(corpus_dir) in ("model", None):
        raise UsageError(
            f"{model_dir} is not a gaitkit model folder: hmmdefs is missing; it is a prepared "
            f"corpus: are the corpus and model folder arguments swapped? (gaitkit {command} "
            f"MODEL_DIR CORPUS_DIR)")


def _renamed(value, old, new):
    """An option's value, warning once that its name `old` is now `new`."""
    if value is not None:
        click.echo(f"gaitkit: warning: {old} is deprecated; use {new}", err=True)
    return value


def _echo(text):
    if not _quiet():
        click.echo(text)


# ----------------------------------------------------------------------- train
@click.command("train")
@click.argument("corpus_dir", type=click.Path(exists=True, file_okay=False))
@click.option("-o", "--output", "model_dir", required=True, type=click.Path(file_okay=False),
              help="Model folder to create.")
@_config_option
@click.option("--backend", type=click.Choice(["gaitkit", "htk"]), default=None,
              show_default=_recipe_default("train", "backend"),
              help="gaitkit's tool mirrors, or HTK's own tools (on PATH or in $HTK_BIN).")
@click.option("--covariance", type=click.Choice(["full", "diag"]), default=None,
              show_default=_recipe_default("train", "covariance"),
              help="Covariance of the states' Gaussians: full matrices or diagonal.")
@click.option("--states", type=click.IntRange(1, 50), default=None,
              show_default=_recipe_default("train", "states"),
              help="Emitting states per step model.")
@click.option("--iterations", type=click.IntRange(0, 100), default=None,
              show_default=_recipe_default("train", "herest_iterations"),
              help="HERest iterations.")
@click.option("--mixtures", "mixtures", default=None, metavar="1,2,4", callback=_mixture_counts,
              show_default=_recipe_default("train", "mixtures"),
              help="Mixture components per state of each round: after the single "
                   "Gaussians, HHEd MU n then HERest for each further count.")
@click.option("--force", is_flag=True, help="Rerun every stage.")
@click.option("--workers", type=click.IntRange(1, 4096), default=None,
              help="Run HInit/HRest (one task per model) and HERest's shards on a local "
                   "Dask cluster of this many worker processes (needs gaitkit[cluster]).")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
              show_default="$GAITKIT_SCHEDULER when set",
              help="Run them on an existing Dask cluster instead.")
@click.option("--ship-data", is_flag=True,
              help="Send the parameter files with HERest's shard tasks instead of letting "
                   "the workers read them from the corpus path.")
@click.option("--shard-frames", type=click.IntRange(1, None), default=50_000, show_default=True,
              help="Frames per HERest shard (the partition depends on the corpus only).")
def train(corpus_dir, model_dir, config_path, backend, covariance, states, iterations, mixtures,
          force, workers, scheduler, ship_data, shard_frames):
    """Train the step models of a prepared corpus (HCompV -> HInit -> HRest -> HERest).

    The model is the same, byte for byte, in process, with --workers N or on
    a remote --scheduler.  A stage whose settings and input files (by
    content) are unchanged is skipped; --force reruns them all.

    Example: gaitkit train out/corpus -o out/models --workers 2
    """
    config = _config(config_path, train={"backend": backend, "covariance": covariance,
                                         "states": states, "herest_iterations": iterations,
                                         "mixtures": mixtures})
    tc = config["train"]
    n = 3 + 2 * 2 + tc["herest_iterations"] + (len(tc["mixtures"]) - 1) * (
        1 + mixture_iterations(tc))
    bar = Progress("training", n)
    last = [0]

    def progress(stage, done, total):
        # the corpus' number of models decides the total
        bar.done(stage, done - last[0], total=total)
        last[0] = done
    try:
        with open_engine(workers, scheduler) as engine:
            report = train_models(corpus_dir, model_dir, config, force=force,
                                  progress=progress, engine=engine, ship_data=ship_data,
                                  shard_frames=shard_frames)
    finally:
        bar.close()
    ran = [k for k, v in report["stages"].items() if v != "skipped"]
    _echo(f"gaitkit train: {model_dir}/hmmdefs ({report['backend']} backend, "
          f"{report['engine']}; "
          f"{len(ran)} stage(s) run, {len(report['stages']) - len(ran)} unchanged)"
          + (f"; HERest average log prob per frame {report['log_prob_per_frame']:.4f}"
             if "log_prob_per_frame" in report else ""))
    rounds = report["rounds"]
    if len(rounds) > 1:
        _echo(f"gaitkit train: mixture rounds of {', '.join(str(r['mixtures']) for r in rounds)} "
              f"components per state (the final {rounds[-1]['mixtures']} in hmmdefs); HERest "
              f"log prob per frame " + ", ".join(
                  "-" if r["log_prob_per_frame"] is None else f"{r['log_prob_per_frame']:.4f}"
                  for r in rounds))


# ---------------------------------------------------------------------- decode
@click.command("decode")
@click.argument("model_dir", type=click.Path(exists=True, file_okay=False))
@click.argument("corpus_dir", type=click.Path(exists=True, file_okay=False))
@_config_option
@click.option("--strategy", type=click.Choice(["offline", "viterbi", "filter", "fixed-lag"]),
              default=None, show_default=_recipe_default("decode", "strategy"),
              help="Offline HVite-style Viterbi, or an online strategy.")
@click.option("--lag", type=click.IntRange(0, 1000), default=None,
              show_default=_recipe_default("decode", "lag"),
              help="Frames of delay for fixed-lag.")
@click.option("--mask", type=click.Choice(["input", "all"]), default="input", show_default=True,
              help="Observed dimensions: the input statics, or every dimension.")
@click.option("--split", type=click.Choice(["test", "train", "all"]), default="test",
              show_default=True, help="The corpus' takes to decode.")
@click.option("--network", type=click.Choice(["alternating", "free-loop", "grammar"]),
              default=None, show_default=_recipe_default("decode", "network"),
              help="Recognition network.")
@click.option("--backend", type=click.Choice(["gaitkit", "htk"]), default="gaitkit",
              show_default=True, help="htk: HTK's HParse and HVite (offline, all dims).")
@click.option("-i", "--mlf", "out_mlf", type=click.Path(dir_okay=False),
              help="Write the decoded steps to this MLF.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Write the figures as JSON.")
def decode(model_dir, corpus_dir, config_path, strategy, lag, mask, split, network, backend,
           out_mlf, json_path):
    """Decode a corpus' takes and score them against their step labels.

    Prints the state agreement (the frames whose decoded model and state are
    those of the offline alignment on all dimensions) and HResults' %Corr
    and Acc of the steps.

    Example: gaitkit decode out/models out/corpus --strategy fixed-lag --lag 4
    """
    _check_order("decode", model_dir, corpus_dir)
    config = _config(config_path)
    d = config["decode"]
    strategy = strategy or d["strategy"]
    lag = d["lag"] if lag is None else lag
    if lag and strategy != "fixed-lag":
        raise click.UsageError("--lag needs --strategy fixed-lag")
    if strategy == "fixed-lag" and not lag:
        # a lag of 0 would decide every frame as viterbi does, silently
        raise click.UsageError("--strategy fixed-lag needs --lag N (N >= 1 frames of delay)")
    result = decode_corpus(model_dir, corpus_dir, split=split, strategy=strategy, lag=lag,
                           mask=mask, network=network or d["network"], out_mlf=out_mlf,
                           backend=backend)
    _echo(f"{strategy}{' L=' + str(lag) if strategy == 'fixed-lag' else ''} ({mask} dims, "
          f"{len(result['takes'])} takes): state agreement with the offline alignment "
          f"{100 * result['frame_agreement']:.1f}%, steps %Corr={result['percent_correct']:.2f} "
          f"Acc={result['percent_accuracy']:.2f}"
          + (f", per frame median {result['median_us']:.1f} us, p99 {result['p99_us']:.1f} us"
             if result["median_us"] is not None else ""))
    if json_path:
        with atomic_write(json_path, "w") as f:
            json.dump(result, f, indent=1)


# ------------------------------------------------------------------ synthesise
@click.command("synthesise")
@click.argument("model_dir", type=click.Path(exists=True, file_okay=False))
@click.option("-o", "--output", "out_base", required=True, type=click.Path(dir_okay=False),
              help="Output path without extension (.htk and .bvh are written).")
@click.option("--labels", "label_file", type=click.Path(exists=True, dir_okay=False),
              help="An HTK label file (steps, or states as HVite -f writes them).")
@click.option("--steps", default=None, help="Step names instead of a label file, e.g. LRLRLR.")
@click.option("--mode", type=click.Choice(["batch", "reactive"]), default="batch",
              show_default=True,
              help="One MLPG over the whole label sequence (as HMGenS), or MAGE's "
                   "reactive P/C/F state queue.")
@click.option("--past", type=click.IntRange(0, 10000), default=20, show_default=True,
              help="P: past state models in the reactive queue.")
@click.option("--current", type=click.IntRange(1, 10000), default=1, show_default=True,
              help="C: state models pushed per reactive iteration.")
@click.option("--future", type=click.IntRange(0, 10000), default=0, show_default=True,
              help="F: future state models of the reactive queue.")
@click.option("--backend", type=click.Choice(["gaitkit", "htk"]), default="gaitkit",
              show_default=True, help="htk: HTS's HMGenS (batch mode).")
@click.option("--covariance", "covariance", type=click.Choice(["full", "diag"]), default=None,
              show_default="full in batch mode, diag in reactive mode",
              help="MLPG precisions: the states' full blocks (as HMGenS) or the marginal "
                   "variances (much faster).")
@click.option("--mlpg", "covariance", type=click.Choice(["full", "diag"]), default=None,
              hidden=True, help="Old name of --covariance.",
              callback=lambda ctx, param, value: _renamed(value, "--mlpg", "--covariance"))
def synthesise(model_dir, out_base, label_file, steps, mode, past, current, future, backend,
               covariance):
    """Synthesise a whole-body walk from step labels (MLPG, batch or reactive).

    Example: gaitkit synthesise out/models --steps LRLRLR -o out/walk
    """
    if (label_file is None) == (steps is None):
        raise click.UsageError("give exactly one of --labels FILE or --steps LRLR...")
    if label_file is not None:
        labels = read_lab(label_file).labels
    else:
        labels = list(steps.replace(",", " ").split()) if " " in steps or "," in steps \
            else list(steps)
    result = synthesise_labels(model_dir, labels, out_base, mode=mode, past=past,
                               current=current, future=future, backend=backend,
                               covariance=covariance)
    _echo(f"gaitkit synthesise: {result['frames']} frames -> {result['param']}, {result['bvh']}")


# ----------------------------------------------------------------- reconstruct
def _settings_config(config_path, settings, **sections):
    """The recipe settings with the reconstructor options given on the command line."""
    layered = {k: dict(v) for k, v in sections.items()}
    for name, value in cli_values(settings).items():
        section, key = SETTINGS[name].toml
        layered.setdefault(section, {})[key] = value
    return _config(config_path, **layered)


def _recipe_options(config):
    """The Reconstructor options of a recipe's [synthesis] and [decode]."""

    d = config["decode"]
    if d["lag"] and d["strategy"] != "fixed-lag":
        raise click.UsageError("--lag needs --strategy fixed-lag")
    try:
        return reconstructor_options(config)
    except UsageError as exc:
        raise click.UsageError(str(exc)) from None


@click.command("reconstruct")
@click.argument("model_dir", type=click.Path(exists=True, file_okay=False))
@click.argument("input_bvh", type=click.Path(exists=True, dir_okay=False))
@click.option("-o", "--output", "output_bvh", required=True, type=click.Path(dir_okay=False),
              help="Full-body BVH to write.")
@_config_option
@click_options()
@click.option("--stats", "stats_path", type=click.Path(dir_okay=False),
              help="Write the timing (streamed per-frame latency percentiles, whole-file "
                   "replay throughput) and options as JSON.")
@click.option("--labels", "labels_path", type=click.Path(dir_okay=False),
              help="Write the decoded steps as an HTK label file.")
@click.option("--view", "view_path", type=click.Path(dir_okay=False),
              help="Also write the input beside the reconstruction as an animation "
                   "(.html, .gif or .mp4; see gaitkit view), the decoded steps of --labels "
                   "under it.")
@_mixtures_option
def reconstruct(model_dir, input_bvh, output_bvh, config_path, stats_path, labels_path,
                view_path, mixtures, **settings):
    """Reconstruct a take's lower body from its upper body, streamed frame by frame.

    The settings default to the recipe file's [decode] and [synthesis].

    Example: gaitkit reconstruct models/ walk.bvh -o out/walk_full.bvh --future 2
    """
    if view_path:
        output_format(view_path)            # a bad extension fails before any work
    options = _recipe_options(_settings_config(config_path, settings))
    stats = reconstruct_file(model_dir, input_bvh, output_bvh, stats_path=stats_path,
                             labels_path=labels_path, mixtures=mixtures, **options)
    t = stats["timing"]
    _echo(f"gaitkit reconstruct: {t['frames']} frames -> {output_bvh}; streamed per frame "
          f"median {t['median_us']:.1f} us, p99 {t['p99_us']:.1f} us; whole-file replay "
          f"{t['replay_fps']:.0f} frames/s ({t['realtime_factor']:.0f}x realtime); "
          f"delay {stats['delay_frames']} frame(s)")
    if "decode" in stats:
        _echo(f"gaitkit reconstruct: {stats['decode']['summary']}")
    if view_path:
        view_reconstruction(view_path, input_bvh, output_bvh, labels_path)
        _echo(f"gaitkit reconstruct: view -> {view_path}")


# -------------------------------------------------------------------- evaluate
@click.command("evaluate")
@click.argument("model_dir", type=click.Path(exists=True, file_okay=False))
@click.argument("corpus_dir", type=click.Path(exists=True, file_okay=False))
@_config_option
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Write the table as JSON.")
@click.option("--text", "text_path", type=click.Path(dir_okay=False),
              help="Write the table as text.")
@click.option("--quick", is_flag=True,
              help="Leave out the slow rows (full-covariance MLPG, P/F sweeps).")
@click.option("--view", "n_views", type=click.IntRange(0, 1000), default=0, show_default=True,
              help="Write animated views (true, reconstructed, no mapping) of the first N "
                   "test takes.")
@click.option("--view-dir", type=click.Path(file_okay=False), default="views",
              show_default=True, help="Folder of the --view pages (view_<take>.html).")
@click.option("--loso", is_flag=True,
              help="Leave one style out: for each style of the corpus, train models (with the "
                   "recipe's settings) on the other styles' takes and evaluate them on its "
                   "takes; the table is the mean over the folds.")
@click.option("--loso-dir", type=click.Path(file_okay=False), default=None,
              show_default="MODEL_DIR/loso",
              help="With --loso: the folder of the folds (<style>/corpus, models, results).")
@click.option("--styles", default=None,
              help="With --loso: only these held-out styles (comma-separated).")
@click.option("--workers", type=click.IntRange(1, 4096), default=None,
              help="Run the rows (or with --loso the folds) as tasks on a local Dask cluster "
                   "of this many worker processes (needs gaitkit[cluster]); the figures are "
                   "the same, only the timing columns are measured on the workers.")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
              show_default="$GAITKIT_SCHEDULER when set",
              help="Run them on an existing Dask cluster instead (the workers read the "
                   "corpus and model folders, and write the folds, at the paths given).")
@_mixtures_option
def evaluate(model_dir, corpus_dir, config_path, json_path, text_path, quick, n_views,
             view_dir, loso, loso_dir, styles, workers, scheduler, mixtures):
    """The reconstruction metrics table over a corpus' test takes.

    The model folder comes first, then the corpus, as for decode.

    \b
    Examples:
    gaitkit evaluate out/models out/corpus --text out/results.txt
    gaitkit evaluate out/models out/corpus --loso --workers 2
    """
    _check_order("evaluate", model_dir, corpus_dir)
    if (loso_dir or styles) and not loso:
        raise click.UsageError("--loso-dir and --styles go with --loso")
    config = _config(config_path)
    e = config["evaluate"]
    base = _recipe_options(config)          # the recipe's settings, as gaitkit demo uses them
    conditions = QUICK_CONDITIONS if quick else DEFAULT_CONDITIONS
    rows = [name for name, _ in conditions] + (_baseline_rows(e["context"]) if e["baselines"]
                                               else [])
    with open_engine(workers, scheduler) as engine:
        # in process, no engine: the rows one after another, each named as it starts
        engine = None if isinstance(engine, InProcessEngine) else engine
        if loso:
            _evaluate_loso(corpus_dir, loso_dir or os.path.join(model_dir, "loso"), config,
                           conditions, base, styles, engine, json_path, text_path, mixtures)
            return
        bar = Progress("evaluating", sum(_row_cost(r) for r in rows))
        try:
            result = run(corpus_dir, model_dir, conditions=conditions, baselines=e["baselines"],
                         context=e["context"], gmr_components=e["gmr_components"],
                         base_options=base, engine=engine, mixtures=mixtures,
                         progress=(lambda name: bar.start(name, _row_cost(name)))
                         if engine is None else None,
                         finished=(lambda name: bar.done(name, _row_cost(name)))
                         if engine is not None else None)
        finally:
            bar.close()
    write_results(result, json_path, text_path)
    _echo(format_table(result).rstrip())
    if n_views:
        views = write_test_views(view_dir, corpus_dir, model_dir, n_views,
                                 options=dict(base, mixtures=mixtures))
        _echo(f"views: {len(views)} page(s) in {view_dir}")


def _evaluate_loso(corpus_dir, work_dir, config, conditions, base, styles, engine, json_path,
                   text_path, mixtures):
    """``evaluate --loso``: one fold per style, one bar over the folds."""
    e = config["evaluate"]
    chosen = [s.strip() for s in styles.split(",") if s.strip()] if styles else None
    n_folds = len(chosen) if chosen else len(corpus_styles(Manifest.of_corpus(corpus_dir)))
    bar = Progress("leave one style out", n_folds)
    try:
        summary = leave_one_style_out(
            corpus_dir, work_dir, config, conditions=conditions, styles=chosen,
            baselines=e["baselines"], context=e["context"], gmr_components=e["gmr_components"],
            base_options=base, mixtures=mixtures, engine=engine,
            finished=lambda style: bar.done(f"fold {style}"))
    finally:
        bar.close()
    text = format_loso(summary)
    if json_path:
        with atomic_write(json_path, "w") as f:
            json.dump(summary, f, indent=1)
            f.write("\n")
    if text_path:
        with atomic_write(text_path, "w") as f:
            f.write(text)
    _echo(text.rstrip())
    _echo(f"folds in {work_dir}/<style>; {len(summary['warnings'])} distinct gaitkit "
          f"warning(s) while training them")


# ------------------------------------------------------------------------ demo
@click.command("demo")
@click.argument("out_dir", type=click.Path(file_okay=False))
@_config_option
@click.option("--styles", default=None, help="Comma-separated walker styles.",
              show_default="all, or the recipe file's synthetic.styles")
@click.option("--takes", type=click.IntRange(2, 20), default=None,
              show_default=_recipe_default("synthetic", "takes"),
              help="Takes per style; the last of each style is the test take.")
@click.option("--seed", type=int, default=None, show_default=_recipe_default("synthetic", "seed"),
              help="Random seed of the synthetic walkers.")
@click.option("--seconds", type=click.FloatRange(2.0, 120.0), default=None,
              show_default=_recipe_default("synthetic", "seconds"),
              help="Length of each synthetic take.")
@click.option("--no-plots", is_flag=True, help="Skip the plots (no matplotlib needed).")
@click.option("--view", "n_views", type=click.IntRange(0, 100), default=1, show_default=True,
              help="Animated views (HTML) of the first N test takes in OUT_DIR/views (0: none).")
@click_options()
def demo(out_dir, config_path, styles, takes, seed, seconds, no_plots, n_views, **settings):
    """Synthetic corpus -> prepare -> train -> reconstruct -> evaluate -> plots.

    The reconstructor settings default to the recipe file's [decode] and
    [synthesis].

    Example: gaitkit demo out/demo --takes 3 --future 2
    """
    config = _settings_config(config_path, settings, synthetic={
        "styles": [s.strip() for s in styles.split(",") if s.strip()] if styles else None,
        "takes": takes, "seed": seed, "seconds": seconds})
    _recipe_options(config)
    summary = run_demo(out_dir, config, plots=not no_plots, views=n_views,
                       progress=_StageTimes("gaitkit demo"))
    _echo(summary["text"].rstrip())
