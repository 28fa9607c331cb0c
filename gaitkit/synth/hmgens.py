"""HMGenS: parameter generation from a model set and label files (HTS).

The steps, as HTS 2.3's HMGenS with ``-c 0`` (state and mixture
sequences given, Cholesky MLPG):

1. **State sequence and durations** per label, from one of
   * a state-level alignment (``-s``; HVite ``-f`` output, state labels
     ``L[2]`` with the model name as auxiliary label on a model's first
     state): ``duration = (int)(end / f + 0.5) - frames so far``, ``f`` the
     frame period (``-f``, default 50000 = 5 ms: quirk 12);
   * HTS duration models (``-N``): a one-state model per HMM whose stream
     ``k`` is the duration of emitting state ``k + 1``: ``duration =
     max(1, (int)(mean + 0.5))``; the state sequence is the most likely
     path of the transition matrix without self loops;
   * (gaitkit) the transition matrices: the expected duration
     ``1 / (1 - a_ii)`` of each state on that same path, rounded the same
     way.
2. **Per-frame pdfs**: each frame gets its state's Gaussian (per stream
   the mixture component of largest weight) over every *PdfStream* (a
   group of HMM streams generated together: config ``PDFSTRSIZE``,
   ``PDFSTRORDER`` = statics, ``PDFSTREXT``, ``WINFN``/``WINDIR``/``WINEXT``).
   As in HTS the inverse variances and weighted means are held in float32.
3. **MLPG** with HMGenS's edge rule (:mod:`gaitkit.synth.mlpg`), solved in
   float64, stored as float32.
4. **Output**: ``<name>.<ext>`` per PdfStream (text ``%e`` per value, one
   frame per line, or ``-B`` raw big-endian float32 without header),
   ``<ext>_pdf`` with ``-p`` (per frame the weighted means then the
   precisions; full covariance: the lower triangle rows), and ``.dur``
   (state durations, only when durations come from models).
"""
from __future__ import annotations

import math
import os
import re
import sys
from dataclasses import dataclass, field

import numpy as np

from gaitkit.errors import GaitkitError, HTKFormatError, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk.args import ToolOptions, flag, positional, switch
from gaitkit.htk.config import read_config
from gaitkit.htk.hmmlist import read_hmm_list
from gaitkit.htk.label import find_labels, label_file_name, read_mlf
from gaitkit.htk.mmf import read_mmf
from gaitkit.htk.script import read_script
from gaitkit.synth.mlpg import MLPGSystem
from gaitkit.synth.windows import read_window

__all__ = ["PdfStream", "ModelSegment", "Generation", "pdf_streams_from_config",
           "durations_from_alignment", "durations_from_models", "durations_from_transitions",
           "best_state_path", "generate", "write_parameters", "write_pdfs", "write_durations",
           "DEFAULT_FRAME_PERIOD", "HMGenSOptions", "run"]

#: HMGenS's default ``-f``: 50000 x 100 ns = 5 ms (quirk 12).
DEFAULT_FRAME_PERIOD = 50000


@dataclass(frozen=True)
class PdfStream:
    """HMM streams generated together.

    Attributes
    ----------
    streams : tuple of int
        0-based HMM stream indices.
    order : int
        Number of static dimensions (``PDFSTRORDER``).
    ext : str
        Output file extension (``PDFSTREXT``; HTS's default ``gen``).
    windows : tuple of Window
    window_files : tuple of str
        The window file names (for the trace).
    """
    streams: tuple
    order: int
    ext: str
    windows: tuple
    window_files: tuple = ()


@dataclass
class ModelSegment:
    """One model instance of the label sequence with its states.

    Attributes
    ----------
    name : str
        Model name.
    states : list of int
        HTK state numbers (2 .. N-1) in the order visited.
    durations : list of int, frames
    duration_means : list of float or None
        The duration models' means (for ``.dur``), when durations came from them.
    """
    name: str
    states: list
    durations: list
    duration_means: list | None = None

    @property
    def n_frames(self) -> int:
        return int(sum(self.durations))


@dataclass
class Generation:
    """The result of :func:`generate` for one utterance.

    Attributes
    ----------
    segments : list of ModelSegment
    parameters : list of ndarray, shape (T, order), float32
        Generated statics per PdfStream.
    weighted_means : list of ndarray, shape (T, K), float32
        ``P mu`` per frame with dropped rows zeroed (``.par_pdf``).
    precisions : list of ndarray, shape (T, K) or (T, K, K), float32
    log_prob : float
        Sum over frames of the log output probability of the generated
        observations (windows applied to the generated statics, terms
        outside the utterance left out): HMGenS's ``Average LogP`` times T.
    """
    segments: list
    parameters: list
    weighted_means: list
    precisions: list
    log_prob: float = 0.0
    frame_states: list = field(default_factory=list)

    @property
    def n_frames(self) -> int:
        return int(sum(s.n_frames for s in self.segments))


# ------------------------------------------------------------------ config

def _parse_vec(text, kind, key, entry):
    """HTK's ``IntVec n a b ...`` / ``StrVec n a b ...`` config values."""
    toks = text.split()
    where = {} if entry is None else dict(path=entry.path, line=entry.line, column=entry.column)
    if len(toks) < 2 or toks[0] != kind:
        raise HTKFormatError(f"{key} = {text!r}: expected '{kind} n value...'", where.get("path"),
                             line=where.get("line"), column=where.get("column"))
    try:
        n = int(toks[1])
    except ValueError:
        raise HTKFormatError(f"{key} = {text!r}: the count {toks[1]!r} is not an integer",
                             where.get("path"), line=where.get("line"),
                             column=where.get("column")) from None
    vals = toks[2:2 + n]
    if len(vals) != n:
        raise HTKFormatError(f"{key} = {text!r}: announces {n} values, has {len(vals)}",
                             where.get("path"), line=where.get("line"), column=where.get("column"))
    if kind == "IntVec":
        try:
            return [int(v) for v in vals], toks[2 + n:]
        except ValueError:
            raise HTKFormatError(f"{key} = {text!r}: values must be integers", where.get("path"),
                                 line=where.get("line"), column=where.get("column")) from None
    return vals, toks[2 + n:]


def _entry(config, key):
    try:
        return config.entry(key)
    except (KeyError, AttributeError):
        return None


def _window_path(name, win_dir, win_ext):
    """HTK's MakeFN for a window file: directory and extension replaced."""
    base = name.rsplit("/", 1)[-1] if win_dir else name
    path = (win_dir.rstrip("/") + "/" + base) if win_dir else base
    if win_ext:
        dot = path.rfind(".")
        if dot > path.rfind("/"):
            path = path[:dot]
        path += "." + win_ext
    return path


def pdf_streams_from_config(config, stream_widths, *, base_dir=None) -> list:
    """The PdfStreams of HMGenS's configuration.

    Parameters
    ----------
    config : gaitkit.htk.config.Config or None
        ``PDFSTRSIZE``, ``PDFSTRORDER``, ``PDFSTREXT``, ``WINFN`` (one
        ``StrVec`` per PdfStream, concatenated), ``WINDIR``, ``WINEXT``.
    stream_widths : sequence of int
        The model set's stream widths.
    base_dir : str, optional
        Directory window paths are relative to (default: the current one).

    Raises
    ------
    HTKFormatError, UsageError
        Malformed vectors; orders or window counts that do not fit the
        stream widths (HTS's CheckGenSetUp checks).
    """
    get = (lambda k: None) if config is None else (lambda k: config.get_str(k, None))
    widths = list(stream_widths)
    n_str = get("PDFSTRSIZE")
    sizes = (_parse_vec(n_str, "IntVec", "PDFSTRSIZE", _entry(config, "PDFSTRSIZE"))[0]
             if n_str else [1] * len(widths))
    if sum(sizes) != len(widths):
        raise UsageError(f"PDFSTRSIZE {sizes} covers {sum(sizes)} streams, the models have "
                         f"{len(widths)}")
    o_str = get("PDFSTRORDER")
    orders = (_parse_vec(o_str, "IntVec", "PDFSTRORDER", _entry(config, "PDFSTRORDER"))[0]
              if o_str else [1] * len(sizes))
    e_str = get("PDFSTREXT")
    exts = (_parse_vec(e_str, "StrVec", "PDFSTREXT", _entry(config, "PDFSTREXT"))[0]
            if e_str else ["gen"] * len(sizes))
    w_str = get("WINFN")
    if not w_str:
        raise UsageError("HMGenS: window file names are not specified (config WINFN)")
    win_lists, rest = [], w_str
    while rest and len(win_lists) < len(sizes):
        names, tail = _parse_vec(" ".join(rest) if isinstance(rest, list) else rest, "StrVec",
                                 "WINFN", _entry(config, "WINFN"))
        win_lists.append(names)
        rest = tail
    if len(orders) < len(sizes) or len(exts) < len(sizes) or len(win_lists) < len(sizes):
        raise UsageError(f"HMGenS: {len(sizes)} PdfStreams but {len(orders)} orders, "
                         f"{len(exts)} extensions, {len(win_lists)} window lists")
    win_dir, win_ext = get("WINDIR"), get("WINEXT")
    out, first = [], 0
    for p, size in enumerate(sizes):
        streams = tuple(range(first, first + size))
        first += size
        v_size = sum(widths[s] for s in streams)
        order = orders[p]
        if order < 1 or order > v_size:
            raise UsageError(f"HMGenS: order of PdfStream {p + 1} should be within 1--{v_size}, "
                             f"got {order}")
        files = tuple(_window_path(n, win_dir, win_ext) for n in win_lists[p])
        if len(files) * order != v_size:
            raise UsageError(f"HMGenS: {len(files)} windows times order {order} should equal "
                             f"the PdfStream's vector size {v_size}")
        wins = tuple(read_window(f if base_dir is None else os.path.join(base_dir, f))
                     for f in files)
        out.append(PdfStream(streams, order, exts[p], wins, files))
    return out


# --------------------------------------------------------------- durations

_STATE_RE = re.compile(r"\[(\d+)\]$")


def _state_number(name):
    m = _STATE_RE.search(name)
    if m is None:
        raise GaitkitError(f"state label {name!r} has no [state] index")
    return int(m.group(1))


def durations_from_alignment(labels, model_set, frame_period=DEFAULT_FRAME_PERIOD) -> list:
    """Model segments from a state-level alignment (HMGenS ``-s``).

    Parameters
    ----------
    labels : sequence of gaitkit.htk.label.Label
        State labels ``<model>[k]``; the first state of each model carries
        the model name as its first auxiliary label.
    model_set : ModelSet
    frame_period : int, 100 ns

    Returns
    -------
    list of ModelSegment
    """
    if frame_period <= 0:
        raise UsageError(f"frame period must be positive, got {frame_period}")
    segs, done = [], 0
    for i, lab in enumerate(labels):
        if lab.aux:
            name = lab.aux[0].name
            if name not in model_set:
                raise GaitkitError(f"cannot find hmm {name} in current model list")
            segs.append(ModelSegment(name, [], []))
        elif not segs:
            raise GaitkitError("invalid label format for generation with state alignments: the "
                               "first label has no model name")
        k = _state_number(lab.name)
        hmm = model_set[segs[-1].name]
        if k <= 1 or k >= hmm.num_states:
            raise GaitkitError(f"state {k} of label {i + 1} ({lab.name}) is out of range "
                               f"2..{hmm.num_states - 1}")
        if lab.end is None:
            raise GaitkitError(f"state label {i + 1} ({lab.name}) has no end time")
        dur = int(lab.end / frame_period + 0.5) - done
        if dur < 0:
            raise GaitkitError(f"state label {i + 1} ({lab.name}) ends before the previous one")
        done += dur
        segs[-1].states.append(k)
        segs[-1].durations.append(dur)
    return segs


def best_state_path(hmm) -> list:
    """HTS's state sequence without an alignment: from the entry state,
    repeatedly the most likely transition other than the self loop (ties:
    the lower state), until the exit; returns HTK state numbers."""
    a = hmm.trans_mat
    n = hmm.num_states
    path, j, seen = [], 0, set()
    while j != n - 1:
        row = a[j].copy()
        row[j] = -np.inf
        row[0] = -np.inf
        best = int(np.argmax(row))
        if not row[best] > 0:
            raise GaitkitError(f"model {hmm.name}: no transition out of state {j + 1}")
        if best in seen:
            raise GaitkitError(f"model {hmm.name}: cyclic best transition path")
        seen.add(best)
        if best != n - 1:
            path.append(best + 1)
        j = best
    return path


def durations_from_models(labels, model_set, duration_set) -> list:
    """Model segments with durations from HTS duration models (``-N``).

    Each label's duration model (same name) has one emitting state whose
    stream ``k`` (1-dim) is the duration of state ``k + 1``; a state lasts
    ``max(1, (int)(mean + 0.5))`` frames.
    """
    segs = []
    for lab in labels:
        name = lab.name
        if name not in duration_set:
            raise GaitkitError(f"cannot find duration model {name} in current list")
        if name not in model_set:
            raise GaitkitError(f"cannot find hmm {name} in current model list")
        hmm = model_set[name]
        means = np.concatenate([s.mixtures[0].gaussian.mean
                                for s in duration_set[name].states[0].streams])
        states = best_state_path(hmm)
        means_used, durs = [], []
        for k in states:
            if k - 2 >= means.size:
                raise GaitkitError(f"duration model {name} has {means.size} values, state {k} "
                                   "needs more")
            m = float(np.float32(means[k - 2]))
            means_used.append(m)
            durs.append(max(1, int(m + 0.5)))
        segs.append(ModelSegment(name, states, durs, means_used))
    return segs


def durations_from_transitions(labels, model_set) -> list:
    """Model segments with each state's expected duration ``1 / (1 - a_ii)``
    from the transition matrix, rounded as for duration models."""
    segs = []
    for lab in labels:
        if lab.name not in model_set:
            raise GaitkitError(f"cannot find hmm {lab.name} in current model list")
        hmm = model_set[lab.name]
        states = best_state_path(hmm)
        means, durs = [], []
        for k in states:
            a = float(hmm.trans_mat[k - 1, k - 1])
            if a >= 1.0:
                raise GaitkitError(f"model {hmm.name} state {k} never leaves (a_ii = 1)")
            m = 1.0 / (1.0 - a)
            means.append(m)
            durs.append(max(1, int(m + 0.5)))
        segs.append(ModelSegment(lab.name, states, durs, means))
    return segs


# -------------------------------------------------------------- generation

def _stream_gaussian(state, streams):
    """HTS's choice per stream (largest weight), concatenated over `streams`."""
    means, vars_, invs = [], [], []
    full = False
    for s in streams:
        if s >= len(state.streams):
            raise GaitkitError(f"state has {len(state.streams)} streams, PdfStream needs {s + 1}")
        mix = max(state.streams[s].mixtures, key=lambda m: m.weight)
        g = mix.gaussian
        means.append(g.mean)
        if g.is_full:
            full = True
            invs.append(g.inv_covar)
            vars_.append(None)
        else:
            vars_.append(g.variance)
            invs.append(None)
    return means, vars_, invs, full


def _frame_models(model_set, segments, pstream):
    """Float32 per-frame precisions and means of one PdfStream (HTS's
    in-memory values: ``1 / var`` rounded to float32)."""
    cache = {}
    mus, precs, full_any, frames = [], [], False, []
    for seg in segments:
        hmm = model_set[seg.name]
        for k, d in zip(seg.states, seg.durations):
            key = (id(hmm), k)
            if key not in cache:
                means, vars_, invs, full = _stream_gaussian(hmm.states[k - 2], pstream.streams)
                mu = np.concatenate(means).astype(np.float32)
                if full:
                    n = mu.size
                    prec = np.zeros((n, n), dtype=np.float32)
                    i = 0
                    for v, inv in zip(vars_, invs):
                        w = (inv.shape[0] if inv is not None else v.size)
                        prec[i:i + w, i:i + w] = (inv if inv is not None
                                                  else np.diag(1.0 / v.astype(np.float32).astype(np.float64)))
                        i += w
                else:
                    v = np.concatenate(vars_).astype(np.float32).astype(np.float64)
                    prec = (1.0 / v).astype(np.float32)
                cache[key] = (mu, prec, full)
            mu, prec, full = cache[key]
            full_any |= full
            for _ in range(d):
                mus.append(mu)
                precs.append(prec)
                frames.append((seg.name, k))
    return mus, precs, full_any, frames


def _log_output(model_set, segments, pstreams, params):
    """Sum of log b over the frames of the generated observations."""
    total = 0.0
    obs = []
    for ps, c in zip(pstreams, params):
        c = c.astype(np.float64)
        T = c.shape[0]
        parts = []
        for w in ps.windows:
            o = np.zeros_like(c)
            for j in range(w.left, w.right + 1):
                cj = w.coef(j)
                lo, hi = max(0, -j), min(T, T - j)
                if hi > lo:
                    o[lo:hi] += cj * c[lo + j:hi + j]
            parts.append(o)
        obs.append((ps, np.concatenate(parts, axis=1)))
    t = 0
    for seg in segments:
        hmm = model_set[seg.name]
        for k, d in zip(seg.states, seg.durations):
            state = hmm.states[k - 2]
            sw = state.stream_weights
            for ps, o in obs:
                col = 0
                for s in ps.streams:
                    width = model_set.options.stream_widths[s]
                    x = o[t:t + d, col:col + width]
                    col += width
                    mixes = state.streams[s].mixtures
                    lls = []
                    for m in mixes:
                        if m.weight <= 0:
                            continue
                        lls.append(math.log(m.weight) + m.gaussian.log_likelihood(x))
                    ll = lls[0] if len(lls) == 1 else np.logaddexp.reduce(np.stack(lls), axis=0)
                    weight = 1.0 if sw is None else float(sw[s])
                    total += weight * float(np.sum(ll))
            t += d
    return total


def generate(model_set, segments, pdf_streams) -> Generation:
    """MLPG over the model segments of one utterance.

    Parameters
    ----------
    model_set : ModelSet
    segments : list of ModelSegment
    pdf_streams : list of PdfStream

    Returns
    -------
    Generation
    """
    if model_set.options.msd_info and any(model_set.options.msd_info):
        raise GaitkitError("multi-space (MSD) streams are not supported by gaitkit's HMGenS")
    T = sum(s.n_frames for s in segments)
    if T < 1:
        raise GaitkitError("the label sequence gives no frames to generate")
    params, weighted, precisions = [], [], []
    frames = []
    for ps in pdf_streams:
        mus, precs, full, frames = _frame_models(model_set, segments, ps)
        mu = np.stack(mus)
        D = ps.order
        cov = "full" if full else "diag"
        system = MLPGSystem(ps.windows, T, D, covariance=cov)
        mask = np.repeat(system.keep, D, axis=1)
        if full:
            pr = np.stack([p if p.ndim == 2 else np.diag(p) for p in precs]).astype(np.float32)
            pr = pr * (mask[:, :, None] & mask[:, None, :])
            w = np.einsum("tij,tj->ti", pr.astype(np.float64),
                          mu.astype(np.float64)).astype(np.float32) + np.float32(0.0)
        else:
            pr = np.stack(precs) * mask
            # + 0 turns the -0.0 of a dropped row into HTS's +0.0.
            w = (pr * mu).astype(np.float32) + np.float32(0.0)
        c = system.solve(w.astype(np.float64), pr.astype(np.float64))
        params.append(c.astype(np.float32))
        weighted.append(w)
        precisions.append(pr.astype(np.float32))
    gen = Generation(segments, params, weighted, precisions, frame_states=frames)
    gen.log_prob = _log_output(model_set, segments, pdf_streams, params)
    return gen


# ------------------------------------------------------------------ output

def _write_rows(path, rows, binary):
    rows = [np.asarray(r, dtype=np.float32) for r in rows]
    if binary:
        with atomic_write(path, "wb") as f:
            for r in rows:
                f.write(r.astype(">f4").tobytes())
    else:
        with atomic_write(path, "w") as f:
            for r in rows:
                f.write("".join(" %e" % float(v) for v in r.ravel()) + "\n")


def write_parameters(path, parameters, *, binary=False):
    """Write generated parameters as HMGenS does.

    Parameters
    ----------
    path : str or os.PathLike
    parameters : ndarray, shape (T, order)
    binary : bool
        ``-B``: big-endian float32, no header; else one line per frame,
        each value written ``" %e"``.
    """
    _write_rows(path, list(np.asarray(parameters, dtype=np.float32)), binary)


def write_pdfs(path, weighted_means, precisions, *, binary=False):
    """Write the ``-p`` pdf sequence: per frame ``P mu`` then the
    precisions (a vector for diagonal, the lower triangle rows for full)."""
    rows = []
    for w, p in zip(weighted_means, precisions):
        rows.append(np.asarray(w, dtype=np.float32))
        if np.ndim(p) == 1:
            rows.append(np.asarray(p, dtype=np.float32))
        else:
            if binary:
                rows.append(np.concatenate([p[i, :i + 1] for i in range(p.shape[0])]))
            else:
                rows.extend(p[i, :i + 1] for i in range(p.shape[0]))
    _write_rows(path, rows, binary)


def format_durations(segments) -> str:
    """The text of a ``.dur`` file (HTS's WriteStateDurations)."""
    lines = []
    for seg in segments:
        total, total_mean = 0, np.float32(0.0)
        means = seg.duration_means or [float("nan")] * len(seg.states)
        for k, d, m in zip(seg.states, seg.durations, means):
            lines.append(f"{seg.name}.state[{k}]: duration={d} (frame), mean={float(np.float32(m)):e}")
            total += d
            total_mean = np.float32(total_mean + np.float32(m))
        lines.append(f"{seg.name}: duration={total} (frame), mean={float(total_mean):e}")
    return "\n".join(lines) + "\n"


def write_durations(path, segments):
    """Write a ``.dur`` file: per state and per model, duration and mean."""
    with atomic_write(path, "w") as f:
        f.write(format_durations(segments))


# ------------------------------------------------------------------ the tool

def output_name(label_path, out_dir, ext) -> str:
    """HTK's MakeFN: the label name's base with `out_dir` and `ext`."""
    return label_file_name(label_path, label_dir=out_dir, label_ext=ext)


def generate_files(model_set, utterances, pdf_streams, *, out_dir=None, durations="alignment",
                   duration_set=None, frame_period=DEFAULT_FRAME_PERIOD, binary=False,
                   pdf_output=False, log=None, log_durations=None):
    """HMGenS's main loop: generate and write every utterance.

    Parameters
    ----------
    model_set : ModelSet
    utterances : sequence of (name, labels)
        `name` is the label file argument (``hts/cmp/take``): outputs are
        ``<out_dir>/<base>.<ext>``; `labels` a sequence of Label.
    pdf_streams : list of PdfStream
    out_dir : str, optional
        ``-M``; default the name's own directory.
    durations : {"alignment", "models", "transitions"}
    duration_set : ModelSet, optional
        The duration models (``-N``), for ``durations="models"``.
    frame_period : int, 100 ns
        ``-f``.
    binary, pdf_output : bool
        ``-B`` and ``-p``.
    log : callable, optional
        Receives HMGenS's trace lines (``-T 1``).
    log_durations : callable, optional
        Receives the state-duration lines (HMGenS's ``-T 2``).

    Returns
    -------
    (float, int)
        Total log probability and number of frames (the final
        "average log prob per frame" is their ratio).
    """
    say = log or (lambda line: None)
    total_lp, total_t = 0.0, 0
    for name, labels in utterances:
        base = name.rsplit("/", 1)[-1]
        say(f" Generating Label {base}")
        if durations == "alignment":
            segs = durations_from_alignment(labels, model_set, frame_period)
        elif durations == "models":
            if duration_set is None:
                raise UsageError("HMGenS: durations from models need a duration model set (-N)")
            segs = durations_from_models(labels, model_set, duration_set)
        elif durations == "transitions":
            segs = durations_from_transitions(labels, model_set)
        else:
            raise UsageError(f"unknown duration source {durations!r}")
        gen = generate(model_set, segs, pdf_streams)
        T = gen.n_frames
        say(f" Total number of frames = {T}")
        for p, c in enumerate(gen.parameters):
            say(f"  PdfStream[{p + 1}]: {c.shape[0]} frames")
        say(f"  Average LogP = {gen.log_prob / T:e}")
        if durations != "alignment":
            write_durations(output_name(name, out_dir, "dur"), segs)
            if log_durations is not None:
                for line in format_durations(segs).splitlines():
                    log_durations(line)
        for ps, c, w, pr in zip(pdf_streams, gen.parameters, gen.weighted_means, gen.precisions):
            write_parameters(output_name(name, out_dir, ps.ext), c, binary=binary)
            if pdf_output:
                write_pdfs(output_name(name, out_dir, ps.ext + "_pdf"), w, pr, binary=binary)
        total_lp += gen.log_prob
        total_t += T
    return total_lp, total_t


# ---------------------------------------------------------------- the tool

@dataclass(frozen=True, kw_only=True)
class HMGenSOptions(ToolOptions):
    """HMGenS's options: ``hmgens [options] hmmList [dmList] labFiles...``.

    ``-S`` scripts list label files.  With neither ``-s`` nor ``-N`` (a
    gaitkit extension) the state durations are the expected durations of
    the transition matrices and the positional arguments are ``hmmList
    labFiles...``.

    Attributes
    ----------
    state_align : bool
        ``-s``: durations from a state-level alignment (then no dmList).
    gen_type : int
        ``-c``: generation type; gaitkit does 0 only (Cholesky, state and
        mixture sequences given).
    frame_period : float, 100 ns
        ``-f``.
    macro_files, duration_files : tuple of str
        ``-H`` model files, ``-N`` duration model files.
    mlfs, label_dir, label_ext
        ``-I``, ``-L``, ``-X`` (None: ``lab``).
    out_dir : str, optional
        ``-M``: where the generated files go.
    binary : bool
        ``-B``: binary output.
    pdf_output : bool
        ``-p``: also write the pdf sequences.
    hmm_list : str
    duration_list : str, optional
        The duration models' list (with ``-N``, without ``-s``).
    label_files : tuple of str
        After those of the ``-S`` scripts.
    """
    TOOL = "HMGenS"
    USAGE = "gaitkit hmgens [options] hmmList [dmList] labFiles..."
    MIN_POSITIONAL = 1
    state_align: bool = flag("s", "use the state alignment for durations")
    gen_type: int = switch("c", 0, types=(int,), low=0, high=2,
                           help="parameter generation type (0 only)")
    frame_period: float = switch("f", float(DEFAULT_FRAME_PERIOD), types=(float,), low=0.0,
                                 high=10000000.0, help="frame shift in 100 ns (50000)")
    macro_files: tuple = switch("H", (), repeat=True, help="load an HMM macro file")
    duration_files: tuple = switch("N", (), repeat=True,
                                   help="load a duration model macro file")
    mlfs: tuple = switch("I", (), repeat=True, help="load a master label file")
    label_dir: str | None = switch("L", help="label file directory")
    label_ext: str | None = switch("X", help="label file extension (lab)")
    out_dir: str | None = switch("M", help="directory for the generated files")
    binary: bool = flag("B", "write the generated parameters in binary")
    pdf_output: bool = flag("p", "also write the pdf sequences")
    hmm_list: str = positional()
    duration_list: str | None = positional()
    label_files: tuple = positional(rest=True)

    @classmethod
    def _positionals(cls, pos, switches):
        kwargs = {"hmm_list": pos.pop(0)}
        if switches.get("duration_files") and not switches.get("state_align"):
            if not pos:
                raise UsageError(f"HMGenS: -N needs a duration model list; usage: {cls.USAGE}")
            kwargs["duration_list"] = pos.pop(0)
        kwargs["label_files"] = tuple(pos)
        return kwargs


def _model_set_kind(model_set):
    shared = any(model_set.macros.get(k) for k in ("s", "m", "u", "t", "w", "d", "i"))
    return "SHARED" if shared else "PLAIN"


def run(options: HMGenSOptions, out=None) -> int:
    """Run HMGenS: generate the parameters of every label file.

    Parameters
    ----------
    options : HMGenSOptions
    out : file, optional
        The trace (standard output).

    Returns
    -------
    int
        0.
    """
    out = out or sys.stdout

    def say(line=""):
        out.write(line + "\n")
        out.flush()

    config = read_config(list(options.configs), tool="HMGENS") if options.configs else None
    if options.echo_command:
        say(options.echo_line())
    if options.show_config:
        out.write(config.format() if config is not None
                  else "\nNo HTK Configuration Parameters Set\n\n")
    trace = options.trace
    if config is not None:
        trace = trace or config.get_int("TRACE", 0)
    cfg_bool = (lambda k, d: d if config is None else config.get_bool(k, d))
    binary = options.binary or cfg_bool("SAVEBINARY", False)
    pdf_output = options.pdf_output or cfg_bool("OUTPDF", False)
    state_align = options.state_align or cfg_bool("STATEALIGN", False)
    if options.gen_type != 0:
        raise UsageError(f"HMGenS: -c {options.gen_type} (EM-based generation) is not "
                         "supported; gaitkit's HMGenS does -c 0 (state and mixture sequences "
                         "given)")
    frame_period = int(options.frame_period)
    if frame_period <= 0:
        raise UsageError("HMGenS: -f needs a positive frame period")
    if not options.macro_files:
        raise UsageError("HMGenS: no model file given (-H)")
    if options.hmm_list is None:
        raise UsageError(f"HMGenS: no HMM list given; usage: {options.USAGE}")

    hmm_names = read_hmm_list(options.hmm_list)
    labels = list(options.label_files)
    if state_align:
        durations, dm_list = "alignment", None
        if options.duration_list is not None and not options.state_align:
            # STATEALIGN set by the configuration: what looked like the
            # duration list (after -N) is the first label file
            labels.insert(0, options.duration_list)
    elif options.duration_files:
        if options.duration_list is None:
            raise UsageError(f"HMGenS: -N needs a duration model list; usage: "
                             f"{options.USAGE}")
        durations, dm_list = "models", read_hmm_list(options.duration_list)
    else:
        durations, dm_list = "transitions", None
    for script in options.scripts:
        labels.extend(e.logical for e in read_script(script))
    if not labels:
        raise UsageError(f"HMGenS: no label files given; usage: {options.USAGE}")

    model_set = read_mmf(list(options.macro_files), hmm_list=hmm_names)
    duration_set = (read_mmf(list(options.duration_files), hmm_list=dm_list)
                    if durations == "models" else None)
    pdf_streams = pdf_streams_from_config(config, model_set.options.stream_widths)
    if trace & 1:
        say("HGen  ML Generating: Transitions Durations Spaces Mixtures Parameters    ")
        say()
        n_phys = len({id(h) for h in model_set})
        say(f"HMMSet is {_model_set_kind(model_set)}")
        say(f"{len(hmm_names)} Logical/{n_phys} Physical Models Loaded, "
            f"VecSize={model_set.options.vec_size}")
        say(f"{len(options.macro_files)} MMF input files")
        if duration_set is not None:
            say(f"DurationModelSet is {_model_set_kind(duration_set)}")
            say(f"{len(dm_list)} Logical/{len({id(h) for h in duration_set})} Physical Models "
                f"Loaded, VecSize={duration_set.options.vec_size}")
            say(f"{len(options.duration_files)} MMF input files")
        elif durations == "transitions":
            say("State durations from the transition matrices (no -s, no -N)")
        widths = model_set.options.stream_widths
        for p, ps in enumerate(pdf_streams):
            say(f"PdfStream [{p + 1}]:")
            say(f"  #streams: {len(ps.streams)} (vSize={sum(widths[s] for s in ps.streams)})")
            say(f"  #order:   {ps.order}")
            say(f"  file ext: {ps.ext}")
            for d, f in enumerate(ps.window_files):
                say(f"  {d + 1}-th window: {f}")
        say()

    mlfs = [read_mlf(p) for p in options.mlfs]
    label_ext = options.label_ext or "lab"

    def utterances():
        for name in labels:
            trans = find_labels(name, mlfs=mlfs, label_dir=options.label_dir,
                                label_ext=label_ext)
            yield name, trans.labels

    total_lp, total_t = generate_files(
        model_set, utterances(), pdf_streams, out_dir=options.out_dir, durations=durations,
        duration_set=duration_set, frame_period=frame_period, binary=binary,
        pdf_output=pdf_output, log=say if trace & 1 else None,
        log_durations=say if trace & 2 else None)
    if trace & 1:
        say(f"Generation complete - average log prob per frame = {total_lp / total_t:e} "
            f"({total_t} frames)")
    if options.show_config and config is not None:
        out.write(config.format())
    return 0
