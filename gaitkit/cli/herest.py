"""``gaitkit herest``: HERest's command line over :func:`gaitkit.train.herest.run`.

Usage: ``gaitkit herest [options] hmmList dataFiles...`` (or, with ``-p 0``,
``hmmList accFiles...``).  Switches as HERest: ``-c f`` forward-pass beam and
Gaussian-occupancy threshold (statistics where ``log gamma > -f``; 10), ``-m N`` minimum examples (3), ``-p N`` parallel mode
(N > 0: write the accumulators of this shard to ``-M``/HER<N>.acc and stop;
0: merge the accumulator files given and update), ``-s f`` statistics
file, ``-t f [i l]`` backward beam, ``-u tmvw`` what to update, ``-v f``
minimum variance (also turns variance flooring on), ``-w f`` mixture
weight floor (``f`` times MINMIX, 1e-5; the other weights scaled to sum to
one), ``-B`` binary output, ``-H`` model files, ``-I`` MLFs, ``-L`` label
directory, ``-X`` label extension, ``-M`` output directory, and the
standard ``-A -C -D -S -T``.  ``-h s`` is HTK's speaker name mask: HTK
uses it only for adaptation transforms, which gaitkit does not estimate
(``-u a`` is refused), so, as in HTK without them, the models are the same
with or without it.  States with mixtures are re-estimated component by
component (weights, means, covariances; ``-u tmvw``; a component whose
weight falls to MINMIX or below is defunct).  Refused by name: ``-d`` and
``-x`` (models are loaded from MMFs with ``-H``), ``-o`` (saved as MMFs in
``-M``), and ``-p`` with mixture models.

\b
Example:
gaitkit herest -C corpus/config/train.cfg -S corpus/lists/train.scp -I
    corpus/labels/steps.mlf -H models/hmm0/hmmdefs -M models/hmm1 models/models.list
"""
from __future__ import annotations

from gaitkit.cli.htkargs import htk_command
from gaitkit.train.herest import HERestOptions, run

__all__ = ["herest", "run_herest"]


def run_herest(argv, out=None) -> int:
    """Run HERest with HTK's command line `argv` (without the tool name)."""
    return run(HERestOptions.from_argv(argv), out)


@htk_command("herest", "HERest", __doc__)
def herest(argv):
    run_herest(argv)
