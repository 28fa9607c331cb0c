"""The realtime reconstructor: upper body in, lower body out, frame by frame.

Per input frame (the observed input statics of one frame, in the order of
the corpus manifest's ``mask.input_static``):

1. optional causal calibration of the input (an offset per input
   dimension, see :class:`Calibration`);
2. optional input deltas (HTK's regression over the corpus'
   ``DELTAWINDOW``; they need ``DELTAWINDOW`` frames of the future, so they
   add that delay);
3. the online decoder (:class:`gaitkit.decode.online.OnlineDecoder`) decides
   the model and state from the observed dimensions only; the state inside
   the decided step may be timed again by the frames since the step began
   and the tempo (:class:`gaitkit.decode.timing.StateTimer`, the
   ``state_timing`` option);
4. the covariance-based mapping (:class:`gaitkit.synth.mapping.StateMapping`)
   turns that state's Gaussian into the model of the output statics,
   deltas and accelerations given the input frame (a state with several
   mixture components: :class:`gaitkit.synth.mixmap.MixtureMapping`, the
   ``mixture_mapping`` option);
5. the mapped model enters the reactive MLPG engine (a P/C/F state queue,
   :class:`gaitkit.synth.reactive.WindowMLPG`, or the recursive engine),
   which returns the output frames that became ready.

Everything per model and mask (marginals, regressions, conditional
precisions, banded MLPG systems, the network's transition structure) is
computed in the constructor; :meth:`Reconstructor.push` only indexes,
multiplies and solves small fixed-size systems, and its memory does not
grow with the stream.
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from gaitkit.corpus.manifest import Manifest
from gaitkit.corpus.modeldir import ModelDir
from gaitkit.decode.network import named as named_network
from gaitkit.decode.online import OnlineDecoder
from gaitkit.decode.timing import StateTimer, expected_state_durations
from gaitkit.errors import GaitkitError, UsageError
from gaitkit.mocap import features as F
from gaitkit.mocap.bvh import Motion, read_bvh
from gaitkit.realtime.options import ReconstructorOptions
from gaitkit.synth.mapping import stacked_dims
from gaitkit.synth.mixmap import MixtureMapping, mapping_of_model_set
from gaitkit.synth.reactive import RecursiveFullMLPG, RecursiveMLPG, WindowMLPG
from gaitkit.synth.windows import as_windows

__all__ = ["Reconstructor", "OutputFrame", "ReplayResult", "Calibration", "load_model_dir",
           "corpus_windows", "ENGINES", "CALIBRATIONS", "ASSIGNMENTS",
           "phase_features", "step_duration_bounds", "training_step_frames",
           "calibration_prior", "causal_inputs"]

ENGINES = ("window", "recursive")
ASSIGNMENTS = ("auto", "hard", "soft")
CALIBRATIONS = ("none", "offset", "adaptive")


@dataclass(frozen=True)
class OutputFrame:
    """One synthesised frame.

    Attributes
    ----------
    index : int
        Frame number in the take (0-based, the input frame it belongs to).
    values : ndarray, shape (n_output_static,)
        The output statics (manifest ``mask.output_static`` order).
    label : str
        The decoded model (step) of this frame.
    state : int
        The HTK state number (2 .. N-1) the frame is mapped with: the
        decoder's, or timed inside the decoded step (``state_timing``).
    score : float
        The decoder's normalised log score of its own decided state.
    """
    index: int
    values: np.ndarray
    label: str
    state: int
    score: float


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """What a file replay produced (:meth:`Reconstructor.replay`).

    Attributes
    ----------
    outputs : ndarray, shape (T, n_output_static)
        Output statics per input frame.
    labels : list of str, length T
        The decoded model (step) of each frame.
    states : ndarray of int, shape (T,)
        The decoded HTK state numbers.
    wall_seconds : float
        Time of the whole replay.
    push_seconds : ndarray, shape (T + 1,), or None
        A streamed, timed replay: the time of each :meth:`Reconstructor.push`
        and, last, of the flush.  None for a take-at-a-time replay.
    """
    outputs: np.ndarray
    labels: list
    states: np.ndarray
    wall_seconds: float
    push_seconds: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        return int(self.outputs.shape[0])

    def stats(self, frame_rate) -> dict:
        """Throughput (``replay_fps``, ``realtime_factor`` at `frame_rate`,
        frames per second) and, for a timed stream, the per-push latency
        percentiles (``median_us``, ``p90_us``, ``p99_us``, ``max_us``,
        ``mean_us``, microseconds)."""
        n = self.n_frames
        fps = n / self.wall_seconds if self.wall_seconds > 0 else float("inf")
        out = {"frames": n, "replay_fps": fps, "realtime_factor": fps / float(frame_rate)}
        if self.push_seconds is not None and n:
            us = np.asarray(self.push_seconds[:n], dtype=np.float64) * 1e6
            out.update(median_us=float(np.median(us)), p90_us=float(np.percentile(us, 90)),
                       p99_us=float(np.percentile(us, 99)), max_us=float(us.max()),
                       mean_us=float(us.mean()))
        return out


class Calibration:
    """A causal offset per input dimension, for a performer who is not the
    performer of the training data (other rest angles).

    ``offset`` mode: the mean of the first `seconds` of input is compared
    with the training data's mean and the difference subtracted from every
    later frame (during those first seconds the running mean so far is
    used).  ``adaptive`` mode: the same with an exponential moving average
    of time constant `seconds`, so the offset keeps following slow drifts.

    With `prior_frames` ``n0`` the offset after ``n`` frames of the window
    is the running estimate times ``n / (n + n0)``: the posterior mean of
    an offset whose prior is 0 (``n0`` = the within-take variance over the
    variance of the offset across takes, :func:`calibration_prior`).  With
    ``n0 = 0`` the first frame is calibrated to the training mean itself,
    whatever it is, and the first frames carry almost nothing of the
    input's swing; the decoder then sits on one model until its longest
    step forces it on (the demo's regression, fixed by the prior).

    Parameters
    ----------
    mode : {"none", "offset", "adaptive"}
    target_mean : ndarray, shape (n,)
        The training data's mean of the input dimensions.
    frame_rate : float, frames per second
    seconds : float
    prior_frames : float or ndarray, shape (n,), frames
        ``n0`` (default 0: the offset estimate is trusted from the first
        frame on).
    """

    def __init__(self, mode, target_mean, frame_rate, seconds=2.0, prior_frames=0.0):
        if mode not in CALIBRATIONS:
            raise UsageError(f"unknown calibration {mode!r} (choose {', '.join(CALIBRATIONS)})")
        if not seconds > 0:
            raise UsageError(f"calibration seconds must be > 0, got {seconds!r}")
        self.mode = mode
        self.target = np.asarray(target_mean, dtype=np.float64)
        prior = np.broadcast_to(np.asarray(prior_frames, dtype=np.float64), self.target.shape)
        if not np.all(np.isfinite(prior) & (prior >= 0)):
            raise UsageError(f"calibration prior frames must be finite and >= 0, got "
                             f"{prior_frames!r}")
        self.prior = prior.copy()
        self.n_frames = max(1, int(round(seconds * frame_rate)))
        self.alpha = 1.0 / self.n_frames
        self._mean = np.zeros_like(self.target)
        # the weight once the window is full, computed once (the per-frame path)
        self._full_weight = self._weight(self.n_frames) if self.prior.any() else 1.0
        self.reset()

    def _weight(self, n):
        """The offset estimate's weight ``n / (n + n0)`` after ``n`` frames, shape
        (n,) or (len(n), dims) for an array of counts."""
        n = np.minimum(np.asarray(n, dtype=np.float64), self.n_frames)
        if n.ndim:
            n = n[:, None]
        return n / (n + self.prior)

    def reset(self):
        self._mean[:] = 0.0
        self.seen = 0

    def apply_all(self, x):
        """The calibrated frames of a whole take, shape (T, n): what calling
        the calibration on each frame in turn gives (from a reset)."""
        x = np.asarray(x, dtype=np.float64)
        if self.mode == "none" or x.shape[0] == 0:
            return x
        n = np.arange(1, x.shape[0] + 1)[:, None]
        if self.mode == "offset":
            mean = np.cumsum(x, axis=0) / n
            k = min(self.n_frames, x.shape[0]) - 1
            mean[k + 1:] = mean[k]
        else:
            mean = np.empty_like(x)
            m = np.zeros(x.shape[1])
            for t in range(x.shape[0]):
                m += max(self.alpha, 1.0 / (t + 1)) * (x[t] - m)
                mean[t] = m
        self.seen += x.shape[0]
        self._mean[:] = mean[-1]
        return x - (mean - self.target) * self._weight(np.arange(1, x.shape[0] + 1))

    def __call__(self, x):
        if self.mode == "none":
            return x
        self.seen += 1
        if self.mode == "offset":
            if self.seen <= self.n_frames:
                self._mean += (x - self._mean) / self.seen
        else:
            a = max(self.alpha, 1.0 / self.seen)
            self._mean += a * (x - self._mean)
        w = self._full_weight if self.seen >= self.n_frames else self._weight(self.seen)
        return x - (self._mean - self.target) * w


def corpus_windows(manifest: Manifest) -> tuple:
    """The windows the corpus' dynamic features were made with
    (:meth:`Manifest.windows`), as MLPG windows.

    HTS windows when ``gaitkit prepare --windows`` made the corpus, else the
    windows equal to HTK's regression deltas (``DELTAWINDOW``/``ACCWINDOW``).
    """
    return as_windows(manifest.windows())


def load_model_dir(model_dir, mixtures=None):
    """Read a model folder written by ``gaitkit train`` (:meth:`ModelDir.load`).

    Parameters
    ----------
    model_dir : str or os.PathLike
    mixtures : int, optional
        The training round of this many mixture components per state
        (``mixtures = [1, 2, 4]`` keeps every round); default the final one.

    Returns
    -------
    model_set : ModelSet
    manifest : Manifest
        The manifest of the corpus the models were trained on.
    train_stats : TrainStats or None
        Mean and std of every model dimension over the training data (used
        by the calibration).
    """
    return ModelDir(model_dir).load(mixtures)


#: The frame rate (fps) at which the decoder's re-synchronisation margin is
#: given: at another rate the margin in log units scales by rate / 30.
RESYNC_REFERENCE_RATE = 30.0
#: Seconds of input whose mean the decoder's offset calibration takes.
PHASE_CALIBRATION_SECONDS = 2.0
#: The decoder calibration's prior (:class:`Calibration`'s ``prior_frames``,
#: in seconds) for a model folder that does not record the training takes'
#: own (:func:`calibration_prior`; older folders, diagonal models).
PHASE_CALIBRATION_PRIOR_SECONDS = 1.0


def calibration_prior(takes) -> np.ndarray:
    """The calibration prior ``n0`` per dimension from training takes, frames.

    ``n0`` = the mean within-take variance over the variance of the take
    means: how many frames of a new take weigh as much as the prior that
    its offset is 0 (:class:`Calibration`).  A dimension whose take means
    do not vary gets the largest finite prior (1e6 frames: no calibration).

    Parameters
    ----------
    takes : sequence of ndarray, shape (T_i, n)
        At least two takes of the same dimensions.

    Returns
    -------
    ndarray, shape (n,)
    """
    if len(takes) < 2:
        raise GaitkitError(f"the calibration prior needs two takes or more, got {len(takes)}")
    means = np.array([np.mean(x, axis=0) for x in takes])
    within = np.mean([np.var(x, axis=0) for x in takes], axis=0)
    between = means.var(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        n0 = np.where(between > 0, within / between, np.inf)
    return np.minimum(n0, 1e6)
#: Step-duration bounds relative to the training steps: the shortest allowed
#: is this fraction of the median step, the longest this multiple of the
#: longest step.
STEP_MIN_OF_MEDIAN, STEP_MAX_OF_LONGEST = 0.6, 1.1


def training_step_frames(manifest) -> dict:
    """Frames of every complete training step, per model: ``{name: [n, ...]}``.

    A take's first and last steps are cut by the take's ends, so they are
    left out (unless a model has no other step).
    """
    full, cut = {}, {}
    for take in manifest.takes_of("train"):
        steps = take.steps
        for k, (start, end, name) in enumerate(steps):
            (full if 0 < k < len(steps) - 1 else cut).setdefault(str(name), []).append(
                int(end) - int(start))
    return {m: full.get(m) or cut[m] for m in set(full) | set(cut)}


def step_duration_bounds(step_frames) -> dict | None:
    """The decoder's ``(min, max)`` step durations in frames per model, or
    None without training steps (see :data:`STEP_MIN_OF_MEDIAN`)."""
    if not step_frames:
        return None
    return {m: (max(1, int(np.floor(STEP_MIN_OF_MEDIAN * np.median(v)))),
                max(1, int(np.ceil(STEP_MAX_OF_LONGEST * max(v)))))
            for m, v in step_frames.items()}


def expected_duration_bounds(model_set, names, factor=3.0) -> dict:
    """Step-duration bounds without training steps: at most `factor` times
    each model's expected duration (``sum 1 / (1 - a_ii)`` over its
    emitting states), at least one frame."""
    return {name: (1, max(1, int(np.ceil(factor * float(d.sum())))))
            for name, d in expected_state_durations(model_set, names).items()}


def phase_prior_frames(tuning, n_dims, frame_rate) -> np.ndarray:
    """The decoder calibration's prior n0 per input static, frames: the
    model folder's (:func:`calibration_prior`, recorded in its tuning),
    else :data:`PHASE_CALIBRATION_PRIOR_SECONDS` for every dimension."""
    prior = tuning.get("calibration_prior_frames")
    if prior is None or len(prior) != n_dims:
        return np.full(n_dims, PHASE_CALIBRATION_PRIOR_SECONDS * frame_rate)
    return np.asarray(prior, dtype=np.float64)


def phase_features(statics) -> np.ndarray:
    """The decoder's observation of a take: statics and their causal first
    differences (``x_t - x_(t-1)``, 0 at the first frame), shape (T, 2n).

    The difference stands for the models' delta (the central difference,
    which needs the next frame); it lags it by half a frame and adds no
    delay.  It carries the phase of the arm swing that the statics alone
    leave ambiguous.
    """
    x = np.asarray(statics, dtype=np.float64)
    d = np.zeros_like(x)
    d[1:] = x[1:] - x[:-1]
    return np.hstack([x, d])


def causal_inputs(statics, span=1, accels=False) -> np.ndarray:
    """The mapping's causal input: statics, their causal difference over
    `span` frames ``(x_t - x_(t-k)) / k`` standing for the delta and, with
    `accels`, the causal second difference ``x_t - 2 x_(t-1) + x_(t-2)``
    standing for the acceleration, shape (T, 2n) or (T, 3n).

    Frames before the take's first are taken equal to it (the differences
    start at 0).  The differences are in units per frame (per frame
    squared), the scale of the corpus' windows (HCopy's regression deltas,
    HTS's ``-0.5 0 0.5`` and ``1 -2 1``).  No delay: only past frames.
    """
    x = np.asarray(statics, dtype=np.float64)
    k = int(span)

    def back(j):
        """The take `j` frames back, shape (T, n)."""
        return np.concatenate([np.repeat(x[:1], min(j, len(x)), axis=0),
                               x[:max(len(x) - j, 0)]])
    parts = [x, (x - back(k)) / k]
    if accels:
        parts.append(x - 2.0 * back(1) + back(2))
    return np.hstack(parts)


def _state_timer(network, model_set, step_frames, mode) -> StateTimer:
    """The state timing of the reconstructor's decisions: the training
    steps' median per model as the tempo's prior (without training steps,
    the models' expected durations)."""
    names = sorted({str(m) for m in network.state_model})
    prior = {m: float(np.median(v)) for m, v in step_frames.items() if m in names}
    expected = expected_state_durations(model_set, [m for m in names if m not in prior])
    prior.update({m: float(d.sum()) for m, d in expected.items()})
    return StateTimer(network, prior, mode=mode)


class Reconstructor:
    """Decoder + mapping + state queue + MLPG, one frame at a time.

    Parameters
    ----------
    model_set : ModelSet
        Step models over the corpus' full vectors (statics, deltas, accels).
    manifest : Manifest
        The manifest of the corpus the models were trained on.
    options : ReconstructorOptions, optional
        Decoder, mapping, queue and engine settings (their help, limits and
        defaults: :data:`gaitkit.realtime.options.SETTINGS`); the defaults
        when not given.
    train_mean : ndarray, optional
        Mean of every model dimension over the training data (needed by a
        calibration).
    **settings
        Settings by name (``past=10, strategy="filter"``), applied over
        `options`.

    Attributes
    ----------
    settings : ReconstructorOptions
    options : dict
        The same as a dict (for status replies).
    input_dim, output_dim : int
    input_names, output_names : list of str
    frame_rate : float
    delay : int
        Frames between an input frame and its output frame.
    """

    def __init__(self, model_set, manifest, options: ReconstructorOptions | None = None, *,
                 train_mean=None, **settings):
        o = options if options is not None else ReconstructorOptions()
        if settings:
            o = o.changed(**settings)
        strategy, lag, past, current, future = o.strategy, o.lag, o.past, o.current, o.future
        mapping, covariance, input_deltas = o.mapping, o.covariance, o.input_deltas
        calibration, network, assignment = o.calibration, o.network, o.assignment
        tuning = manifest.extra.get("tuning") or {}
        # shrinkage < 0 and causal_deltas "auto": the model folder's
        # leave-one-take-out choice (gaitkit train), else the exact mapping
        shrinkage = o.shrinkage if o.shrinkage >= 0 else float(tuning.get("shrinkage", 0.0))
        causal_deltas = (o.causal_deltas == "on" or o.causal_deltas == "auto"
                         and tuning.get("input_deltas") == "causal" and not input_deltas)
        # the mapping's other choices: "auto" / 0 are the folder's, else today's
        shrink_to = o.shrink_to if o.shrink_to != "auto" else str(tuning.get("shrink_to",
                                                                             "zero"))
        cond_cov = (o.conditional_covariance if o.conditional_covariance != "auto"
                    else str(tuning.get("conditional_covariance", "ridge")))
        causal_span = o.causal_span or int(tuning.get("causal_span", 1))
        pool_shrinkage = (o.pool_shrinkage if o.pool_shrinkage >= 0
                          else float(tuning.get("pool_shrinkage", 0.0)))
        variance_scale = tuning.get("variance_scale") if o.variance_scale == "auto" else None
        causal_accels = causal_deltas and (o.causal_accels == "on" or o.causal_accels == "auto"
                                           and bool(tuning.get("causal_accels", False)))
        if causal_deltas and input_deltas:
            raise UsageError("causal_deltas and input_deltas are two ways of giving the "
                             "mapping the input's deltas: choose one")
        decoder_input, step_bounds = o.decoder_input, o.step_bounds
        # the margin is a gap between path scores, which grows with the frames
        # per second of the same evidence: it is per 1/30 s (the rate it was
        # chosen at), so the same walk at 120 fps re-synchronises as at 30
        resync = (o.resync * manifest.frame_rate / RESYNC_REFERENCE_RATE
                  if o.resync > 0 and strategy == "viterbi" else None)
        self.model_set = model_set
        self.manifest = manifest
        self.settings = o
        self.options = o.as_dict()
        self.shrinkage, self.causal_deltas = shrinkage, causal_deltas   # as resolved
        self.shrink_to, self.conditional_covariance = shrink_to, cond_cov
        self.causal_span, self.causal_accels = causal_span, causal_accels
        self.pool_shrinkage = pool_shrinkage
        self.assignment = ("soft" if assignment == "soft" or assignment == "auto"
                           and tuning.get("assignment") == "soft" else "hard")
        n_static, vec_size = manifest.n_static, manifest.vec_size
        if model_set.options.vec_size != vec_size:
            raise GaitkitError(f"the models have vector size {model_set.options.vec_size}, "
                               f"the corpus manifest {vec_size}")
        n_windows = len(manifest.blocks)
        self.n_static = n_static
        in_static, out_static = manifest.input_static, manifest.output_static
        if in_static.size == 0 or out_static.size == 0:
            raise GaitkitError("the corpus manifest has an empty input or output mask")
        self.in_static, self.out_static = in_static, out_static
        self.input_names, self.output_names = manifest.input_names, manifest.output_names
        self.input_dim, self.output_dim = in_static.size, out_static.size
        self.frame_rate = manifest.frame_rate
        if (input_deltas or causal_deltas) and n_windows < 2:
            raise UsageError("input deltas asked for, but the corpus has no deltas")
        self._causal = bool(causal_deltas)
        windows = corpus_windows(manifest)
        if causal_accels and n_windows < 3:
            raise UsageError("causal accelerations asked for, but the corpus has no "
                             "accelerations")
        x_dims = stacked_dims(in_static, n_static, 3 if causal_accels else
                              2 if input_deltas or causal_deltas else 1)
        y_dims = stacked_dims(out_static, n_static, n_windows)
        self.x_dims, self.y_dims = x_dims, y_dims
        # network, decoder: a realtime decoder needs a network without end
        labels = list(manifest.labels)
        net = named_network(network, model_set, labels, online=True)
        self.step_frames = training_step_frames(manifest)
        bounds = None
        if step_bounds:
            bounds = step_duration_bounds(self.step_frames) or expected_duration_bounds(
                model_set, labels)
        self._phase = decoder_input in ("phase", "phase-raw")
        dec_dims = stacked_dims(in_static, n_static, 2) if self._phase and n_windows >= 2 \
            else x_dims
        self._phase = self._phase and n_windows >= 2
        offset_prior = None
        if o.offset_variance and self._phase and decoder_input == "phase" \
                and calibration == "none" and train_mean is not None:
            # the phase calibration's offset (see below) is uncertain over
            # the first frames; the differences carry no offset
            offset_prior = np.r_[phase_prior_frames(tuning, in_static.size, self.frame_rate),
                                 np.full(in_static.size, np.inf)]
        self.decoder = OnlineDecoder(
            net, dims=dec_dims, strategy=strategy, lag=lag, durations=bounds, resync=resync,
            entry=o.decoder_entry, resync_hold=o.resync_hold, offset_prior=offset_prior,
            offset_window=max(1, int(round(PHASE_CALIBRATION_SECONDS * self.frame_rate))))
        # mapping, once per state and mask (mixture states: a mixture of
        # regressions, unless mixture_mapping is heaviest)
        map_x = x_dims if mapping else np.zeros(0, dtype=np.intp)
        self.mapping = mapping_of_model_set(model_set, map_x, y_dims, feed=o.mixture_mapping,
                                            covariance=covariance, warn=False,
                                            shrinkage=shrinkage, shrink_to=shrink_to,
                                            conditional_covariance=cond_cov,
                                            pool_shrinkage=pool_shrinkage,
                                            variance_scale=variance_scale)
        self._mixture = isinstance(self.mapping, MixtureMapping)
        self.identity_mapping = self.mapping.identity
        self._net_to_map = np.array([self.mapping.index(str(net.state_model[j]),
                                                        int(net.state_num[j]))
                                     for j in range(net.n_states)], dtype=np.intp)
        self._soft = self.assignment == "soft"
        self._net_labels = [str(m) for m in net.state_model]
        self._net_state_num = np.asarray(net.state_num, dtype=np.intp)
        # synthesis engine
        if o.engine == "window":
            self.engine = WindowMLPG(windows, out_static.size, past, current, future,
                                     covariance=covariance)
        elif covariance == "diag":
            self.engine = RecursiveMLPG(windows, out_static.size, future)
        else:
            self.engine = RecursiveFullMLPG(windows, out_static.size, future)
        # the state inside each decided step (state_timing)
        self.timer = _state_timer(net, model_set, self.step_frames, o.state_timing)
        # calibration
        target = None
        if train_mean is not None:
            target = np.asarray(train_mean, dtype=np.float64)[in_static]
        if calibration != "none" and target is None:
            raise UsageError("a calibration needs the training data's mean "
                             "(train_stats.json in the model folder)")
        self._train_mean = train_mean
        prior = phase_prior_frames(tuning, in_static.size, self.frame_rate)
        if calibration != "none":
            # a calibration asked for (a performer unlike the training
            # takes'): the decoder's input is calibrated the same way
            self._phase_calibration = Calibration(calibration, target, self.frame_rate,
                                                  o.calibration_seconds)
        else:
            self._phase_calibration = Calibration(
                "offset" if target is not None and decoder_input != "phase-raw" else "none",
                target if target is not None else np.zeros(in_static.size),
                self.frame_rate, PHASE_CALIBRATION_SECONDS, prior_frames=prior)
        self.calibration = Calibration(calibration, target if target is not None
                                       else np.zeros(in_static.size),
                                       self.frame_rate, o.calibration_seconds)
        # input deltas: the corpus' delta window over the calibrated input,
        # clamped at the take's start (as HCopy does), `right` frames late
        self._delta_win = windows[1] if input_deltas else None
        self._in_delay = windows[1].right if input_deltas else 0
        self._hist = (windows[1].right - windows[1].left + 1) if input_deltas else \
            max(causal_span, 2 if causal_accels else 1) + 1 if self._causal else 1
        self.delay = self._in_delay + int(lag) + int(future)
        self.reset()

    @classmethod
    def from_model_dir(cls, model_dir, *, mixtures=None, **kwargs) -> "Reconstructor":
        """Build from a ``gaitkit train`` folder (see :func:`load_model_dir`; `mixtures`
        picks a training round)."""
        model_set, manifest, stats = load_model_dir(model_dir, mixtures)
        if stats is not None:
            kwargs.setdefault("train_mean", stats.mean)
        return cls(model_set, manifest, **kwargs)

    # -- stream state -------------------------------------------------------
    def reset(self) -> None:
        """Start a new take."""
        self.decoder.reset()
        self.timer.reset()
        self.engine.reset()
        self.calibration.reset()
        self.frames_in = 0
        self.frames_out = 0
        self._flushed = False
        self._raw = deque(maxlen=self._hist)          # calibrated input statics
        self._phase_calibration.reset()
        self._phase_prev = None                        # the decoder's last static input
        self._phase_obs = {}                           # frame -> decoder observation
        self._obs = {}                                 # frame -> observed vector
        self._decisions = deque()                      # (frame, label, state, score)

    def configure(self, options: ReconstructorOptions | None = None, **changes) -> None:
        """Change settings (``past``, ``future``, ``mapping``, ``strategy``, ``lag``, ...).

        The reconstructor is rebuilt with the new settings (the per-model
        precomputation runs again) and starts a new take.  Leaving the
        fixed-lag strategy without naming a lag sets it to 0.

        Parameters
        ----------
        options : ReconstructorOptions, optional
            All the settings at once (then `changes` apply over them).
        **changes
            Settings by name; None values are ignored.

        Raises
        ------
        UsageError
            An unknown setting or a value outside its limits; this
            reconstructor is then left as it was.
        """
        target = (options if options is not None else self.settings).changed(**changes)
        # build the new one first: a bad option leaves this one as it was
        new = Reconstructor(self.model_set, self.manifest, target, train_mean=self._train_mean)
        self.__dict__.update(new.__dict__)

    def describe(self) -> dict:
        """Options and counters, for a status query."""
        return dict(self.options, frames_in=self.frames_in, frames_out=self.frames_out,
                    delay=self.delay, input_dim=self.input_dim, output_dim=self.output_dim,
                    identity_mapping=bool(self.identity_mapping))

    # -- per frame ------------------------------------------------------------
    def _observed(self, newest, final=False):
        """Observed vectors that became complete: ``[(frame, vector)]``.

        Without input deltas that is the newest frame.  With them, frame
        ``f`` needs the frames ``f + left .. f + right`` of the delta window
        (clamped to the take's first frame, and at :meth:`flush` to its
        last), so it is complete ``right`` frames later.
        """
        raw = self._raw
        if self._causal:
            # frames before the take's first are the first (causal_inputs)
            n, k = len(raw), self.causal_span
            parts = [raw[-1], (raw[-1] - raw[max(n - 1 - k, 0)]) / k]
            if self.causal_accels:
                parts.append(raw[-1] - 2.0 * raw[max(n - 2, 0)] + raw[max(n - 3, 0)])
            return [(newest, np.concatenate(parts))]
        if self._delta_win is None:
            return [(newest, raw[-1])]
        win = self._delta_win
        oldest = newest - len(raw) + 1
        targets = (range(max(0, newest - win.right + 1), newest + 1) if final
                   else [newest - win.right] if newest >= win.right else [])
        out = []
        for f in targets:
            d = sum(c * raw[min(max(f + j, 0), newest) - oldest]
                    for j, c in zip(range(win.left, win.right + 1), win.coefficients) if c)
            out.append((f, np.concatenate([raw[f - oldest], d])))
        return out

    def _map_soft(self, weights, x):
        """Posterior-weighted sum of every state's ``(P mean, P)``."""
        m = self.mapping
        if self._mixture:
            return m.map_soft_weighted(weights, x)
        wm = weights @ m.weighted_offsets
        if m.nx:
            wm = wm + np.tensordot(weights, m.weighted_regressions, axes=1) @ x
        return wm, np.tensordot(weights, m.precisions, axes=1)

    def _synthesise(self, decisions):
        frames = []
        for frame, label, state, score, net_state, x, weights in decisions:
            xm = x if self.options["mapping"] else x[:0]
            if weights is None:
                wm, prec = self.mapping.map_weighted(self._net_to_map[net_state], xm)
            else:
                wm, prec = self._map_soft(weights, xm)
            self._decisions.append((frame, label, state, score))
            ready = self.engine.push_weighted(wm, prec)
            frames.extend(self._emit(ready))
        return frames

    def _emit(self, ready):
        out = []
        for row in ready:
            frame, label, state, score = self._decisions.popleft()
            out.append(OutputFrame(frame, row, label, state, score))
            self.frames_out += 1
        return out

    def _state_weights(self, frame):
        if not self._soft:
            return None
        post = self.decoder.posterior(frame)
        w = np.bincount(self._net_to_map, weights=post, minlength=self.mapping.n_states)
        return w / w.sum()

    def _timed(self, d):
        """A decoder decision as the reconstructor's decision tuple, its state
        inside the step timed (:class:`gaitkit.decode.timing.StateTimer`)."""
        j = self.timer.push(d.index, self.decoder.posterior(d.frame)
                            if self.timer.mode == "blend" else None)
        return (d.frame, d.label, int(self._net_state_num[j]), d.score, j,
                self._obs.pop(d.frame), self._state_weights(d.frame))

    def _decide(self, observed):
        decisions = []
        for f, x in observed:
            self._obs[f] = x
            d = self.decoder.push(self._phase_obs.pop(f) if self._phase else x)
            if d is not None:
                decisions.append(self._timed(d))
        return decisions

    def push(self, frame) -> list:
        """Consume one input frame; return the output frames that became ready.

        Parameters
        ----------
        frame : array-like, shape (input_dim,)
            The input statics (radians), in ``input_names`` order.

        Returns
        -------
        list of OutputFrame
            Empty while the delay (input deltas, decoder lag, F) fills; one
            frame per input frame afterwards (C frames every C frames).
        """
        if self._flushed:
            raise GaitkitError("the take was flushed: call reset() to start a new one")
        x = np.asarray(frame, dtype=np.float64)
        if x.shape != (self.input_dim,):
            raise GaitkitError(f"frame {self.frames_in}: expected {self.input_dim} input values, "
                               f"got shape {x.shape}")
        if not np.all(np.isfinite(x)):
            raise GaitkitError(f"frame {self.frames_in}: input has NaN or infinite values")
        t = self.frames_in
        self.frames_in += 1
        if self._phase:
            xc = self._phase_calibration(x)
            prev = xc if self._phase_prev is None else self._phase_prev
            self._phase_obs[t] = np.concatenate([xc, xc - prev])
            self._phase_prev = xc
        self._raw.append(self.calibration(x))
        return self._synthesise(self._decide(self._observed(t)))

    def flush(self) -> list:
        """End of the take: the frames still waiting in the delays."""
        frames = []
        if self.frames_in == 0 or self._flushed:
            return frames
        self._flushed = True
        if self._in_delay:
            frames += self._synthesise(self._decide(self._observed(self.frames_in - 1,
                                                                   final=True)))
        decisions = [self._timed(d) for d in self.decoder.flush()]
        frames += self._synthesise(decisions)
        frames += self._emit(self.engine.flush())
        return frames

    def _check_take(self, inputs):
        x = np.asarray(inputs, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.input_dim:
            raise GaitkitError(f"replay takes frames of shape (T, {self.input_dim}), "
                               f"got {x.shape}")
        bad = np.flatnonzero(~np.all(np.isfinite(x), axis=1))
        if bad.size:
            raise GaitkitError(f"frame {bad[0]}: input has NaN or infinite values")
        return x

    def _stream(self, x, timed=False, frames=None):
        """Push every frame of `x` and flush (from a reset): the streamed replay.

        Returns ``(outputs, labels, states, push_seconds)``; `frames`, a
        list, also collects the :class:`OutputFrame` objects.
        """
        self.reset()
        n = x.shape[0]
        out = np.zeros((n, self.output_dim))
        labels = [""] * n
        states = np.zeros(n, dtype=np.intp)
        times = np.empty(n + 1) if timed else None
        clock = time.perf_counter
        ready = []
        for t in range(n):
            if timed:
                t0 = clock()
                ready = self.push(x[t])
                times[t] = clock() - t0
            else:
                ready = self.push(x[t])
            for f in ready:
                out[f.index], labels[f.index], states[f.index] = f.values, f.label, f.state
            if frames is not None:
                frames += ready
        t0 = clock()
        ready = self.flush()
        if timed:
            times[n] = clock() - t0
        for f in ready:
            out[f.index], labels[f.index], states[f.index] = f.values, f.label, f.state
        if frames is not None:
            frames += ready
        if self.frames_out != n:
            raise GaitkitError(f"the reconstructor returned {self.frames_out} frames for "
                               f"{n} input frames")
        return out, labels, states, times

    def replay(self, inputs, *, stream=False, timed=False) -> ReplayResult:
        """File replay: the frames that streaming the take gives.

        By default the take is computed a take at a time: the decoder
        scores every frame in one batched call (and, with the
        ``"viterbi"`` strategy, decides them by the bare partial-Viterbi
        recursion, :meth:`OnlineDecoder.viterbi_states`); the mapping maps
        the decided states' models in one product per state; the MLPG is
        the engine's :meth:`run_weighted` (one compiled loop with numba).
        The soft assignment takes every frame's filtered posteriors from
        one pass of the forward filter
        (:meth:`OnlineDecoder.filtered_posteriors`) and weights the mapped
        models in matrix products.  The decisions and frames are the
        streaming ones.  With `stream` (or `timed`, or the ``"blend"`` state
        timing, which needs each frame's posteriors as they come) every
        frame is pushed as a live stream would, and `timed` records the
        time of each push.

        Parameters
        ----------
        inputs : ndarray, shape (T, input_dim)
        stream : bool
        timed : bool
            Stream and time every push (``ReplayResult.push_seconds``).

        Returns
        -------
        ReplayResult
        """
        x = self._check_take(inputs)
        # No BLAS limit is entered here (nor per push): threadpoolctl reads
        # the process' library list on every entry, ~2-5 ms, more than a
        # short take's whole replay (tools/bench_reconstructor.py
        # --gc-freeze).  The realtime path relies on the process-wide limit
        # set once at start-up (every gaitkit command does it, --threads;
        # a script calls gaitkit.blas.use_threads).
        wall = time.perf_counter()
        # the blend timing needs each frame's posteriors, as they come
        if stream or timed or self.timer.mode == "blend" or x.shape[0] == 0:
            outputs, labels, states, times = self._stream(x, timed=timed)
            return ReplayResult(outputs, labels, states, time.perf_counter() - wall, times)
        outputs, labels, states = self._replay_batched(x)
        return ReplayResult(outputs, labels, states, time.perf_counter() - wall)

    def mapped_take(self, inputs) -> tuple:
        """The mapped models of a take, as the take-at-a-time replay feeds MLPG
        (hard assignment, one Gaussian per state).

        Parameters
        ----------
        inputs : ndarray, shape (T, input_dim)

        Returns
        -------
        states : ndarray of int, shape (T,)
            The mapping's state of each frame (:meth:`StateMapping.index`).
        means : ndarray, shape (T, ny)
            The mapped means of the output statics, deltas and
            accelerations (window-major).
        variances : ndarray, shape (T, ny)
            Their mapped variances (the diagonal of ``S_y|x``).
        """
        if self._mixture:
            raise GaitkitError("mapped_take maps with one Gaussian per state; this mapping "
                               "is a mixture of regressions")
        x = self._check_take(inputs)
        net_states, obs, _ = self._decoded(x)
        self.reset()
        s = self._net_to_map[net_states]
        means, _ = self.mapping.map_sequence(s, obs if self.options["mapping"] else obs[:, :0])
        return s, means, np.diagonal(self.mapping.covariances, axis1=1, axis2=2)[s]

    def decided_take(self, inputs) -> tuple:
        """The decoder's side of a take-at-a-time replay: what :meth:`map_take`
        maps.

        Parameters
        ----------
        inputs : ndarray, shape (T, input_dim)

        Returns
        -------
        net_states : ndarray of int, shape (T,)
            The network state decided at each frame (state timing applied).
        observations : ndarray, shape (T, nx)
            The mapping's input of each frame (calibrated statics and this
            reconstructor's input deltas / accelerations).
        posteriors : ndarray, shape (T, n_network_states), or None
            The decoder's filtered posteriors of each frame (the soft
            assignment's weights); None with the hard assignment.
        """
        return self._decoded(self._check_take(inputs))

    def _decoded(self, x):
        """:meth:`decided_take` of a checked take (from a reset)."""
        self.reset()
        n = x.shape[0]
        raw = self.calibration.apply_all(x)
        if self._causal:
            obs = causal_inputs(raw, self.causal_span, self.causal_accels)
        elif self._delta_win is None:
            obs = raw
        else:
            win = self._delta_win
            t = np.arange(n)
            delta = sum(c * raw[np.clip(t + j, 0, n - 1)]
                        for j, c in zip(range(win.left, win.right + 1), win.coefficients) if c)
            obs = np.hstack([raw, delta])
        dec_obs = phase_features(self._phase_calibration.apply_all(x)) if self._phase else obs
        if self.options["strategy"] == "viterbi":
            net_states = self.decoder.viterbi_states(dec_obs)
        else:
            decisions = self.decoder.push_many(dec_obs) + self.decoder.flush()
            if len(decisions) != n:
                raise GaitkitError(f"the decoder decided {len(decisions)} frames of {n}")
            net_states = np.array([d.index for d in decisions], dtype=np.intp)
        net_states = self.timer.run(net_states)
        post = self.decoder.filtered_posteriors(dec_obs) if self._soft else None
        return net_states, obs, post

    def _replay_batched(self, x):
        net_states, obs, post = self._decoded(x)
        n = x.shape[0]
        outputs = self.map_take(net_states, obs, posteriors=post)
        self.frames_in = self.frames_out = n
        self._flushed = True
        return (outputs, [self._net_labels[j] for j in net_states],
                self._net_state_num[net_states])

    def map_states(self, mapping) -> np.ndarray:
        """The state of `mapping` of every network state, shape (n_network_states,)
        (:meth:`StateMapping.index`)."""
        return np.array([mapping.index(self._net_labels[j], int(self._net_state_num[j]))
                         for j in range(len(self._net_labels))], dtype=np.intp)

    def map_take(self, net_states, observations, *, posteriors=None, mapping=None) -> np.ndarray:
        """The output statics of a take from the decoder's decisions: each
        frame's mapped model (its decided state's, or with `posteriors` the
        posterior-weighted sum of every state's ``(P mean, P)``, the soft
        assignment) through the MLPG engine's :meth:`run_weighted`.

        What :meth:`replay` computes after the decoder; with another
        `mapping` (the same models, other mapping settings, e.g. a tuning
        candidate's) the decisions of one decoding serve several mappings.
        Leaves the engine's stream state used: :meth:`reset` before pushing.

        Parameters
        ----------
        net_states : ndarray of int, shape (T,)
            Network states (:meth:`decided_take`).
        observations : ndarray, shape (T, nx)
            The mapping's input of each frame (``nx`` of `mapping`).
        posteriors : ndarray, shape (T, n_network_states), optional
            The decoder's filtered posteriors of each frame: soft assignment.
        mapping : StateMapping or MixtureMapping, optional
            Default this reconstructor's own.

        Returns
        -------
        ndarray, shape (T, output_dim)
        """
        own = mapping is None
        m = self.mapping if own else mapping
        to_map = self._net_to_map if own else self.map_states(m)
        obs = np.asarray(observations, dtype=np.float64)
        if not self.options["mapping"]:
            obs = obs[:, :0]
        if obs.ndim != 2 or obs.shape[1] != m.nx or obs.shape[0] != len(net_states):
            raise GaitkitError(f"map_take takes ({len(net_states)}, {m.nx}) observations "
                               f"for {len(net_states)} decided frames, got {obs.shape}")
        mixture = isinstance(m, MixtureMapping)
        self.engine.reset()
        if posteriors is not None:
            # every state's weight: its network states' posteriors summed
            # (the streamed _state_weights, in one product)
            member = np.zeros((len(to_map), m.n_states))
            member[np.arange(len(to_map)), to_map] = 1.0
            w = np.asarray(posteriors, dtype=np.float64) @ member
            w /= w.sum(axis=1, keepdims=True)
            if mixture:
                pairs = [m.map_soft_weighted(w[t], obs[t]) for t in range(obs.shape[0])]
                wm = np.array([p[0] for p in pairs]).reshape(obs.shape[0], m.ny)
                prec = np.array([p[1] for p in pairs]).reshape(
                    (obs.shape[0],) + m.components.precisions.shape[1:])
                return self.engine.run_weighted(wm, prec)
            wm = w @ m.weighted_offsets
            if m.nx:
                for s in np.flatnonzero(w.any(axis=0)):
                    wm += w[:, s, None] * (obs @ m.weighted_regressions[s].T)
            return self.engine.run_weighted(wm, np.tensordot(w, m.precisions, axes=1))
        s = to_map[np.asarray(net_states, dtype=np.intp)]
        if mixture:
            return self.engine.run_weighted(*m.map_sequence_weighted(s, obs))
        wm = m.weighted_offsets[s]
        if m.nx:
            # one product per state used: the frames sorted by state
            order = np.argsort(s, kind="stable")
            bounds = np.flatnonzero(np.diff(s[order])) + 1
            for rows in np.split(order, bounds):
                wm[rows] += obs[rows] @ m.weighted_regressions[s[rows[0]]].T
        return self.engine.run_weighted(wm, m.precisions[s])

    def run(self, inputs) -> tuple:
        """The streamed replay with every :class:`OutputFrame` (scores
        included): what :meth:`replay` with ``stream=True`` computes.

        Parameters
        ----------
        inputs : ndarray, shape (T, input_dim)

        Returns
        -------
        outputs : ndarray, shape (T, output_dim)
        frames : list of OutputFrame
        """
        frames = []
        outputs = self._stream(np.asarray(inputs, dtype=np.float64), frames=frames)[0]
        return outputs, frames

    # -- input vectors from a BVH take ----------------------------------------
    def input_frames(self, bvh) -> np.ndarray:
        """The input vectors of a BVH take, in the order :meth:`push` takes them.

        The features the model was trained on (the corpus' feature spec:
        each input joint's rotation vector, radians), columns
        :attr:`input_names`; a take at another frame rate is resampled to
        :attr:`frame_rate` first, as ``gaitkit prepare`` would.  The whole
        take is returned, uncropped.

        Parameters
        ----------
        bvh : str, os.PathLike or Motion
            A BVH file, or a take already read
            (:func:`gaitkit.mocap.bvh.read_bvh`), with the corpus' skeleton.

        Returns
        -------
        ndarray, shape (T, input_dim), float64
            T frames at :attr:`frame_rate`.

        Raises
        ------
        UsageError
            The take's skeleton is not the corpus' (names the first
            missing joint).
        """
        motion = bvh if isinstance(bvh, Motion) else read_bvh(bvh)
        spec = self.manifest.features
        if motion.skeleton.names != spec.skeleton.names:
            missing = [j for j in spec.joints if j not in motion.skeleton.names]
            raise UsageError(f"take {motion.name or '<motion>'} has another skeleton than the "
                             f"model's corpus" + (f" (no joint {missing[0]})" if missing else ""))
        if abs(motion.fps - self.frame_rate) > 1e-3 * self.frame_rate:
            motion = F.resample(motion, self.frame_rate)
        return F.extract_features(motion, spec)[:, self.in_static]
