"""``gaitkit hrest``: HRest's command line over :func:`gaitkit.train.hrest.run`.

Usage: ``gaitkit hrest [options] hmm dataFiles...``.  Switches as HRest:
``-e f`` convergence epsilon (1e-4), ``-i N`` maximum iterations (20),
``-l s`` segment label, ``-m N`` minimum number of segments (3), ``-u
tmvw`` (``w``: the weights of mixture states), ``-v f`` minimum variance
(0; a ``~v varFloor1`` macro replaces it), ``-w f`` mixture weight floor
(``f`` times MINMIX, 1e-5; the other weights scaled to sum to one; 0),
``-g f`` (HTS) write a state-duration model (one state, one
one-dimensional stream per emitting state: mean and variance of its
duration in frames), ``-B``, ``-H``, ``-I``, ``-L``, ``-X``, ``-M`` and
the standard ``-A -C -D -S -T``.

\b
Example:
gaitkit hrest -C corpus/config/train.cfg -S corpus/lists/train.scp -I
    corpus/labels/steps.mlf -H models/hcompv/macros -l L -M models/hrest models/hinit/L
"""
from __future__ import annotations

from gaitkit.cli.htkargs import htk_command
from gaitkit.train.hrest import HRestOptions, run

__all__ = ["hrest", "run_hrest"]


def run_hrest(argv, out=None) -> int:
    """Run HRest with HTK's command line `argv` (without the tool name)."""
    return run(HRestOptions.from_argv(argv), out)


@htk_command("hrest", "HRest", __doc__)
def hrest(argv):
    run_hrest(argv)
