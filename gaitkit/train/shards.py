"""HERest's E-step over fixed shards of the training list.

HTK parallelises HERest by hand: each of N processes runs ``-p n`` on a
part of the data and saves its accumulators, and ``-p 0`` adds them up.
Here the same split is made by the library, so that an engine (in
process, or a Dask cluster: :mod:`gaitkit.recipe.cluster`) can run the
shards wherever it likes and the model stays the same bit for bit:

* the partition depends only on the corpus: consecutive utterances of
  the list, a new shard started when the current one holds at least
  ``shard_frames`` frames.  Never on the number of workers;
* every shard's statistics are collected by the same function
  (:func:`collect_shard`), with the BLAS thread limit the caller asks for;
* the shards' accumulators are added on the caller's side in shard order
  (:func:`reduce_in_order`), so the floating-point sums are formed in one
  fixed order whatever ran them.

The in-process path goes through the same shards, so ``--workers``,
``--scheduler`` and no engine at all write the same ``hmmdefs``.
"""
from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass

import numpy as np

from gaitkit.blas import current_threads, limit_threads
from gaitkit.errors import GaitkitError, HTKFormatError
from gaitkit.htk.param import parse_param, read_header, read_param
from gaitkit.htk.script import select_frames
from gaitkit.train.herest import MIN_LOG_FWD, MIN_LOG_OCC, UtteranceResult, collect
from gaitkit.train.stats import Accumulators

__all__ = ["Utterance", "ShardResult", "DEFAULT_SHARD_FRAMES", "partition", "utterances_of",
           "load_frames", "collect_shard", "reduce_in_order", "collect_sharded",
           "sharded_e_step"]

#: Frames per shard when nothing else is asked for: a few seconds of work
#: per task at 189 dimensions, full covariance (75 MB of frames).  A corpus
#: smaller than this is one shard, whose statistics are exactly those of
#: ``gaitkit herest`` on the whole list.
DEFAULT_SHARD_FRAMES = 50_000


@dataclass(frozen=True)
class Utterance:
    """One training file of HERest's list.

    Attributes
    ----------
    key : str
        The logical name (for labels and trace lines).
    path : str
        The parameter file, as the workers see it.
    names : tuple of str
        The model names of its label sequence.
    n_frames : int
        Its frame count (from the header).
    data : bytes or None
        The file's bytes, when they are shipped with the task
        (``--ship-data``) instead of read by the worker.
    start, end : int or None
        A script entry's frame range ``[start, end]`` (HTK's
        ``file[s,e]``), None for the whole file.
    """
    key: str
    path: str
    names: tuple
    n_frames: int
    data: bytes | None = None
    start: int | None = None
    end: int | None = None


@dataclass
class ShardResult:
    """What one shard gives back: its statistics and one result per utterance."""
    index: int
    accumulators: Accumulators
    results: list


def partition(utterances, shard_frames=DEFAULT_SHARD_FRAMES):
    """Split the training list into consecutive shards of about `shard_frames` frames.

    Parameters
    ----------
    utterances : sequence of Utterance
        In list order.
    shard_frames : int
        A shard is closed as soon as it holds at least this many frames.

    Returns
    -------
    list of tuple of Utterance
        Every utterance once, in order; no empty shard.
    """
    if int(shard_frames) < 1:
        raise GaitkitError(f"the shard size must be at least 1 frame, got {shard_frames}")
    shards, current, frames = [], [], 0
    for utt in utterances:
        current.append(utt)
        frames += utt.n_frames
        if frames >= shard_frames:
            shards.append(tuple(current))
            current, frames = [], 0
    if current:
        shards.append(tuple(current))
    return shards


def utterances_of(entries, *, ship_data=False):
    """:class:`Utterance` records for ``(key, path, names[, start, end])`` tuples.

    Only the headers are read (for the frame counts), unless `ship_data`,
    when each file's bytes are read once to travel with its task.
    """
    out = []
    for key, path, names, *frame_range in entries:
        start, end = frame_range if frame_range else (None, None)
        path = os.fspath(path)
        data = None
        try:
            if ship_data:
                with open(path, "rb") as f:
                    data = f.read()
                n_frames = parse_param(data, path=path).data.shape[0]
            else:
                n_frames = read_header(path).n_samples
        except OSError as exc:
            raise HTKFormatError(f"cannot read the parameter file: {exc.strerror}",
                                 path) from None
        if start is not None and end is not None:
            n_frames = end - start + 1
        out.append(Utterance(str(key), path, tuple(names), int(n_frames), data, start, end))
    return out


def load_frames(utt: Utterance) -> np.ndarray:
    """The frames of an utterance, from its shipped bytes or its file, as float64 (T, n)."""
    pf = parse_param(utt.data, path=utt.path) if utt.data is not None else read_param(utt.path)
    data = select_frames(pf.data, utt.start, utt.end, path=utt.path)
    return np.asarray(data, dtype=np.float64)


def collect_shard(model_set, shard, index=0, *, beam=None, min_log_fwd=MIN_LOG_FWD,
                  min_log_occ=MIN_LOG_OCC, threads=None, load=load_frames) -> ShardResult:
    """The E-step of HERest over one shard.

    Parameters
    ----------
    model_set : ModelSet
    shard : sequence of Utterance
    index : int
        The shard's place in the partition (given back).
    beam, min_log_fwd, min_log_occ
        As for :func:`gaitkit.train.herest.accumulate_utterance`.
    threads : int, optional
        The BLAS thread limit while collecting (:func:`gaitkit.blas.limit_threads`);
        None leaves the process's limit as it is.
    load : callable(Utterance) -> ndarray
        How an utterance's frames are read.

    Returns
    -------
    ShardResult
        Accumulators (flushed) and an :class:`UtteranceResult` per utterance.
    """
    vec_size = model_set.options.vec_size

    def frames_of_shard():
        for utt in shard:
            frames = load(utt)
            if frames.ndim != 2 or frames.shape[1] != vec_size:
                raise GaitkitError(f"HERest: {utt.path} has {frames.shape[-1]} dims, "
                                   f"the models {vec_size}")
            yield utt.key, frames, utt.names

    results = []
    with (limit_threads(threads) if threads is not None else contextlib.nullcontext()):
        # HERest's own E-step: a one-shard partition is exactly its result
        acc = collect(model_set, frames_of_shard(), beam=beam, min_log_fwd=min_log_fwd,
                      min_log_occ=min_log_occ,
                      on_utterance=lambda key, res: results.append(res))
    return ShardResult(index, acc, results)


def reduce_in_order(model_set, shard_results):
    """Add the shards' accumulators in shard order.

    Parameters
    ----------
    model_set : ModelSet
        For the zero accumulators of an empty list.
    shard_results : sequence of ShardResult
        In any order; they are sorted by index first.

    Returns
    -------
    (Accumulators, list of UtteranceResult)
        The sum, and the utterance results in list order.
    """
    ordered = sorted(shard_results, key=lambda r: r.index)
    if [r.index for r in ordered] != list(range(len(ordered))):
        raise GaitkitError(f"shard results {[r.index for r in ordered]} are not one per shard")
    total = Accumulators.zeros(model_set)
    results: list[UtteranceResult] = []
    for r in ordered:
        total = total + r.accumulators
        results.extend(r.results)
    return total, results


def collect_sharded(model_set, utterances, engine=None, *, shard_frames=DEFAULT_SHARD_FRAMES,
                    threads=None, progress=None, **options):
    """HERest's E-step over a training list, shard by shard, on an engine.

    Parameters
    ----------
    model_set : ModelSet
    utterances : sequence of Utterance
    engine : object with ``map(fn, items, shared=..., label=..., progress=...)``, optional
        Where the shards run (:mod:`gaitkit.recipe.cluster`); in this
        process, one shard after another, when None.
    shard_frames : int
    threads : int, optional
        BLAS threads per shard task; default: on an engine, this process's
        limit (so workers sum as the client would), here, unchanged.
    progress : callable(done, total), optional
    **options
        ``beam``, ``min_log_fwd``, ``min_log_occ``.

    Returns
    -------
    (Accumulators, list of UtteranceResult)
    """
    shards = partition(utterances, shard_frames)
    tasks = list(enumerate(shards))
    if engine is None:
        parts = []
        for k, (index, shard) in enumerate(tasks):
            parts.append(collect_shard(model_set, shard, index, threads=threads, **options))
            if progress is not None:
                progress(k + 1, len(tasks))
    else:
        threads = current_threads() if threads is None else threads
        parts = engine.map(_shard_task, tasks, shared=(model_set, threads, options),
                           label="HERest shards", progress=progress)
    return reduce_in_order(model_set, parts)


def _shard_task(model_set, threads, options, task):
    index, shard = task
    return collect_shard(model_set, shard, index, threads=threads, **options)


def sharded_e_step(model_set, items, *, engine=None, shard_frames=DEFAULT_SHARD_FRAMES,
                   ship_data=False, threads=None, progress=None, **options):
    """HERest's E-step over fixed shards, in the form :func:`gaitkit.train.herest.run` takes.

    Parameters
    ----------
    model_set : ModelSet
    items : sequence of (logical, physical, names, start, end)
    engine, shard_frames, threads, progress
        As for :func:`collect_sharded`.
    ship_data : bool
        Send each file's bytes with its task instead of letting the
        worker read the path.
    **options
        ``beam``, ``min_log_fwd``, ``min_log_occ``.

    Returns
    -------
    (Accumulators, list of UtteranceResult)
    """
    utts = utterances_of(items, ship_data=ship_data)
    return collect_sharded(model_set, utts, engine, shard_frames=shard_frames,
                           threads=threads, progress=progress, **options)

