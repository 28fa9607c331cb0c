"""Command-line options generated from the reconstructor's settings.

One click option per field of
:class:`gaitkit.realtime.options.ReconstructorOptions`, with its kind,
limits, choices and help text; ``gaitkit reconstruct``, ``serve`` and
``demo`` use them, so a new setting appears on all three at once.
"""
from __future__ import annotations

import click

from gaitkit.errors import UsageError
from gaitkit.realtime.options import SETTINGS

__all__ = ["click_options", "cli_values", "SettingType"]


class SettingType(click.ParamType):
    """A number read and checked by its :class:`~gaitkit.realtime.options.Setting`
    (the same rule and message as ``/gaitkit/config`` and the recipe file)."""

    def __init__(self, setting):
        self.setting = setting
        self.name = setting.kind.__name__

    def convert(self, value, param, ctx):
        try:
            return self.setting.check(value, strict=False)
        except UsageError as exc:
            self.fail(str(exc), param, ctx)


def _click_type(setting):
    if setting.choices:
        return click.Choice(list(setting.choices))
    return SettingType(setting)


def _deprecated_alias(setting):
    def callback(ctx, param, value):
        if value is not None:
            click.echo(f"gaitkit: warning: {param.opts[0]} is deprecated; use "
                       f"{setting.flag}", err=True)
        return value
    return callback


def click_options(exclude=()):
    """A decorator adding one click option per setting (default None: unset).

    The option is the field's name with dashes (``--input-deltas``); a
    flag is a pair (``--mapping/--no-mapping``).  Each has the setting's
    help text with its default and limits.  Deprecated aliases are hidden
    options that warn.  :func:`cli_values` reads them back.
    """
    def decorate(f):
        for name, setting in reversed(list(SETTINGS.items())):
            if name in exclude:
                continue
            for alias in setting.aliases:
                f = click.option(alias, f"_alias_{name}", type=_click_type(setting),
                                 default=None, hidden=True,
                                 callback=_deprecated_alias(setting))(f)
            if setting.kind is bool:
                flag = setting.flag
                f = click.option(f"{flag}/--no-{flag[2:]}", name, default=None,
                                 help=setting.help_text())(f)
            else:
                f = click.option(setting.flag, name, type=_click_type(setting), default=None,
                                 metavar=None if setting.choices else setting.kind.__name__.upper(),
                                 help=setting.help_text())(f)
        return f
    return decorate


def cli_values(kwargs: dict) -> dict:
    """The settings given on the command line, popped from a command's `kwargs`.

    Returns
    -------
    dict
        ``{name: value}`` of the options given (an alias counts as its
        setting; the setting's own name wins when both are given).
    """
    out = {}
    for name in SETTINGS:
        alias = kwargs.pop(f"_alias_{name}", None)
        value = kwargs.pop(name, None)
        value = alias if value is None else value
        if value is not None:
            out[name] = value
    return out
