"""The click side of the HTK tool mirrors' command lines.

Click's option parser cannot express HTK's switches (several values, some
optional, ``-h`` meaning "header" in HList), so each mirror is a click
command that hands its raw arguments to the tool's options
(:meth:`gaitkit.htk.args.ToolOptions.from_argv`).
"""
from __future__ import annotations

import click

from gaitkit.errors import UsageError

__all__ = ["htk_command"]


def htk_command(name: str, tool: str, doc: str):
    """Decorate ``f(argv: list[str])`` into a click command taking raw HTK arguments.

    ``-h`` is left to the tool (HList's header switch); ``--help`` prints
    `doc`.
    """
    def wrap(func):
        @click.command(name, help=doc, add_help_option=False,
                       context_settings={"ignore_unknown_options": True,
                                         "allow_interspersed_args": False})
        @click.option("--help", "show_help", is_flag=True, help="Show this message and exit.")
        @click.argument("argv", nargs=-1, type=click.UNPROCESSED)
        @click.pass_context
        def command(ctx, show_help, argv):
            if show_help or not argv:
                click.echo(ctx.get_help())
                ctx.exit(0 if show_help else 2)
            try:
                return func(list(argv))
            except UsageError as exc:
                raise click.UsageError(str(exc), ctx) from None
        command.__doc__ = doc
        return command
    return wrap
