"""Recipe step "prepare": BVH takes (or the synthetic walker) to an HTK corpus.

The corpus folder (all paths in its files are relative to it, so HTK's
tools run from inside it as in the reference corpus)::

    manifest.json          every dimension named, masks, frame rate, skeleton,
                           per-take crops and steps, excluded/failed takes
                           (:class:`gaitkit.corpus.Manifest`)
    param/<take>.htk       USER parameter files (USER_D_A by default)
    labels/lab/<take>.lab  step labels, one file per take
    labels/steps.mlf       all takes ("*/<take>.lab" entries)
    labels/test_ref.mlf    the test takes only
    lists/train.scp, test.scp, all.scp, models.list, dict, grammar
                           (the last three by the writers of gaitkit.htk)
    config/train.cfg       HTK config for training (APPLYVFLOOR = T)

Per take: read (and resample when a frame rate is asked), find the steps
(:mod:`gaitkit.mocap.steps`), compute the features of the whole take
(:mod:`gaitkit.mocap.features`), keep the labelled frames, append deltas
and accelerations with HTK's float32 regression (:mod:`gaitkit.htk.deltas`)
and write them (:mod:`gaitkit.htk.param`).  A take with no complete step is
reported and left out; a file that cannot be read stops the run, or with
``keep_going`` is reported and skipped.
"""
from __future__ import annotations

import fnmatch
import math
import os
import warnings
from dataclasses import dataclass

import numpy as np

from gaitkit.corpus.manifest import (CORPUS_LISTS, MANIFEST_NAME, CorpusTake, ExcludedTake,
                                     FailedInput, Manifest)
from gaitkit.errors import GaitkitWarning, HTKFormatError, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk import deltas as htk_deltas
from gaitkit.htk import label as htk_label
from gaitkit.htk import param as htk_param
from gaitkit.htk.dictionary import Pronunciation, write_dict
from gaitkit.htk.grammar import alternatives, one_or_more, optional, sequence, word, \
    write_grammar
from gaitkit.htk.hmmlist import write_hmm_list
from gaitkit.mocap import features as F
from gaitkit.mocap import synthetic
from gaitkit.mocap.bvh import Motion, parse_bvh, read_bvh, write_bvh
from gaitkit.mocap.joints import joint_groups
from gaitkit.mocap.steps import find_steps, leg_joints, up_axis_problem
from gaitkit.recipe.cluster import worker_address

__all__ = ["PrepareConfig", "collect_inputs", "prepare_corpus", "prepare_synthetic",
           "step_grammar", "write_corpus_lists", "ShippedFile", "ship_files", "MANIFEST_NAME"]



class _TakeMismatch(UsageError):
    """A take that does not fit the corpus (skeleton, frame rate): skippable."""


@dataclass(frozen=True)
class PrepareConfig:
    """Settings of :func:`prepare_corpus`.

    Parameters
    ----------
    fps : float, optional
        Corpus frame rate; takes at another rate are resampled (slerp).
        Default: the first take's rate (every take must then share it).
    joints : sequence of str, optional
        Feature joints; default every joint whose rotation varies in the
        first take.
    input_joints, output_joints : sequence of str, optional
        Explicit mask groups (see :func:`gaitkit.mocap.joints.joint_groups`);
        default from the joint names (head, torso, arms in; hips, legs out).
    joint_preset : str
        Naming preset for roles ("auto", "bandai", "mixamo", "cmu", ...).
    roles : dict, optional
        Explicit ``{joint: role}`` for names no preset knows.
    root : {"none", "position", "height_velocity"}
        Root translation features.
    heading : {"keep", "remove"}
        "remove": the hips (root-most feature joint) in the take's heading
        frame (see :mod:`gaitkit.mocap.features`).
    deltas, accels : bool
        Append Δ (and Δ²): parameter kind USER, USER_D or USER_D_A.
    delta_window, acc_window : int
        HTK's DELTAWINDOW / ACCWINDOW.
    test_pattern : str, optional
        Comma-separated glob patterns on take names: matching takes form
        the test set.  Default: no test set.
    keep_going : bool
        Skip (and report) files that cannot be read instead of stopping.
    labels : (str, str)
        Names of the left and right step labels.
    reference : dict, optional
        ``{joint: rotation vector}`` exp-map branch references; default the
        canonical vectors of the first take's frame 0.
    save_bvh : bool
        Also write each take (as used, after resampling) to ``bvh/``.
    windows : sequence of (path or array), optional
        HTS windows (``.win`` files or coefficient arrays) instead of HTK's
        regression deltas: the files are then USER ``[c*w0, c*w1, ...]`` as
        HTS training ``.cmp`` files (edges replicated, float64, rounded
        once to float32); `deltas`/`accels` are ignored.
    """

    fps: float | None = None
    joints: tuple | None = None
    input_joints: tuple | None = None
    output_joints: tuple | None = None
    joint_preset: str = "auto"
    roles: dict | None = None
    root: str = "none"
    deltas: bool = True
    accels: bool = True
    delta_window: int = 2
    acc_window: int = 2
    test_pattern: str | None = None
    keep_going: bool = False
    labels: tuple = ("L", "R")
    reference: dict | None = None
    save_bvh: bool = False
    windows: tuple | None = None
    heading: str = "keep"

    def __post_init__(self):
        if self.fps is not None and not (self.fps > 0 and math.isfinite(self.fps)):
            raise UsageError(f"fps must be a positive number, got {self.fps!r}")
        if self.root not in F.ROOT_MODES:
            raise UsageError(f"root must be one of {', '.join(F.ROOT_MODES)}, got {self.root!r}")
        if self.heading not in F.HEADING_MODES:
            raise UsageError(f"heading must be one of {', '.join(F.HEADING_MODES)}, "
                             f"got {self.heading!r}")
        if self.accels and not self.deltas:
            raise UsageError("accelerations need deltas (USER_A is not an HTK kind)")
        for w, what in ((self.delta_window, "delta_window"), (self.acc_window, "acc_window")):
            if not (isinstance(w, int) and w >= 1):
                raise UsageError(f"{what} must be a whole number >= 1, got {w!r}")
        if len(self.labels) != 2 or self.labels[0] == self.labels[1]:
            raise UsageError(f"labels must be two different names, got {self.labels!r}")

    @property
    def parm_kind(self) -> str:
        if self.windows:
            return "USER"
        return "USER" + ("_D" if self.deltas else "") + ("_A" if self.accels else "")

    def window_coefficients(self) -> list:
        """The HTS windows as arrays (files read), or [] without windows."""
        out = []
        for w in self.windows or ():
            if isinstance(w, (str, os.PathLike)):
                out.append(htk_deltas.read_window(w))
            else:
                out.append(np.asarray(w, dtype=np.float64).reshape(-1))
        return out


def collect_inputs(inputs) -> list:
    """Expand folders into their ``*.bvh`` files (sorted); keep files and Motions.

    Raises
    ------
    UsageError
        A path that does not exist, a folder without BVH files, or two
        takes with the same name.
    """
    out = []
    for item in inputs:
        if isinstance(item, Motion):
            out.append(item)
            continue
        path = os.fspath(item)
        if os.path.isdir(path):
            found = sorted(os.path.join(path, f) for f in os.listdir(path)
                           if f.lower().endswith(".bvh"))
            if not found:
                raise UsageError(f"{path}: no .bvh files in this folder")
            out.extend(found)
        elif os.path.isfile(path):
            out.append(path)
        else:
            raise UsageError(f"{path}: no such file or folder")
    seen = {}
    for item in out:
        name = item.name if isinstance(item, Motion) else \
            os.path.splitext(os.path.basename(item))[0]
        if name in seen:
            raise UsageError(f"two takes named {name!r}: {seen[name]} and "
                             f"{item if not isinstance(item, Motion) else '<motion>'}")
        seen[name] = item if not isinstance(item, Motion) else "<motion>"
    return out


def _is_test(name: str, pattern: str | None) -> bool:
    if not pattern:
        return False
    return any(fnmatch.fnmatchcase(name, p.strip()) for p in pattern.split(",") if p.strip())


def _same_rate(a: float, b: float) -> bool:
    # BVH frame times are printed with few digits (0.0333333 for 30 fps)
    return abs(a - b) <= 1e-4 * max(a, b)


def step_grammar(left: str, right: str):
    """The step grammar: steps alternate, starting with either foot
    (``( < L R > [ L ] | < R L > [ R ] )``)."""
    lw, rw = word(left), word(right)
    return alternatives(sequence(one_or_more(sequence(lw, rw)), optional(lw)),
                        sequence(one_or_more(sequence(rw, lw)), optional(rw)))


@dataclass(frozen=True)
class _TakeSettings:
    """What every take's task needs besides its input (sent to each worker once)."""
    config: PrepareConfig
    kind: str
    windows: list


@dataclass(frozen=True)
class _Reference:
    """What the corpus' first readable take fixes for the others."""
    name: str
    frame_time: float
    spec: object
    groups: object
    legs: object
    names: tuple
    channels: tuple


@dataclass
class _TakeResult:
    """One take, prepared (or why not): what the client writes and records."""
    src: str
    name: str | None = None
    status: str = "ok"                  # "ok", "excluded" or "failed"
    message: str = ""
    failure: tuple | None = None        # (kind, message, HTKFormatError fields or None)
    worker: str | None = None           # the Dask worker that found the failure
    reference: _Reference | None = None
    data: np.ndarray | None = None
    samp_period: int = 0
    steps: tuple = ()
    motion: Motion | None = None
    record: dict | None = None
    static_range: tuple | None = None   # (min, max) of each static column over the take
    warning: str | None = None          # said by the client (workers' warnings are lost)


def _prepare_take(shared: _TakeSettings, first: _Reference | None, task) -> _TakeResult:
    """Read one take and compute its parameter file's frames and its steps.

    `first` is None for the corpus' first readable take, which then fixes
    the reference; the others are checked against it.  Nothing is written.
    """
    done, item = task
    config = shared.config
    src = ("<motion>" if isinstance(item, Motion) else
           item.path if isinstance(item, ShippedFile) else os.fspath(item))
    try:
        motion = _read_take(item)
        name = motion.name or f"take{done:03d}"
        source_fps = motion.fps
        if config.fps is not None and not _same_rate(motion.frame_time, 1.0 / config.fps):
            motion = F.resample(motion, config.fps)
        if first is not None and not _same_rate(motion.frame_time, first.frame_time):
            raise _TakeMismatch(f"take {name} runs at {1 / motion.frame_time:.6g} fps, "
                                f"the corpus at {1 / first.frame_time:.6g} fps; give a frame "
                                f"rate (--fps) to resample")
        if first is None:
            try:
                spec = F.make_spec(motion, config.joints, config.root,
                                   reference=config.reference, heading=config.heading)
                groups = joint_groups(motion.skeleton.names, config.joint_preset,
                                      config.roles, config.input_joints, config.output_joints)
                legs = leg_joints(motion.skeleton.names, config.joint_preset, config.roles)
            except UsageError as exc:
                raise UsageError(f"{src}: {exc}") from None
            first = _Reference(name, motion.frame_time, spec, groups, legs,
                               tuple(motion.skeleton.names), tuple(motion.skeleton.channels))
        elif (tuple(motion.skeleton.names) != first.names
              or tuple(motion.skeleton.channels) != first.channels):
            raise _TakeMismatch(f"take {name} has another skeleton (joints or channels) "
                                f"than the corpus' first take {first.name}")
    except HTKFormatError as exc:
        return _TakeResult(src, status="failed", worker=worker_address(), failure=(
            "format", str(exc), (exc.message, exc.path, exc.line, exc.column, exc.offset,
                                 exc.frame)))
    except _TakeMismatch as exc:
        return _TakeResult(src, status="failed", worker=worker_address(),
                           failure=("mismatch", str(exc), None))
    result = _TakeResult(src, name, reference=first)
    positions = motion.positions()
    problem = up_axis_problem(positions, first.legs, motion.skeleton.names)
    if problem is not None:
        # not refused: with root = "none" a corpus that is Z-up throughout
        # still trains, but its root features and the step check are wrong
        result.warning = (f"{src}: take {name}: {problem}; its root features and "
                          f"step check take the wrong axis as up")
    seg = find_steps(motion, legs=first.legs, positions=positions, left=config.labels[0],
                     right=config.labels[1])
    if seg.n_steps == 0:
        result.status = "excluded"
        result.message = (f"no complete step ({motion.n_frames} frames, threshold "
                          f"{seg.threshold:.2f} deg)")
        return result
    start, end = seg.crop
    feats = F.extract_features(motion, first.spec)
    statics = feats[start:end].astype(np.float32)
    result.static_range = (statics.min(axis=0), statics.max(axis=0))
    if shared.windows:
        data = htk_deltas.apply_windows(statics, shared.windows).astype(np.float32)
    elif config.deltas:
        data = htk_deltas.append_deltas(statics, shared.kind, config.delta_window,
                                        config.acc_window)
    else:
        data = statics
    r = motion.skeleton.index(first.spec.root_joint)
    result.data = data
    result.samp_period = F.samp_period_of(first.frame_time)
    result.steps = tuple(seg.steps())
    result.motion = motion if config.save_bvh else None
    result.message = f"{seg.n_steps} steps, {end - start} frames"
    result.record = dict(bvh=src, source_fps=source_fps, bvh_frames=motion.n_frames,
                         crop_start=start, crop_end=end, frames=end - start,
                         threshold=seg.threshold, origin=positions[start, r].tolist())
    return result


@dataclass(frozen=True)
class ShippedFile:
    """A BVH file's bytes, read by the client and sent with its task (``--ship-data``)."""
    path: str
    data: bytes


def ship_files(items) -> list:
    """The items with every file path replaced by its :class:`ShippedFile`."""
    out = []
    for item in items:
        if isinstance(item, Motion):
            out.append(item)
            continue
        path = os.fspath(item)
        try:
            with open(path, "rb") as f:
                out.append(ShippedFile(path, f.read()))
        except OSError as exc:
            raise HTKFormatError(f"cannot read the file: {exc.strerror}", path) from None
    return out


def _read_take(item) -> Motion:
    if isinstance(item, Motion):
        return item
    if not isinstance(item, ShippedFile):
        return read_bvh(item)
    # as read_bvh decodes a file
    try:
        text = item.data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = item.data.decode("latin-1")
    return parse_bvh(text, item.path, os.path.splitext(os.path.basename(item.path))[0])


def _raise_unless_skipped(result: _TakeResult, config: PrepareConfig) -> None:
    """A take that could not be read stops the run, unless `keep_going`."""
    if result.failure is None or config.keep_going:
        return
    kind, message, fields = result.failure
    where = f" (read on worker {result.worker})" if result.worker else ""
    if kind == "format":
        text, path, line, column, offset, frame = fields
        raise HTKFormatError(text + where, path, line=line, column=column, offset=offset,
                             frame=frame)
    raise UsageError(f"{result.src}: {message}{where}")


def _write_take(out_dir, result: _TakeResult, config: PrepareConfig, take_info) -> _TakeResult:
    """Write one prepared take's files; the result keeps its record, not its frames."""
    if result.status != "ok":
        return result
    name = result.name
    rel = os.path.join("param", name + ".htk")
    htk_param.write_param(os.path.join(out_dir, rel), result.data, result.samp_period,
                          config.parm_kind)
    sp = result.samp_period
    labels = [htk_label.Label(s * sp, e * sp, lab) for s, e, lab in result.steps]
    htk_label.write_lab(os.path.join(out_dir, "labels", "lab", name + ".lab"),
                        htk_label.Transcription.from_labels(labels))
    if result.motion is not None:
        write_bvh(os.path.join(out_dir, "bvh", name + ".bvh"), result.motion)
    info = dict(take_info(name)) if take_info else {}
    record = CorpusTake(
        name=name, steps=result.steps,
        split="test" if _is_test(name, config.test_pattern) else "train",
        param=rel.replace(os.sep, "/"), style=info.pop("style", None), extra=info,
        **result.record)
    return _TakeResult(result.src, name, "ok", result.message, None, result.reference,
                       record=record, static_range=result.static_range)


def constant_columns(results, columns) -> list:
    """The static columns that do not change over the training takes.

    HCompV cannot make a prototype of a dimension with zero variance, so a
    feature joint that never moves (CMU's clavicles in the BVH
    conversions, a joint the capture did not track) stops training; found
    here, it is named.  Over every take when none is a training take.

    Parameters
    ----------
    results : sequence of _TakeResult
        The prepared takes (``status == "ok"``, with ``static_range``).
    columns : sequence of str
        The static columns' names.

    Returns
    -------
    list of str
        Names of the columns whose range over the takes is 0.
    """
    ok = [r for r in results if r.status == "ok" and r.static_range is not None]
    train = [r for r in ok if r.record.split == "train"] or ok
    if not train:
        return []
    lo = np.min([r.static_range[0] for r in train], axis=0)
    hi = np.max([r.static_range[1] for r in train], axis=0)
    return [columns[k] for k in np.flatnonzero(hi - lo <= 0.0)]


def write_corpus_lists(manifest: Manifest, out_dir) -> None:
    """Write a corpus' HTK lists, label files and config from its manifest.

    The MLF of every take and of the test takes, ``train/test/all.scp``,
    the model list, dictionary, grammar and ``train.cfg``
    (:data:`gaitkit.corpus.manifest.CORPUS_LISTS`), each atomically.
    """
    left, right = manifest.labels
    sp = manifest.samp_period
    path = lambda key: manifest.list_path(out_dir, key)                   # noqa: E731

    def entries(takes):
        return {f"*/{f.name}.lab": htk_label.Transcription.from_labels(
            [htk_label.Label(s * sp, e * sp, lab) for s, e, lab in f.steps]) for f in takes}
    htk_label.write_mlf(path("mlf"), entries(manifest.takes))
    htk_label.write_mlf(path("test_mlf"), entries(manifest.takes_of("test")))
    for key in ("train", "test", "all"):
        with atomic_write(path(key), "w") as fh:
            fh.write("".join(f.param + "\n" for f in manifest.takes_of(key)))
    write_hmm_list(path("models"), [left, right])
    write_dict(path("dict"), {lab: [Pronunciation([lab], outsym=lab)] for lab in (left, right)})
    write_grammar(path("grammar"), step_grammar(left, right))
    with atomic_write(path("config"), "w") as fh:
        fh.write("APPLYVFLOOR = T\n")


def prepare_corpus(inputs, out_dir, config: PrepareConfig | None = None, *,
                   progress=None, source: str = "bvh", extra: dict | None = None,
                   take_info=None, engine=None, ship_data=False) -> dict:
    """Turn BVH takes into an HTK training corpus (layout in the module doc).

    Parameters
    ----------
    inputs : sequence of path or Motion
        BVH files, folders of BVH files, or motions already in memory.
    out_dir : str or os.PathLike
        The corpus folder (created).
    config : PrepareConfig, optional
    progress : callable, optional
        Called after every take as ``progress(done, total, name, status,
        message)`` with status ``"ok"``, ``"excluded"`` (no complete step)
        or ``"failed"`` (unreadable, with keep_going).
    source : str
        Recorded in the manifest (``"bvh"`` or ``"synthetic"``).
    extra : dict, optional
        More top-level manifest entries.
    take_info : callable, optional
        ``take_info(name) -> dict`` of more entries for a take's record.
    engine : optional
        Where the takes are read and their features computed
        (:mod:`gaitkit.recipe.cluster`), one task per take after the first
        (read here: it fixes the skeleton, features and frame rate); this
        process writes every file, each take's as its task ends, the lists
        and the manifest in input order at the end.  The corpus is the same
        byte for byte on every engine.  None: one take after another here.
    ship_data : bool
        With an engine: read each BVH file here and send its bytes with its
        task, instead of letting the worker read the path.

    Returns
    -------
    Manifest
        The manifest (also written as ``manifest.json``).

    Raises
    ------
    HTKFormatError
        A file that cannot be read (without keep_going), naming it.
    UsageError
        Bad settings, a take with another skeleton or frame rate, or no
        usable take at all.
    """
    config = config or PrepareConfig()
    items = collect_inputs(inputs)
    if not items:
        raise UsageError("no input takes")
    out_dir = os.fspath(out_dir)
    kind = config.parm_kind
    windows = config.window_coefficients()

    shared = _TakeSettings(config, kind, windows)
    names = [f"take {'<motion>' if isinstance(item, Motion) else os.fspath(item)}"
             for item in items]
    if ship_data and engine is not None:
        items = ship_files(items)
    first = None                        # the corpus' first readable take: its reference
    files, excluded, failed = [], [], []
    results = [None] * len(items)
    done = [0]

    def take_done(k, result):
        # written as it arrives (any order: one file per take); kept: its record only
        if result.warning:
            warnings.warn(result.warning, GaitkitWarning, stacklevel=3)
        result = _write_take(out_dir, result, config, take_info)
        results[k] = result
        done[0] += 1
        if result.failure is not None and config.keep_going:
            report(done[0], result.src, "failed", result.failure[1])
        elif result.status == "excluded":
            report(done[0], result.name, "excluded", result.message)
        elif result.status == "ok":
            report(done[0], result.name, "ok", result.message)

    def report(n, name, status, message=""):
        if progress is not None:
            progress(n, len(items), name, status, message)

    # the first readable take decides the skeleton, the features and the frame
    # rate of the corpus: it is read here, before the others are handed out
    k = 0
    while k < len(items) and first is None:
        result = _prepare_take(shared, None, (k + 1, items[k]))
        _raise_unless_skipped(result, config)
        take_done(k, result)
        if result.failure is None:
            first = result.reference
        k += 1
    rest = list(range(k, len(items)))
    if rest:
        tasks = [(j + 1, items[j]) for j in rest]
        if engine is None:
            for j, task in zip(rest, tasks):
                result = _prepare_take(shared, first, task)
                _raise_unless_skipped(result, config)
                take_done(j, result)
        else:
            def arrived(m, result):
                _raise_unless_skipped(result, config)
                take_done(rest[m], result)
            engine.map(_prepare_take, tasks, shared=(shared, first), label="prepare takes",
                       names=[names[j] for j in rest], finished=arrived, keep=False)
    for result in results:              # in input order, whatever order they finished in
        if result.failure is not None:
            failed.append(FailedInput(result.src, result.failure[1]))
        elif result.status == "excluded":
            excluded.append(ExcludedTake(result.name, result.src, result.message))
        else:
            files.append(result.record)
    if not files:
        raise UsageError("no take of the input has a complete step: nothing to prepare"
                         + (f" ({len(failed)} unreadable)" if failed else ""))
    left, right = config.labels
    spec, groups, legs, frame_time = first.spec, first.groups, first.legs, first.frame_time
    still = constant_columns(results, list(spec.columns))
    if still:
        joints = list(dict.fromkeys(c.rsplit(".", 1)[0] for c in still))
        raise UsageError(f"feature joint(s) {', '.join(joints)} do not move in any training "
                         f"take ({len(still)} constant column(s): {', '.join(still[:6])}"
                         f"{' ...' if len(still) > 6 else ''}); a model cannot be trained on "
                         f"a constant dimension: leave them out of the feature joints "
                         f"([corpus] joints or --joints)")

    manifest = Manifest(
        features=spec, frame_time=frame_time, parm_kind=kind, groups=groups,
        labels=(left, right), takes=files,
        delta_window=config.delta_window if config.deltas and not windows else None,
        acc_window=config.acc_window if config.accels and not windows else None,
        hts_windows=[w.tolist() for w in windows] if windows else None, legs=legs,
        source=source, excluded=excluded, failed=failed, lists=CORPUS_LISTS, extra=extra)

    write_corpus_lists(manifest, out_dir)
    manifest.write(os.path.join(out_dir, MANIFEST_NAME))
    return manifest


def prepare_synthetic(out_dir, styles=None, takes: int = 3, *, seed: int = 0,
                      seconds: float = 8.0, fps: float = 30.0,
                      config: PrepareConfig | None = None, progress=None, engine=None) -> dict:
    """Prepare a corpus from the synthetic walker (:mod:`gaitkit.mocap.synthetic`).

    Parameters
    ----------
    out_dir : str or os.PathLike
    styles : sequence of str, optional
        Walker styles (default all).
    takes : int
        Takes per style.
    seed : int
    seconds, fps : float
        Take length and frame rate of the walker.
    config : PrepareConfig, optional
        Default: the test set is the last take of every style.
    progress : callable, optional
    engine : optional
        Where the takes' features are computed (as for :func:`prepare_corpus`).

    Returns
    -------
    Manifest
        The manifest; its ``extra["synthetic"]`` records the styles, seed
        and parameters.
    """
    if config is None:
        config = PrepareConfig(test_pattern=f"*_{takes:03d}" if takes > 1 else None)
    motions = synthetic.synthetic_corpus(styles, takes, seed=seed, seconds=seconds, fps=fps)
    used = list(synthetic.STYLE_NAMES if styles is None else styles)
    extra = {"synthetic": {"styles": used, "takes": takes, "seed": seed,
                           "seconds": seconds, "fps": fps,
                           "parameters": {s: synthetic.PRESETS[s].to_dict() for s in used}}}
    return prepare_corpus(motions, out_dir, config, progress=progress, source="synthetic",
                          extra=extra, take_info=_synthetic_style, engine=engine)


def _synthetic_style(name):
    return {"style": name.split("_")[1]}
