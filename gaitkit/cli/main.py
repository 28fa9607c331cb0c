"""The ``gaitkit`` root command.

Every subcommand lives in its own module of :mod:`gaitkit.cli` and is
imported only when it is run, so ``gaitkit --help`` stays fast and a
command's heavy imports never slow another one down.

Exit codes: 0 success, 1 a gaitkit error (bad input file, failed step),
2 a usage error (bad flag or argument), 130 interrupted.
"""
from __future__ import annotations

import importlib
import logging
import sys

import click

from gaitkit.errors import GaitkitError

__all__ = ["cli", "COMMANDS"]

#: command name -> (module, attribute, one-line help)
COMMANDS = {
    # HTK tool mirrors
    "hlist": ("gaitkit.cli.hlist", "hlist", "HList: print HTK parameter files."),
    "hcopy": ("gaitkit.cli.hcopy", "hcopy", "HCopy: convert HTK parameter files."),
    "hhed": ("gaitkit.cli.hhed", "hhed", "HHEd: load, merge and save MMF model sets."),
    "hcompv": ("gaitkit.cli.hcompv", "hcompv", "HCompV: global mean/covariance, flat start, vFloors."),
    "hinit": ("gaitkit.cli.hinit", "hinit", "HInit: Viterbi initialisation of one model."),
    "hrest": ("gaitkit.cli.hrest", "hrest", "HRest: Baum-Welch re-estimation of one model."),
    "herest": ("gaitkit.cli.herest", "herest", "HERest: embedded re-estimation of a model set."),
    "hvite": ("gaitkit.cli.hvite", "hvite", "HVite: Viterbi recognition and forced alignment."),
    "hresults": ("gaitkit.cli.hresults", "hresults", "HResults: score recognised labels."),
    "hmgens": ("gaitkit.cli.hmgens", "hmgens", "HMGenS: MLPG parameter generation."),
    # The recipe
    "prepare": ("gaitkit.cli.prepare", "prepare", "BVH (or the synthetic walker) to an HTK corpus."),
    "train": ("gaitkit.cli.recipe", "train", "Train step models on a prepared corpus."),
    "decode": ("gaitkit.cli.recipe", "decode", "Decode a corpus offline or online."),
    "synthesise": ("gaitkit.cli.recipe", "synthesise", "Synthesise the output dimensions from labels."),
    "reconstruct": ("gaitkit.cli.recipe", "reconstruct", "Reconstruct a take's lower body, frame by frame."),
    "evaluate": ("gaitkit.cli.recipe", "evaluate", "The reconstruction metrics table."),
    "demo": ("gaitkit.cli.recipe", "demo", "Synthetic corpus -> train -> reconstruct -> evaluate -> plots."),
    "serve": ("gaitkit.cli.serve", "serve", "Realtime reconstruction over OSC/UDP."),
    "replay": ("gaitkit.cli.serve", "replay", "Stream a take to a server and measure latency."),
    "view": ("gaitkit.cli.view", "view", "Takes as animated stick figures (HTML, GIF, MP4)."),
}


class LazyGroup(click.Group):
    """A group whose commands are imported when used."""

    def list_commands(self, ctx):
        return sorted(COMMANDS)

    def get_command(self, ctx, name):
        entry = COMMANDS.get(name)
        if entry is None:
            return None
        module_name, attr, help_text = entry
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise

            @click.command(name, help=help_text + " (not available in this build)",
                           context_settings={"ignore_unknown_options": True})
            @click.argument("args", nargs=-1, type=click.UNPROCESSED)
            def missing(args):
                raise click.ClickException(f"'gaitkit {name}' is not available in this build")
            return missing
        return getattr(module, attr)


class _Cli(LazyGroup):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except GaitkitError as exc:
            if ctx.obj and ctx.obj.get("debug"):
                raise
            click.echo(f"gaitkit: error: {exc}", err=True)
            ctx.exit(1)
        except OSError as exc:
            # a file that cannot be opened or written: name it, no traceback
            if ctx.obj and ctx.obj.get("debug"):
                raise
            where = f"{exc.filename}: " if exc.filename else ""
            click.echo(f"gaitkit: error: {where}{exc.strerror or exc}", err=True)
            ctx.exit(1)
        except KeyboardInterrupt:
            click.echo("gaitkit: interrupted", err=True)
            ctx.exit(130)


@click.group(cls=_Cli, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("-v", "--verbose", count=True, help="More output (repeatable).")
@click.option("-q", "--quiet", is_flag=True, help="Errors only.")
@click.option("--debug", is_flag=True, help="Show tracebacks.")
@click.version_option(package_name="gaitkit")
@click.pass_context
def cli(ctx, verbose, quiet, debug):
    """gaitkit: HTK/HTS for motion capture and realtime gesture mapping."""
    ctx.ensure_object(dict)
    ctx.obj.update(verbose=verbose, quiet=quiet, debug=debug)
    level = logging.ERROR if quiet else (logging.DEBUG if verbose > 1 else
                                         logging.INFO if verbose else logging.WARNING)
    logging.basicConfig(level=level, format="gaitkit: %(message)s", stream=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    cli()
