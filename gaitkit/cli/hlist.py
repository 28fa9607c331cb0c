"""``gaitkit hlist``: HList's command line over :func:`gaitkit.htk.hlist.run`."""
from __future__ import annotations

from gaitkit.cli.htkargs import htk_command
from gaitkit.htk.hlist import HListOptions, run

__all__ = ["hlist", "run_hlist"]

DOC = """HList: print HTK parameter files, as HTK's HList does.

\b
gaitkit hlist [-h] [-t] [-o] [-r] [-z] [-s N] [-e N] [-i N] [-n N]
              [-A] [-D] [-T N] [-C cf ...] [-S scp ...] file ...
"""


def run_hlist(argv, out=None) -> int:
    """Run HList with HTK's command line `argv` (without the tool name)."""
    return run(HListOptions.from_argv(argv), out)


@htk_command("hlist", "HList", DOC)
def hlist(argv):
    run_hlist(argv)
