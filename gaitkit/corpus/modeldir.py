"""The model folder ``gaitkit train`` writes: :class:`ModelDir` owns its layout.

Every path of the folder is defined here, for the trainer that writes it
and for the decoder, synthesiser and reconstructor that read it::

    proto                  the prototype HMM
    hcompv/                proto, vFloors, macros, hcompv.log
    hinit/, hrest/         <model> and <model>.log per step model
    hmm0/                  hmmdefs (HHEd's merge), hhed.log
    hmm1/ ... hmmN/        hmmdefs, herest.log, stats (HERest iterations)
    hmmdefs                the final model set (a copy of hmmN/hmmdefs)
    models.list            the HMM list
    manifest.json          the manifest of the corpus it was trained on
    train_stats.json       frames, mean and std of every dimension over the
                           training takes (:class:`TrainStats`)
    recipe.json            the corpus folder, the recipe settings, the report
    work/                  train.scp (absolute paths), empty.hed
    decode/                the HTK backend's decoding files
    .stamps/<stage>.json   what each stage was run with (reruns skip it)

Reading (:meth:`ModelDir.load`) checks that the folder is one (with a hint
when a corpus folder is given instead), and that the models and the
manifest agree (vector size, parameter kind, step labels).

Examples
--------
>>> folder = ModelDir("models")                                 # doctest: +SKIP
>>> model_set, manifest, stats = folder.load()                  # doctest: +SKIP
>>> folder.manifest().check_compatible(Manifest.of_corpus("corpus"))  # doctest: +SKIP
"""
from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass

import numpy as np

from gaitkit.corpus._fields import Fields, load_json
from gaitkit.corpus.manifest import MANIFEST_NAME, Manifest
from gaitkit.errors import HTKFormatError, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk.mmf import read_mmf
from gaitkit.htk.hmmlist import read_hmm_list

__all__ = ["ModelDir", "TrainStats"]


@dataclass(frozen=True, eq=False)
class TrainStats:
    """Per-dimension statistics of the training takes (``train_stats.json``).

    Attributes
    ----------
    frames : int
    mean, std : ndarray, shape (vec_size,)
    """

    frames: int
    mean: np.ndarray
    std: np.ndarray

    def __post_init__(self):
        for k in ("mean", "std"):
            a = np.asarray(getattr(self, k), dtype=np.float64)
            a.flags.writeable = False
            object.__setattr__(self, k, a)
        if self.mean.shape != self.std.shape or self.mean.ndim != 1:
            raise UsageError(f"train statistics: mean {self.mean.shape} and std "
                             f"{self.std.shape} must be vectors of one length")

    def to_dict(self) -> dict:
        return {"frames": int(self.frames), "mean": self.mean.tolist(),
                "std": self.std.tolist()}

    @classmethod
    def from_dict(cls, data, path=None) -> "TrainStats":
        r = Fields(data, path if path is not None else "<train stats>")
        mean, std = r.numbers("mean"), r.numbers("std")
        if len(mean) != len(std):
            raise r.error("std", f"has {len(std)} values, 'mean' {len(mean)}")
        return cls(r.whole("frames", minimum=0), np.array(mean), np.array(std))


@dataclass(frozen=True)
class ModelDir:
    """A model folder (layout in the module doc).

    Parameters
    ----------
    path : str or os.PathLike
    """

    path: str

    HMMDEFS = "hmmdefs"
    MODELS_LIST = "models.list"
    MANIFEST = MANIFEST_NAME
    TRAIN_STATS = "train_stats.json"
    RECIPE = "recipe.json"

    def __post_init__(self):
        object.__setattr__(self, "path", os.fspath(self.path))

    def join(self, *parts) -> str:
        """A path inside the folder."""
        return os.path.join(self.path, *parts)

    # -- the layout --------------------------------------------------------
    @property
    def hmmdefs(self) -> str:
        """The final model set."""
        return self.join(self.HMMDEFS)

    @property
    def models_list(self) -> str:
        return self.join(self.MODELS_LIST)

    @property
    def manifest_path(self) -> str:
        return self.join(self.MANIFEST)

    @property
    def train_stats_path(self) -> str:
        return self.join(self.TRAIN_STATS)

    @property
    def recipe_path(self) -> str:
        return self.join(self.RECIPE)

    @property
    def proto(self) -> str:
        return self.join("proto")

    @property
    def train_scp(self) -> str:
        return self.join("work", "train.scp")

    @property
    def empty_hed(self) -> str:
        return self.join("work", "empty.hed")

    @property
    def decode_dir(self) -> str:
        """Where the HTK backend of ``gaitkit decode`` keeps its files."""
        return self.join("decode")

    def stage_dir(self, stage: str) -> str:
        """A stage's folder: ``"hcompv"``, ``"hinit"``, ``"hrest"``, ``"hmm0"`` ..."""
        return self.join(stage)

    def hmm_dir(self, iteration: int) -> str:
        """``hmm<i>``: HHEd's merge (0) or HERest iteration `iteration`."""
        return self.join(f"hmm{int(iteration)}")

    def hmm(self, iteration: int) -> str:
        """The model set of ``hmm<i>``."""
        return os.path.join(self.hmm_dir(iteration), self.HMMDEFS)

    def stamp(self, stage: str) -> str:
        """The record of what `stage` was run with."""
        return self.join(".stamps", stage + ".json")

    @property
    def stamps_dir(self) -> str:
        return self.join(".stamps")

    # -- checks ------------------------------------------------------------
    def check(self) -> None:
        """Refuse a folder that is not a model folder.

        Raises
        ------
        UsageError
            Saying which file is missing; for a prepared corpus given
            instead, a hint that the arguments may be swapped.
        """
        for name, path in ((self.HMMDEFS, self.hmmdefs), (self.MANIFEST, self.manifest_path)):
            if os.path.isfile(path):
                continue
            hint = "make one with 'gaitkit train'"
            if os.path.isfile(self.manifest_path) and os.path.isdir(self.join("param")):
                hint = ("it is a prepared corpus: are the corpus and model folder "
                        "arguments swapped?")
            raise UsageError(f"{self.path} is not a gaitkit model folder: {name} is missing "
                             f"({hint})")

    # -- reading -----------------------------------------------------------
    def manifest(self) -> Manifest:
        """The manifest of the corpus the models were trained on."""
        self.check()
        return Manifest.read(self.manifest_path)

    def train_stats(self) -> TrainStats | None:
        """The training statistics, or None when the folder has none."""
        if not os.path.isfile(self.train_stats_path):
            return None
        return TrainStats.from_dict(load_json(self.train_stats_path, "train statistics"),
                                    self.train_stats_path)

    def model_set(self):
        """The final model set (``hmmdefs``, with ``models.list`` when present)."""
        self.check()
        hmm_list = read_hmm_list(self.models_list) if os.path.isfile(self.models_list) \
            else None
        return read_mmf([self.hmmdefs], hmm_list=hmm_list)

    def load(self):
        """Models, manifest and training statistics, checked against each other.

        Returns
        -------
        model_set : ModelSet
        manifest : Manifest
        train_stats : TrainStats or None

        Raises
        ------
        UsageError
            Not a model folder.
        HTKFormatError
            A damaged file; models whose vector size or parameter kind is
            not the manifest's, or without a model for a step label.
        """
        manifest = self.manifest()
        model_set = self.model_set()
        vec = model_set.options.vec_size
        if vec != manifest.vec_size:
            raise HTKFormatError(f"the models have vector size {vec}, but the model folder's "
                                 f"{self.MANIFEST} has {manifest.vec_size} dimensions "
                                 f"({manifest.n_static} statics, {manifest.parm_kind})",
                                 self.hmmdefs)
        kind = getattr(model_set.options, "parm_kind", None)
        if kind and str(kind).upper() != manifest.parm_kind.upper():
            raise HTKFormatError(f"the models are of parameter kind {kind}, the model "
                                 f"folder's {self.MANIFEST} {manifest.parm_kind}", self.hmmdefs)
        missing = [lab for lab in manifest.labels if lab not in model_set.names]
        if missing:
            raise HTKFormatError(f"no model for the step label {missing[0]!r} of the "
                                 f"model folder's {self.MANIFEST}", self.hmmdefs)
        stats = self.train_stats()
        if stats is not None and stats.mean.size != vec:
            raise HTKFormatError(f"key 'mean': {stats.mean.size} values for {vec} dimensions",
                                 self.train_stats_path)
        return model_set, manifest, stats

    def recipe(self) -> dict | None:
        """``recipe.json`` (what the training was run with), or None."""
        if not os.path.isfile(self.recipe_path):
            return None
        data = load_json(self.recipe_path, "recipe record")
        Fields(data, self.recipe_path)
        return data

    def check_corpus(self, corpus: Manifest, corpus_dir=None) -> None:
        """Refuse a corpus that does not agree with the models' corpus
        (:meth:`Manifest.check_compatible`)."""
        self.manifest().check_compatible(corpus, model=self.path, corpus=None if corpus_dir
                                         is None else os.fspath(corpus_dir))

    # -- writing -----------------------------------------------------------
    def create(self) -> None:
        os.makedirs(self.path, exist_ok=True)

    def write_manifest(self, manifest: Manifest) -> None:
        manifest.write(self.manifest_path)

    def write_train_stats(self, stats: TrainStats) -> None:
        with atomic_write(self.train_stats_path, "w") as f:
            json.dump(stats.to_dict(), f)

    def write_recipe(self, corpus_dir, config: dict, report: dict, *,
                     blas_threads: int | None = None) -> None:
        """``recipe.json``: the corpus folder (absolute), the settings, the BLAS
        thread limit of the run and the report."""
        record = {"corpus": os.path.abspath(os.fspath(corpus_dir)), "config": config}
        if blas_threads is not None:
            record["blas_threads"] = blas_threads
        record["report"] = report
        with atomic_write(self.recipe_path, "w") as f:
            json.dump(record, f, indent=1)

    def install_final(self, iteration: int) -> None:
        """Copy ``hmm<iteration>/hmmdefs`` to the final ``hmmdefs`` (atomically)."""
        with open(self.hmm(iteration), "rb") as src, atomic_write(self.hmmdefs, "wb") as dst:
            shutil.copyfileobj(src, dst)

