"""What a prepared corpus was made from, so that ``gaitkit prepare`` can skip
an unchanged corpus and refuse to overwrite one made with other settings.

The corpus folder keeps ``.prepare.json``: the settings (every field of
:class:`~gaitkit.recipe.prepare.PrepareConfig`, the window coefficients
rather than their file names, and the walker's parameters for a synthetic
corpus) and the inputs (each BVH file's path and the SHA-256 of its
bytes).  It is removed before a corpus is rewritten and written after the
manifest, so a run that fails half-way never leaves a record that matches.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os

from gaitkit.corpus.manifest import Manifest
from gaitkit.errors import GaitkitError, UsageError
from gaitkit.fileio import atomic_write

__all__ = ["STAMP_NAME", "PrepareRecord", "prepare_record", "check_corpus", "write_record",
           "forget_record"]

STAMP_NAME = ".prepare.json"


@dataclasses.dataclass(frozen=True)
class PrepareRecord:
    """The settings and inputs of one ``prepare`` run.

    Attributes
    ----------
    settings : dict
        JSON values, by setting name.
    inputs : list of [str, str]
        ``[path, sha256]`` per BVH file, in order (empty for the walker).
    """

    settings: dict
    inputs: list
    #: the settings' default values (not written): a setting that a newer
    #: gaitkit added is absent from an older record, which made the corpus
    #: with what is now its default
    defaults: dict = dataclasses.field(default_factory=dict, compare=False)

    def to_dict(self) -> dict:
        return {"settings": self.settings, "inputs": self.inputs}


def _json_value(value):
    return json.loads(json.dumps(value, sort_keys=True, default=str))


def _sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def prepare_record(config, sources=(), synthetic=None) -> PrepareRecord:
    """The record of preparing `sources` (BVH paths) or the walker with `config`.

    Parameters
    ----------
    config : PrepareConfig
    sources : sequence of str
        The BVH files (folders already expanded).
    synthetic : dict, optional
        The walker's settings (styles, takes, seed, seconds, fps).
    """
    # keep_going decides only what happens to unreadable inputs (hashed anyway)
    settings = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)
                if f.name != "keep_going"}
    if settings.get("windows"):
        # what the windows are, not where their files are
        settings["windows"] = [list(map(float, w)) for w in config.window_coefficients()]
    settings["synthetic"] = synthetic
    inputs = [[os.path.abspath(p), _sha256(p)] for p in sources]
    defaults = {f.name: f.default for f in dataclasses.fields(config)
                if f.default is not dataclasses.MISSING and f.name in settings}
    return PrepareRecord(_json_value(settings), inputs, _json_value(defaults))


def _read_record(out_dir):
    path = os.path.join(out_dir, STAMP_NAME)
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return "damaged"
    if not isinstance(data, dict) or not isinstance(data.get("settings"), dict):
        return "damaged"
    return PrepareRecord(data["settings"], data.get("inputs") or [])


def _complete(out_dir) -> bool:
    """Whether the corpus' manifest and every parameter file it lists exist."""
    try:
        manifest = Manifest.of_corpus(out_dir)
        for take in manifest.takes:
            manifest.param_path(out_dir, take)      # raises for a missing file
    except (GaitkitError, OSError, ValueError):
        return False
    return True


def _flat(settings: dict) -> dict:
    """``{"synthetic": {"takes": 2}}`` as ``{"synthetic.takes": 2}`` (one level)."""
    out = {}
    for k, v in settings.items():
        if isinstance(v, dict):
            out.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        else:
            out[k] = v
    return out


def _differences(old: dict, new: dict) -> list:
    old, new = _flat(old), _flat(new)
    keys = sorted(set(old) | set(new))
    return [f"{k} {_short(old.get(k))} -> {_short(new.get(k))}" for k in keys
            if old.get(k) != new.get(k)]


def _short(value, limit=40):
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def check_corpus(out_dir, record: PrepareRecord, *, force=False) -> str:
    """What preparing `record` into `out_dir` means.

    Returns
    -------
    str
        ``"new"`` (no corpus there), ``"unchanged"`` (the same settings
        and inputs made the corpus there, and it is complete: nothing to
        do), ``"inputs changed"`` (same settings, other input files: it is
        prepared again), ``"incomplete"`` (same settings and inputs, but a
        listed parameter file is missing: prepared again), ``"forced"``
        (`force` and another corpus there).

    Raises
    ------
    UsageError
        A corpus made with other settings (each difference named), or one
        without a record (an older gaitkit), is there and `force` is off.
    """
    out_dir = os.fspath(out_dir)
    if not os.path.isfile(os.path.join(out_dir, "manifest.json")):
        return "new"
    old = _read_record(out_dir)
    if old is None or old == "damaged":
        if force:
            return "forced"
        why = ("has no record of its settings (prepared by an older gaitkit)" if old is None
               else f"has a damaged {STAMP_NAME}")
        raise UsageError(f"{out_dir} holds a corpus that {why}; give --force to "
                         f"overwrite it, or another -o folder")
    # a setting the old record lacks was added since, and was its default then
    old_settings = {**{k: v for k, v in record.defaults.items() if k not in old.settings},
                    **old.settings}
    if old_settings != record.settings:
        if force:
            return "forced"
        diff = _differences(old_settings, record.settings)
        raise UsageError(f"{out_dir} holds a corpus prepared with other settings "
                         f"({'; '.join(diff)}); give --force to overwrite it, or another "
                         f"-o folder")
    if [list(i) for i in old.inputs] != record.inputs:
        return "inputs changed"
    return "unchanged" if _complete(out_dir) else "incomplete"


def forget_record(out_dir) -> None:
    """Remove the record before the corpus is rewritten."""
    try:
        os.remove(os.path.join(os.fspath(out_dir), STAMP_NAME))
    except FileNotFoundError:
        pass


def write_record(out_dir, record: PrepareRecord) -> None:
    """Write the record once the corpus is complete."""
    with atomic_write(os.path.join(os.fspath(out_dir), STAMP_NAME), "w") as f:
        json.dump(record.to_dict(), f, indent=1)
        f.write("\n")
