"""HCompV: the global mean and covariance of the data, flat start, vFloors.

HCompV sums the frames (of the whole files, or of the segments with a
given label) in float64; the mean is ``sum x / N``, the covariance the ML
estimate ``sum x x^T / N - mean mean^T`` (its diagonal for a diagonal
prototype).  Every emitting state of the prototype gets the covariance
(and with ``-m`` the mean); ``-f f`` also gives the variance floor macro
``~v varFloor1 = f x`` the variances (the diagonal for full covariance).
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from gaitkit.errors import GaitkitError
from gaitkit.fileio import atomic_write
from gaitkit.htk.args import flag, switch
from gaitkit.htk.session import data_files, frames_of
from gaitkit.train.driver import PrototypeOptions, start_prototype_run
from gaitkit.train.segments import extract_segments
from gaitkit.train.update import invert_covariance

__all__ = ["GlobalStats", "global_stats", "flat_start", "write_var_floor", "HCompVOptions",
           "run"]


@dataclass
class GlobalStats:
    """Sums of the frames: count, ``sum x``, ``sum x x^T``.  Addable."""
    n_frames: int
    sum_x: np.ndarray
    sum_xx: np.ndarray

    def __add__(self, other):
        return GlobalStats(self.n_frames + other.n_frames, self.sum_x + other.sum_x,
                           self.sum_xx + other.sum_xx)

    @property
    def mean(self) -> np.ndarray:
        return self.sum_x / self.n_frames

    @property
    def covariance(self) -> np.ndarray:
        m = self.mean
        c = self.sum_xx / self.n_frames - np.outer(m, m)
        return 0.5 * (c + c.T)


def global_stats(frame_blocks, dim) -> GlobalStats:
    """Accumulate :class:`GlobalStats` over blocks of frames, each (T, dim)."""
    n, sx, sxx = 0, np.zeros(dim), np.zeros((dim, dim))
    for x in frame_blocks:
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != dim:
            raise GaitkitError(f"frames have shape {x.shape}; the prototype has {dim} dims")
        n += x.shape[0]
        sx += x.sum(axis=0)
        sxx += x.T @ x
    if n == 0:
        raise GaitkitError("HCompV: no frames to accumulate")
    return GlobalStats(n, sx, sxx)


def flat_start(model_set, stats: GlobalStats, *, update_means=True):
    """Put the global mean/covariance into every emitting state (in place).

    Returns
    -------
    ridge : float
        The regularisation needed to invert a singular full covariance (0 if none).
    """
    cov = stats.covariance
    mean = stats.mean
    var = np.diag(cov).copy()
    if np.any(var <= 0):
        raise GaitkitError(f"HCompV: {int(np.sum(var <= 0))} dimension(s) have zero "
                           "variance (constant data); cannot build a prototype")
    inv, ridge = (None, 0.0)
    if model_set.options.cov_kind == "FULLC":
        inv, ridge = invert_covariance(cov)
    for hmm in model_set:
        for state in hmm.states:
            for stream in state.streams:
                for mix in stream.mixtures:
                    g = mix.gaussian
                    if update_means:
                        g.mean = mean.copy()
                    if g.is_full:
                        g.inv_covar = inv.copy()
                    else:
                        g.variance = var.copy()
                    g.gconst = None
                    g.gconst = g.compute_gconst()
    return ridge


def write_var_floor(path, floor, name="varFloor1") -> None:
    """Write HCompV's ``vFloors`` file (``~v varFloor1`` / ``<Variance> n``)."""
    floor = np.asarray(floor, dtype=np.float64)
    with atomic_write(path, "w") as f:
        f.write(f"~v {name}\n<Variance> {floor.size}\n")
        f.write("".join(f" {v:e}" for v in floor) + "\n")


# ---------------------------------------------------------------- the tool

@dataclass(frozen=True, kw_only=True)
class HCompVOptions(PrototypeOptions):
    """HCompV's options: ``hcompv [options] hmm dataFiles...``.

    Attributes
    ----------
    var_floor_scale : float, optional
        ``-f f``: also write ``vFloors`` (``~v varFloor1`` = f x the global
        variances).
    segment_label : str, optional
        ``-l s``: only the segments with this label (with ``-I -L -X``).
    update_means : bool
        ``-m``: update the means too.
    output_name : str, optional
        ``-o s``: the output model's name.
    """
    TOOL = "HCompV"
    USAGE = "hcompv [options] hmm dataFiles..."
    var_floor_scale: float | None = switch("f", types=(float,), low=0.0,
                                           help="write variance floors f x variance")
    segment_label: str | None = switch("l", help="segment label")
    update_means: bool = flag("m", "update the means")
    output_name: str | None = switch("o", help="output model name")


def run(options: HCompVOptions, out=None) -> int:
    """Run HCompV: flat start of the prototype, and ``vFloors`` with ``-f``.

    Parameters
    ----------
    options : HCompVOptions
    out : file, optional
        Where the trace goes (standard output).

    Returns
    -------
    int
        0.
    """
    run_ = start_prototype_run(options, out)
    sess, files = run_.session, run_.files
    ms = files.model_set
    label = options.segment_label
    out_dir = options.out_dir
    entries = data_files(options.scripts, options.data_files)
    if not entries:
        raise GaitkitError("HCompV: no data files (-S or arguments)")
    source = options.labels() if label is not None else None
    if sess.trace:
        sess.say("Calculating Fixed Variance")
        sess.say(f"  HMM Prototype: {options.model}")
        sess.say(f"  Segment Label: {label if label else 'None'}")
        sess.say(f"  Num Streams  : {len(ms.options.stream_widths)}")
        sess.say(f"  UpdatingMeans: {'Yes' if options.update_means else 'No'}")
        sess.say(f"  Target Direct: {out_dir if out_dir else os.curdir}")

    def blocks():
        for entry in entries:
            frames, samp_period = frames_of(entry)
            if source is None:
                yield frames
            else:
                yield from extract_segments(frames, source.transcription(entry).labels,
                                            label, samp_period, 1)

    stats = global_stats(blocks(), ms.options.vec_size)
    if sess.trace:
        sess.say(f"{stats.n_frames} speech frames accumulated for stream 1")
        sess.say("Updating HMM Means and Covariances")
    ridge = flat_start(ms, stats, update_means=options.update_means)
    if ridge:
        sess.say(f" global covariance regularised to stay positive definite when written "
                 f"(lambda = {ridge:g})")
    run_.save_renamed(list(ms.hmms)[-1], options.output_name, only=[len(files.paths) - 1])
    if options.var_floor_scale is not None:
        floor = options.var_floor_scale * stats.covariance.diagonal()
        target = os.path.join(out_dir or os.curdir, "vFloors")
        write_var_floor(target, floor)
        if sess.trace:
            sess.say(f"Var floor macros output to file {target}")
    sess.finish()
    return 0
