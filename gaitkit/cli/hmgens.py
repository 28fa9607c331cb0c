"""``gaitkit hmgens``: HTS's HMGenS command line over :func:`gaitkit.synth.hmgens.run`.

``gaitkit hmgens [options] hmmList [dmList] labFiles...``

Switches (as HMGenS's): ``-s`` (durations from a state-level alignment;
then no ``dmList``), ``-N mmf`` (duration models; positional ``dmList``
follows ``hmmList``), ``-c 0`` (generation type: only 0, Cholesky with
state and mixture sequences given), ``-f f`` (frame period in 100 ns,
default 50000 = 5 ms), ``-H mmf`` (repeatable), ``-I mlf`` (repeatable),
``-L dir`` / ``-X ext`` (label directory and extension, default ``lab``),
``-M dir`` (output directory), ``-B`` (binary output), ``-p`` (also write
the pdf sequence ``<ext>_pdf``), and the standard ``-A -C -D -S -T -V``
(``-S`` lists label files).

Configuration (``-C``): ``PDFSTRSIZE``, ``PDFSTRORDER``, ``PDFSTREXT``,
``WINFN``, ``WINDIR``, ``WINEXT``; ``SAVEBINARY``, ``OUTPDF``,
``STATEALIGN`` as in HMGenS.

gaitkit extension: with neither ``-s`` nor ``-N`` the state durations are
the expected durations of the transition matrices (``1 / (1 - a_ii)``) and
the positional arguments are ``hmmList labFiles...``.
"""
from __future__ import annotations

from gaitkit.cli.htkargs import htk_command
from gaitkit.synth.hmgens import HMGenSOptions, run

__all__ = ["hmgens", "run_hmgens"]


def run_hmgens(argv, out=None) -> int:
    """Run HMGenS with HTK's command line `argv` (without the tool name)."""
    return run(HMGenSOptions.from_argv(argv), out)


@htk_command("hmgens", "HMGenS", __doc__)
def hmgens(argv):
    run_hmgens(argv)
