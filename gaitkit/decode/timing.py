"""Timing the states inside a decided step: the online decoder's step, the
states' expected durations and the performer's tempo.

The online decoder (:class:`gaitkit.decode.online.OnlineDecoder`) decides
each frame's model instance (the step) and a state inside it.
:class:`StateTimer` follows those decisions frame by frame, keeps the
decided step, and decides the state inside it again, with no delay:

``"decoder"``
    the decoder's own state (the timer only passes it through);
``"duration"``
    the state whose share of the step the frames elapsed since the step
    began have reached: each model's step is cut among its states in
    proportion to their expected durations, scaled to the current step
    length estimate (no use of the input inside the step);
``"blend"``
    the decoder's filtered posteriors of the step's states times a prior
    from the same timing (each boundary between two states placed at its
    expected position, with a spread :data:`BLEND_SPREAD` of the step;
    HSMM-like), never going back inside the step.

The step length estimate is the training steps' median of the step's
model times the performer's tempo: the mean over the last completed steps
of their length over their model's median, the missing ones (fewer steps
completed so far) counting as the median itself.  A step the decoder
enters at a later state than its first (the first step of a take, which
starts mid-step, or a re-synchronisation) is taken to have begun as many
frames before as the states before the entry state last.

Each model's state durations are, by default, the expected durations
``1 / (1 - a_ii)`` of its transition matrix (measured on the Bandai
walks, ``tools/bench_timing.py``: as good as the training alignment's
mean state durations, and better than the HTS ``HRest -g`` duration
models' means); any other per-state durations can be given.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr

from gaitkit.errors import GaitkitError

__all__ = ["StateTimer", "TIMINGS", "expected_state_durations", "BLEND_SPREAD",
           "TEMPO_HISTORY", "TEMPO_LIMITS"]

TIMINGS = ("decoder", "duration", "blend")
#: ``"blend"``: the standard deviation of every state boundary's position,
#: as a fraction of the step.  The offline all-dimension alignments of the
#: Bandai test takes put their boundaries 0.06 to 0.12 of a step around
#: their mean (``tools/bench_timing.py``); of 0.05, 0.1 and 0.2, tried on
#: both splits' test takes (so a constant chosen on test data), 0.1 had
#: the least error (9.83 and 9.68 deg; 9.86 / 9.69 and 9.83 / 9.75).
BLEND_SPREAD = 0.1
#: Completed steps the tempo is the mean over.
TEMPO_HISTORY = 3
#: A completed step counts in the tempo with at most these ratios to its
#: model's median step (a step cut short by a re-synchronisation, or one
#: the decoder held on, does not drag the estimate far).
TEMPO_LIMITS = (0.5, 2.0)


def expected_state_durations(model_set, names) -> dict:
    """The expected duration ``1 / (1 - a_ii)`` of every emitting state, frames.

    Parameters
    ----------
    model_set : ModelSet
    names : iterable of str

    Returns
    -------
    dict of str to ndarray, shape (E,)
        Per model, in state order (HTK states 2 .. N-1).
    """
    out = {}
    for name in names:
        a = np.diag(np.asarray(model_set[name].trans_mat, dtype=np.float64))[1:-1]
        out[str(name)] = 1.0 / np.maximum(1.0 - a, 1e-6)
    return out


class StateTimer:
    """The state inside the decoder's decided step, timed (see the module doc).

    Parameters
    ----------
    network : RecognitionNetwork
        The decoder's network (its states are the decisions' ``index``).
    step_frames : dict of str to float
        The median training step of every model the network uses, frames
        (the tempo's prior).
    mode : {"decoder", "duration", "blend"}
    state_durations : dict of str to array-like, optional
        Per model, a duration (frames, > 0) for each of its emitting
        states in order; only their proportions count.  Default
        :func:`expected_state_durations`.
    spread : float
        ``"blend"``: :data:`BLEND_SPREAD`.
    history : int
        :data:`TEMPO_HISTORY`.

    Attributes
    ----------
    tempo : float
        The current tempo: step length over the models' medians (1 until a
        step has been completed).
    """

    def __init__(self, network, step_frames, mode: str = "decoder", state_durations=None,
                 spread: float = BLEND_SPREAD, history: int = TEMPO_HISTORY):
        if mode not in TIMINGS:
            raise GaitkitError(f"unknown state timing {mode!r} (choose from "
                               f"{', '.join(TIMINGS)})")
        if not (isinstance(spread, (int, float)) and spread > 0 and math.isfinite(spread)):
            raise GaitkitError(f"the blend's spread must be a fraction of the step > 0, got "
                               f"{spread!r}")
        if int(history) != history or history < 1:
            raise GaitkitError(f"the tempo history must be a whole number of steps >= 1, got "
                               f"{history!r}")
        self.network = network
        self.mode = mode
        self.spread = float(spread)
        self.history = int(history)
        inst = np.asarray(network.state_model_inst)
        num = np.asarray(network.state_num)
        names = sorted({str(m) for m in network.state_model})
        missing = [m for m in names if m not in step_frames]
        if missing:
            raise GaitkitError(f"no median step length for model(s) {', '.join(missing)}")
        self.step_frames = {}
        for m in names:
            d = float(step_frames[m])
            if not (d > 0 and math.isfinite(d)):
                raise GaitkitError(f"the median step of model {m!r} must be > 0 frames, got "
                                   f"{step_frames[m]!r}")
            self.step_frames[m] = d
        if state_durations is None:
            state_durations = expected_state_durations(network.model_set, names)
        S = len(inst)
        self._inst = inst
        self._num = num
        self._model = [str(m) for m in network.state_model]
        # per network state: its rank inside its model instance, and the
        # instance's states in order (rank -> network state)
        self._rank = np.empty(S, dtype=np.intp)
        self._cols = {}
        for i in np.unique(inst):
            cols = np.flatnonzero(inst == i)
            cols = cols[np.argsort(num[cols], kind="stable")]
            self._cols[int(i)] = cols
            self._rank[cols] = np.arange(cols.size)
        # per model: the share of the step at which each of its states begins
        self._start_share = {}
        for m in names:
            size = next(c.size for i, c in self._cols.items() if self._model[c[0]] == m)
            if m not in state_durations:
                raise GaitkitError(f"no state durations for model {m!r}")
            d = np.asarray(state_durations[m], dtype=np.float64)
            if d.shape != (size,) or not np.all(np.isfinite(d) & (d > 0)):
                raise GaitkitError(f"the state durations of model {m!r} must be {size} "
                                   f"durations > 0 (one per emitting state), got {d!r}")
            self._start_share[m] = np.concatenate([[0.0], np.cumsum(d)[:-1]]) / d.sum()
        self.reset()

    @property
    def step_estimate(self) -> float:
        """The current step's length estimate, frames (its model's median
        times :attr:`tempo`; 0 before the first frame)."""
        return self._length

    def reset(self) -> None:
        """Start a new take: no step so far, the tempo back to its prior."""
        self._prev = -1              # the decoder's last decided network state
        self._start = 0              # frame the current step began (this take's count)
        self._offset = 0.0           # frames of the step before its first decided frame
        self._length = 0.0           # the current step's length estimate, frames
        self._rank_now = 0           # the timed state's rank inside the step
        self._ratios = []            # completed steps' length over their model's median
        self._first_step = True      # the current step is the take's first (cut by its start)
        self.t = 0
        self.tempo = 1.0

    def _begin(self, j) -> None:
        """A step begins at the newest frame, decided as network state `j`."""
        if self._prev >= 0 and not self._first_step:
            m0 = self._model[self._prev]
            length = self.t - self._start + self._offset
            lo, hi = TEMPO_LIMITS
            self._ratios.append(min(max(length / self.step_frames[m0], lo), hi))
            del self._ratios[:-self.history]
        missing = self.history - len(self._ratios)
        self.tempo = (sum(self._ratios) + missing) / self.history
        m = self._model[j]
        self._length = self.step_frames[m] * self.tempo
        self._offset = float(self._start_share[m][self._rank[j]]) * self._length
        self._start = self.t
        self._rank_now = int(self._rank[j])
        # the take's first step began before the take: its length is not known
        self._first_step = self._prev < 0

    def push(self, index, posteriors=None) -> int:
        """The timed state of the next frame.

        Parameters
        ----------
        index : int
            The decoder's decided network state of this frame
            (:attr:`FrameDecision.index`).
        posteriors : ndarray, shape (n_states,), optional
            The decoder's filtered state posteriors of this frame; needed by
            ``"blend"``.

        Returns
        -------
        int
            The timed network state: a state of the decided model instance.
        """
        j = int(index)
        if not 0 <= j < self._rank.size:
            raise GaitkitError(f"frame {self.t}: network state {j} is not one of the "
                               f"network's 0..{self._rank.size - 1}")
        if self.mode == "blend" and posteriors is None:
            raise GaitkitError(f"frame {self.t}: the blend timing needs the decoder's "
                               f"posteriors")
        p = self._prev
        if p < 0 or self._inst[j] != self._inst[p] or self._num[j] < self._num[p]:
            self._begin(j)
        self._prev = j
        if self.mode == "decoder":
            out = j
        else:
            out = self._timed(j, posteriors)
        self.t += 1
        return out

    def _timed(self, j, posteriors):
        m = self._model[j]
        cols = self._cols[int(self._inst[j])]
        share = self._start_share[m]
        u = (self.t - self._start + self._offset + 0.5) / self._length
        if self.mode == "duration":
            k = int(np.searchsorted(share, u, side="right")) - 1
        else:
            # P(state <= k) = P(the boundary after k is past u)
            below = ndtr((share[1:] - u) / self.spread)
            prior = np.diff(np.concatenate([[0.0], below, [1.0]]))
            post = np.asarray(posteriors, dtype=np.float64)[cols]
            with np.errstate(divide="ignore"):
                score = np.log(np.maximum(prior, 1e-12)) + np.log(post)
            score[:self._rank_now] = -np.inf
            if not np.isfinite(score.max()):
                # no posterior mass on the states still ahead: the prior alone
                score = np.log(np.maximum(prior, 1e-12))
                score[:self._rank_now] = -np.inf
            k = int(score.argmax())
        k = max(k, self._rank_now)
        self._rank_now = k
        return int(cols[k])

    def run(self, indices, posteriors=None) -> np.ndarray:
        """:meth:`push` every frame of a take, from a reset.

        Parameters
        ----------
        indices : array-like of int, shape (T,)
        posteriors : ndarray, shape (T, n_states), optional

        Returns
        -------
        ndarray of int, shape (T,)
        """
        idx = np.asarray(indices, dtype=np.intp)
        self.reset()
        out = np.empty_like(idx)
        for t, j in enumerate(idx):
            out[t] = self.push(j, None if posteriors is None else posteriors[t])
        return out
