"""HTK configuration files (``-C``).

A configuration file is a sequence of ``[TOOL:]NAME = VALUE`` settings
(several may share a line), with ``#`` starting a comment outside quoted
strings and ``#include "file"`` reading another file.  As in HTK's
``HShell``:

* names (and the TOOL/module prefix) are letters and digits, upper-cased;
* a value is a word or a single- or double-quoted string (``\\ooo`` octal
  and ``\\c`` escapes); its type is decided from its text, quoted or not:
  ``T``/``TRUE``/``F``/``FALSE`` are booleans, a text of digits, signs
  and dots is a number (a float if it has a dot, otherwise an integer read
  C-style, so ``010`` is octal 8), anything else a string (so ``1e-5`` is
  a string to HTK; :meth:`Config.get_float` accepts it anyway);
* several files may be given, and a later setting of the same TOOL:NAME
  replaces the earlier one (keeping its place);
* a setting with a TOOL prefix is seen only by that tool or module, and
  wins over the global setting.

:meth:`Config.format` prints the table HTK's ``-D`` prints, with ``#`` in
front of the settings no lookup has used yet.
"""
from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass

from gaitkit.errors import HTKFormatError
from gaitkit.htk.deltas import MAX_REGRESSION_WINDOW

__all__ = ["ConfigEntry", "Config", "read_config", "parse_config", "ParamConfig",
           "param_config", "HTK_DEFAULTS", "INT_RANGES"]

_MAX_INCLUDE_DEPTH = 15

#: Defaults of the variables gaitkit's tools read (HTK 3.4.1 + HTS 2.3;
#: note SAVEWITHCRC is true in this build, so HCopy adds _K by default).
HTK_DEFAULTS = {
    "SOURCEKIND": "ANON", "TARGETKIND": "ANON",
    "SOURCEFORMAT": "HTK", "TARGETFORMAT": "HTK",
    "DELTAWINDOW": 2, "ACCWINDOW": 2, "THIRDWINDOW": 2, "SIMPLEDIFFS": False,
    "SAVECOMPRESSED": False, "SAVEWITHCRC": True, "ZMEANSOURCE": False,
    "NATURALREADORDER": False, "NATURALWRITEORDER": False,
    "APPLYVFLOOR": False, "MINFORPROB": 10.0, "TRACE": 0,
}

#: Inclusive ranges of integer variables, checked when a tool reads them.
#: HTK takes any integer for the regression windows (0 divides by zero; a
#: huge one costs that many steps per frame, minutes of work before
#: anything fails); gaitkit stops at the config line instead.
INT_RANGES = {
    "DELTAWINDOW": (1, MAX_REGRESSION_WINDOW),
    "ACCWINDOW": (1, MAX_REGRESSION_WINDOW),
    "THIRDWINDOW": (1, MAX_REGRESSION_WINDOW),
}


@dataclass(frozen=True)
class ConfigEntry:
    """One setting.

    Attributes
    ----------
    tool : str or None
        The TOOL/module prefix (upper case), None for a global setting.
    name : str
        Upper case.
    value : bool, int, float or str
    text : str
        The value as written (unquoted).
    path : str
    line, column : int
        1-based place of the value.
    """
    tool: str | None
    name: str
    value: object
    text: str
    path: str
    line: int
    column: int

    @property
    def kind(self) -> str:
        """``"bool"``, ``"int"``, ``"float"`` or ``"str"``."""
        if isinstance(self.value, bool):
            return "bool"
        if isinstance(self.value, int):
            return "int"
        if isinstance(self.value, float):
            return "float"
        return "str"


# ---------------------------------------------------------------- parsing

class _Reader:
    """Character reader with line/column tracking."""

    def __init__(self, text: str, path: str):
        self.text = text
        self.path = path
        self.pos = 0
        self.line = 1
        self.col = 1

    def peek(self):
        return self.text[self.pos] if self.pos < len(self.text) else ""

    def get(self):
        ch = self.peek()
        if ch:
            self.pos += 1
            if ch == "\n":
                self.line += 1
                self.col = 1
            else:
                self.col += 1
        return ch

    def error(self, message, line=None, column=None):
        return HTKFormatError(message, self.path, line=line or self.line,
                              column=column or self.col)


def _skip_blank_and_comments(r: _Reader, includes: list):
    """Skip white space and comments; collect ``#include`` targets."""
    while True:
        ch = r.peek()
        if ch and ch.isspace():
            r.get()
            continue
        if ch == "#":
            line, col = r.line, r.col
            r.get()
            rest = []
            while r.peek() and r.peek() != "\n":
                rest.append(r.get())
            comment = "".join(rest)
            words = comment.split(None, 1)
            if comment.startswith("include") and words[0] == "include":
                if len(words) < 2:
                    raise r.error("#include needs a file name", line, col)
                name = words[1].strip()
                if len(name) >= 2 and name[0] == name[-1] and name[0] in "\"'":
                    name = name[1:-1]
                includes.append((name, line, col))
            continue
        return


def _read_name(r: _Reader):
    line, col = r.line, r.col
    chars = []
    while r.peek() and r.peek().isascii() and r.peek().isalnum():
        chars.append(r.get())
    return "".join(chars).upper(), line, col


def _read_value(r: _Reader):
    """HTK's ReadString on the rest of the line: a word or a quoted string."""
    while r.peek() in (" ", "\t", "\r", "\f", "\v"):
        r.get()
    line, col = r.line, r.col
    ch = r.peek()
    if ch == "" or ch == "\n":
        raise r.error("parameter value expected after '='")
    quote = None
    if ch in "\"'":
        quote = r.get()
    out = []
    while True:
        ch = r.peek()
        if quote is not None:
            if ch == "":
                raise r.error(f"end of file inside the string opened at line {line}, "
                              f"column {col}")
            if ch == quote:
                r.get()
                break
        elif ch == "" or ch.isspace():
            break
        ch = r.get()
        if ch == "\\":
            nxt = r.get()
            if nxt == "":
                raise r.error("end of file after '\\'")
            if nxt in "01234567":
                digits = nxt
                for _ in range(2):
                    d = r.get()
                    if d == "" or d not in "01234567":
                        raise r.error("an octal escape needs three digits (\\ooo)")
                    digits += d
                ch = chr(int(digits, 8))
            else:
                ch = nxt
        out.append(ch)
    return "".join(out), line, col


def _typed_value(text: str, r: _Reader, line: int, col: int):
    if text in ("T", "TRUE"):
        return True
    if text in ("F", "FALSE"):
        return False
    if text and all(ch.isdigit() or ch in "+-." for ch in text):
        if "." in text:
            try:
                return float(text)
            except ValueError:
                raise r.error(f"value {text!r} looks like a number but is not one",
                              line, col) from None
        body = text.lstrip("+-")
        sign = -1 if text.startswith("-") else 1
        if text.count("-") + text.count("+") > 1 or not body or any(c in "+-" for c in body):
            raise r.error(f"value {text!r} looks like a number but is not one", line, col)
        if len(body) > 1 and body.startswith("0"):
            if any(c in "89" for c in body):
                raise r.error(f"value {text!r} is an octal number to HTK (leading 0) "
                              "but has the digit 8 or 9", line, col)
            return sign * int(body, 8)
        return sign * int(body)
    return text


def parse_config(text: str, path="<config>", *, _depth=0) -> list:
    """Parse the text of a configuration file into entries, in file order.

    Raises
    ------
    HTKFormatError
        With line and column: a missing ``=`` or value, an unterminated
        string, a bad number, a missing parameter name after ``TOOL:``, an
        unreadable or too deeply nested ``#include``.
    """
    path = os.fspath(path)
    r = _Reader(text, path)
    entries = []
    includes = []

    def flush_includes():
        for name, line, col in includes:
            target = name if os.path.isabs(name) else os.path.join(
                os.path.dirname(path), name)
            if _depth >= _MAX_INCLUDE_DEPTH:
                raise r.error(f"#include nested more than {_MAX_INCLUDE_DEPTH} deep", line, col)
            try:
                with open(target, encoding="utf-8", errors="replace") as f:
                    sub = f.read()
            except OSError as exc:
                raise r.error(f"cannot read #include file {name!r}: {exc.strerror}",
                              line, col) from None
            entries.extend(parse_config(sub, target, _depth=_depth + 1))
        includes.clear()

    while True:
        _skip_blank_and_comments(r, includes)
        flush_includes()
        if not r.peek():
            break
        name, line, col = _read_name(r)
        if not name:
            raise r.error(f"parameter name expected, found {r.peek()!r}")
        while r.peek() in (" ", "\t"):
            r.get()
        tool = None
        if r.peek() == ":":
            r.get()
            while r.peek() in (" ", "\t"):
                r.get()
            tool = name
            name, line, col = _read_name(r)
            if not name:
                raise r.error(f"parameter name expected after '{tool}:', found "
                              f"{r.peek()!r}")
            while r.peek() in (" ", "\t"):
                r.get()
        if r.peek() != "=":
            found = r.peek()
            raise r.error(f"'=' expected after {name}, found "
                          f"{'end of line' if found in ('', chr(10)) else repr(found)}")
        r.get()
        text_value, vline, vcol = _read_value(r)
        value = _typed_value(text_value, r, vline, vcol)
        entries.append(ConfigEntry(tool, name, value, text_value, path, vline, vcol))
    return entries


# ---------------------------------------------------------------- the config

class Config(Mapping):
    """The settings of one or more configuration files, as a tool sees them.

    ``config[KEY]`` is the value a tool named `tool` reads for KEY: its own
    ``TOOL: KEY`` setting if any, else the global one.  Lookups through
    the typed getters mark the setting as used (for :meth:`format`).

    Parameters
    ----------
    entries : list of ConfigEntry
        In file order; later settings of the same TOOL:NAME replace
        earlier ones.
    tool : str, optional
        The tool (e.g. ``"HCOPY"``); case-insensitive.
    """

    def __init__(self, entries=(), tool=None):
        self.tool = tool.upper() if tool else None
        table = {}
        for e in entries:
            table[(e.tool, e.name)] = e     # dict keeps the first place
        # HTK prints newest first: the reverse of first appearance.
        self._entries = list(table.values())[::-1]
        self._seen = set()

    # Mapping interface ------------------------------------------------
    def _visible(self):
        out = {}
        for e in reversed(self._entries):
            if e.tool is None:
                out.setdefault(e.name, e)
        for e in reversed(self._entries):
            if e.tool is not None and e.tool == self.tool:
                out[e.name] = e
        return out

    def __getitem__(self, key):
        return self.entry(key).value

    def __iter__(self):
        return iter(self._visible())

    def __len__(self):
        return len(self._visible())

    def __repr__(self):
        return f"Config(tool={self.tool!r}, {dict(self)!r})"

    @property
    def entries(self) -> list:
        """All settings, in the order HTK prints them."""
        return list(self._entries)

    def entry(self, key, module=None) -> ConfigEntry:
        """The setting a lookup of `key` finds (KeyError if none).

        Parameters
        ----------
        module : str, optional
            An HTK module (``"HPARM"``, ``"HSHELL"``) whose ``MODULE: KEY``
            settings are also seen, and win over the tool's and the
            global one.
        """
        key = key.upper()
        for owner in (module.upper() if module else None, self.tool):
            if owner is None:
                continue
            for e in self._entries:
                if e.tool == owner and e.name == key:
                    return e
        for e in self._entries:
            if e.tool is None and e.name == key:
                return e
        raise KeyError(key)

    def _lookup(self, key, module):
        try:
            e = self.entry(key, module)
        except KeyError:
            return None
        self._seen.add((e.tool, e.name))
        return e

    def _wrong_type(self, e: ConfigEntry, wanted: str):
        return HTKFormatError(f"{e.name} = {e.text!r} is {e.kind} but should be {wanted}",
                              e.path, line=e.line, column=e.column)

    def get_bool(self, key, default=None, *, module=None):
        """A boolean setting (``T``/``F``/``TRUE``/``FALSE``)."""
        e = self._lookup(key, module)
        if e is None:
            return default
        if e.kind != "bool":
            raise self._wrong_type(e, "a boolean (T or F)")
        return e.value

    def get_int(self, key, default=None, *, module=None):
        """An integer setting (range-checked when :data:`INT_RANGES` has it)."""
        e = self._lookup(key, module)
        if e is None:
            return default
        if e.kind != "int":
            raise self._wrong_type(e, "an integer")
        if e.name in INT_RANGES:
            low, high = INT_RANGES[e.name]
            if not low <= e.value <= high:
                raise HTKFormatError(f"{e.name} = {e.value} is outside {low}..{high}",
                                     e.path, line=e.line, column=e.column)
        return e.value

    def get_float(self, key, default=None, *, module=None):
        """A number (integer, float, or a string such as ``1e-5`` that reads as one)."""
        e = self._lookup(key, module)
        if e is None:
            return default
        if e.kind in ("int", "float"):
            return float(e.value)
        if e.kind == "str":
            try:
                return float(e.value)
            except ValueError:
                pass
        raise self._wrong_type(e, "a number")

    def get_str(self, key, default=None, *, module=None):
        """A string setting (numbers are returned as written)."""
        e = self._lookup(key, module)
        if e is None:
            return default
        if e.kind == "bool":
            raise self._wrong_type(e, "a string")
        return e.text

    def mark_all_seen(self):
        """Mark every setting as used (what HTK's final ``-D`` table shows
        once the tool has read its configuration)."""
        self._seen.update((e.tool, e.name) for e in self._entries)

    def format(self) -> str:
        """The table HTK's ``-D`` prints (``PrintConfig``), newlines included."""
        if not self._entries:
            return "\nNo HTK Configuration Parameters Set\n\n"
        lines = ["", f"HTK Configuration Parameters[{len(self._entries)}]",
                 f"  {'Module/Tool':<14s}  {'Parameter':<14s}  {'Value':>16s}"]
        for e in self._entries:
            mark = " " if (e.tool, e.name) in self._seen else "#"
            if e.kind == "bool":
                value = f"{'TRUE' if e.value else 'FALSE':>16s}"
            elif e.kind == "int":
                value = f"{e.value:16d}"
            elif e.kind == "float":
                value = f"{e.value:16f}"
            else:
                value = f"{e.value:>16s}"
            lines.append(f"{mark} {e.tool or '':<14s}  {e.name:<14s}  {value}")
        return "\n".join(lines) + "\n\n"


def read_config(paths, tool=None) -> Config:
    """Read one or several configuration files (later settings win).

    Parameters
    ----------
    paths : str, os.PathLike or sequence of them
        In command-line order (``-C a -C b``).
    tool : str, optional
        The tool whose ``TOOL: KEY`` settings apply (``"HCOPY"``).

    Raises
    ------
    HTKFormatError
        A syntax error (with line and column), or a file that cannot be
        read.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    entries = []
    for path in paths:
        try:
            with open(path, encoding="utf-8", errors="replace") as f:
                text = f.read()
        except OSError as exc:
            raise HTKFormatError(f"cannot read configuration file: {exc.strerror}", path) from None
        entries.extend(parse_config(text, path))
    return Config(entries, tool)


# ---------------------------------------------------------------- HParm's variables

@dataclass(frozen=True)
class ParamConfig:
    """The parameter-file settings HCopy and HList read (HTK's ``HPARM``).

    Attributes
    ----------
    source_kind, target_kind : str
        ``"ANON"`` when not set (target: same as the source).
    delta_window, acc_window, third_window : int
    simple_diffs : bool
    save_compressed, save_with_crc : bool
    zmean_source : bool
    read_order, write_order : {"big", "native"}
    source_format, target_format : str
    """
    source_kind: str = "ANON"
    target_kind: str = "ANON"
    delta_window: int = 2
    acc_window: int = 2
    third_window: int = 2
    simple_diffs: bool = False
    save_compressed: bool = False
    save_with_crc: bool = True
    zmean_source: bool = False
    read_order: str = "big"
    write_order: str = "big"
    source_format: str = "HTK"
    target_format: str = "HTK"


def param_config(config: Config) -> ParamConfig:
    """Read the HPARM/HSHELL variables of `config` (marking them used)."""
    d = HTK_DEFAULTS
    get = config.get_str
    return ParamConfig(
        source_kind=get("SOURCEKIND", d["SOURCEKIND"], module="HPARM"),
        target_kind=get("TARGETKIND", d["TARGETKIND"], module="HPARM"),
        delta_window=config.get_int("DELTAWINDOW", d["DELTAWINDOW"], module="HPARM"),
        acc_window=config.get_int("ACCWINDOW", d["ACCWINDOW"], module="HPARM"),
        third_window=config.get_int("THIRDWINDOW", d["THIRDWINDOW"], module="HPARM"),
        simple_diffs=config.get_bool("SIMPLEDIFFS", d["SIMPLEDIFFS"], module="HPARM"),
        save_compressed=config.get_bool("SAVECOMPRESSED", d["SAVECOMPRESSED"], module="HPARM"),
        save_with_crc=config.get_bool("SAVEWITHCRC", d["SAVEWITHCRC"], module="HPARM"),
        zmean_source=config.get_bool("ZMEANSOURCE", d["ZMEANSOURCE"], module="HPARM"),
        read_order="native" if config.get_bool("NATURALREADORDER", False, module="HSHELL") else "big",
        write_order="native" if (config.get_bool("NATURALWRITEORDER", False, module="HSHELL")
                                 or config.get_bool("NATURALWRITEORDER", False, module="HPARM"))
        else "big",
        source_format=get("SOURCEFORMAT", d["SOURCEFORMAT"], module="HPARM"),
        target_format=get("TARGETFORMAT", d["TARGETFORMAT"], module="HPARM"),
    )
