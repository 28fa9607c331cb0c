"""The reconstructor's settings, declared once.

:class:`ReconstructorOptions` is a frozen dataclass whose every field
carries a :class:`Setting` in its metadata: the kind, the default, the
limits or choices, the units, the help text and the recipe (TOML) key.
Everything that reads a reconstructor setting is generated from it:

* the command-line options of ``gaitkit reconstruct``, ``serve`` and
  ``demo`` (:mod:`gaitkit.cli.options` makes them from :data:`SETTINGS`);
* the ``/gaitkit/config`` and ``--stdin`` ``config`` parser
  (:func:`parse_value`, :func:`parse_pairs`);
* the check of the recipe file's ``[decode]`` and ``[synthesis]`` keys
  (:func:`toml_check`, :func:`from_recipe`).

Adding a setting is one field here (and its line in ``defaults.toml``; a
test keeps the two equal).  The limits bound what one sender of ``gaitkit
serve`` can make the server spend: the state queue's P/C/F and the
decoder's lag decide a frame's cost and a stream's memory.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from gaitkit.errors import UsageError

__all__ = ["Setting", "ReconstructorOptions", "SETTINGS", "MAX_PAST", "MAX_CURRENT",
           "MAX_FUTURE", "MAX_LAG", "parse_value", "parse_pairs", "toml_check", "toml_keys",
           "from_recipe"]

#: Limits of the state queue and of the decoder's lag (frames): 5 s of
#: past, 2 s of future and of lag at 30 fps.  A frame's cost grows with
#: P + C + F (the window MLPG's system) and a stream's memory with P + C + F
#: and the lag, so these bound both.  Measured on a 24-in/21-out Bandai
#: model, the dearest settings within them (full precisions, P = 150,
#: F = 60) take ~37 MB and ~15 ms a frame (the recursive engine with full
#: precisions and F = 60: ~15 MB, ~57 ms); ``gaitkit serve`` measures each
#: stream's cost per frame and memory when it builds it, against its own
#: limits.
MAX_PAST = 150
MAX_CURRENT = 30
MAX_FUTURE = 60
MAX_LAG = 60

_TRUE = ("1", "on", "true", "yes", "t")
_FALSE = ("0", "off", "false", "no", "f")


@dataclass(frozen=True)
class Setting:
    """What one reconstructor setting is and accepts.

    Parameters
    ----------
    default : bool, int, float or str
        Also decides the kind of value (a bool is a flag, a str a choice).
    help : str
        One sentence or two, for ``--help`` and the docs.
    low, high : number, optional
        Inclusive limits of an int or float setting.
    choices : tuple of str, optional
        The names a str setting accepts.
    units : str, optional
        E.g. ``"frames"``, ``"s"``.
    toml : (str, str)
        ``(section, key)`` of the recipe file.
    toml_extra : tuple of str
        Names the recipe key accepts beyond `choices` because another step
        reads it too (``network = "grammar"`` is for offline decoding; the
        reconstructor then uses the endless ``"alternating"``).
    aliases : tuple of str
        Deprecated command-line names, hidden from ``--help``.
    """

    default: object
    help: str
    low: float | None = None
    high: float | None = None
    choices: tuple = ()
    units: str = ""
    toml: tuple = ()
    toml_extra: tuple = ()
    aliases: tuple = ()
    name: str = ""

    @property
    def kind(self) -> type:
        return type(self.default)

    @property
    def flag(self) -> str:
        """The command-line name: the field's name with dashes."""
        return "--" + self.name.replace("_", "-")

    def describe_limits(self) -> str:
        """``"0..100 frames"``, ``"diag, full"`` or ``"on/off"``."""
        if self.kind is bool:
            return "on/off"
        if self.choices:
            return ", ".join(self.choices)
        units = f" {self.units}" if self.units else ""
        return f"{self.low:g}..{self.high:g}{units}"

    def check(self, value, *, strict: bool = True):
        """`value` as this setting's kind, inside its limits.

        Parameters
        ----------
        value : bool, int, float or str
            A Python value of the right kind (``strict``) or, with
            ``strict=False``, as received over OSC or on stdin: a string
            (``"20"``, ``"on"``), a float of a whole number for an int
            (Pure Data sends only floats), 0/1 for a flag.

        Raises
        ------
        UsageError
            Naming the setting and what it accepts.
        """
        kind = type(self.default)
        if isinstance(value, str) and not strict and kind is not str:
            text = value.strip().lower()
            if kind is bool:
                if text in _TRUE:
                    return True
                if text in _FALSE:
                    return False
                raise self._refuse(value)
            try:
                value = float(text)
            except ValueError:
                raise self._refuse(value) from None
        if kind is bool:
            if isinstance(value, bool):
                return value
            if not strict and isinstance(value, (int, float)) and value in (0, 1):
                return bool(value)
            raise self._refuse(value)
        if kind is str:
            if isinstance(value, str) and value in self.toml_extra:
                raise UsageError(f"{self.name} {value!r} is for offline decoding only; here "
                                 f"choose {', '.join(self.choices)}")
            if not isinstance(value, str) or value not in self.choices:
                raise UsageError(f"unknown {self.name} {value!r:.60} (choose "
                                 f"{', '.join(self.choices)})")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self._refuse(value)
        if not math.isfinite(value):
            raise self._refuse(value)
        if kind is int:
            if isinstance(value, float) and (strict or value != int(value)):
                raise self._refuse(value)
            value = int(value)
        else:
            value = float(value)
        if not self.low <= value <= self.high:
            raise UsageError(f"{self.name} must be within {self.describe_limits()} "
                             f"(the limit of this setting), got {value:g}")
        return value

    def _refuse(self, value) -> UsageError:
        return UsageError(f"{self.name} takes {self._expects()}, got {value!r:.60}")

    def _expects(self) -> str:
        if self.kind is bool:
            return "on/off (true/false, 1/0)"
        if self.kind is str:
            return "one of " + ", ".join(self.choices)
        number = "a whole number" if self.kind is int else "a number"
        return f"{number} in {self.describe_limits()}"

    def help_text(self) -> str:
        """The ``--help`` text: the sentence, the limits and the default."""
        default = ("on" if self.default else "off") if self.kind is bool else self.default
        limits = "" if self.kind in (bool, str) else f"; {self.describe_limits()}"
        return f"{self.help} [default: {default}{limits}]"


def _setting(default, help, **meta):
    return field(default=default, metadata={"setting": Setting(default, help, **meta)})


@dataclass(frozen=True)
class ReconstructorOptions:
    """The options of :class:`gaitkit.realtime.reconstructor.Reconstructor`.

    Every field is checked against its :class:`Setting` (kind and limits),
    and the lag against the strategy: ``"fixed-lag"`` needs a lag of at
    least 1 frame (with 0 it would decide as ``"viterbi"`` does),
    ``"viterbi"`` takes none, ``"filter"`` may smooth over one.  See
    :data:`SETTINGS` for each field's help, limits and recipe key.
    """

    strategy: str = _setting(
        "viterbi", "Decoder decision: viterbi (forward-only best path, no delay), filter "
        "(forward posteriors) or fixed-lag (best path over LAG frames of delay; needs --lag).",
        choices=("viterbi", "filter", "fixed-lag"), toml=("decode", "strategy"))
    lag: int = _setting(
        0, "Frames of delay of the fixed-lag decoder (at least 1 with strategy fixed-lag, "
        "0 with viterbi; filter smooths over it).", low=0, high=MAX_LAG, units="frames",
        toml=("decode", "lag"))
    decoder_input: str = _setting(
        "phase", "What the decoder observes: phase (the input statics, offset-calibrated "
        "over their first 2 s with the training takes' prior, and their causal "
        "differences; no delay), phase-raw (the same uncalibrated) or mapping (the "
        "mapping's input, the paper's).", choices=("phase", "phase-raw", "mapping"),
        toml=("decode", "decoder_input"))
    resync: float = _setting(
        3.0, "Re-synchronisation margin of the decision path, log units per observed "
        "dimension at 30 fps (x rate/30 at another rate; viterbi; 0: decide the best "
        "partial path, the paper's).", low=0.0,
        high=1e6, toml=("decode", "resync"))
    step_bounds: bool = _setting(
        True, "Bound the decoder's step durations by the training steps (0.6x the median "
        "to 1.1x the longest).", toml=("decode", "step_bounds"))
    network: str = _setting(
        "alternating", "Recognition network without end: alternating steps (L R L ...) or a "
        "free loop of the step models.", choices=("alternating", "free-loop"),
        toml=("decode", "network"), toml_extra=("grammar",))
    past: int = _setting(
        20, "P: past state models kept in the MLPG state queue.", low=0, high=MAX_PAST,
        units="frames", toml=("synthesis", "past"))
    current: int = _setting(
        1, "C: state models pushed per MLPG iteration.", low=1, high=MAX_CURRENT,
        units="frames", toml=("synthesis", "current"))
    future: int = _setting(
        0, "F: future state models (F frames of delay).", low=0, high=MAX_FUTURE,
        units="frames", toml=("synthesis", "future"))
    mapping: bool = _setting(
        True, "Covariance-based mapping of the state models given the input (off: each "
        "state's mean, the 'average walk').", toml=("synthesis", "mapping"))
    shrinkage: float = _setting(
        -1.0, "Ridge shrinkage of the mapping's regressions, times the input variances (0: "
        "the exact conditional of the paper; < 0: the model folder's leave-one-take-out "
        "choice).", low=-1.0, high=1e6, toml=("synthesis", "shrinkage"))
    causal_deltas: str = _setting(
        "auto", "Give the mapping the input's causal differences as deltas (no delay): on, "
        "off, or auto (the model folder's leave-one-take-out choice).",
        choices=("auto", "on", "off"), toml=("synthesis", "causal_deltas"))
    engine: str = _setting(
        "window", "MLPG engine: window (MAGE's state queue) or recursive (Kalman-style).",
        choices=("window", "recursive"), toml=("synthesis", "engine"))
    covariance: str = _setting(
        "diag", "MLPG precisions: diag (per dimension, fast) or full (the states' full "
        "blocks).", choices=("diag", "full"), toml=("synthesis", "covariance"),
        aliases=("--mlpg",))
    input_deltas: bool = _setting(
        False, "Also observe the input deltas (adds their window's frames of delay).",
        toml=("synthesis", "input_deltas"))
    assignment: str = _setting(
        "auto", "Map each frame with its decoded state (hard) or with every state weighted "
        "by the decoder's posteriors (soft); auto: the model folder's leave-one-take-out "
        "choice (else hard).", choices=("auto", "hard", "soft"),
        toml=("synthesis", "assignment"))
    mixture_mapping: str = _setting(
        "moment", "How a state with several mixture components maps the input (a mixture "
        "of regressions, each component weighted by its posterior given the input): moment "
        "(the moment-matched Gaussian), best (the best component's conditional) or heaviest "
        "(the component of largest weight whatever the input, as HMGenS).",
        choices=("moment", "best", "heaviest"), toml=("synthesis", "mixture_mapping"))
    calibration: str = _setting(
        "none", "Causal input calibration: none, offset (mean of the first seconds) or "
        "adaptive (moving average); the decoder's phase input is then calibrated the same "
        "way.", choices=("none", "offset", "adaptive"),
        toml=("synthesis", "calibration"))
    calibration_seconds: float = _setting(
        2.0, "Seconds the calibration averages over.", low=0.05, high=600.0, units="s",
        toml=("synthesis", "calibration_seconds"))
    shrink_to: str = _setting(
        "auto", "What the mapping's shrinkage pulls each state's regression towards: zero "
        "(ridge), model (the regression pooled over the states of its model), all (pooled "
        "over every state), or auto (the model folder's leave-one-take-out choice).",
        choices=("auto", "zero", "model", "all"), toml=("synthesis", "shrink_to"))
    conditional_covariance: str = _setting(
        "auto", "The mapped covariance of a shrunk regression: ridge (S_yy - A S_xy), "
        "residual (the covariance of what the shrunk predictor leaves), or auto (the model "
        "folder's choice).", choices=("auto", "ridge", "residual"),
        toml=("synthesis", "conditional_covariance"))
    causal_span: int = _setting(
        0, "Frames the mapping's causal difference spans, (x_t - x_(t-k)) / k (no delay); "
        "0: the model folder's leave-one-take-out choice (else 1).", low=0, high=MAX_LAG,
        units="frames", toml=("synthesis", "causal_span"))
    causal_accels: str = _setting(
        "auto", "Give the mapping the input's causal second differences as accelerations "
        "(with the causal deltas; no delay): on, off, or auto (the model folder's choice).",
        choices=("auto", "on", "off"), toml=("synthesis", "causal_accels"))
    pool_shrinkage: float = _setting(
        -1.0, "Ridge shrinkage of the pooled regression the states are shrunk towards "
        "(shrink_to model or all), times its input variances; < 0: the model folder's "
        "choice (else 0).", low=-1.0, high=1e6, toml=("synthesis", "pool_shrinkage"))
    variance_scale: str = _setting(
        "auto", "Scale the mapped variances per synthesised dimension as the model folder's "
        "leave-one-take-out chose (the held-out residual variance over the model's, and "
        "the weights of the deltas and accelerations): auto (the folder's choice, none "
        "without one) or off.", choices=("auto", "off"),
        toml=("synthesis", "variance_scale"))
    state_timing: str = _setting(
        "decoder", "The state inside the decoded step: decoder (the decoder's own), duration "
        "(timed by the frames since the step began, the states' expected durations and the "
        "performer's tempo) or blend (the decoder's posteriors times that timing's prior); "
        "no delay.", choices=("decoder", "duration", "blend"),
        toml=("decode", "state_timing"))
    decoder_entry: str = _setting(
        "first", "Where the decoder may start a take: first (the first state of a step "
        "model) or occupancy (any state, weighted by the share of the frames the models "
        "expect it to hold, as a take starts anywhere inside a step).",
        choices=("first", "occupancy"), toml=("decode", "entry"))
    resync_hold: str = _setting(
        "after-first", "Whether a re-synchronisation before the decided step's shortest "
        "duration may only go on inside it or to the start of the next step, not into the "
        "middle of another (viterbi, with step_bounds): off, on, or after-first (every step "
        "but the take's first, whose start is a guess).",
        choices=("off", "after-first", "on"), toml=("decode", "resync_hold"))
    offset_variance: bool = _setting(
        True, "Score the decoder's phase input with the uncertainty of its calibration "
        "offset added to the statics' variances (large over the first frames, when the "
        "offset is barely known; no delay).", toml=("decode", "offset_variance"))

    def __post_init__(self):
        for name, setting in SETTINGS.items():
            object.__setattr__(self, name, setting.check(getattr(self, name)))
        if self.strategy == "fixed-lag" and self.lag < 1:
            raise UsageError("strategy fixed-lag needs a lag of at least 1 frame (with 0 it "
                             "decides as viterbi does); e.g. lag 5")
        if self.strategy == "viterbi" and self.lag:
            raise UsageError(f"strategy viterbi takes no lag (got {self.lag}); use fixed-lag")

    def changed(self, **changes) -> "ReconstructorOptions":
        """These options with `changes` applied (None values are ignored).

        Leaving the fixed-lag strategy without naming a lag sets the lag
        to 0 (the other strategies take none).

        Raises
        ------
        UsageError
            An unknown name, a value outside its limits, a lag that does
            not fit the strategy.
        """
        changes = {k: v for k, v in changes.items() if v is not None}
        unknown = sorted(set(changes) - set(SETTINGS))
        if unknown:
            raise UsageError(f"unknown reconstructor option(s): {', '.join(unknown)} "
                             f"(known: {', '.join(SETTINGS)})")
        if changes.get("strategy", "fixed-lag") != "fixed-lag" and "lag" not in changes:
            changes["lag"] = 0
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


#: name -> :class:`Setting`, in field order.
SETTINGS = {f.name: dataclasses.replace(f.metadata["setting"], name=f.name)
            for f in dataclasses.fields(ReconstructorOptions)}


# ----------------------------------------------------------------- OSC / stdin
def parse_value(key, value):
    """One ``/gaitkit/config`` (or stdin ``config``) value, checked.

    Parameters
    ----------
    key : str
    value : int, float, bool or str
        As received (a string on stdin, floats from Pure Data).

    Raises
    ------
    UsageError
        An unknown key, a value of the wrong kind or outside the limits.
    """
    setting = SETTINGS.get(key) if isinstance(key, str) else None
    if setting is None:
        raise UsageError(f"unknown config key {str(key)[:40]!r}; known: {', '.join(SETTINGS)}")
    return setting.check(value, strict=False)


def parse_pairs(args) -> dict:
    """``key value key value ...`` -> ``{key: value}`` (later keys win).

    Raises
    ------
    UsageError
        An odd count, a key that is not a string, or a bad value.
    """
    if not args or len(args) % 2:
        raise UsageError("config takes key/value pairs: " + ", ".join(SETTINGS))
    return {args[k]: parse_value(args[k], args[k + 1]) for k in range(0, len(args), 2)}


# ----------------------------------------------------------------- recipe file
def toml_keys() -> dict:
    """``{(section, key): name}`` of the recipe keys that are settings."""
    return {s.toml: name for name, s in SETTINGS.items()}


def toml_check(section, key, value):
    """Check a recipe value that is a reconstructor setting.

    Returns
    -------
    bool
        False when ``[section] key`` is not a setting (the caller checks it).

    Raises
    ------
    UsageError
        The value's kind, limits or choices (``[section] key ...``).
    """
    name = toml_keys().get((section, key))
    if name is None:
        return False
    setting = SETTINGS[name]
    kind = setting.kind
    ok = (isinstance(value, bool) if kind is bool else
          isinstance(value, (int, float)) and not isinstance(value, bool) if kind is float
          else isinstance(value, int) and not isinstance(value, bool) if kind is int
          else isinstance(value, str))
    if not ok:
        raise UsageError(f"[{section}] {key} must be {kind.__name__}, got {value!r}")
    if kind is str and value not in setting.choices + setting.toml_extra:
        raise UsageError(f"[{section}] {key} must be one of "
                         f"{', '.join(setting.choices + setting.toml_extra)}, got {value!r}")
    if kind is not str:
        try:
            setting.check(value)
        except UsageError as exc:
            raise UsageError(f"[{section}] {key}: {exc}") from None
    return True


def from_recipe(config: dict) -> ReconstructorOptions:
    """The options of a recipe's ``[decode]`` and ``[synthesis]`` settings.

    ``network = "grammar"`` (the corpus' step grammar, for offline
    decoding) becomes its endless form, ``"alternating"``.
    """
    values = {}
    for name, setting in SETTINGS.items():
        section, key = setting.toml
        value = config[section][key]
        if isinstance(value, str) and value in setting.toml_extra:
            value = setting.default
        values[name] = value
    return ReconstructorOptions(**values)
