"""What a prepared corpus is: the :class:`Manifest` of ``manifest.json``.

``gaitkit prepare`` writes ``manifest.json`` at the root of the corpus
folder, and ``gaitkit train`` copies it into the model folder: it is the
interface between the stages.  :class:`Manifest` is its typed, immutable
form; nothing else reads or writes the file.

The file (format ``"gaitkit-corpus"``, version 1) is one JSON object:

==================  ============================================================
key                 meaning
==================  ============================================================
``format``          ``"gaitkit-corpus"``
``version``         ``1``; a reader refuses a newer version
``source``          ``"bvh"`` or ``"synthetic"``
``frame_time``      seconds per frame; ``frame_rate`` and ``samp_period``
                    (100 ns, rounded) are derived from it
``parm_kind``       ``USER``, ``USER_D`` or ``USER_D_A`` (``USER`` with HTS
                    windows)
``delta_window``,   HCopy's ``DELTAWINDOW``/``ACCWINDOW`` of the dynamic
``acc_window``      features, or null
``windows``         the HTS windows (centred coefficient lists), or null
``features``        the feature spec (:class:`~gaitkit.mocap.features.FeatureSpec`:
                    skeleton, feature joints, root mode, branch references)
``groups``          the input / output / other joint groups
``labels``          the two step labels (left, right)
``legs``            the joints the step finder used
``files``           one record per take (:class:`CorpusTake`)
``excluded``,       takes left out (no complete step) and inputs that could
``failed``          not be read
``lists``           the corpus' HTK lists, relative to its folder
==================  ============================================================

and, derived from those and checked on reading: ``frame_rate``,
``samp_period``, ``n_static``, ``vec_size``, ``joints``, ``columns``,
``dimensions`` (name, joint, axis, block kind and group of every
dimension) and ``mask`` (input / output dimensions, of the statics and of
all blocks).  Any other top-level key (``synthetic``: the walker's
settings; in a model folder's copy, ``tuning``, the mapping's shrinkage,
and ``rounds``, the training rounds of :class:`~gaitkit.corpus.modeldir.Round`)
is kept as :attr:`Manifest.extra`.

Reading checks every key's type and the derived keys against the others;
an error names the file and the key (``manifest.json: key
'mask.input_static': ...``).  A file without ``format`` (from another
tool, or older than the format) is refused with the advice to prepare
the corpus again.

Examples
--------
>>> manifest = Manifest.read("corpus")                        # doctest: +SKIP
>>> manifest.n_static, manifest.vec_size, manifest.frame_rate  # doctest: +SKIP
(24, 72, 30.0)
>>> [t.name for t in manifest.takes_of("test")]               # doctest: +SKIP
['walk_normal_002', 'walk_proud_002']
>>> model.check_compatible(manifest)                          # doctest: +SKIP
"""
from __future__ import annotations

import functools
import json
import os
import types
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from gaitkit.corpus._fields import Fields, load_json
from gaitkit.errors import HTKFormatError, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk.deltas import regression_window_coefficients
from gaitkit.mocap.features import FeatureSpec, samp_period_of
from gaitkit.mocap.joints import JointGroups
from gaitkit.mocap.skeleton import Skeleton
from gaitkit.mocap.steps import LegJoints

__all__ = ["Manifest", "CorpusTake", "ExcludedTake", "FailedInput", "Dimension",
           "IncompatibleCorpusError", "MANIFEST_NAME", "MANIFEST_FORMAT", "MANIFEST_VERSION",
           "CORPUS_LISTS", "SPLITS"]

MANIFEST_NAME = "manifest.json"
MANIFEST_FORMAT = "gaitkit-corpus"
MANIFEST_VERSION = 1
SPLITS = ("train", "test")
#: The corpus folder's HTK lists (relative paths), as ``gaitkit prepare`` lays them out.
CORPUS_LISTS = types.MappingProxyType({
    "train": "lists/train.scp", "test": "lists/test.scp", "all": "lists/all.scp",
    "mlf": "labels/steps.mlf", "test_mlf": "labels/test_ref.mlf",
    "models": "lists/models.list", "dict": "lists/dict", "grammar": "lists/grammar",
    "config": "config/train.cfg"})
_LEG_KEYS = ("hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r", "root")
_REPREPARE = "prepare the corpus again with 'gaitkit prepare' (then train on it)"


class IncompatibleCorpusError(UsageError):
    """A corpus and a model (or two corpora) that do not agree."""


def _frozen_mapping(d) -> Mapping:
    # a deep copy through JSON: the manifest's extras are JSON values
    return types.MappingProxyType(json.loads(json.dumps(dict(d or {}))))


def _readonly(a) -> np.ndarray:
    a = np.asarray(a, dtype=np.intp)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class Dimension:
    """One dimension of the corpus' parameter vectors.

    Attributes
    ----------
    index : int
        Position in the vector (block-major: all statics, then all deltas...).
    name : str
        ``"LeftLeg.rx"`` for a static, ``"LeftLeg.rx.delta"`` for a dynamic one.
    joint, axis : str
    kind : str
        The block: ``"static"``, ``"delta"``, ``"accel"`` (``"win3"`` ...).
    group : {"input", "output", "other"}
    """

    index: int
    name: str
    joint: str
    axis: str
    kind: str
    group: str

    def to_dict(self) -> dict:
        return {"index": self.index, "name": self.name, "joint": self.joint,
                "axis": self.axis, "kind": self.kind, "group": self.group}


@dataclass(frozen=True)
class CorpusTake:
    """One take of a corpus (a ``files`` record).

    Attributes
    ----------
    name : str
    param : str
        Its parameter file, relative to the corpus folder (``/`` separated).
    split : {"train", "test"}
    frames : int
        Frames in the parameter file (the crop).
    steps : tuple of (int, int, str)
        ``(start, end, label)`` frames of each step, relative to the crop.
    crop_start, crop_end : int, optional
        The crop, in frames of the (resampled) take.
    bvh : str, optional
        Where the take came from (``"<motion>"`` for one in memory).
    source_fps : float, optional
        The take's own frame rate.
    bvh_frames : int, optional
        Frames of the (resampled) take.
    threshold : float, optional
        The step finder's threshold (degrees).
    origin : tuple of float, optional
        The root joint's world position at the crop's first frame.
    style : str, optional
        The walker style (synthetic corpora).
    extra : Mapping
        Any other key of the record.
    """

    name: str
    param: str
    split: str
    frames: int
    steps: tuple = ()
    crop_start: int | None = None
    crop_end: int | None = None
    bvh: str | None = None
    source_fps: float | None = None
    bvh_frames: int | None = None
    threshold: float | None = None
    origin: tuple | None = None
    style: str | None = None
    extra: Mapping = field(default_factory=dict)

    def __post_init__(self):
        if self.split not in SPLITS:
            raise UsageError(f"take {self.name!r}: split must be one of "
                             f"{', '.join(SPLITS)}, got {self.split!r}")
        object.__setattr__(self, "steps", tuple((int(s), int(e), str(lab))
                                                for s, e, lab in self.steps))
        if self.origin is not None:
            object.__setattr__(self, "origin", tuple(float(v) for v in self.origin))
        object.__setattr__(self, "extra", _frozen_mapping(self.extra))

    def __reduce__(self):
        # the extras are a read-only mapping proxy, which pickle cannot hold
        values = [getattr(self, f) for f in ("name", "param", "split", "frames", "steps",
                                             "crop_start", "crop_end", "bvh", "source_fps",
                                             "bvh_frames", "threshold", "origin", "style")]
        return (CorpusTake, (*values, dict(self.extra)))

    _ORDER = ("name", "bvh", "source_fps", "bvh_frames", "crop_start", "crop_end", "frames",
              "threshold", "steps", "split", "param", "origin", "style")

    def to_dict(self) -> dict:
        """The JSON record (keys in the order ``gaitkit prepare`` writes them;
        optional keys that are None are left out)."""
        out = {}
        for k in self._ORDER:
            v = getattr(self, k)
            if v is None and k not in ("name", "param", "split", "frames"):
                continue
            if k == "steps":
                v = [[s, e, lab] for s, e, lab in v]
            elif k == "origin":
                v = list(v)
            out[k] = v
        out.update(json.loads(json.dumps(dict(self.extra))))
        return out

    @classmethod
    def _from_fields(cls, r: Fields) -> "CorpusTake":
        steps = []
        for k, s in enumerate(r.list("steps")):
            if not (isinstance(s, list) and len(s) == 3 and all(
                    isinstance(v, int) and not isinstance(v, bool) for v in s[:2])
                    and isinstance(s[2], str)):
                raise r.error(f"steps[{k}]", f"expected [start, end, label], found "
                                             f"{json.dumps(s)[:40]}")
            steps.append(tuple(s))
        split = r.string("split")
        if split not in SPLITS:
            raise r.error("split", f"expected one of {', '.join(SPLITS)}, found {split!r}")
        origin = r.numbers("origin", None)
        known = set(cls._ORDER)
        return cls(name=r.string("name"), param=r.string("param"), split=split,
                   frames=r.whole("frames", minimum=0), steps=tuple(steps),
                   crop_start=r.optional_whole("crop_start", minimum=0),
                   crop_end=r.optional_whole("crop_end", minimum=0),
                   bvh=r.optional_string("bvh"), source_fps=r.optional_number("source_fps"),
                   bvh_frames=r.optional_whole("bvh_frames", minimum=0),
                   threshold=r.optional_number("threshold"),
                   origin=None if origin is None else tuple(origin),
                   style=r.optional_string("style"),
                   extra={k: v for k, v in r.data.items() if k not in known})


@dataclass(frozen=True)
class ExcludedTake:
    """A take left out of the corpus (no complete step)."""

    name: str
    source: str
    reason: str

    def to_dict(self) -> dict:
        return {"name": self.name, "source": self.source, "reason": self.reason}


@dataclass(frozen=True)
class FailedInput:
    """An input that could not be read (with ``keep_going``)."""

    source: str
    error: str

    def to_dict(self) -> dict:
        return {"source": self.source, "error": self.error}


def _blocks_of(parm_kind: str, n_windows: int) -> tuple:
    if n_windows:
        if parm_kind != "USER":
            raise UsageError(f"a corpus with HTS windows has parameter kind USER, "
                             f"got {parm_kind!r}")
        return tuple((["static", "delta", "accel"]
                      + [f"win{k}" for k in range(3, n_windows)])[:n_windows])
    kinds = {"USER": ("static",), "USER_D": ("static", "delta"),
             "USER_D_A": ("static", "delta", "accel")}
    if parm_kind not in kinds:
        raise UsageError(f"a corpus' parameter kind is USER, USER_D or USER_D_A, "
                         f"got {parm_kind!r}")
    return kinds[parm_kind]


@dataclass(frozen=True, eq=False)
class Manifest:
    """A prepared corpus: its features, dimensions, masks, frame rate, takes.

    Parameters
    ----------
    features : FeatureSpec
        The feature columns and how to turn them back into motion.
    frame_time : float, seconds
    parm_kind : {"USER", "USER_D", "USER_D_A"}
    groups : JointGroups
        Input (observed), output (synthesised) and other joints.
    labels : (str, str)
        The left and right step labels (model names).
    takes : sequence of CorpusTake
    delta_window, acc_window : int, optional
        HCopy's ``DELTAWINDOW`` / ``ACCWINDOW`` (frames) of the deltas and
        accelerations; None without them or with HTS windows.
    hts_windows : sequence of sequence of float, optional
        The HTS windows the dynamic features were made with (centred
        coefficients; the first is the static ``[1]``).
    legs : LegJoints, optional
        The joints the step finder used.
    source : str
        ``"bvh"`` or ``"synthetic"``.
    excluded : sequence of ExcludedTake
    failed : sequence of FailedInput
    lists : Mapping of str to str
        The corpus' HTK lists, relative paths (default :data:`CORPUS_LISTS`).
    extra : Mapping
        Other top-level keys of the file (kept on writing).
    version : int
        The file's format version.
    path : str, optional
        The file it was read from (for messages; not part of the value).

    Notes
    -----
    Two manifests are equal when their JSON forms (:meth:`to_dict`) are.
    """

    features: FeatureSpec
    frame_time: float
    parm_kind: str
    groups: JointGroups
    labels: tuple
    takes: tuple = ()
    delta_window: int | None = None
    acc_window: int | None = None
    hts_windows: tuple | None = None
    legs: LegJoints | None = None
    source: str = "bvh"
    excluded: tuple = ()
    failed: tuple = ()
    lists: Mapping = field(default_factory=lambda: dict(CORPUS_LISTS))
    extra: Mapping = field(default_factory=dict)
    version: int = MANIFEST_VERSION
    path: str | None = field(default=None, compare=False)

    def __post_init__(self):
        if not (isinstance(self.frame_time, (int, float)) and np.isfinite(self.frame_time)
                and self.frame_time > 0):
            raise UsageError(f"frame_time must be a positive number of seconds, "
                             f"got {self.frame_time!r}")
        object.__setattr__(self, "frame_time", float(self.frame_time))
        labels = tuple(str(lab) for lab in self.labels)
        if len(labels) != 2 or labels[0] == labels[1]:
            raise UsageError(f"labels must be two different names, got {self.labels!r}")
        object.__setattr__(self, "labels", labels)
        windows = None
        if self.hts_windows:
            windows = tuple(tuple(float(c) for c in w) for w in self.hts_windows)
            for w in windows:
                if len(w) % 2 == 0:
                    raise UsageError(f"an HTS window has an odd number of coefficients, "
                                     f"got {len(w)}")
        object.__setattr__(self, "hts_windows", windows)
        _blocks_of(self.parm_kind, len(windows or ()))
        for w, what in ((self.delta_window, "delta_window"), (self.acc_window, "acc_window")):
            if w is not None and not (isinstance(w, int) and w >= 1):
                raise UsageError(f"{what} must be a whole number >= 1, got {w!r}")
        object.__setattr__(self, "takes", tuple(self.takes))
        names = [t.name for t in self.takes]
        if len(set(names)) != len(names):
            twice = sorted({n for n in names if names.count(n) > 1})
            raise UsageError(f"take {twice[0]!r} is listed twice")
        object.__setattr__(self, "excluded", tuple(self.excluded))
        object.__setattr__(self, "failed", tuple(self.failed))
        object.__setattr__(self, "lists", types.MappingProxyType(dict(self.lists)))
        object.__setattr__(self, "extra", _frozen_mapping(self.extra))
        for j in self.features.dim_joints:
            self.groups.group_of(j)

    # -- what the vectors are ----------------------------------------------
    @property
    def columns(self) -> tuple:
        """Static column names (``"Spine.rx"``, ..., ``"Hips.height"``, ...)."""
        return tuple(self.features.columns)

    @property
    def joints(self) -> tuple:
        """The feature joints (whose rotations are columns), skeleton order."""
        return tuple(self.features.joints)

    @property
    def skeleton(self) -> Skeleton:
        return self.features.skeleton

    @property
    def n_static(self) -> int:
        return self.features.n_dims

    @property
    def blocks(self) -> tuple:
        """The kind of each block of `n_static` dimensions: ``("static",
        "delta", "accel")`` for USER_D_A."""
        return _blocks_of(self.parm_kind, len(self.hts_windows or ()))

    @property
    def vec_size(self) -> int:
        return self.n_static * len(self.blocks)

    @property
    def frame_rate(self) -> float:
        """Frames per second (``1 / frame_time``)."""
        return 1.0 / self.frame_time

    @property
    def samp_period(self) -> int:
        """HTK's sample period, 100 ns (rounded)."""
        return samp_period_of(self.frame_time)

    @functools.cached_property
    def dimensions(self) -> tuple:
        """Every dimension of the vectors (:class:`Dimension`), block-major."""
        static = self.columns
        n = len(static)
        dims = []
        for b, kind in enumerate(self.blocks):
            for i, col in enumerate(static):
                joint, axis = col.rsplit(".", 1)
                dims.append(Dimension(b * n + i, col if kind == "static" else f"{col}.{kind}",
                                      joint, axis, kind, self.groups.group_of(joint)))
        return tuple(dims)

    @functools.cached_property
    def input_static(self) -> np.ndarray:
        """Static columns of the input (observed) joints, shape (n_in,), intp."""
        return _readonly([k for k, j in enumerate(self.features.dim_joints)
                          if j in self.groups.input])

    @functools.cached_property
    def output_static(self) -> np.ndarray:
        """Static columns of the output (synthesised) joints, shape (n_out,), intp."""
        return _readonly([k for k, j in enumerate(self.features.dim_joints)
                          if j in self.groups.output])

    @functools.cached_property
    def input(self) -> np.ndarray:
        """Every dimension (all blocks) of the input joints, intp."""
        return _readonly([d.index for d in self.dimensions if d.group == "input"])

    @functools.cached_property
    def output(self) -> np.ndarray:
        """Every dimension (all blocks) of the output joints, intp."""
        return _readonly([d.index for d in self.dimensions if d.group == "output"])

    @property
    def input_names(self) -> list:
        return [self.columns[i] for i in self.input_static]

    @property
    def output_names(self) -> list:
        return [self.columns[i] for i in self.output_static]

    def windows(self) -> tuple:
        """The windows of the dynamic features, one per block.

        The HTS windows when the corpus was made with them, else the
        windows equal to HCopy's regression over ``delta_window`` /
        ``acc_window`` (:func:`gaitkit.htk.deltas.regression_window_coefficients`).

        Returns
        -------
        tuple of ndarray
            Centred coefficients (offset 0 at element ``len // 2``), float64.
        """
        if self.hts_windows:
            return tuple(np.array(w, dtype=np.float64) for w in self.hts_windows)
        return regression_window_coefficients(self.delta_window or 2, self.acc_window or 2,
                                              order=len(self.blocks) - 1)

    # -- takes ------------------------------------------------------------
    def takes_of(self, split: str) -> tuple:
        """The takes of a split (``"train"``, ``"test"``, or ``"all"``)."""
        if split == "all":
            return self.takes
        if split not in SPLITS:
            raise UsageError(f"unknown split {split!r} (choose train, test, all)")
        return tuple(t for t in self.takes if t.split == split)

    def take(self, name: str) -> CorpusTake:
        for t in self.takes:
            if t.name == name:
                return t
        raise UsageError(f"no take {name!r} in the corpus")

    def list_path(self, corpus_dir, key: str) -> str:
        """The path of one of the corpus' HTK lists in the folder `corpus_dir`.

        Parameters
        ----------
        corpus_dir : str or os.PathLike
        key : str
            A key of :data:`CORPUS_LISTS` (``"train"``, ``"mlf"``, ``"grammar"``,
            ``"dict"``, ``"config"`` ...).
        """
        if key not in self.lists:
            raise UsageError(f"the corpus has no list {key!r} (lists: {', '.join(self.lists)})")
        return os.path.join(os.fspath(corpus_dir), *self.lists[key].split("/"))

    def param_path(self, corpus_dir, take: CorpusTake) -> str:
        """The parameter file of `take` in the corpus folder `corpus_dir`.

        Raises
        ------
        UsageError
            The file is missing: the corpus folder is incomplete, or is not
            the folder of this manifest.
        """
        path = os.path.join(os.fspath(corpus_dir), *take.param.split("/"))
        if not os.path.isfile(path):
            raise UsageError(f"{os.fspath(corpus_dir)}: the parameter file {take.param} of take "
                             f"{take.name} is missing: the corpus folder is incomplete "
                             f"({_REPREPARE})")
        return path

    # -- JSON --------------------------------------------------------------
    def to_dict(self) -> dict:
        """The JSON object of ``manifest.json`` (keys in the order of the module doc)."""
        dims = [d.to_dict() for d in self.dimensions]
        out = {
            "format": MANIFEST_FORMAT,
            "version": self.version,
            "source": self.source,
            "frame_rate": self.frame_rate,
            "frame_time": self.frame_time,
            "samp_period": self.samp_period,
            "parm_kind": self.parm_kind,
            "delta_window": self.delta_window,
            "acc_window": self.acc_window,
            "windows": [list(w) for w in self.hts_windows] if self.hts_windows else None,
            "n_static": self.n_static,
            "vec_size": self.vec_size,
            "joints": list(self.joints),
            "columns": list(self.columns),
            "dimensions": dims,
            "mask": {"input": self.input.tolist(), "output": self.output.tolist(),
                     "input_static": self.input_static.tolist(),
                     "output_static": self.output_static.tolist()},
            "groups": {"input": list(self.groups.input), "output": list(self.groups.output),
                       "other": list(self.groups.other)},
            "labels": list(self.labels),
        }
        if self.legs is not None:
            out["legs"] = {k: getattr(self.legs, k) for k in _LEG_KEYS}
        out.update({
            "features": self.features.to_dict(),
            "files": [t.to_dict() for t in self.takes],
            "excluded": [e.to_dict() for e in self.excluded],
            "failed": [f.to_dict() for f in self.failed],
            "lists": dict(self.lists),
        })
        out.update(json.loads(json.dumps(dict(self.extra))))
        return out

    def __eq__(self, other):
        if not isinstance(other, Manifest):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None

    def __reduce__(self):
        # through the JSON form (exact: the write/read round trip is the identity),
        # as the mapping proxies of the extras cannot be pickled
        return (Manifest.from_dict, (self.to_dict(), self.path))

    @classmethod
    def from_dict(cls, data, path=None) -> "Manifest":
        """Check and convert the JSON object of a manifest.

        Parameters
        ----------
        data : dict
        path : str, optional
            The file, for the messages.

        Raises
        ------
        HTKFormatError
            A key missing or of the wrong type, a derived key that does not
            agree with the others, not a gaitkit corpus manifest, or a
            newer version; the message names the file and the key.
        """
        where = path if path is not None else "<manifest>"
        r = Fields(data, where)
        if "format" not in data:
            raise HTKFormatError(
                "not a gaitkit corpus manifest: key 'format' is missing (a file of another "
                f"tool, or older than gaitkit's corpus format); {_REPREPARE}", where)
        fmt = r.string("format")
        if fmt != MANIFEST_FORMAT:
            raise r.error("format", f"is {fmt!r}, not {MANIFEST_FORMAT!r}: not a gaitkit "
                                    f"corpus manifest; {_REPREPARE}")
        version = r.whole("version", minimum=1)
        if version > MANIFEST_VERSION:
            raise r.error("version", f"is {version}: the corpus was made by a newer gaitkit "
                                     f"(this one reads version {MANIFEST_VERSION}); update "
                                     f"gaitkit or {_REPREPARE}")
        try:
            features = FeatureSpec.from_dict(r.object("features").data)
        except HTKFormatError:
            raise
        except KeyError as exc:
            raise r.error("features", f"not a feature spec: key {exc} is missing") from None
        except (TypeError, ValueError, IndexError, AttributeError) as exc:
            raise r.error("features", f"not a feature spec ({exc})") from None
        g = r.object("groups")
        groups = JointGroups(tuple(g.strings("input")), tuple(g.strings("output")),
                             tuple(g.strings("other")))
        legs = None
        if "legs" in data:
            lf = r.object("legs")
            legs = LegJoints(**{k: lf.optional_string(k) if k == "root" else lf.string(k)
                                for k in _LEG_KEYS})
        windows = r.list("windows", None)
        for k, w in enumerate(windows or ()):
            if not (isinstance(w, list) and w and all(
                    isinstance(c, (int, float)) and not isinstance(c, bool)
                    and np.isfinite(c) for c in w)):
                raise r.error(f"windows[{k}]", "expected a list of finite coefficients")
        lists = r.object("lists", None)
        if lists is not None:
            lists = {k: lists.string(k) for k in lists.data}
            missing = [k for k in CORPUS_LISTS if k not in lists]
            if missing:
                raise r.error(f"lists.{missing[0]}", "is missing")
        takes = tuple(CorpusTake._from_fields(f) for f in r.objects("files"))
        excluded = tuple(ExcludedTake(e.string("name"), e.string("source"), e.string("reason"))
                         for e in r.objects("excluded", []))
        failed = tuple(FailedInput(e.string("source"), e.string("error"))
                       for e in r.objects("failed", []))
        labels = r.strings("labels")
        known = {"format", "version", "source", "frame_rate", "frame_time", "samp_period",
                 "parm_kind", "delta_window", "acc_window", "windows", "n_static", "vec_size",
                 "joints", "columns", "dimensions", "mask", "groups", "labels", "legs",
                 "features", "files", "excluded", "failed", "lists"}
        try:
            manifest = cls(features=features, frame_time=r.number("frame_time"),
                           parm_kind=r.string("parm_kind"), groups=groups,
                           labels=tuple(labels), takes=takes,
                           delta_window=r.optional_whole("delta_window", minimum=1),
                           acc_window=r.optional_whole("acc_window", minimum=1),
                           hts_windows=windows, legs=legs, source=r.string("source", "bvh"),
                           excluded=excluded, failed=failed,
                           lists=lists if lists is not None else CORPUS_LISTS,
                           extra={k: v for k, v in data.items() if k not in known},
                           version=version, path=None if path is None else os.fspath(path))
        except UsageError as exc:
            raise HTKFormatError(f"not a consistent corpus manifest: {exc}", where) from None
        manifest._check_derived(r)
        return manifest

    def _check_derived(self, r: Fields) -> None:
        """The stored derived keys must equal what the other keys give."""
        mine = self.to_dict()
        def short(v):
            text = json.dumps(v)
            return text if len(text) <= 60 else text[:56] + " ..."

        for key in ("samp_period", "n_static", "vec_size", "joints", "columns"):
            if key in r.data and r.data[key] != mine[key]:
                raise r.error(key, f"is {short(r.data[key])}, but the feature spec and "
                                   f"parm_kind give {short(mine[key])}")
        if "frame_rate" in r.data:
            rate = r.number("frame_rate")
            if abs(rate - self.frame_rate) > 1e-9 * self.frame_rate:
                raise r.error("frame_rate", f"is {rate}, but frame_time gives "
                                            f"{self.frame_rate}")
        if "dimensions" in r.data and r.list("dimensions") != mine["dimensions"]:
            raise r.error("dimensions", "does not agree with the feature spec, parm_kind and "
                                        "groups")
        if "mask" in r.data:
            m = r.object("mask")
            for k in ("input", "output", "input_static", "output_static"):
                if k in m.data and m.wholes(k) != mine["mask"][k]:
                    raise m.error(k, "does not agree with the feature spec and groups")

    @classmethod
    def read(cls, path) -> "Manifest":
        """Read a ``manifest.json`` (or the one in the folder `path`).

        Raises
        ------
        UsageError
            No such file.
        HTKFormatError
            Not JSON, or not a valid manifest (see :meth:`from_dict`).
        """
        path = os.fspath(path)
        if os.path.isdir(path):
            path = os.path.join(path, MANIFEST_NAME)
        return cls.from_dict(load_json(path, "corpus manifest"), path)

    @classmethod
    def of_corpus(cls, corpus_dir) -> "Manifest":
        """The manifest of a prepared corpus folder.

        Raises
        ------
        UsageError
            A folder without ``manifest.json``, or a model folder (which
            holds its corpus' manifest but not its files) given as a corpus.
        """
        corpus_dir = os.fspath(corpus_dir)
        path = os.path.join(corpus_dir, MANIFEST_NAME)
        if not os.path.isfile(path):
            raise UsageError(f"{corpus_dir} is not a prepared corpus (no {MANIFEST_NAME}); "
                             f"run 'gaitkit prepare' first")
        if os.path.isfile(os.path.join(corpus_dir, "hmmdefs")):
            raise UsageError(f"{corpus_dir} is a gaitkit model folder, not a prepared corpus "
                             f"(are the corpus and model folder arguments swapped?)")
        return cls.read(path)

    def write(self, path) -> str:
        """Write ``manifest.json`` atomically (`path`: the file or its folder).

        Returns
        -------
        str
            The file written.
        """
        path = os.fspath(path)
        if os.path.isdir(path) or not path.endswith(".json"):
            path = os.path.join(path, MANIFEST_NAME)
        with atomic_write(path, "w") as fh:
            json.dump(self.to_dict(), fh, indent=1)
            fh.write("\n")
        return path

    # -- agreement ---------------------------------------------------------
    def check_skeleton(self, skeleton: Skeleton, what: str) -> None:
        """Refuse a skeleton whose joints, hierarchy or channels differ.

        Raises
        ------
        IncompatibleCorpusError
            Naming `what` and the first difference.
        """
        diff = _skeleton_difference(self.skeleton, skeleton)
        if diff:
            raise IncompatibleCorpusError(f"{what} has another skeleton than the model's "
                                          f"corpus: {diff[1]} (the model's corpus: {diff[0]})")

    def differences(self, other: "Manifest") -> list:
        """What differs between this manifest and `other`, for using a model
        trained on this corpus on the corpus `other`.

        Compared: the dimensions (parameter kind, statics, vector size), the
        feature columns, the dynamic-feature windows, the skeleton (joints,
        hierarchy, channels), the frame rate, the input/output masks and
        the step labels.  The takes, the split and the branch references
        may differ.

        Returns
        -------
        list of (str, str, str)
            ``(what, this manifest's, other's)`` as readable phrases.
        """
        out = []
        if (self.parm_kind, self.n_static, self.vec_size) != \
                (other.parm_kind, other.n_static, other.vec_size):
            out.append(("dimensions", _dims_phrase(self), _dims_phrase(other)))
        if self.columns != other.columns:
            out.append(("feature columns",) + _columns_phrases(self.columns, other.columns))
        a, b = self.windows(), other.windows()
        if len(a) == len(b) and not all(np.array_equal(x, y) for x, y in zip(a, b)):
            out.append(("windows", _windows_phrase(self), _windows_phrase(other)))
        diff = _skeleton_difference(self.skeleton, other.skeleton)
        if diff:
            out.append(("skeleton",) + diff)
        if self.samp_period != other.samp_period:
            out.append(("frame rate", f"{self.frame_rate:.6g} fps",
                        f"{other.frame_rate:.6g} fps"))
        if self.columns == other.columns and (
                not np.array_equal(self.input_static, other.input_static)
                or not np.array_equal(self.output_static, other.output_static)):
            out.append(("masks", _mask_phrase(self), _mask_phrase(other)))
        if self.labels != other.labels:
            out.append(("labels", f"step labels {' '.join(self.labels)}",
                        f"step labels {' '.join(other.labels)}"))
        return out

    def check_compatible(self, other: "Manifest", *, model=None, corpus=None) -> None:
        """Refuse to use a model trained on this corpus with the corpus `other`.

        Parameters
        ----------
        other : Manifest
            The corpus given.
        model, corpus : str, optional
            The model folder and the corpus folder, for the message.

        Raises
        ------
        IncompatibleCorpusError
            One message: "this model was trained on a corpus with ...; the
            corpus ... has ...".
        """
        diffs = self.differences(other)
        if not diffs:
            return
        corpus = corpus if corpus is not None else (
            os.path.dirname(other.path) if other.path else None)
        model = f"this model ({model})" if model else "this model"
        raise IncompatibleCorpusError(
            f"{model} was trained on a corpus with "
            + "; ".join(m for _, m, _ in diffs)
            + f"; the corpus {corpus + ' ' if corpus else ''}has "
            + "; ".join(o for _, _, o in diffs)
            + ". Give the corpus the model was trained on, or prepare this one with the "
              "model's settings (the model folder's recipe.json records them) and train on it")


def _dims_phrase(m: Manifest) -> str:
    return (f"{m.vec_size} dimensions ({m.n_static} statics, {m.parm_kind}"
            + (f", {len(m.hts_windows)} HTS windows" if m.hts_windows else "") + ")")


def _columns_phrases(a, b) -> tuple:
    only_a = [c for c in a if c not in set(b)]
    only_b = [c for c in b if c not in set(a)]

    def phrase(cols, only, who):
        text = f"{len(cols)} feature columns"
        if only:
            text += (f" ({', '.join(only[:3])}{' ...' if len(only) > 3 else ''} not in "
                     f"{who})")
        elif not only_a and not only_b:
            text += " (in another order)"
        return text
    return phrase(a, only_a, "this corpus"), phrase(b, only_b, "the model's")


def _windows_phrase(m: Manifest) -> str:
    if m.hts_windows:
        return "HTS windows " + ", ".join(str(list(w)) for w in m.hts_windows)
    return f"regression deltas (DELTAWINDOW {m.delta_window}, ACCWINDOW {m.acc_window})"


def _mask_phrase(m: Manifest) -> str:
    return (f"input joints {', '.join(m.groups.input) or 'none'} and output joints "
            f"{', '.join(m.groups.output) or 'none'}")


def _skeleton_difference(a: Skeleton, b: Skeleton):
    """None, or (a's, b's) phrases of the first difference."""
    if a.names != b.names:
        if len(a.names) != len(b.names):
            return (f"a skeleton of {len(a.names)} joints",
                    f"a skeleton of {len(b.names)} joints")
        k = next(i for i, (x, y) in enumerate(zip(a.names, b.names)) if x != y)
        return f"joint {k} named {a.names[k]}", f"joint {k} named {b.names[k]}"
    if not np.array_equal(a.parents, b.parents):
        k = int(np.flatnonzero(np.asarray(a.parents) != np.asarray(b.parents))[0])
        pa, pb = (a.names[p] if p >= 0 else "none" for p in (a.parents[k], b.parents[k]))
        return f"{a.names[k]} under {pa}", f"{a.names[k]} under {pb}"
    if a.channels != b.channels:
        k = next(i for i, (x, y) in enumerate(zip(a.channels, b.channels)) if x != y)
        return (f"{a.names[k]} channels {' '.join(a.channels[k])}",
                f"{a.names[k]} channels {' '.join(b.channels[k])}")
    return None
