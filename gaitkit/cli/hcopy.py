"""``gaitkit hcopy``: HTK's HCopy for parameter files.

Thin wrapper: parses HCopy's switches and source/target groups
(``src [+ src ...] tgt``, also from ``-S`` scripts) and calls
:func:`gaitkit.htk.hcopy.copy_files` for each group.
"""
from __future__ import annotations

import sys

from gaitkit import __version__
from gaitkit.cli.htkargs import Switch, htk_command, parse
from gaitkit.errors import GaitkitError, UsageError
from gaitkit.htk import param as P
from gaitkit.htk.config import param_config, read_config
from gaitkit.htk.hcopy import copy_files, target_kind_of
from gaitkit.htk.script import parse_extended_name, read_script

MAXTIME = 1e13
_UNSUPPORTED = {
    "a": "-a (auxiliary labels)", "i": "-i (output MLF)", "l": "-l (label output dir)",
    "m": "-m (label margins)", "n": "-n (label index extraction)",
    "x": "-x (label extraction)", "G": "-G (label format)", "I": "-I (input MLF)",
    "L": "-L (label dir)", "P": "-P (label format)", "X": "-X (label extension)",
}

SWITCHES = (
    Switch("e", (float,), low=-MAXTIME, high=MAXTIME, help="end copy at time t (100 ns)"),
    Switch("s", (float,), low=0, high=MAXTIME, help="start copy at time t (100 ns)"),
    Switch("t", (int,), low=10, high=100000, help="trace line width (70)"),
    Switch("F", (str,), help="source file format (HTK only)"),
    Switch("O", (str,), help="target file format (HTK only)"),
    Switch("a", (int,)), Switch("i", (str,)), Switch("l", (str,)), Switch("m", (float,)),
    Switch("n", (int, int), min_values=1), Switch("x", (str, int), min_values=1),
    Switch("G", (str,)), Switch("I", (str,)), Switch("L", (str,)), Switch("P", (str,)),
    Switch("X", (str,)),
)

DOC = """HCopy: copy and convert HTK parameter files, as HTK's HCopy does.

\b
gaitkit hcopy [-s t] [-e t] [-t n] [-A] [-D] [-T N] [-C cf ...] [-S scp ...]
              src [+ src ...] tgt ...
Times are in 100 ns.  Reads SOURCEKIND, TARGETKIND, DELTAWINDOW, ACCWINDOW,
THIRDWINDOW, SIMPLEDIFFS, SAVECOMPRESSED, SAVEWITHCRC (default T),
NATURALREADORDER, NATURALWRITEORDER from the -C files.
"""


def _groups(words):
    """Split ``s1 + s2 t1 s3 t2`` into ([s1, s2], t1), ([s3], t2)."""
    groups = []
    i = 0
    while len(words) - i > 1:
        sources = [words[i]]
        i += 1
        target = words[i]
        i += 1
        while target.text == "+":
            if i >= len(words):
                raise UsageError("HCopy: append file name expected after +")
            sources.append(words[i])
            i += 1
            if i >= len(words):
                raise UsageError("HCopy: target file or + operator expected")
            target = words[i]
            i += 1
        groups.append((sources, target))
    if i < len(words):
        raise UsageError("HCopy: target file or + operator expected")
    return groups


def _trace_line(items, width):
    out, linelen = [], 0
    for k, item in enumerate(items):
        out.append(item + " ")
        linelen += len(item) + 1
        if linelen > width and k + 2 < len(items):
            out.append("\n    ")
            linelen = 0
    if linelen > 0:
        out.append("\n")
    return "".join(out)


@htk_command("hcopy", "HCopy", DOC)
def hcopy(argv):
    args = parse("HCopy", argv, SWITCHES)
    for letter, what in _UNSUPPORTED.items():
        if letter in args:
            raise UsageError(f"HCopy: {what} is not supported by gaitkit (label files)")
    for letter in ("F", "O"):
        if letter in args and args.get(letter).upper() != "HTK":
            raise UsageError(f"HCopy: file format {args.get(letter)} is not supported "
                             "(gaitkit reads and writes HTK format only)")
    # sys.stdout itself (click.get_text_stream is deprecated from Click 8.5 and
    # goes in Click 9); under click.testing.CliRunner it is the captured stream
    out = sys.stdout
    cmdline = " ".join(["HCopy", *argv]) + " \n"
    if "A" in args:
        out.write(cmdline)
    if "V" in args:
        out.write(f"\ngaitkit {__version__}: HCopy mirror\n\n")
    config = read_config(args.configs, tool="HCOPY")
    if "D" in args:
        out.write(config.format())
    words = [parse_extended_name(w) for w in args.positional]
    for scp in args.scripts:
        words.extend(read_script(scp))
    groups = _groups(words)
    if not groups:
        raise UsageError("HCopy: no source and target files given")
    pc = param_config(config)
    trace = args.trace or config.get_int("TRACE", 0)
    width = args.get("t", 70)
    for sources, target in groups:
        if trace & 2:
            first = sources[0]
            try:
                head = P.read_header(first.physical, byte_order=pc.read_order)
            except OSError:
                head = None
            if head is not None:
                tk = target_kind_of(head.parm_kind & ~(P.HASCOMPX | P.HASCRCC), pc)
                out.write(f"Source file format: HTK [{P.kind_name(head.parm_kind)}]\n")
                out.write(f"Target file format: HTK [{P.kind_name(tk)}]\n")
                out.write(f"Source rate: {head.samp_period:.0f} Target rate: "
                          f"{head.samp_period:.0f} \n")
        try:
            copy_files(sources, target.text, pc, start=args.get("s"), end=args.get("e"))
        except OSError as exc:
            raise GaitkitError(f"HCopy: cannot open {exc.filename}: {exc.strerror}") from None
        if trace & 1:
            items = [sources[0].text]
            for s in sources[1:]:
                items += ["+", s.text]
            items += ["->", target.text]
            out.write(_trace_line(items, width))
    # HTS 2.3's HCopy prints the command line and the configuration once more
    # after the last file, then HShell's Exit prints the configuration again
    # (see ../shared/fixtures/htk/logs/hcopy/*.log).
    if "A" in args:
        out.write(cmdline)
    if "D" in args:
        out.write(config.format())
        out.write(config.format())
    out.flush()

