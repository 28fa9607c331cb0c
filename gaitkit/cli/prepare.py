"""``gaitkit prepare``: BVH takes (or the synthetic walker) to an HTK corpus.

Thin wrapper over :func:`gaitkit.recipe.prepare.prepare_corpus` and
:func:`gaitkit.recipe.prepare.prepare_synthetic`.
"""
from __future__ import annotations

import json
import sys

import click
from click.core import ParameterSource

from gaitkit.errors import HTKFormatError, UsageError
from gaitkit.mocap import features as F
from gaitkit.mocap import joints as J
from gaitkit.mocap import synthetic
from gaitkit.recipe.cluster import InProcessEngine, open_engine
from gaitkit.recipe.config import corpus_windows_setting, load_config
from gaitkit.recipe.prepare import (
    PrepareConfig,
    collect_inputs,
    prepare_corpus,
    prepare_synthetic,
)
from gaitkit.recipe.prepare_stamp import (
    check_corpus,
    forget_record,
    prepare_record,
    write_record,
)

__all__ = ["prepare"]


def _names(text):
    if text is None:
        return None
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    return names or None


def _read_reference(path):
    with open(path, encoding="utf-8") as fh:
        try:
            data = json.load(fh)
        except json.JSONDecodeError as exc:
            raise click.BadParameter(f"{path}: not JSON ({exc})", param_hint="--reference")
    vectors = data.get("vectors", data) if isinstance(data, dict) else None
    if not isinstance(vectors, dict) or not all(
            isinstance(v, list) and len(v) == 3 for v in vectors.values()):
        raise click.BadParameter(f"{path}: expected {{joint: [rx, ry, rz]}} or "
                                 f"{{\"vectors\": {{...}}}}", param_hint="--reference")
    return {k: [float(x) for x in v] for k, v in vectors.items()}


class _Progress:
    """Progress bar on stderr for runs of more than a few takes, notes for the rest."""

    def __init__(self, total, quiet):
        self.quiet = quiet
        self.bar = None
        if not quiet and total > 3:
            self.bar = click.progressbar(length=total, label="preparing", file=sys.stderr,
                                         show_pos=True)
            self.bar.__enter__()

    def __call__(self, done, total, name, status, message):
        if self.bar is not None:
            self.bar.update(1)
        # each take left out or skipped is reported here, once, as it happens
        if status != "ok" and not self.quiet:
            # off the progress bar's line when there is one
            lead = "\n" if self.bar is not None else ""
            click.echo(f"{lead}gaitkit prepare: {name}: {status}: {message}", err=True)

    def close(self):
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None


@click.command("prepare", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("inputs", nargs=-1, type=click.Path(exists=True))
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Corpus folder to create.")
@click.option("--synthetic", is_flag=True, help="Use the built-in stylistic walker.")
@click.option("--styles", help="Walker styles, comma-separated.",
              show_default="all: " + ", ".join(synthetic.STYLE_NAMES))
@click.option("--takes", type=click.IntRange(1, 1000), default=3, show_default=True,
              help="Walker takes per style.")
@click.option("--seed", type=int, default=0, show_default=True, help="Walker random seed.")
@click.option("--seconds", type=click.FloatRange(1.0, 600.0), default=8.0, show_default=True,
              help="Walker take length.")
@click.option("--fps", type=click.FloatRange(1.0, 1000.0), default=None,
              show_default="the takes' own rate; 30 for the walker",
              help="Corpus frame rate; takes at other rates are resampled.")
@click.option("--joints", help="Feature joints, comma-separated.",
              show_default="every joint whose rotation varies")
@click.option("--input-joints", help="Input (mask) joints, comma-separated; the other "
                                     "feature joints are output.")
@click.option("--output-joints", help="Output (mask) joints, comma-separated.")
@click.option("--preset", type=click.Choice(("auto", "patterns") + tuple(J.PRESETS)),
              default="auto", show_default=True, help="Joint naming preset.")
@click.option("--role", "roles", multiple=True, metavar="JOINT=ROLE",
              help="Explicit joint role for names no preset knows (repeatable), e.g. "
                   "--role Bein_L=upper_leg_l; roles: " + ", ".join(J.ROLES) + ".")
@click.option("--root", type=click.Choice(F.ROOT_MODES), default="none", show_default=True,
              help="Root translation features.")
@click.option("--deltas/--no-deltas", default=True, show_default=True,
              help="Append deltas (USER_D).")
@click.option("--accels/--no-accels", default=True, show_default=True,
              help="Append accelerations (USER_D_A; needs deltas).")
@click.option("--delta-window", type=click.IntRange(1, 10), default=2, show_default=True,
              help="HTK DELTAWINDOW (regression half-width, frames).")
@click.option("--acc-window", type=click.IntRange(1, 10), default=2, show_default=True,
              help="HTK ACCWINDOW.")
@click.option("--windows", help="HTS window files, comma-separated (e.g. win0,win1,win2): "
                                "USER files [c*w0, c*w1, ...] instead of HTK deltas.")
@click.option("--test-pattern", help="Comma-separated globs on take names for the test set.",
              show_default="none; for the walker its last take of each style")
@click.option("--keep-going", is_flag=True, help="Report and skip unreadable files.")
@click.option("--save-bvh", is_flag=True, help="Also write the takes as used to bvh/.")
@click.option("--reference", type=click.Path(exists=True, dir_okay=False),
              help="JSON of exp-map branch reference vectors per joint.")
@click.option("--force", is_flag=True,
              help="Prepare even when the inputs and settings are unchanged, and overwrite "
                   "a corpus made with other settings.")
@click.option("--config", "config_path", type=click.Path(exists=True, dir_okay=False),
              help="Recipe file (TOML): its [corpus] and [synthetic] settings stand for "
                   "the options above that are not given.")
@click.option("--workers", type=click.IntRange(1, 4096), default=None,
              help="Read the takes and compute their features on a local Dask cluster of "
                   "this many worker processes (needs gaitkit[cluster]); the corpus is the "
                   "same byte for byte.")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
              show_default="$GAITKIT_SCHEDULER when set",
              help="Do it on an existing Dask cluster instead.")
@click.option("--ship-data", is_flag=True,
              help="Send each BVH file's bytes with its task instead of letting the workers "
                   "read the path.")
@click.pass_context
def prepare(ctx, inputs, out_dir, synthetic, styles, takes, seed, seconds, fps, joints,
            input_joints, output_joints, preset, roles, root, deltas, accels, delta_window,
            acc_window, windows, test_pattern, keep_going, save_bvh, reference, force,
            config_path, workers, scheduler, ship_data):
    """Turn BVH files (or the synthetic walker) into an HTK corpus.

    INPUTS are BVH files or folders of them.  An OUTPUT made from the same
    inputs (by content) and settings is left as it is; one made with other
    settings is refused unless --force is given.

    \b
    Examples:
    gaitkit prepare takes/ -o out/corpus --test-pattern '*_002'
    gaitkit prepare --synthetic --styles normal,proud --takes 3 -o out/corpus
    gaitkit prepare takes/ -o out/corpus --workers 2
    """
    quiet = bool(ctx.obj and ctx.obj.get("quiet"))
    heading = "keep"                    # [corpus] heading: a recipe setting, no option
    if config_path is not None:
        recipe = _recipe_defaults(ctx, config_path)
        heading = recipe.get("heading", heading)
        fps = recipe.get("fps", fps)
        joints, input_joints = recipe.get("joints", joints), recipe.get("input_joints", input_joints)
        output_joints, preset = recipe.get("output_joints", output_joints), recipe.get("preset", preset)
        root, deltas, accels = recipe.get("root", root), recipe.get("deltas", deltas), \
            recipe.get("accels", accels)
        delta_window = recipe.get("delta_window", delta_window)
        acc_window = recipe.get("acc_window", acc_window)
        test_pattern = recipe.get("test_pattern", test_pattern)
        windows = recipe.get("windows", windows)
        roles = recipe.get("roles", roles) or ()
        styles, takes = recipe.get("styles", styles), recipe.get("takes", takes)
        seed, seconds = recipe.get("seed", seed), recipe.get("seconds", seconds)
    if synthetic and inputs:
        raise click.UsageError("give BVH files or --synthetic, not both")
    if not synthetic and not inputs:
        raise click.UsageError("give BVH files or folders, or --synthetic")
    if accels and not deltas:
        accels = False
    style_list = _names(styles)
    if style_list:
        bad = [s for s in style_list if s not in synthetic_styles()]
        if bad:
            raise click.BadParameter(f"unknown style(s) {', '.join(bad)} (styles: "
                                     f"{', '.join(synthetic_styles())})", param_hint="--styles")
    role_map = {}
    for item in roles:
        joint, sep, role = item.partition("=")
        if not sep or not joint.strip() or not role.strip():
            raise click.BadParameter(f"expected JOINT=ROLE, got {item!r}", param_hint="--role")
        role_map[joint.strip()] = role.strip()
    if synthetic and test_pattern is None and takes > 1:
        test_pattern = f"*_{takes:03d}"
    try:
        config = PrepareConfig(
            fps=fps, joints=_names(joints), input_joints=_names(input_joints),
            output_joints=_names(output_joints), joint_preset=preset,
            roles=role_map or None, root=root, heading=heading,
            deltas=deltas, accels=accels, delta_window=delta_window, acc_window=acc_window,
            test_pattern=test_pattern, keep_going=keep_going, save_bvh=save_bvh,
            windows=windows if isinstance(windows, tuple) else _names(windows),
            reference=_read_reference(reference) if reference else None)
        if config.windows:
            config.window_coefficients()
    except (UsageError, HTKFormatError, OSError) as exc:
        raise click.UsageError(str(exc))

    sources = [] if synthetic else collect_inputs(inputs)
    walker = dict(styles=list(style_list or synthetic_styles()), takes=takes, seed=seed,
                  seconds=seconds, fps=fps or 30.0) if synthetic else None
    record = prepare_record(config, sources, synthetic=walker)
    status = check_corpus(out_dir, record, force=force)
    if status == "unchanged" and not force:
        if not quiet:
            click.echo(f"gaitkit prepare: {out_dir} is up to date (the same inputs and "
                       f"settings made it); nothing prepared (--force prepares it again)")
        return
    forget_record(out_dir)
    total = len(walker["styles"]) * takes if synthetic else len(sources)
    bar = _Progress(total, quiet)
    try:
        with open_engine(workers, scheduler) as engine:
            # in process: no engine, the takes one after another as before
            engine = None if isinstance(engine, InProcessEngine) else engine
            if synthetic:
                manifest = prepare_synthetic(out_dir, style_list, takes, seed=seed,
                                             seconds=seconds, fps=fps or 30.0, config=config,
                                             progress=bar, engine=engine)
            else:
                manifest = prepare_corpus(list(inputs), out_dir, config, progress=bar,
                                          engine=engine, ship_data=ship_data)
    finally:
        bar.close()
    write_record(out_dir, record)
    files = manifest.takes
    n_test = len(manifest.takes_of("test"))
    if not quiet:
        click.echo(f"gaitkit prepare: {_count(len(files), 'take')} "
                   f"({sum(f.frames for f in files)} "
                   f"frames, {len(files) - n_test} train, {n_test} test) of "
                   f"{manifest.vec_size} dims {manifest.parm_kind} at "
                   f"{manifest.frame_rate:.6g} fps into {out_dir}")
        click.echo(f"gaitkit prepare: {_STATUS[status]}")
        left = [(len(manifest.excluded), "left out"), (len(manifest.failed), "skipped")]
        if any(n for n, _ in left):
            click.echo("gaitkit prepare: " + ", ".join(f"{_count(n, 'take')} {what}"
                                                       for n, what in left if n)
                       + " (reasons above)")


#: what a run did, by :func:`gaitkit.recipe.prepare_stamp.check_corpus`'s answer
_STATUS = {
    "new": "a new corpus",
    "inputs changed": "the inputs changed since the corpus was made: prepared again",
    "incomplete": "the corpus had lost files: prepared again",
    "forced": "overwrote the corpus made with other settings (--force)",
    "unchanged": "prepared again (--force); the inputs and settings were unchanged",
}


def _count(n, noun):
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _recipe_defaults(ctx, config_path) -> dict:
    """Recipe settings for the options the command line left at their default."""


    try:
        recipe = load_config(config_path)
    except (UsageError, HTKFormatError) as exc:
        raise click.BadParameter(str(exc), param_hint="--config")
    c, s = recipe["corpus"], recipe["synthetic"]
    join = (lambda v: ",".join(v) if v else None)
    values = {"fps": c["fps"], "joints": join(c["joints"]),
              "input_joints": join(c["input_joints"]), "output_joints": join(c["output_joints"]),
              "preset": c["joint_preset"], "root": c["root"], "heading": c["heading"],
              "deltas": c["deltas"],
              "accels": c["accels"], "delta_window": c["delta_window"],
              "acc_window": c["acc_window"], "test_pattern": c["test_pattern"] or None,
              "styles": join(s["styles"]), "takes": s["takes"], "seed": s["seed"],
              "seconds": s["seconds"], "windows": corpus_windows_setting(c),
              "roles": tuple(f"{k}={v}" for k, v in c["roles"].items()) or None}
    return {k: v for k, v in values.items()
            if ctx.get_parameter_source(k) in (ParameterSource.DEFAULT, None)}


def synthetic_styles():
    return synthetic.STYLE_NAMES
