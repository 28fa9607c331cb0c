"""Offline Viterbi decoding and forced alignment (HVite's recogniser).

Token passing over a :class:`~gaitkit.decode.network.RecognitionNetwork`
is, with one token per state, the Viterbi recursion in log space; here it
is done for all states of a frame at once (float64), with optional beam
pruning (HVite's ``-t``: states more than `beam` below the frame's best are
dropped).  The best path is traced back and cut into state, model and word
segments, each with HVite's score: the sum over its frames of the log
output probabilities and of the log transition probabilities taken from
those frames (a state's self loops and the transition leaving it, including
its model's exit; entry transitions and word-network arc scores count for
the segment they enter).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gaitkit.decode.network import (
    MODEL_BOUNDARY,
    WORD_BOUNDARY,
    RecognitionNetwork,
    linear,
)
from gaitkit.errors import ConvergenceError, GaitkitError
from gaitkit.hmm.gaussian import GaussianBank
from gaitkit.htk.label import AuxLabel, Label

__all__ = ["StateScorer", "Alignment", "Segment", "viterbi", "decode", "align",
           "transcription_labels"]


def _component_table(comp_pdf, n_pdfs):
    """``(n_pdfs, K_max)`` indices of each state's components, padded with
    ``len(comp_pdf)`` (the column of -inf that :meth:`StateScorer.log_output`
    appends)."""
    counts = np.bincount(comp_pdf, minlength=n_pdfs)
    table = np.full((n_pdfs, max(int(counts.max()), 1)), comp_pdf.size, dtype=np.intp)
    for p in range(n_pdfs):
        sel = np.flatnonzero(comp_pdf == p)
        table[p, :sel.size] = sel
    return table


def mixture_log_sum(log_terms, table) -> np.ndarray:
    """Log-sum-exp over each state's weighted components.

    Parameters
    ----------
    log_terms : ndarray, shape (T, C)
        ``log w + log N(x)`` of every component.
    table : ndarray of int, shape (n_pdfs, K_max)
        Each state's component columns, padded with ``C``
        (:func:`_component_table`).

    Returns
    -------
    ndarray, shape (T, n_pdfs)
        ``-inf`` for a state without a live component.
    """
    padded = np.concatenate([log_terms, np.full((log_terms.shape[0], 1), -np.inf)], axis=1)
    terms = padded[:, table]                                   # (T, n_pdfs, K_max)
    top = np.max(terms, axis=2)
    shift = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(divide="ignore"):
        return shift + np.log(np.sum(np.exp(terms - shift[:, :, None]), axis=2))


class StateScorer:
    """Log output probabilities ``log b_j(x)`` of the distinct states of a network.

    Handles several streams (stream weights multiply the stream log
    likelihoods, as in HTK) and Gaussian mixtures (log-sum-exp over the
    weighted components).  With `dims`, only the observed dimensions are
    scored: the marginal Gaussians are computed here, once.

    Parameters
    ----------
    pdfs : sequence of State
    stream_widths : sequence of int
        Widths of the streams (``Options.stream_widths``).
    dims : array-like of int or bool mask over the full vector, optional
        The observed dimensions.
    arithmetic : {"float64", "htk"}
        ``"htk"`` reproduces HTK's float32 output probabilities term by term
        (HModel's order: diagonal ``gconst + sum (x-m)^2 / v``; full: the
        off-diagonal products summed column by column, doubled, then the
        diagonal ones), for HVite parity -- with full 63-dimensional
        covariances float32 rounding moves a log likelihood by up to ~5e-3.
        Single-Gaussian, single-stream sets, all dimensions, only.

    Attributes
    ----------
    n_dims : int
        Observed dimensions.
    """
    def __init__(self, pdfs, stream_widths, dims=None, arithmetic="float64"):
        if arithmetic not in ("float64", "htk"):
            raise GaitkitError(f"unknown arithmetic {arithmetic!r} (float64 or htk)")
        self.arithmetic = arithmetic
        self.pdfs = list(pdfs)
        self.n_pdfs = len(pdfs)
        widths = [int(w) for w in stream_widths]
        total = sum(widths)
        if dims is None:
            obs = np.arange(total)
        else:
            obs = np.asarray(dims)
            if obs.dtype == bool:
                if obs.shape != (total,):
                    raise GaitkitError(f"mask has {obs.shape[0]} entries, the models "
                                       f"{total} dimensions")
                obs = np.flatnonzero(obs)
            obs = np.unique(obs.astype(np.intp))
            if obs.size == 0:
                raise GaitkitError("no dimension is observed")
            if obs.min() < 0 or obs.max() >= total:
                raise GaitkitError(f"observed dimension out of range 0..{total - 1}")
        self.dims = obs
        self.n_dims = int(obs.size)
        self.full_dim = total
        self.streams = []      # (columns in the observed vector, bank, comp_pdf, log_w, stream weight per pdf)
        self._mix_index = []   # per stream: (n_pdfs, K_max) component table, or None
        offset = 0
        for s, width in enumerate(widths):
            local = obs[(obs >= offset) & (obs < offset + width)] - offset
            cols = np.flatnonzero((obs >= offset) & (obs < offset + width))
            offset += width
            if local.size == 0:
                continue
            gaussians, comp_pdf, log_w = [], [], []
            sweights = np.ones(self.n_pdfs)
            for p, state in enumerate(pdfs):
                if len(state.streams) != len(widths):
                    raise GaitkitError(f"a state has {len(state.streams)} streams, the "
                                       f"model set {len(widths)}")
                if state.stream_weights is not None:
                    sweights[p] = float(state.stream_weights[s])
                for mix in state.streams[s].mixtures:
                    if mix.weight <= 0.0:
                        continue
                    gaussians.append(mix.gaussian)
                    comp_pdf.append(p)
                    log_w.append(math.log(mix.weight))
            whole = local.size == width
            try:
                bank = GaussianBank(gaussians, dims=None if whole else local)
            except np.linalg.LinAlgError:
                bad = [k for k, g in enumerate(gaussians) if g.is_full
                       and not _positive_definite(g.inv_covar)]
                where = ", ".join(str(comp_pdf[k]) for k in bad[:5]) if bad else "?"
                raise GaitkitError(f"stream {s + 1}: {len(bad) or 'an'} inverse covariance(s) "
                                   f"not positive definite (distinct states {where}); "
                                   f"cannot score them") from None
            comp_pdf = np.asarray(comp_pdf, dtype=np.intp)
            single = np.array_equal(comp_pdf, np.arange(self.n_pdfs)) and \
                np.allclose(log_w, 0.0, atol=0.0)
            self.streams.append((cols, bank, comp_pdf, np.asarray(log_w), sweights, single))
            self._mix_index.append(None if single else _component_table(comp_pdf, self.n_pdfs))
        if arithmetic == "htk" and not (len(self.streams) == 1
                                        and self.n_dims == total
                                        and np.all(self.streams[0][4] == 1.0)):
            raise GaitkitError("HTK arithmetic is only emulated for single-stream models "
                               "scored on all dimensions")

    def _observed(self, x):
        x = np.asarray(x, dtype=np.float64)
        if x.ndim == 1:
            x = x[None]
        if x.shape[1] == self.full_dim and self.n_dims != self.full_dim:
            x = x[:, self.dims]
        if x.shape[1] != self.n_dims:
            raise GaitkitError(f"frames have {x.shape[1]} dimensions, expected "
                               f"{self.n_dims} observed (of {self.full_dim})")
        return x

    def log_output(self, x) -> np.ndarray:
        """``log b`` of every frame and distinct state.

        Parameters
        ----------
        x : array-like, shape (T, n_full) or (T, n_dims)

        Returns
        -------
        ndarray, shape (T, n_pdfs)
        """
        x = self._observed(x)
        if self.arithmetic == "htk":
            return self._htk_float32(x)
        out = np.zeros((x.shape[0], self.n_pdfs))
        for (cols, bank, comp_pdf, log_w, sweights, single), table in zip(self.streams,
                                                                          self._mix_index):
            ll = bank.log_likelihoods(x[:, cols])
            if single:
                out += sweights * ll
            else:
                # log-sum-exp over each state's components at once: the
                # table pads with a column of -inf (one gather, no loop over
                # states; scipy's logsumexp per state cost ~0.3 ms a frame)
                out += sweights * mixture_log_sum(ll + log_w, table)
        return out


    def _htk_float32(self, x, chunk=128):
        f32 = np.float32
        x = x.astype(f32)
        T, n = x.shape
        out = np.empty((T, self.n_pdfs))
        if not hasattr(self, "_pairs"):
            j, i = np.triu_indices(n, k=1)     # j < i, j-major: HTK's loop order
            self._pairs = (i, j)
        ii, jj = self._pairs
        for p, state in enumerate(self.pdfs):
            if len(state.streams[0].mixtures) > 1:
                out[:, p] = self._htk_mixture(x, state.streams[0].mixtures, chunk)
                continue
            out[:, p] = self._htk_component(x, state.gaussian, chunk)
        return out

    def _htk_mixture(self, x, mixtures, chunk):
        """HTK's SOutP of a mixture: ``LAdd`` of ``log w + MOutP`` over the live
        components (weight above MINMIX), ``LAdd`` ignoring a term more than
        -log(-LZERO) (about 23) below the other; stored in float32."""
        min_log_exp = -math.log(1.0e10)
        total = None
        for mix in mixtures:
            w = float(np.float32(mix.weight))
            if not w > 1.0e-5:
                continue
            term = float(np.float32(math.log(w))) + self._htk_component(x, mix.gaussian, chunk)
            if total is None:
                total = term
                continue
            hi, lo = np.maximum(total, term), np.minimum(total, term)
            diff = lo - hi
            total = np.where(diff < min_log_exp, hi, hi + np.log1p(np.exp(diff)))
        return total.astype(np.float32).astype(np.float64)

    def _htk_component(self, x, g, chunk):
        """HTK's MOutP of one Gaussian for every frame, in float32 (HTK's order)."""
        f32 = np.float32
        T = x.shape[0]
        ii, jj = self._pairs
        out = np.empty(T)
        mean = g.mean.astype(f32)
        gconst = f32(g.log_norm())
        for a in range(0, T, chunk):
            xmm = x[a:a + chunk] - mean
            if g.is_full:
                inv = g.inv_covar.astype(f32)
                terms = (xmm[:, ii] * xmm[:, jj]) * inv[ii, jj]
                off = np.add.accumulate(terms, axis=1, dtype=f32)[:, -1] * f32(2)
                diag = (xmm * xmm) * np.diag(inv)
                seq = np.concatenate([off[:, None], diag], axis=1)
                total = np.add.accumulate(seq, axis=1, dtype=f32)[:, -1] + gconst
            else:
                var = g.variance.astype(f32)
                terms = (xmm * xmm) / var
                seq = np.concatenate([np.full((len(xmm), 1), gconst, dtype=f32), terms],
                                     axis=1)
                total = np.add.accumulate(seq, axis=1, dtype=f32)[:, -1]
            out[a:a + chunk] = (-0.5 * total.astype(np.float64)).astype(f32)
        return out


def _positive_definite(m) -> bool:
    try:
        np.linalg.cholesky(m)
        return True
    except np.linalg.LinAlgError:
        return False


@dataclass(frozen=True)
class Segment:
    """A stretch of frames ``[start, end)`` of one state, model or word."""
    start: int
    end: int
    name: str
    log_score: float
    #: state-level segments: the model name / word name starting here (or None)
    model: str | None = None
    model_score: float = 0.0
    word: str | None = None
    word_score: float = 0.0


@dataclass
class Alignment:
    """The best path through a network.

    Attributes
    ----------
    states : ndarray of int, shape (T,)
        Network state instance at every frame.
    boundary : ndarray of int8, shape (T,)
        Boundary code of the transition into each frame's state (frame 0:
        word boundary).
    frame_score : ndarray, shape (T,)
        Score charged to each frame (see the module docstring).
    frame_lm : ndarray, shape (T,)
        Word-network part of `frame_score` (non-zero at word starts).
    log_score : float
        Total log score of the path (including the exit).
    network : RecognitionNetwork
    n_active : float
        Average number of active model instances per frame.
    """
    states: np.ndarray
    boundary: np.ndarray
    frame_score: np.ndarray
    frame_lm: np.ndarray
    log_score: float
    network: RecognitionNetwork
    n_active: float = 0.0

    @property
    def n_frames(self) -> int:
        return int(self.states.shape[0])

    def _cuts(self, level):
        net = self.network
        if level == "state":
            change = np.diff(self.states) != 0
            change |= self.boundary[1:] >= MODEL_BOUNDARY
        elif level == "model":
            change = self.boundary[1:] >= MODEL_BOUNDARY
            change |= np.diff(net.state_model_inst[self.states]) != 0
        else:
            change = self.boundary[1:] >= WORD_BOUNDARY
            change |= np.diff(net.state_word_inst[self.states]) != 0
        starts = np.concatenate([[0], np.flatnonzero(change) + 1])
        ends = np.concatenate([starts[1:], [self.n_frames]])
        return starts, ends

    def segments(self, level: str = "word") -> list:
        """The path cut into segments.

        Parameters
        ----------
        level : {"word", "model", "state"}

        Returns
        -------
        list of Segment
            Words with no output symbol are left out of the word level.
        """
        if level not in ("word", "model", "state"):
            raise GaitkitError(f"unknown segment level {level!r}")
        net = self.network
        csum = np.concatenate([[0.0], np.cumsum(self.frame_score)])
        starts, ends = self._cuts(level)
        out = []
        if level == "state":
            ms, me = self._cuts("model")
            ws, we = self._cuts("word")
            model_at = {int(s): float(csum[e] - csum[s]) for s, e in zip(ms, me)}
            word_at = {int(s): float(np.sum(self.frame_lm[s:e])) for s, e in zip(ws, we)}
        for s, e in zip(starts, ends):
            j = self.states[s]
            score = float(csum[e] - csum[s])
            if level == "state":
                model = net.state_model[j] if int(s) in model_at else None
                word = None
                if int(s) in word_at:
                    word = net.word_inst_name[net.state_word_inst[j]]
                out.append(Segment(int(s), int(e), net.state_label(j), score,
                                   model=model, model_score=model_at.get(int(s), 0.0),
                                   word=word, word_score=word_at.get(int(s), 0.0)))
            elif level == "model":
                word = None
                wlm = 0.0
                if s == 0 or self.boundary[s] >= WORD_BOUNDARY or \
                        net.state_word_inst[j] != net.state_word_inst[self.states[s - 1]]:
                    word = net.word_inst_name[net.state_word_inst[j]]
                    wlm = float(self.frame_lm[s])
                out.append(Segment(int(s), int(e), str(net.state_model[j]), score,
                                   word=word, word_score=wlm))
            else:
                name = net.word_inst_name[net.state_word_inst[j]]
                if name is None:
                    continue
                out.append(Segment(int(s), int(e), name, score))
        return out

    def words(self) -> list:
        """The recognised word sequence."""
        return [seg.name for seg in self.segments("word")]


def viterbi(network: RecognitionNetwork, log_b: np.ndarray, *, beam: float | None = None,
            ) -> Alignment:
    """Best path through `network` for the per-state log output probabilities `log_b`.

    Parameters
    ----------
    network : RecognitionNetwork
    log_b : ndarray, shape (T, S)
        ``log b_j(x_t)`` for every state instance (not distinct pdf).
    beam : float, optional
        Prune states more than `beam` below the best at each frame
        (HVite ``-t``); ``None`` or 0: no pruning.

    Returns
    -------
    Alignment

    Raises
    ------
    ConvergenceError
        When no path reaches the network exit (e.g. too few frames).
    """
    log_b = np.asarray(log_b, dtype=np.float64)
    T, S = log_b.shape
    if S != network.n_states:
        raise GaitkitError(f"log_b has {S} states, the network {network.n_states}")
    if T == 0:
        raise ConvergenceError("no frames to decode")
    pred, log_trans = network.pred, network.log_trans
    rows = np.arange(S)
    back = np.empty((T, S), dtype=np.int32)    # k index into pred
    delta = network.log_init + log_b[0]
    back[0] = 0
    prune = beam is not None and beam > 0
    active_models = np.zeros(network.n_models, dtype=bool)
    n_active = 0
    for t in range(1, T + 1):
        if prune:
            delta = np.where(delta < delta.max() - beam, -np.inf, delta)
        active_models[:] = False
        active_models[network.state_model_inst[np.isfinite(delta)]] = True
        n_active += int(active_models.sum())
        if t == T:
            break
        cand = delta[pred] + log_trans
        k = np.argmax(cand, axis=1)
        back[t] = k
        delta = cand[rows, k] + log_b[t]
    final = delta + network.log_final
    j = int(np.argmax(final))
    if not np.isfinite(final[j]):
        raise ConvergenceError(f"no path reaches the end of the network in {T} frames")
    states = np.empty(T, dtype=np.intp)
    ks = np.empty(T, dtype=np.intp)
    states[T - 1] = j
    for t in range(T - 1, 0, -1):
        ks[t] = back[t, states[t]]
        states[t - 1] = pred[states[t], ks[t]]
    return _score_path(network, log_b, states, ks, float(final[j]), n_active / T)


def _score_path(network, log_b, states, ks, total, n_active):
    T = states.shape[0]
    frame = log_b[np.arange(T), states].copy()
    boundary = np.full(T, WORD_BOUNDARY, dtype=np.int8)
    lm = np.zeros(T)
    frame[0] += network.log_init[states[0]]
    lm[0] = network.log_init_lm[states[0]]
    if T > 1:
        j, k = states[1:], ks[1:]
        lt = network.log_trans[j, k]
        src = network.log_trans_src[j, k]
        frame[:-1] += src
        frame[1:] += lt - src
        boundary[1:] = network.boundary[j, k]
        lm[1:] = network.log_trans_lm[j, k]
    frame[-1] += network.log_final[states[-1]]
    return Alignment(states, boundary, frame, lm, total, network, n_active)


def decode(network: RecognitionNetwork, frames, *, beam: float | None = None,
           scorer: StateScorer | None = None, arithmetic: str = "float64") -> Alignment:
    """Viterbi-decode parameter frames.

    Parameters
    ----------
    network : RecognitionNetwork
    frames : array-like, shape (T, n)
    beam : float, optional
    scorer : StateScorer, optional
        Reuse a scorer built for this network's pdfs.
    arithmetic : {"float64", "htk"}
        See :class:`StateScorer` (when no `scorer` is given).
    """
    if scorer is None:
        scorer = StateScorer(network.pdfs, network.model_set.options.stream_widths,
                             arithmetic=arithmetic)
    log_b = scorer.log_output(frames)[:, network.state_pdf]
    return viterbi(network, log_b, beam=beam)


def align(words, dictionary, model_set, frames, *, beam=None) -> Alignment:
    """Forced alignment of `frames` to the word sequence `words`."""
    return decode(linear(words, dictionary, model_set), frames, beam=beam)


def transcription_labels(alignment: Alignment, samp_period: int, *, states: bool = False,
                         models: bool = False, norm_scores: bool = False,
                         kill_scores: bool = False, centre_times: bool = False,
                         kill_times: bool = False, kill_words: bool = False,
                         kill_models: bool = False) -> list:
    """The labels HVite writes for an alignment.

    Parameters
    ----------
    alignment : Alignment
    samp_period : int, 100 ns
        Frame period; a segment of frames ``[s, e)`` spans ``s P`` to ``e P``.
    states, models : bool
        ``-f`` (state-level lines ``L[2]``) and ``-m`` (model-level).  With
        ``-f`` the first state of a model (with ``-m``) and of a word carry
        those names as auxiliary labels; with ``-m`` alone, models carry
        their word.  Neither: one line per word, its score including the
        word network's.
    norm_scores, kill_scores, centre_times, kill_times, kill_words, kill_models : bool
        HVite's ``-o N S C T W M``: scores divided by the frame count
        (``floor(duration / P + 0.4)``), scores removed, times moved half a
        frame inwards, times removed, word names removed, model names
        removed (``-f -m``).

    Returns
    -------
    list of gaitkit.htk.label.Label
    """
    P = int(samp_period)

    def frames_of(s, e):
        return int(np.floor((e - s) + 0.4))

    def norm(score, s, e):
        if kill_scores:
            return 0.0
        if not norm_scores:
            return score
        n = frames_of(s, e)
        return 0.0 if n == 0 else score / n

    # HVite's times: a word starts at its lattice node's time, frame * P
    # seconds in double; the states (models) inside it follow by adding
    # their durations, held as float32 seconds -- so a state boundary can
    # be off by one 100 ns unit from frame * P; "%.0f" prints the result.
    frame_dur = P / 1e7
    word_starts = set(int(f) for f in alignment._cuts("word")[0])
    clock = [0.0]

    def times(s, e, chained):
        if chained:
            start = s * frame_dur * 1e7 if s in word_starts else clock[0]
            end = start + float(np.float32((e - s) * frame_dur)) * 1e7
            clock[0] = end
        else:
            start, end = s * frame_dur * 1e7, e * frame_dur * 1e7
        if kill_times:
            return None, None
        if centre_times:
            start, end = start + P / 2, end - P / 2
        return int(round(start)), int(round(end))

    out = []
    if states:
        model_ends = {}
        if models:
            for seg in alignment.segments("model"):
                model_ends[seg.start] = seg.end
        for seg in alignment.segments("state"):
            aux = []
            if models and not kill_models and seg.model is not None:
                aux.append(AuxLabel(str(seg.model),
                                    norm(seg.model_score, seg.start, model_ends[seg.start])))
            if seg.word is not None and not kill_words:
                aux.append(AuxLabel(seg.word, 0.0 if kill_scores else seg.word_score))
            start, end = times(seg.start, seg.end, True)
            out.append(Label(start, end, seg.name, norm(seg.log_score, seg.start, seg.end),
                             aux=tuple(aux)))
    elif models:
        for seg in alignment.segments("model"):
            aux = []
            if seg.word is not None and not kill_words:
                aux.append(AuxLabel(seg.word, 0.0 if kill_scores else seg.word_score))
            start, end = times(seg.start, seg.end, True)
            out.append(Label(start, end, seg.name, norm(seg.log_score, seg.start, seg.end),
                             aux=tuple(aux)))
    else:
        for seg in alignment.segments("word"):
            start, end = times(seg.start, seg.end, False)
            out.append(Label(start, end, seg.name, norm(seg.log_score, seg.start, seg.end)))
    return out
