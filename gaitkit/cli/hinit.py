"""``gaitkit hinit``: HInit's command line over :func:`gaitkit.train.hinit.run`.

Usage: ``gaitkit hinit [options] hmm dataFiles...``.  Switches as HInit:
``-e f`` convergence epsilon (1e-4), ``-i N`` maximum iterations (20),
``-l s`` the label whose segments are used (default whole files), ``-m N``
minimum number of segments (3), ``-n`` update the loaded model without
uniform segmentation, ``-o s`` output model name, ``-u tmvw`` what to update,
``-v f`` minimum variance (1e-2; a ``~v varFloor1`` macro replaces it),
``-w f`` mixture weight floor (``f`` times MINMIX, 1e-5; the other weights
scaled to sum to one; 0), ``-B`` binary output, ``-H`` macro files, ``-I`` MLFs, ``-L`` label
directory, ``-X`` label extension, ``-M`` output directory, and the
standard ``-A -C -D -S -T``.

States with several mixture components are trained as HTK's HInit does:
the uniform segmentation's frames of a state are split into one cluster
per component by HTK's linear k-means (weights from the cluster sizes),
then each Viterbi iteration gives every frame to its state's most likely
component and re-estimates weights (``w``), means and covariances of each
component (``-u tmvw``); a component that gets no frame keeps its mean and
covariance and gets weight 0.  A full-covariance component with no more
frames than dimensions stops the run with an error (so does HTK's HInit).

For full covariance, a covariance that is singular, or too badly
conditioned for its inverse to stay positive definite once written to an
MMF (7 significant digits, or float32), is regularised by adding a
multiple ``lambda`` (1e-6, 2e-6, 5e-6, 1e-5, ... 100) of the variance
floor to its diagonal until the inverse's written margin reaches
``max(1, 11.5 / sqrt(n))`` (see :mod:`gaitkit.train.covariance`); e.g.
189 dimensions and a few hundred frames per state, where HTK's float32
Cholesky fails.  Each such state is
reported with its ``lambda`` and a ``GaitkitWarning`` (HTK stops with an
error instead).  With ``-n`` (or without ``v`` in ``-u``) the loaded
covariances are used as they are, and one that is not positive definite
stops the run with an error naming the model, state and file.

\b
Example:
gaitkit hinit -C corpus/config/train.cfg -S corpus/lists/train.scp -I
    corpus/labels/steps.mlf -H models/hcompv/macros -l L -o L -M models/hinit models/proto
"""
from __future__ import annotations

from gaitkit.cli.htkargs import htk_command
from gaitkit.train.hinit import HInitOptions, run

__all__ = ["hinit", "run_hinit"]


def run_hinit(argv, out=None) -> int:
    """Run HInit with HTK's command line `argv` (without the tool name)."""
    return run(HInitOptions.from_argv(argv), out)


@htk_command("hinit", "HInit", __doc__)
def hinit(argv):
    run_hinit(argv)
