"""``gaitkit hresults``: HResults' command line over :func:`gaitkit.decode.results.run`.

``gaitkit hresults [options] labelList recFiles...``

Each recognised file (an MLF's entries, or label files) is matched with its
reference through ``-I mlf`` / ``-L dir`` / ``-X ext`` (HTK's lookup of the
rec file name with the extension replaced), the label sequences aligned by
dynamic programming, and the statistics printed as HResults prints them.

Switches: ``-I mlf`` (repeatable), ``-L dir``, ``-X ext`` (``lab``),
``-e s t`` (label t counts as s; repeatable), ``-c`` (ignore case), ``-f``
(per-file results), ``-n`` (NIST alignment), ``-p`` (confusion matrix),
``-t`` (aligned transcriptions of files with errors), ``-z s`` (null class
name, ``???``), ``-a s`` / ``-b s`` (the SENT / WORD names), and the
standard ``-A -C -D -S -T -V``.
"""
from __future__ import annotations

from gaitkit.cli.htkargs import htk_command
from gaitkit.decode.results import HResultsOptions, run

__all__ = ["hresults", "run_hresults"]


def run_hresults(argv, out=None) -> int:
    """Run HResults with HTK's command line `argv` (without the tool name)."""
    return run(HResultsOptions.from_argv(argv), out)


@htk_command("hresults", "HResults", __doc__)
def hresults(argv):
    run_hresults(argv)
