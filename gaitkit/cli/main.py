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
import os
import sys
import time
import warnings
from dataclasses import dataclass, field

import click
from click.core import ParameterSource
# threadpoolctl limits only BLAS libraries already loaded, and numpy loads
# OpenBLAS: imported here, so --threads holds whatever a command imports
import numpy  # noqa: F401

from gaitkit import blas
from gaitkit.cli.errors import PrefixedErrors
from gaitkit.errors import GaitkitError, GaitkitWarning

__all__ = ["cli", "COMMANDS", "HTK_TOOLS", "GLOBAL_OPTIONS", "GlobalOption"]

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


#: The HTK tool mirrors: their single-letter switches are HTK's (``-v`` is
#: HRest's variance floor), so they take the global options' long forms only.
HTK_TOOLS = frozenset(("hlist", "hcopy", "hhed", "hcompv", "hinit", "hrest", "herest",
                       "hvite", "hresults", "hmgens"))


def _set_log_level(settings):
    quiet, verbose = settings.get("quiet", False), settings.get("verbose", 0)
    level = logging.ERROR if quiet else (logging.DEBUG if verbose > 1 else
                                         logging.INFO if verbose else logging.WARNING)
    logging.basicConfig(format="gaitkit: %(message)s", stream=sys.stderr)
    logging.getLogger("gaitkit").setLevel(level)


def _set_threads(settings):
    """Apply ``--threads`` (or ``GAITKIT_THREADS``, or 1) to the whole process."""
    threads = settings.get("threads")
    try:
        count = blas.use_threads(threads)
    except GaitkitError as exc:
        raise click.UsageError(str(exc)) from None
    if threads is not None:
        # the count also reaches gaitkit processes started from this one,
        # and the recipe reads it back to record it in the model folder
        os.environ[blas.ENV_VAR] = str(count)


@dataclass(frozen=True)
class GlobalOption:
    """An option of the root command that every command also takes, before
    or after its name (``gaitkit -v train ...`` = ``gaitkit train -v ...``).

    Parameters
    ----------
    decls : tuple of str
        As for :class:`click.Option` (``("-v", "--verbose")``).
    settings : dict
        The other :class:`click.Option` arguments (``count``, ``is_flag``,
        ``type``, ``help``).
    apply : callable, optional
        ``apply(settings)`` once the value is known, with the root
        context's settings dict (e.g. to set the log level).
    """
    decls: tuple
    settings: dict = field(default_factory=dict)
    apply: object = None

    def option(self, long_only=False):
        """The click option for one command (None when it has no long name
        and `long_only`)."""
        decls = [d for d in self.decls if d.startswith("--")] if long_only else list(self.decls)
        if not decls:
            return None
        return click.Option(decls, expose_value=False, callback=self._store,
                            **self.settings)

    def _store(self, ctx, param, value):
        settings = ctx.find_root().ensure_object(dict)
        source = ctx.get_parameter_source(param.name)
        if source is None:      # click sets it after the callback in some versions
            given = value not in (None, False, 0) and value != param.default
        else:
            given = source not in (ParameterSource.DEFAULT, ParameterSource.DEFAULT_MAP)
        if param.name in settings and not given:
            return value                      # the root's value stands
        if param.name in settings and param.count:
            settings[param.name] += value     # gaitkit -v train -v = -vv
        elif param.name in settings and param.is_flag:
            settings[param.name] = settings[param.name] or value
        else:
            settings[param.name] = value
        if self.apply is not None:
            self.apply(settings)
        return value


#: The options of every command (see :class:`GlobalOption`); one line adds one.
GLOBAL_OPTIONS = (
    GlobalOption(("-v", "--verbose"), {"count": True, "help": "More output (repeatable): "
                                       "the time a command took, the warnings behind each "
                                       "summary; -vv debug messages."},
                 apply=_set_log_level),
    GlobalOption(("-q", "--quiet"), {"is_flag": True, "help": "Errors only (no warnings, "
                                     "no progress)."}, apply=_set_log_level),
    GlobalOption(("--debug",), {"is_flag": True, "help": "Show tracebacks and Python's own "
                                "warning format."}),
    GlobalOption(("--threads",), {"metavar": "N", "default": None,
                                  "show_default": f"${blas.ENV_VAR} or {blas.DEFAULT_THREADS}",
                                  "help": "BLAS threads; gaitkit's small-matrix work is "
                                          "fastest single-threaded."},
                 apply=_set_threads),
)


def _with_global_options(command, long_only=False):
    """`command` with the options of :data:`GLOBAL_OPTIONS` (added once)."""
    if getattr(command, "_gaitkit_global_options", False):
        return command
    for g in GLOBAL_OPTIONS:
        opt = g.option(long_only)
        if opt is not None:
            command.params.append(opt)
    command._gaitkit_global_options = True
    return command


def _settings(ctx) -> dict:
    return ctx.find_root().obj or {}


class _WarningPrinter:
    """``warnings.showwarning`` for the command line: ``gaitkit: warning: ...``.

    One line per warning, without Python's source line; ``-v`` adds the
    warnings a summary stands for, ``-q`` drops them all and ``--debug``
    keeps Python's format.
    """

    def __init__(self, ctx):
        self.ctx = ctx

    def __call__(self, message, category, filename, lineno, file=None, line=None):
        settings = _settings(self.ctx)
        if settings.get("debug"):
            click.echo(warnings.formatwarning(message, category, filename, lineno, line),
                       err=True, nl=False)
            return
        if settings.get("quiet"):
            return
        if issubclass(category, GaitkitWarning):
            lines = [f"gaitkit: warning: {message}"]
        else:
            lines = [f"gaitkit: warning: {message} ({category.__name__}, "
                     f"{os.path.basename(filename)}:{lineno})"]
        if settings.get("verbose") and len(getattr(message, "details", ())) > 1:
            lines += [f"gaitkit:   {d}" for d in message.details]
        click.echo("\n".join(lines), err=True)


class LazyGroup(click.Group):
    """A group whose commands are imported when used; each command gets the
    options of :data:`GLOBAL_OPTIONS`."""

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
        command = getattr(module, attr)
        # the listing of gaitkit --help says what COMMANDS says
        command.short_help = command.short_help or help_text
        return _with_global_options(command, long_only=name in HTK_TOOLS)


class _Cli(PrefixedErrors, LazyGroup):
    def invoke(self, ctx):
        with warnings.catch_warnings():
            warnings.showwarning = _WarningPrinter(ctx)
            started = time.perf_counter()
            try:
                return self._invoke(ctx)
            finally:
                if _settings(ctx).get("verbose") and ctx.invoked_subcommand:
                    click.echo(f"gaitkit: {ctx.invoked_subcommand}: "
                               f"{time.perf_counter() - started:.2f} s", err=True)

    def _invoke(self, ctx):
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
@click.version_option(package_name="gaitkit")
@click.pass_context
def cli(ctx):
    """gaitkit: HTK/HTS for motion capture and realtime gesture mapping.

    The options below are also taken after a command's name (the HTK tool
    mirrors take their long forms only: their letters are HTK's).
    """
    ctx.ensure_object(dict)


_with_global_options(cli)


if __name__ == "__main__":  # pragma: no cover
    cli()
