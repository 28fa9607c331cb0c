"""HTK-style command lines, and the typed options of the tool mirrors.

HTK tools take single-letter switches, some with several values (``-t f
i l``), some repeatable (``-H``, ``-C``, ``-S``), mixed with positional
arguments.  :func:`parse` reads such a command line with a tool's table of
:class:`Switch`.

Each tool mirror's options are a frozen dataclass derived from
:class:`ToolOptions` whose fields say which switch (or positional argument)
sets them (:func:`switch`, :func:`flag`, :func:`positional`).  The same
fields give the tool's switch table, :meth:`ToolOptions.from_argv` (the
CLI) and :meth:`ToolOptions.to_argv` (the command line HTK's own tool takes,
for the recipe's HTK backend), so a new flag is one field.

Every tool has HTK's standard switches: ``-A`` (print the command line),
``-C cf`` (config file, repeatable), ``-D`` (print the configuration),
``-S f`` (script file, repeatable), ``-T N`` (trace level) and ``-V``
(version).  Numeric values are range-checked, and an unknown switch is an
error that says so.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import ClassVar

from gaitkit.errors import UsageError

__all__ = ["Switch", "ParsedArgs", "parse", "STANDARD", "ToolOptions", "switch", "flag",
           "positional", "beam_triple", "beam_values"]


@dataclass(frozen=True)
class Switch:
    """One switch of an HTK tool.

    Parameters
    ----------
    letter : str
        The switch without its dash (``"t"``); HTK's switches are one
        letter, case-sensitive.
    types : tuple of type
        The type of each value; ``()`` for a flag.
    min_values : int, optional
        For switches whose trailing values are optional (HERest ``-t f
        [i l]``): how many are required.  Defaults to ``len(types)``.
    repeat : bool
        May be given several times; the values are collected in a list.
    low, high : float, optional
        Inclusive range for every numeric value.
    help : str
    """
    letter: str
    types: tuple = ()
    min_values: int | None = None
    repeat: bool = False
    low: float | None = None
    high: float | None = None
    help: str = ""


STANDARD = (
    Switch("A", help="print the command line"),
    Switch("C", (str,), repeat=True, help="read a configuration file"),
    Switch("D", help="display the configuration variables"),
    Switch("S", (str,), repeat=True, help="read file names from a script file"),
    Switch("T", (int,), low=0, help="trace level"),
    Switch("V", help="print the version"),
)


@dataclass
class ParsedArgs:
    """What :func:`parse` found.

    ``switches`` maps each letter given to its value: ``True`` for a
    flag, the value for one value, a tuple for several, a list of those
    for a repeatable switch.
    """
    tool: str
    switches: dict = field(default_factory=dict)
    positional: list = field(default_factory=list)
    argv: list = field(default_factory=list)

    def get(self, letter, default=None):
        return self.switches.get(letter, default)

    def __contains__(self, letter):
        return letter in self.switches

    @property
    def trace(self) -> int:
        return int(self.switches.get("T", 0))

    @property
    def configs(self) -> list:
        return list(self.switches.get("C", []))

    @property
    def scripts(self) -> list:
        return list(self.switches.get("S", []))


def _convert(tool, letter, kind, text, sw):
    try:
        if kind is int:
            value = int(text, 0) if text.lower().startswith(("0x", "0o")) else int(text)
        elif kind is float:
            value = float(text)
        else:
            value = text
    except ValueError:
        raise UsageError(f"{tool}: -{letter} expects {kind.__name__}, got {text!r}") from None
    if kind in (int, float):
        if sw.low is not None and value < sw.low:
            raise UsageError(f"{tool}: -{letter} {text} is below its minimum {sw.low:g}")
        if sw.high is not None and value > sw.high:
            raise UsageError(f"{tool}: -{letter} {text} is above its maximum {sw.high:g}")
    return value


def _is_number(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def parse(tool: str, argv, switches, *, min_positional=0, max_positional=None,
          usage="") -> ParsedArgs:
    """Parse an HTK tool's command line.

    Parameters
    ----------
    tool : str
        The tool's name for messages (``"HERest"``).
    argv : sequence of str
    switches : sequence of Switch
        The tool's own switches (the standard ones are added).
    min_positional, max_positional : int
        How many positional arguments the tool takes.
    usage : str
        Appended to error messages about positional arguments.

    Raises
    ------
    UsageError
        Unknown switch, missing or bad value, a non-repeatable switch
        given twice, too few or too many positional arguments.
    """
    table = {s.letter: s for s in STANDARD}
    table.update({s.letter: s for s in switches})
    result = ParsedArgs(tool, argv=list(argv))
    args = list(argv)
    i = 0
    while i < len(args):
        arg = args[i]
        i += 1
        if len(arg) >= 2 and arg[0] == "-" and not _is_number(arg):
            letter = arg[1:]
            sw = table.get(letter)
            if sw is None:
                raise UsageError(f"{tool}: unknown or unsupported switch {arg}"
                                 f" (gaitkit's {tool} takes "
                                 f"{' '.join('-' + k for k in sorted(table))})")
            need = len(sw.types) if sw.min_values is None else sw.min_values
            values = []
            for k, kind in enumerate(sw.types):
                if i >= len(args):
                    if k < need:
                        raise UsageError(f"{tool}: {arg} needs {need} value(s)")
                    break
                nxt = args[i]
                optional = k >= need
                if optional and (kind in (int, float)) and not _is_number(nxt):
                    break
                if optional and kind is str and nxt.startswith("-"):
                    break
                values.append(_convert(tool, letter, kind, nxt, sw))
                i += 1
            value = True if not sw.types else (values[0] if len(sw.types) == 1 else tuple(values))
            if sw.repeat:
                result.switches.setdefault(letter, []).append(value)
            elif letter in result.switches:
                raise UsageError(f"{tool}: {arg} given more than once")
            else:
                result.switches[letter] = value
        else:
            result.positional.append(arg)
    n = len(result.positional)
    if n < min_positional or (max_positional is not None and n > max_positional):
        expected = (f"{min_positional}" if max_positional == min_positional else
                    f"at least {min_positional}" if max_positional is None else
                    f"{min_positional} to {max_positional}")
        raise UsageError(f"{tool}: expected {expected} file argument(s), got {n}"
                         + (f"; usage: {usage}" if usage else ""))
    return result


# ---------------------------------------------------------------- typed options

def switch(letter, default=None, *, types=(str,), min_values=None, repeat=False, low=None,
           high=None, help="", convert=None, to_text=None):
    """A field of a tool's options that switch ``-letter`` sets.

    Parameters
    ----------
    letter : str
    default
        The value when the switch is absent (HTK's default, or None).
    types, min_values, repeat, low, high, help
        As :class:`Switch`.  A repeatable switch's field is a tuple.
    convert : callable(value, tool), optional
        Turns the parsed value (of each occurrence, for a repeatable
        switch) into the field's value (``-u tmvw`` into a set of
        letters); raises :class:`UsageError`.
    to_text : callable(value) -> list of str, optional
        The inverse of `convert`: the switch's values on a command line.
    """
    sw = Switch(letter, tuple(types), min_values, repeat, low, high, help)
    return field(default=default, metadata={"switch": sw, "convert": convert,
                                            "to_text": to_text})


def flag(letter, help=""):
    """A boolean field set by the flag ``-letter``."""
    return field(default=False, metadata={"switch": Switch(letter, help=help)})


def positional(default=None, *, rest=False):
    """A field set by the next positional argument (`rest`: all the others, a tuple)."""
    return field(default=() if rest else default, metadata={"positional": "rest" if rest else 1})


def _text(value) -> str:
    if isinstance(value, float):
        return repr(value)
    return str(value)


def beam_triple(value, tool):
    """``-t f [i l]`` as ``(f, i, l)``: ``-t f`` is ``(f, 0, f)`` (no widening)."""
    values = value if isinstance(value, tuple) else (value,)
    if len(values) == 2:
        raise UsageError(f"{tool}: -t takes 1 or 3 values (f [i l])")
    if len(values) == 1:
        return (float(values[0]), 0.0, float(values[0]))
    return tuple(float(v) for v in values)


def beam_values(beam) -> list:
    """The values of ``-t`` for a beam ``(f, i, l)`` (the inverse of :func:`beam_triple`)."""
    f, i, lim = beam
    return [_text(f)] if i == 0.0 and lim == f else [_text(f), _text(i), _text(lim)]


@dataclass(frozen=True, kw_only=True)
class ToolOptions:
    """HTK's standard switches, the base of every tool mirror's options.

    Subclasses set ``TOOL`` (HTK's name, ``"HERest"``), ``USAGE`` and the
    number of positional arguments, and declare their own fields with
    :func:`switch`, :func:`flag` and :func:`positional`.

    Attributes
    ----------
    echo_command : bool
        ``-A``: print the command line first.
    show_config : bool
        ``-D``: print the configuration (before and after the run).
    trace : int
        ``-T N``.
    configs : tuple of str
        ``-C`` files, in order.
    scripts : tuple of str
        ``-S`` files (of data files, or what the tool lists).
    version : bool
        ``-V``.
    command_line : tuple of str, optional
        The command line as given (what ``-A`` echoes); None: the one
        :meth:`to_argv` builds.  Not compared.
    """
    TOOL: ClassVar[str] = ""
    USAGE: ClassVar[str] = ""
    MIN_POSITIONAL: ClassVar[int] = 0
    MAX_POSITIONAL: ClassVar[int | None] = None

    echo_command: bool = flag("A", "print the command line")
    show_config: bool = flag("D", "display the configuration variables")
    trace: int = switch("T", 0, types=(int,), low=0, help="trace level")
    configs: tuple = switch("C", (), repeat=True, help="read a configuration file")
    scripts: tuple = switch("S", (), repeat=True, help="read file names from a script file")
    version: bool = flag("V", "print the version")
    command_line: tuple | None = field(default=None, compare=False, repr=False)

    @classmethod
    def switches(cls) -> tuple:
        """The tool's own switches (the standard ones are added by :func:`parse`)."""
        standard = {s.letter for s in STANDARD}
        return tuple(f.metadata["switch"] for f in dataclasses.fields(cls)
                     if "switch" in f.metadata and f.metadata["switch"].letter not in standard)

    @classmethod
    def from_argv(cls, argv):
        """Parse HTK's command line (without the tool's name) into options.

        Raises
        ------
        UsageError
            As :func:`parse`, or a value the field does not take.
        """
        args = parse(cls.TOOL, argv, cls.switches(), min_positional=cls.MIN_POSITIONAL,
                     max_positional=cls.MAX_POSITIONAL, usage=cls.USAGE)
        kwargs = {}
        pos = list(args.positional)
        for f in dataclasses.fields(cls):
            sw = f.metadata.get("switch")
            if sw is not None and sw.letter in args:
                value = args.get(sw.letter)
                convert = f.metadata.get("convert")
                if sw.repeat:
                    kwargs[f.name] = tuple(convert(v, cls.TOOL) if convert else v
                                           for v in value)
                else:
                    kwargs[f.name] = convert(value, cls.TOOL) if convert else value
        kwargs.update(cls._positionals(pos, kwargs))
        return cls(**kwargs, command_line=tuple(argv))

    @classmethod
    def _positionals(cls, pos, switches) -> dict:
        """Assign the positional arguments to the positional fields, in order.

        `switches` holds the switch fields already found (a tool whose
        positional arguments depend on a switch overrides this).
        """
        kwargs = {}
        for f in dataclasses.fields(cls):
            kind = f.metadata.get("positional")
            if kind == "rest":
                kwargs[f.name] = tuple(pos)
                pos = []
            elif kind is not None and pos:
                kwargs[f.name] = pos.pop(0)
        return kwargs

    def to_argv(self) -> list:
        """The command line of HTK's tool for these options (without its name).

        Switches come in field order (the standard ones first), each only
        when its value differs from the default, then the positional
        arguments.
        """
        argv, tail = [], []
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            kind = f.metadata.get("positional")
            if kind == "rest":
                tail.extend(str(v) for v in value)
                continue
            if kind is not None:
                if value is not None:
                    tail.append(str(value))
                continue
            sw = f.metadata.get("switch")
            if sw is None or value == f.default:
                continue
            if not sw.types:
                # a flag differing from its default is given (HInit -n sets False)
                argv.append("-" + sw.letter)
                continue
            to_text = f.metadata.get("to_text")
            for item in (value if sw.repeat else (value,)):
                if to_text is not None:
                    words = to_text(item)
                elif isinstance(item, tuple):
                    words = [_text(v) for v in item]
                else:
                    words = [_text(item)]
                argv += ["-" + sw.letter, *words]
        return argv + tail

    def echo_line(self) -> str:
        """What ``-A`` prints: the tool's name and its command line, then a space."""
        words = self.command_line if self.command_line is not None else self.to_argv()
        return f"{self.TOOL} {' '.join(words)} "
