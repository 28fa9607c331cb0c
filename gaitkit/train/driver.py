"""What the trainer tool drivers (HCompV, HInit, HRest, HERest) share.

Their options' common switches (:class:`TrainOptions`: ``-B -H -I -L -M
-X``; :class:`PrototypeOptions` adds ``hmm dataFiles...``), the start of a
run of ``tool [options] hmm dataFiles...`` (:func:`start_prototype_run`:
session, ``-M`` check, the ``-H`` files and the model), the segments of one
label, and HTK's model summary and trace lines.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from gaitkit.errors import GaitkitError, UsageError
from gaitkit.htk.args import ToolOptions, flag, positional, switch
from gaitkit.htk.macrofiles import MacroFiles
from gaitkit.htk.session import LabelSource, Session, data_files, frames_of
from gaitkit.train.covariance import check_positive_definite
from gaitkit.train.segments import extract_segments
from gaitkit.train.stats import parse_update_flags

__all__ = ["TrainOptions", "PrototypeOptions", "update_flags_switch", "check_out_dir",
           "check_covariances", "PrototypeRun", "start_prototype_run", "load_segments",
           "model_summary", "flag_words", "say_regularised", "record_iteration",
           "finish_estimation"]


def _update_flags(value, tool):
    return parse_update_flags(value, tool)


def _flags_text(flags):
    return ["".join(c for c in "tmvw" if c in flags)]


def update_flags_switch(default: str):
    """The ``-u tmvw`` field: a set of letters, `default` without the switch."""
    return switch("u", frozenset(default), help="update flags tmvw", convert=_update_flags,
                  to_text=_flags_text)


@dataclass(frozen=True, kw_only=True)
class TrainOptions(ToolOptions):
    """The file switches of every trainer: ``-B -H -I -L -M -X``.

    Attributes
    ----------
    binary : bool
        ``-B``: save the models in binary.
    macro_files : tuple of str
        ``-H`` files, in order.
    mlfs : tuple of str
        ``-I`` master label files.
    label_dir : str, optional
        ``-L``.
    out_dir : str, optional
        ``-M``: where the models are saved (None: over the inputs).
    label_ext : str, optional
        ``-X`` (None: ``lab``).
    """
    binary: bool = flag("B", "save models in binary")
    macro_files: tuple = switch("H", (), repeat=True, help="load macro file")
    mlfs: tuple = switch("I", (), repeat=True, help="load master label file")
    label_dir: str | None = switch("L", help="label file directory")
    out_dir: str | None = switch("M", help="output directory")
    label_ext: str | None = switch("X", help="label file extension")

    def labels(self) -> LabelSource:
        """The label lookup of ``-I``, ``-L`` and ``-X``."""
        return LabelSource(self.mlfs, self.label_dir, self.label_ext)


@dataclass(frozen=True, kw_only=True)
class PrototypeOptions(TrainOptions):
    """``tool [options] hmm dataFiles...`` (HCompV, HInit, HRest).

    Attributes
    ----------
    model : str
        The prototype (or initialised model) file.
    data_files : tuple of str
        Data files after those of the ``-S`` scripts.
    """
    MIN_POSITIONAL = 1
    model: str = positional()
    data_files: tuple = positional(rest=True)


def check_out_dir(out_dir, tool):
    """`out_dir` (``-M``) when it is None or an existing folder."""
    if out_dir is not None and not os.path.isdir(out_dir):
        raise GaitkitError(f"{tool}: output directory {out_dir} does not exist (-M)")
    return out_dir


def check_covariances(files: MacroFiles, tool) -> None:
    """Stop with an error naming model, state and file if a full covariance
    read cannot be scored (not positive definite)."""
    check_positive_definite(files.model_set, tool, describe=files.source_of)


class PrototypeRun(NamedTuple):
    """The start of a run of ``tool [options] hmm dataFiles...`` (HCompV, HInit, HRest)."""
    options: PrototypeOptions
    session: Session
    files: MacroFiles

    def save_renamed(self, model_name, new_name=None, *, only=None):
        """Save the models into ``-M``, `model_name` renamed `new_name` (``-o``).

        With a new name the model file is written under that name.  `only`
        as :meth:`MacroFiles.save`.
        """
        opts = self.options
        rename = {}
        if new_name:
            self.files.rename_model(model_name, new_name)
            rename[opts.model] = new_name
        self.files.save(opts.out_dir, binary=opts.binary, rename=rename, only=only)
        if self.session.trace:
            self.session.say(f"Output written to directory "
                             f"{opts.out_dir if opts.out_dir else os.curdir}")


def start_prototype_run(options: PrototypeOptions, out=None) -> PrototypeRun:
    """Open the session, check ``-M`` and load the ``-H`` files and the model.

    Parameters
    ----------
    options : PrototypeOptions
    out : file, optional
        Where the trace goes (standard output).
    """
    if options.model is None:
        raise UsageError(f"{options.TOOL}: no model file given; usage: {options.USAGE}")
    session = Session(options, out)
    check_out_dir(options.out_dir, options.TOOL)
    files = MacroFiles(options.macro_files, extra=[options.model])
    return PrototypeRun(options, session, files)


def load_segments(options: TrainOptions, files, hmm, label, tool):
    """Segments labelled `label` (None: whole files) of every data file.

    `files` are the data files after the ``-S`` scripts' ones.
    """
    entries = data_files(options.scripts, files)
    if not entries:
        raise GaitkitError(f"{tool}: no data files (-S or arguments)")
    source = options.labels() if label is not None else None
    e = len(hmm.states)
    segs = []
    for entry in entries:
        frames, samp_period = frames_of(entry)
        if frames.shape[1] != hmm.states[0].streams[0].mixtures[0].gaussian.dim:
            raise GaitkitError(f"{tool}: {entry.physical} has {frames.shape[1]} dims, the "
                               f"model {hmm.states[0].gaussian.dim}")
        labels = source.transcription(entry).labels if source is not None else []
        segs += extract_segments(frames, labels, label, samp_period, e)
    return segs


def model_summary(sess, verb, path, hmm, ms, label, lines):
    """HTK's model summary at the start of HInit/HRest (-T 1)."""
    e = len(hmm.states)
    width = ms.options.vec_size
    sess.say(f"{verb} HMM {path} . . . ")
    sess.say(" States   : " + "".join(f"{k:3d}" for k in range(2, e + 2)) + " (width)")
    sess.say(" Mixes  s1: " + "".join(f"{len(s.streams[0].mixtures):3d}" for s in hmm.states)
             + f" ( {width}  )")
    sess.say(f" ( {width}  )")
    sess.say(" Num Using: " + "".join(f"{0:3d}" for _ in hmm.states))
    sess.say(f" Parm Kind:  {ms.options.parm_kind}")
    sess.say(" Number of owners = 1")
    sess.say(f" SegLab   :  {label if label is not None else 'NONE'}")
    for line in lines:
        sess.say(line)
    sess.say("")
    sess.say(" - system is PLAIN")


def flag_words(flags, style):
    """The update flags in words, as HInit (``style="hinit"``) or HRest prints them."""
    if style == "hinit":
        names = (("m", "Means"), ("v", "Variances"), ("w", "MixWeights/DProbs"),
                 ("t", "TransProbs"))
    else:
        names = (("t", "Transitions"), ("m", "Means"), ("v", "Variances"),
                 ("w", "MixWeights"))
    words = "".join(f"{n} " for k, n in names if k in flags)
    return words.rstrip() if style == "hinit" else words


def say_regularised(sess, regularised):
    """One line for each full covariance regularised in training, with its ``lambda``.

    `regularised` holds ``(where, lambda)`` pairs (``result.regularised`` of
    HInit and HRest).
    """
    for where, ridge in regularised:
        sess.say(f" {where}: covariance regularised to stay positive definite when written "
                 f"(lambda = {ridge:g})")


def record_iteration(result, it, new_p, used, old_p, epsilon, say) -> bool:
    """HRest's line for iteration `it`, and its stopping test.

    The change is taken in single precision, as HTK keeps the average, so
    the iteration HRest stops at is HTK's.

    Parameters
    ----------
    result
        Gets ``changes``, ``avg_log_probs`` and ``n_used`` appended/set.
    new_p, old_p : float or None
        This and the previous iteration's average log probability per frame.
    used : int
        Segments used.
    say : callable(str)

    Returns
    -------
    bool
        Whether the change fell below `epsilon`.
    """
    line = f"Ave LogProb at iter {it} = {new_p:10.5f} using {used} examples"
    converged = False
    if old_p is not None:
        delta = float(np.float32(np.float32(new_p) - np.float32(old_p)))
        result.changes.append(delta)
        converged = abs(delta) < epsilon
        line += f"  change = {delta:10.5f}"
    say(line)
    result.avg_log_probs.append(new_p)
    result.n_used = used
    return converged


def finish_estimation(result, converged, it, say):
    """HInit's and HRest's last trace line; `result` gets the verdict and
    the iteration count.

    Returns
    -------
    result
    """
    result.converged = converged
    result.iterations = it
    say(f"Estimation {'converged' if converged else 'aborted'} at iteration {it}")
    return result
