"""``gaitkit hvite``: HVite's command line over :func:`gaitkit.decode.hvite.run`.

``gaitkit hvite [options] dictFile hmmList dataFiles...``

Switches (as HVite's): ``-H mmf`` (repeatable), ``-S scp``, ``-w wdnet``
(recognise with a word network), ``-a`` (align to the label files found
through ``-I mlf`` / ``-L dir`` / ``-X ext``), ``-i mlf`` (write an MLF),
``-l dir`` (label output directory), ``-y ext`` (output extension,
``rec``), ``-f`` (state-level output), ``-m`` (model-level output),
``-o NSCTWM`` (output formatting), ``-t f [i l]`` (beam), ``-p f`` (word
insertion log penalty), ``-s f`` (word-network score scale), and the
standard ``-A -C -D -S -T -V``.

Output is HVite's: entries named after the data files with the extension
replaced (``"param/USER_D_A/<take>.rec"``), lines ``start end label
score``; with ``-f`` one line per state (``L[2]``) with the word on the
first state of each word.
"""
from __future__ import annotations

from gaitkit.cli.htkargs import htk_command
from gaitkit.decode.hvite import HViteOptions, run

__all__ = ["hvite", "run_hvite"]


def run_hvite(argv, out=None) -> int:
    """Run HVite with HTK's command line `argv` (without the tool name)."""
    return run(HViteOptions.from_argv(argv), out)


@htk_command("hvite", "HVite", __doc__)
def hvite(argv):
    run_hvite(argv)
