"""Check the style of every gaitkit command's ``--help`` (issue 15).

Walks the root command and each of its commands with click's own API (no
subprocess) and lists every break of the command-line rules:

- every option has a help text;
- defaults are shown one way, as ``[default: ...]`` (click's
  ``show_default``, or the same words at the end of the text), never as
  ``(default ...)`` or a bare ``(5)``;
- the help has an example (a line ``Example: gaitkit NAME ...``, or
  ``Examples:`` followed by such lines);
- no Sphinx/reST markup (double or single backquotes, ``:mod:``...);
- positional folders are named ``MODEL_DIR`` (made by ``train``) and
  ``CORPUS_DIR`` (made by ``prepare``), the model first;
- one name per setting: an option's destination has the same flag on
  every command.

Usage::

    python tools/check_cli.py [COMMAND ...]

Exit 0 when every rule holds, 1 with one line per break.
"""
from __future__ import annotations

import re
import sys
from pathlib import Path

import click

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gaitkit.cli.main import cli  # noqa: E402

__all__ = ["check", "check_command", "main"]

_MARKUP = re.compile(r"``|:(?:mod|func|class|meth|attr|data|ref|exc|obj|term):|`")
_SHOWN_DEFAULT = re.compile(r"\[default: [^\]]*\]")
_WRITTEN_DEFAULT = re.compile(r"\bdefaults?\b", re.I)
_BARE_DEFAULT = re.compile(r"\(\s*-?\d[\d.]*\s*\)")
_NAMED_ARGUMENTS = {"model": "model_dir", "corpus": "corpus_dir"}


def _example_re(name):
    return re.compile(rf"^\s*Examples?:\s*(?:gaitkit {re.escape(name)}\b|$(?:\n\s*gaitkit "
                      rf"{re.escape(name)}\b))", re.M)


def check_command(name: str, command: click.Command, parent: click.Context) -> list:
    """The rule breaks of one command, as ``"NAME: what"`` lines."""
    problems = []
    ctx = click.Context(command, info_name=name, parent=parent)
    text = command.get_help(ctx)
    if _MARKUP.search(text):
        problems.append(f"{name}: markup in --help: "
                        f"{_MARKUP.search(text).group(0)!r} "
                        f"({_line_of(text, _MARKUP.search(text).start())})")
    if name != parent.info_name and not _example_re(name).search(text):
        problems.append(f"{name}: no example ('Example: gaitkit {name} ...') in --help")
    arguments = [p for p in command.params if isinstance(p, click.Argument)]
    for i, arg in enumerate(arguments):
        lowered = arg.name.lower()
        for word, wanted in _NAMED_ARGUMENTS.items():
            if word in lowered and lowered != wanted:
                problems.append(f"{name}: argument {arg.human_readable_name} should be "
                                f"{wanted.upper()}")
    order = [a.name for a in arguments if a.name in ("model_dir", "corpus_dir")]
    if order and order != ["model_dir", "corpus_dir"][:len(order)] and \
            order != ["corpus_dir"]:
        problems.append(f"{name}: arguments in the order {', '.join(o.upper() for o in order)}; "
                        "the rule is MODEL_DIR CORPUS_DIR")
    if order == ["model_dir", "corpus_dir"] and \
            arguments.index(next(a for a in arguments if a.name == "model_dir")) != 0:
        problems.append(f"{name}: MODEL_DIR is not the first argument")
    for param in command.params:
        if not isinstance(param, click.Option) or param.hidden:
            continue
        flags = "/".join(param.opts + param.secondary_opts)
        if not (param.help or "").strip():
            problems.append(f"{name}: option {flags} has no help text")
            continue
        written = _SHOWN_DEFAULT.sub("", param.help)
        if _WRITTEN_DEFAULT.search(written) or _BARE_DEFAULT.search(written):
            problems.append(f"{name}: option {flags} writes its default in the text; "
                            "use show_default ('[default: ...]')")
    return problems


def _line_of(text, offset):
    start = text.rfind("\n", 0, offset) + 1
    end = text.find("\n", offset)
    return text[start:end if end >= 0 else None].strip()


def _long_flag(option):
    longs = [o for o in option.opts if o.startswith("--")]
    return longs[0] if longs else option.opts[0]


def check(names=None, root: click.Group = cli) -> list:
    """Every rule break of the commands `names` (default all), and of the
    root command when `names` is empty."""
    parent = click.Context(root, info_name="gaitkit")
    problems = []
    commands = [(n, root.get_command(parent, n)) for n in (names or root.list_commands(parent))]
    if not names:
        problems += [p.replace("gaitkit: ", "gaitkit (root): ", 1)
                     for p in check_command("gaitkit", root, parent)]
    flags_of = {}
    for name, command in commands:
        if command is None:
            problems.append(f"{name}: no such command")
            continue
        problems += check_command(name, command, parent)
        for param in command.params:
            if isinstance(param, click.Option) and not param.hidden:
                flags_of.setdefault(param.name, {}).setdefault(_long_flag(param), []).append(name)
    for dest, flags in sorted(flags_of.items()):
        if len(flags) > 1:
            problems.append(f"one setting, {len(flags)} names: " + "; ".join(
                f"{flag} ({', '.join(cmds)})" for flag, cmds in sorted(flags.items())))
    return problems


def main(argv=None) -> int:
    names = list(sys.argv[1:] if argv is None else argv)
    problems = check(names)
    for p in problems:
        print(p)
    if problems:
        print(f"check_cli: {len(problems)} problem(s)", file=sys.stderr)
        return 1
    print("check_cli: every command's --help follows the rules")
    return 0


if __name__ == "__main__":
    sys.exit(main())
