"""``gaitkit hlist``: HTK's HList on parameter files.

Thin wrapper: parses HList's switches and prints what
:func:`gaitkit.htk.hlist.list_param` formats.
"""
from __future__ import annotations

import sys

from gaitkit import __version__
from gaitkit.cli.htkargs import Switch, htk_command, parse
from gaitkit.errors import GaitkitError, UsageError
from gaitkit.htk import hlist as L
from gaitkit.htk.config import param_config, read_config
from gaitkit.htk.hcopy import load_converted
from gaitkit.htk.script import parse_extended_name, read_script

SWITCHES = (
    Switch("d", help="coerce observations to VQ symbols (not supported)"),
    Switch("e", (int,), low=0, help="end at sample N"),
    Switch("h", help="print the source header"),
    Switch("i", (int,), low=1, high=100, help="items per line (10)"),
    Switch("n", (int,), low=1, high=4, help="number of streams (1)"),
    Switch("o", help="print the observation structure"),
    Switch("p", help="play back audio (not supported)"),
    Switch("r", help="raw output: %e values, no numbering"),
    Switch("s", (int,), low=0, help="start at sample N"),
    Switch("t", help="print the target header"),
    Switch("z", help="do not print the data"),
    Switch("F", (str,), help="source file format (HTK only)"),
)

DOC = """HList: print HTK parameter files, as HTK's HList does.

\b
gaitkit hlist [-h] [-t] [-o] [-r] [-z] [-s N] [-e N] [-i N] [-n N]
              [-A] [-D] [-T N] [-C cf ...] [-S scp ...] file ...
"""


def _command_line(tool, argv):
    return " ".join([tool, *argv]) + " \n"


@htk_command("hlist", "HList", DOC)
def hlist(argv):
    args = parse("HList", argv, SWITCHES)
    for letter, what in (("d", "-d (VQ symbols)"), ("p", "-p (audio playback)")):
        if letter in args:
            raise UsageError(f"HList: {what} is not supported by gaitkit")
    if "F" in args and args.get("F").upper() != "HTK":
        raise UsageError(f"HList: source format {args.get('F')} is not supported "
                         "(gaitkit reads HTK format only)")
    start = args.get("s", -1)
    end = args.get("e", -1)
    if "e" in args and "s" in args and args.argv.index("-s") < args.argv.index("-e") \
            and end < start:
        raise UsageError(f"HList: -e {end} is before -s {start}")
    # sys.stdout itself (click.get_text_stream is deprecated from Click 8.5 and
    # goes in Click 9); under click.testing.CliRunner it is the captured stream
    out = sys.stdout
    if "A" in args:
        out.write(_command_line("HList", argv))
    if "V" in args:
        out.write(f"\ngaitkit {__version__}: HList mirror\n\n")
    config = read_config(args.configs, tool="HLIST")
    if "D" in args:
        out.write(config.format())
    pc = param_config(config)
    config.get_int("TRACE", 0)
    files = [parse_extended_name(f) for f in args.positional]
    for scp in args.scripts:
        files.extend(read_script(scp))
    for entry in files:
        try:
            conv = load_converted(entry, pc)
        except OSError as exc:
            raise GaitkitError(f"HList: cannot open {entry.physical}: {exc.strerror}") from None
        try:
            text = L.list_param(
                entry.logical if entry.start is None else entry.text, conv.source, conv.data,
                conv.kind, header="h" in args, target_header="t" in args,
                obs_format="o" in args, print_data="z" not in args, raw="r" in args,
                start=start, end=end, n_items=args.get("i", 10),
                n_streams=args.get("n", 1), trace=args.trace)
        except ValueError as exc:
            raise UsageError(f"HList: {exc}") from None
        out.write(text)
    if "D" in args:
        out.write(config.format())
    out.flush()
