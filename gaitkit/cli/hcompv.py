"""``gaitkit hcompv``: HCompV's command line over :func:`gaitkit.train.hcompv.run`.

Usage: ``gaitkit hcompv [options] hmm dataFiles...``.  Switches as HCompV:
``-f f`` also write ``vFloors`` (``~v varFloor1`` = f x the global
variances), ``-l s`` use only the segments with this label (with ``-I`` /
``-L`` / ``-X``), ``-m`` update the means too, ``-o s`` output model name,
``-B``, ``-H``, ``-M`` and the standard ``-A -C -D -S -T``.
"""
from __future__ import annotations

from gaitkit.cli.htkargs import htk_command
from gaitkit.train.hcompv import HCompVOptions, run

__all__ = ["hcompv", "run_hcompv"]


def run_hcompv(argv, out=None) -> int:
    """Run HCompV with HTK's command line `argv` (without the tool name)."""
    return run(HCompVOptions.from_argv(argv), out)


@htk_command("hcompv", "HCompV", __doc__)
def hcompv(argv):
    run_hcompv(argv)
