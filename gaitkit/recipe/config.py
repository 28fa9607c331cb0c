"""The recipe configuration: one TOML file that every step reads.

The defaults live in ``gaitkit/recipe/defaults.toml`` (a copy is
``recipes/gait-reconstruction/config.toml``); a user's file only needs the
settings it changes.  Unknown sections or keys, and values of the wrong
type, are errors naming the file and the key.
"""
from __future__ import annotations

import copy
import hashlib
import json
import os
import re
from importlib import resources

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

from gaitkit.errors import HTKFormatError, UsageError
from gaitkit.mocap.joints import ROLES
from gaitkit.realtime.options import from_recipe, toml_check

__all__ = ["DEFAULTS_TEXT", "default_config", "load_config", "config_digest",
           "corpus_windows_setting", "reconstructor_options"]

DEFAULTS_TEXT = resources.files("gaitkit.recipe").joinpath("defaults.toml").read_text("utf-8")

#: Choices of the settings that are not reconstructor settings (those are
#: checked by :func:`gaitkit.realtime.options.toml_check`, limits included).
_CHOICES = {
    ("train", "backend"): ("gaitkit", "htk"),
    ("train", "covariance"): ("full", "diag"),
    ("corpus", "root"): ("none", "position", "height_velocity"),
    ("corpus", "heading"): ("keep", "remove"),
    ("corpus", "windows"): ("hts", "regression"),
}

#: Element types of the list settings (their defaults are empty lists).
_LIST_ITEMS = {
    ("corpus", "joints"): (str, "joint names"),
    ("corpus", "input_joints"): (str, "joint names"),
    ("corpus", "output_joints"): (str, "joint names"),
    ("synthetic", "styles"): (str, "style names"),
    ("train", "pruning"): ((int, float), "numbers"),
    ("train", "mixtures"): (int, "whole numbers"),
}

#: The most mixture components per state a recipe may grow (HHEd's MU takes
#: any count; past this a gait state has a few frames per component).
MAX_MIXTURES = 64


def _check_mixtures(path, value):
    """``[train] mixtures``: the component counts of the rounds, 1 first,
    strictly increasing (each round splits the previous one's components)."""
    if not value or value[0] != 1:
        raise HTKFormatError(f"[train] mixtures must start with 1 (the single-Gaussian "
                             f"training every later round splits), got {value!r}", path)
    for k in range(1, len(value)):
        if value[k] <= value[k - 1]:
            raise HTKFormatError(f"[train] mixtures must be increasing, got {value[k]} after "
                                 f"{value[k - 1]} at position {k + 1}", path)
    if value[-1] > MAX_MIXTURES:
        raise HTKFormatError(f"[train] mixtures must be at most {MAX_MIXTURES} components, "
                             f"got {value[-1]}", path)


def _check_roles(path, value):
    """``[corpus] roles``: a table of joint name -> one of the known roles."""
    if not isinstance(value, dict):
        raise HTKFormatError(f"[corpus] roles must be a table of joint = role, got {value!r}",
                             path)
    for joint, role in value.items():
        if not isinstance(role, str) or role not in ROLES:
            raise HTKFormatError(f"[corpus] roles: joint {joint!r} has role {role!r}, not one "
                                 f"of {', '.join(ROLES)}", path)


def default_config() -> dict:
    """The defaults, as nested dicts (a fresh copy)."""
    return tomllib.loads(DEFAULTS_TEXT)


def _check_type(path, section, key, value, default):
    try:
        if toml_check(section, key, value):
            return
    except UsageError as exc:
        raise HTKFormatError(str(exc), path) from None
    ok = (isinstance(value, bool) if isinstance(default, bool) else
          isinstance(value, (int, float)) and not isinstance(value, bool)
          if isinstance(default, float) else
          isinstance(value, int) and not isinstance(value, bool)
          if isinstance(default, int) else
          isinstance(value, str) if isinstance(default, str) else
          isinstance(value, list) if isinstance(default, list) else True)
    if not ok:
        raise HTKFormatError(f"[{section}] {key} must be {type(default).__name__}, "
                             f"got {value!r}", path)
    item = _LIST_ITEMS.get((section, key))
    if item is not None:
        kind, what = item
        for k, v in enumerate(value):
            if not isinstance(v, kind) or isinstance(v, bool):
                raise HTKFormatError(f"[{section}] {key} must be a list of {what}, "
                                     f"got {v!r} at position {k + 1}", path)
    choices = _CHOICES.get((section, key))
    if choices and value not in choices:
        raise HTKFormatError(f"[{section}] {key} must be one of {', '.join(choices)}, "
                             f"got {value!r}", path)
    if (section, key) == ("train", "mixtures"):
        _check_mixtures(path, value)
    if (section, key) == ("corpus", "roles"):
        _check_roles(path, value)
    if (section, key) == ("train", "mixture_iterations") and value < -1:
        raise HTKFormatError(f"[train] mixture_iterations must be -1 (as herest_iterations) "
                             f"or a number of HERest iterations >= 0, got {value}", path)


_TOML_PLACE = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")


def _toml_place(exc, attr):
    """Line or column of a TOML error: the attribute (Python >= 3.14) or the
    ``(at line L, column C)`` suffix of the message (earlier versions)."""
    value = getattr(exc, attr, None)
    if value is not None:
        return int(value)
    m = _TOML_PLACE.search(str(exc.args[0]) if exc.args else "")
    return int(m.group(1 if attr == "lineno" else 2)) if m else None


def _toml_message(exc):
    text = getattr(exc, "msg", None) or (str(exc.args[0]) if exc.args else str(exc))
    return _TOML_PLACE.sub("", text)


def load_config(path=None, overrides=None) -> dict:
    """The recipe settings: defaults, then the file at `path`, then `overrides`.

    Parameters
    ----------
    path : str or os.PathLike, optional
        A TOML recipe file.
    overrides : dict, optional
        ``{section: {key: value}}`` from command-line options (None values
        are ignored).

    Raises
    ------
    HTKFormatError
        Bad TOML (with line and column), text that is not UTF-8 (with the
        byte offset), unknown sections or keys, wrong types.
    UsageError
        `path` does not exist or cannot be read.
    """
    config = default_config()
    layers = []
    if path is not None:
        path = os.fspath(path)
        try:
            with open(path, "rb") as f:
                raw = f.read()
        except FileNotFoundError:
            raise UsageError(f"recipe file {path} does not exist") from None
        except OSError as exc:
            raise UsageError(f"recipe file {path} cannot be read: "
                             f"{exc.strerror or exc}") from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise HTKFormatError(f"not UTF-8 text ({exc.reason})", path,
                                 offset=exc.start) from None
        try:
            user = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise HTKFormatError(f"not valid TOML: {_toml_message(exc)}", path,
                                 line=_toml_place(exc, "lineno"),
                                 column=_toml_place(exc, "colno")) from None
        layers.append((path, user))
    if overrides:
        layers.append(("<command line>", {s: {k: v for k, v in kv.items() if v is not None}
                                          for s, kv in overrides.items()}))
    for where, layer in layers:
        for section, values in layer.items():
            if section not in config:
                raise HTKFormatError(f"unknown section [{section}] (known: "
                                     f"{', '.join(config)})", where)
            if not isinstance(values, dict):
                raise HTKFormatError(f"[{section}] must be a table", where)
            for key, value in values.items():
                if key not in config[section]:
                    raise HTKFormatError(f"unknown setting [{section}] {key} (known: "
                                         f"{', '.join(config[section])})", where)
                _check_type(where, section, key, value, config[section][key])
                config[section][key] = copy.deepcopy(value)
    return config


def corpus_windows_setting(corpus: dict):
    """The HTS window coefficients the ``[corpus]`` settings ask for, or None.

    ``windows = "hts"``: static ``[1]``, delta ``[-0.5, 0, 0.5]`` and
    acceleration ``[1, -2, 1]`` (as many as ``deltas``/``accels`` ask for);
    ``"regression"``: None (HCopy's deltas over ``delta_window``/``acc_window``).
    """
    if corpus["windows"] != "hts" or not corpus["deltas"]:
        return None
    wins = [[1.0], [-0.5, 0.0, 0.5]]
    if corpus["accels"]:
        wins.append([1.0, -2.0, 1.0])
    return tuple(tuple(w) for w in wins)


def reconstructor_options(config: dict) -> dict:
    """The :class:`~gaitkit.realtime.reconstructor.Reconstructor` options of
    a recipe's ``[synthesis]`` and ``[decode]`` settings.

    The realtime decoder needs a network without end: ``network = "grammar"``
    (the corpus' step grammar, for offline decoding) becomes its endless
    form, ``"alternating"``.

    Raises
    ------
    UsageError
        A lag without the fixed-lag strategy, or fixed-lag without a lag.
    """
    d = config["decode"]
    if d["lag"] and d["strategy"] != "fixed-lag":
        raise UsageError("a decoding lag needs the fixed-lag strategy")
    return from_recipe(config).as_dict()


def config_digest(*parts) -> str:
    """A stable digest of settings (for skipping steps that are unchanged)."""
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
