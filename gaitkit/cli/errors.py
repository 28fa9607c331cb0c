"""How the command line reports its errors: one prefix, ``gaitkit: error: ...``.

gaitkit's own errors are printed so by the root command; click's usage
errors (a bad flag, a missing argument: exit 2) and its other exceptions
(exit 1) would print ``Error: ...``.  :class:`PrefixedErrors` gives them
the same prefix, keeping click's usage line and its hint above.
"""
from __future__ import annotations

import click
from click.exceptions import NoArgsIsHelpError

__all__ = ["PrefixedErrors", "ERROR_PREFIX", "show_error"]

ERROR_PREFIX = "gaitkit: error: "


def show_error(exc: click.ClickException, file=None) -> None:
    """Print `exc` as click would, with :data:`ERROR_PREFIX` instead of ``Error:``."""
    ctx = getattr(exc, "ctx", None)
    color = ctx.color if ctx is not None else None
    if isinstance(exc, click.UsageError) and ctx is not None:
        lines = [ctx.get_usage()]
        if ctx.command.get_help_option(ctx) is not None:
            names = ctx.command.get_help_option_names(ctx)
            lines.append(f"Try '{ctx.command_path} {max(names, key=len)}' for help.")
        click.echo("\n".join(lines) + "\n", file=file, err=file is None, color=color)
    click.echo(ERROR_PREFIX + exc.format_message(), file=file, err=file is None, color=color)


def _prefixed(exc):
    # a group called without a command prints its help: that is no error
    if not isinstance(exc, NoArgsIsHelpError):
        exc.show = lambda file=None: show_error(exc, file)
    return exc


class PrefixedErrors(click.Group):
    """A group whose click errors (its own and its commands') print as
    ``gaitkit: error: ...``, with click's exit codes (2 for usage errors)."""

    def make_context(self, *args, **kwargs):
        try:
            return super().make_context(*args, **kwargs)
        except click.ClickException as exc:
            raise _prefixed(exc)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except click.ClickException as exc:
            raise _prefixed(exc)
