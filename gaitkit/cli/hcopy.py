"""``gaitkit hcopy``: HCopy's command line over :func:`gaitkit.htk.hcopy.run`."""
from __future__ import annotations

from gaitkit.cli.htkargs import htk_command
from gaitkit.htk.hcopy import HCopyOptions, run

__all__ = ["hcopy", "run_hcopy"]

DOC = """HCopy: copy and convert HTK parameter files, as HTK's HCopy does.

\b
gaitkit hcopy [-s t] [-e t] [-t n] [-A] [-D] [-T N] [-C cf ...] [-S scp ...]
              src [+ src ...] tgt ...
Times are in 100 ns.  Reads SOURCEKIND, TARGETKIND, DELTAWINDOW, ACCWINDOW,
THIRDWINDOW, SIMPLEDIFFS, SAVECOMPRESSED, SAVEWITHCRC (default T),
NATURALREADORDER, NATURALWRITEORDER from the -C files.
"""


def run_hcopy(argv, out=None) -> int:
    """Run HCopy with HTK's command line `argv` (without the tool name)."""
    return run(HCopyOptions.from_argv(argv), out)


@htk_command("hcopy", "HCopy", DOC)
def hcopy(argv):
    run_hcopy(argv)
