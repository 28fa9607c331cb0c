"""The recipe's commands: ``train``, ``decode``, ``synthesise``,
``reconstruct``, ``evaluate`` and ``demo``.

Each parses its options (over the recipe file given with ``--config``)
and calls one function of :mod:`gaitkit.recipe`.
"""
from __future__ import annotations

import json
import sys

import click

from gaitkit.cli.options import cli_values, click_options
from gaitkit.errors import UsageError
from gaitkit.realtime.options import SETTINGS

__all__ = ["train", "decode", "synthesise", "reconstruct", "evaluate", "demo"]

_config_option = click.option(
    "--config", "config_path", type=click.Path(exists=True, dir_okay=False),
    help="Recipe file (TOML); see recipes/gait-reconstruction/config.toml.")


def _config(config_path, **sections):
    from gaitkit.recipe.config import load_config
    return load_config(config_path, overrides=sections)


def _quiet():
    ctx = click.get_current_context()
    root = ctx.find_root()
    return bool(root.obj and root.obj.get("quiet"))


class _Bar:
    """A click progress bar on stderr, or nothing with -q."""

    def __init__(self, label, total):
        self.bar = None if _quiet() else click.progressbar(length=total, label=label,
                                                           file=sys.stderr)
        if self.bar is not None:
            self.bar.__enter__()

    def step(self, n=1):
        if self.bar is not None:
            self.bar.update(n)

    def close(self):
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None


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
              help="In-house mirrors (default) or HTK's own tools (PATH or $HTK_BIN).")
@click.option("--covariance", type=click.Choice(["full", "diag"]), default=None)
@click.option("--states", type=click.IntRange(1, 50), default=None,
              help="Emitting states per step model (5).")
@click.option("--iterations", type=click.IntRange(0, 100), default=None,
              help="HERest iterations (3).")
@click.option("--force", is_flag=True, help="Rerun every stage.")
@click.option("--workers", type=click.IntRange(1, 4096), default=None,
              help="Run HInit/HRest (one task per model) and HERest's shards on a local "
                   "Dask cluster of this many worker processes (needs gaitkit[cluster]).")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
              help="Run them on an existing Dask cluster instead "
                   "(default: $GAITKIT_SCHEDULER when set).")
@click.option("--ship-data", is_flag=True,
              help="Send the parameter files with HERest's shard tasks instead of letting "
                   "the workers read them from the corpus path.")
@click.option("--shard-frames", type=click.IntRange(1, None), default=50_000, show_default=True,
              help="Frames per HERest shard (the partition depends on the corpus only).")
def train(corpus_dir, model_dir, config_path, backend, covariance, states, iterations, force,
          workers, scheduler, ship_data, shard_frames):
    """Train the step models of a prepared corpus (HCompV -> HInit -> HRest -> HERest).

    The model is the same, byte for byte, in process, with --workers N or on
    a remote --scheduler.

    Example: gaitkit train out/corpus -o out/models --workers 2
    """
    from gaitkit.recipe.cluster import open_engine
    from gaitkit.recipe.train import train_models

    config = _config(config_path, train={"backend": backend, "covariance": covariance,
                                         "states": states, "herest_iterations": iterations})
    n = 3 + 2 * 2 + config["train"]["herest_iterations"]
    bar = _Bar("training", n)
    last = [0]

    def progress(stage, done, total):
        if bar.bar is not None:
            bar.bar.length = total          # the corpus' number of models decides
        bar.step(done - last[0])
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


# ---------------------------------------------------------------------- decode
@click.command("decode")
@click.argument("model_dir", type=click.Path(exists=True, file_okay=False))
@click.argument("corpus_dir", type=click.Path(exists=True, file_okay=False))
@_config_option
@click.option("--strategy", type=click.Choice(["offline", "viterbi", "filter", "fixed-lag"]),
              default=None, help="Offline HVite-style Viterbi, or an online strategy.")
@click.option("--lag", type=click.IntRange(0, 1000), default=None,
              help="Frames of delay for fixed-lag.")
@click.option("--mask", type=click.Choice(["input", "all"]), default="input", show_default=True,
              help="Observed dimensions.")
@click.option("--split", type=click.Choice(["test", "train", "all"]), default="test",
              show_default=True)
@click.option("--network", type=click.Choice(["alternating", "free-loop", "grammar"]),
              default=None, help="Recognition network (the recipe's [decode] network).")
@click.option("--backend", type=click.Choice(["gaitkit", "htk"]), default="gaitkit",
              show_default=True, help="htk: HTK's HParse and HVite (offline, all dims).")
@click.option("-i", "--mlf", "out_mlf", type=click.Path(dir_okay=False),
              help="Write the decoded steps to this MLF.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Write the figures as JSON.")
def decode(model_dir, corpus_dir, config_path, strategy, lag, mask, split, network, backend,
           out_mlf, json_path):
    """Decode a corpus' takes and score them against their step labels."""
    from gaitkit.recipe.decode import decode_corpus

    config = _config(config_path)
    d = config["decode"]
    strategy = strategy or d["strategy"]
    lag = d["lag"] if lag is None else lag
    if lag and strategy != "fixed-lag":
        raise click.UsageError("--lag needs --strategy fixed-lag")
    result = decode_corpus(model_dir, corpus_dir, split=split, strategy=strategy, lag=lag,
                           mask=mask, network=network or d["network"], out_mlf=out_mlf,
                           backend=backend)
    _echo(f"{strategy}{' L=' + str(lag) if strategy == 'fixed-lag' else ''} ({mask} dims, "
          f"{len(result['takes'])} takes): frame agreement "
          f"{100 * result['frame_agreement']:.1f}%, steps %Corr={result['percent_correct']:.2f} "
          f"Acc={result['percent_accuracy']:.2f}"
          + (f", per frame median {result['median_us']:.1f} us, p99 {result['p99_us']:.1f} us"
             if result["median_us"] is not None else ""))
    if json_path:
        from gaitkit.fileio import atomic_write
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
              show_default=True)
@click.option("--past", type=click.IntRange(0, 10000), default=20, show_default=True)
@click.option("--current", type=click.IntRange(1, 10000), default=1, show_default=True)
@click.option("--future", type=click.IntRange(0, 10000), default=0, show_default=True)
@click.option("--backend", type=click.Choice(["gaitkit", "htk"]), default="gaitkit",
              show_default=True, help="htk: HTS's HMGenS (batch mode).")
@click.option("--mlpg", "covariance", type=click.Choice(["full", "diag"]), default=None,
              help="MLPG precisions: the states' full blocks (as HMGenS; the batch default) "
                   "or the marginal variances (the reactive default, much faster).")
def synthesise(model_dir, out_base, label_file, steps, mode, past, current, future, backend,
               covariance):
    """Synthesise a whole-body walk from step labels (MLPG, batch or reactive)."""
    from gaitkit.recipe.synthesise import synthesise_labels

    if (label_file is None) == (steps is None):
        raise click.UsageError("give exactly one of --labels FILE or --steps LRLR...")
    if label_file is not None:
        from gaitkit.htk.label import read_lab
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
    from gaitkit.recipe.config import reconstructor_options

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
def reconstruct(model_dir, input_bvh, output_bvh, config_path, stats_path, labels_path,
                view_path, **settings):
    """Reconstruct a take's lower body from its upper body, streamed frame by frame.

    The settings default to the recipe file's [decode] and [synthesis].

    Example: gaitkit reconstruct models/ walk.bvh -o out/walk_full.bvh --future 2
    """
    from gaitkit.recipe.reconstruct import reconstruct_file

    if view_path:
        from gaitkit.recipe.view import output_format
        output_format(view_path)            # a bad extension fails before any work
    options = _recipe_options(_settings_config(config_path, settings))
    stats = reconstruct_file(model_dir, input_bvh, output_bvh, stats_path=stats_path,
                             labels_path=labels_path, **options)
    t = stats["timing"]
    _echo(f"gaitkit reconstruct: {t['frames']} frames -> {output_bvh}; streamed per frame "
          f"median {t['median_us']:.1f} us, p99 {t['p99_us']:.1f} us; whole-file replay "
          f"{t['replay_fps']:.0f} frames/s ({t['realtime_factor']:.0f}x realtime); "
          f"delay {stats['delay_frames']} frame(s)")
    if view_path:
        from gaitkit.recipe.view import view_reconstruction
        view_reconstruction(view_path, input_bvh, output_bvh, labels_path)
        _echo(f"gaitkit reconstruct: view -> {view_path}")


# -------------------------------------------------------------------- evaluate
@click.command("evaluate")
@click.argument("corpus_dir", type=click.Path(exists=True, file_okay=False))
@click.argument("model_dir", type=click.Path(exists=True, file_okay=False))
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
def evaluate(corpus_dir, model_dir, config_path, json_path, text_path, quick, n_views,
             view_dir):
    """The reconstruction metrics table over a corpus' test takes."""
    from gaitkit.recipe.evaluate import DEFAULT_CONDITIONS, QUICK_CONDITIONS, format_table, \
        write_results
    from gaitkit.recipe.evaluate import evaluate as run

    config = _config(config_path)
    e = config["evaluate"]
    base = _recipe_options(config)          # the recipe's settings, as gaitkit demo uses them
    conditions = QUICK_CONDITIONS if quick else DEFAULT_CONDITIONS
    bar = _Bar("evaluating", len(conditions) + (4 if e["baselines"] else 0))
    try:
        result = run(corpus_dir, model_dir, conditions=conditions, baselines=e["baselines"],
                     context=e["context"], gmr_components=e["gmr_components"],
                     base_options=base, progress=lambda name: bar.step())
    finally:
        bar.close()
    write_results(result, json_path, text_path)
    _echo(format_table(result).rstrip())
    if n_views:
        from gaitkit.recipe.view import write_test_views
        views = write_test_views(view_dir, corpus_dir, model_dir, n_views, options=base)
        _echo(f"views: {len(views)} page(s) in {view_dir}")


# ------------------------------------------------------------------------ demo
@click.command("demo")
@click.argument("out_dir", type=click.Path(file_okay=False))
@_config_option
@click.option("--styles", default=None, help="Comma-separated walker styles (default all).")
@click.option("--takes", type=click.IntRange(2, 20), default=None,
              help="Takes per style (3); the last of each style is the test take.")
@click.option("--seed", type=int, default=None, help="Random seed of the synthetic walkers (0).")
@click.option("--seconds", type=click.FloatRange(2.0, 120.0), default=None,
              help="Length of each synthetic take (8).")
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
    from gaitkit.recipe.demo import run_demo

    config = _settings_config(config_path, settings, synthetic={
        "styles": [s.strip() for s in styles.split(",") if s.strip()] if styles else None,
        "takes": takes, "seed": seed, "seconds": seconds})
    _recipe_options(config)
    bar = _Bar("demo", 6)
    try:
        summary = run_demo(out_dir, config, plots=not no_plots, views=n_views,
                           progress=lambda stage: bar.step())
    finally:
        bar.close()
    _echo(summary["text"].rstrip())
