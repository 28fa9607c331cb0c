"""The model folder ``gaitkit train`` writes: :class:`ModelDir` owns its layout.

Every path of the folder is defined here, for the trainer that writes it
and for the decoder, synthesiser and reconstructor that read it::

    proto                  the prototype HMM
    hcompv/                proto, vFloors, macros, hcompv.log
    hinit/, hrest/         <model> and <model>.log per step model
    hmm0/                  hmmdefs (HHEd's merge), hhed.log
    hmm1/ ... hmmN/        hmmdefs, herest.log, stats (HERest iterations):
                           the single-Gaussian round (``mixtures = [1]``)
    mix2/, mix4/ ...       one folder per further round of the recipe's
                           ``mixtures`` (``[1, 2, 4]``): hmm0/ (mu.hed, HHEd's
                           ``MU n`` of the previous round's models, hhed.log),
                           hmm1/ ... hmmK/ (HERest, as above), hmmdefs (the
                           round's model set, a copy of hmmK/hmmdefs)
    hmmdefs                the final model set (a copy of the last round's)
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
manifest agree (vector size, parameter kind, step labels).  It reads the
final model set, or with ``mixtures=n`` the round of `n` components per
state.  The rounds are recorded in the folder's ``manifest.json``, key
``rounds`` (:class:`Round`: components, model file, HERest iterations,
average log probability per frame, which one is final); a round's folder
is written under a temporary name and renamed when the round is complete,
so a folder that was interrupted never holds half a round.

Examples
--------
>>> folder = ModelDir("models")                                 # doctest: +SKIP
>>> model_set, manifest, stats = folder.load()                  # doctest: +SKIP
>>> [r.mixtures for r in folder.rounds()]                       # doctest: +SKIP
[1, 2, 4]
>>> two, _, _ = folder.load(mixtures=2)                         # doctest: +SKIP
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

__all__ = ["ModelDir", "TrainStats", "Round"]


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
class Round:
    """One round of the training recipe (an entry of the manifest's ``rounds``).

    Attributes
    ----------
    mixtures : int
        Mixture components per state.
    model : str
        The round's model set, relative to the model folder
        (``hmm3/hmmdefs``, ``mix2/hmmdefs``).
    herest_iterations : int
        HERest iterations of the round (after HHEd's ``MU``).
    log_prob_per_frame : float or None
        HERest's average log probability per frame of the round's last
        iteration (None without HERest iterations).
    final : bool
        The round whose models are the folder's ``hmmdefs``.
    """

    mixtures: int
    model: str
    herest_iterations: int
    log_prob_per_frame: float | None
    final: bool = False

    def to_dict(self) -> dict:
        return {"mixtures": int(self.mixtures), "model": self.model,
                "herest_iterations": int(self.herest_iterations),
                "log_prob_per_frame": self.log_prob_per_frame, "final": bool(self.final)}

    @classmethod
    def from_fields(cls, r: Fields) -> "Round":
        final = r.raw("final", False)
        if not isinstance(final, bool):
            raise r.error("final", f"expected true/false, found {final!r}")
        model = r.string("model")
        if os.path.isabs(model) or ".." in model.replace("\\", "/").split("/"):
            raise r.error("model", f"expected a path inside the model folder, found {model!r}")
        return cls(r.whole("mixtures", minimum=1), model,
                   r.whole("herest_iterations", minimum=0),
                   r.optional_number("log_prob_per_frame"), final)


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

    def round_dir(self, mixtures: int) -> str:
        """``mix<n>``: the folder of the round of `mixtures` components (n > 1; the
        single-Gaussian round is ``hmm0`` ... ``hmmN`` at the top)."""
        if int(mixtures) < 2:
            raise UsageError(f"the single-Gaussian round has no mix folder, got {mixtures}")
        return self.join(f"mix{int(mixtures)}")

    def round_model(self, mixtures: int, iterations: int) -> str:
        """A round's model set: ``hmm<iterations>/hmmdefs`` of the single-Gaussian
        round, ``mix<n>/hmmdefs`` of the others."""
        if int(mixtures) == 1:
            return self.hmm(iterations)
        return os.path.join(self.round_dir(mixtures), self.HMMDEFS)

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

    def rounds(self) -> tuple:
        """The rounds of the training recipe (:class:`Round`), fewest components
        first; ``()`` for a folder trained before rounds were recorded.

        Raises
        ------
        HTKFormatError
            A damaged ``rounds`` entry (the message names the file and the key).
        """
        manifest = self.manifest()
        if "rounds" not in manifest.extra:
            return ()
        r = Fields({"rounds": json.loads(json.dumps(manifest.extra["rounds"]))},
                   self.manifest_path)
        rounds = tuple(Round.from_fields(f) for f in r.objects("rounds"))
        counts = [x.mixtures for x in rounds]
        if not rounds or counts != sorted(set(counts)):
            raise r.error("rounds", f"expected rounds of increasing components, found "
                                    f"{counts}")
        if sum(x.final for x in rounds) != 1:
            raise r.error("rounds", f"expected one final round, found "
                                    f"{sum(x.final for x in rounds)}")
        return rounds

    def model_path(self, mixtures: int | None = None) -> str:
        """The MMF of the final model set (None) or of the round of `mixtures`
        components per state.

        Raises
        ------
        UsageError
            No such round (the message lists the folder's rounds).
        """
        if mixtures is None:
            self.check()
            return self.hmmdefs
        rounds = self.rounds()
        for r in rounds:
            if r.mixtures == int(mixtures):
                return self.hmmdefs if r.final else self.join(r.model)
        have = (f"it has the rounds {', '.join(str(r.mixtures) for r in rounds)}" if rounds
                else "it records no rounds (trained with mixtures = [1], or before rounds "
                     "were recorded): load its final models")
        raise UsageError(f"{self.path}: no round of {int(mixtures)} mixture component(s) per "
                         f"state; {have}")

    def model_set(self, mixtures: int | None = None):
        """The final model set (``hmmdefs``, with ``models.list`` when present), or
        the round of `mixtures` components per state (:meth:`model_path`)."""
        path = self.model_path(mixtures)
        if not os.path.isfile(path):
            raise UsageError(f"{self.path}: the model file {os.path.relpath(path, self.path)} "
                             f"of the round of {mixtures} component(s) is missing (train "
                             f"again)")
        hmm_list = read_hmm_list(self.models_list) if os.path.isfile(self.models_list) \
            else None
        return read_mmf([path], hmm_list=hmm_list)

    def load(self, mixtures: int | None = None):
        """Models, manifest and training statistics, checked against each other.

        Parameters
        ----------
        mixtures : int, optional
            Load the round of this many components per state (default: the
            final model set).

        Returns
        -------
        model_set : ModelSet
        manifest : Manifest
        train_stats : TrainStats or None

        Raises
        ------
        UsageError
            Not a model folder; no round of `mixtures` components.
        HTKFormatError
            A damaged file; models whose vector size or parameter kind is
            not the manifest's, or without a model for a step label.
        """
        manifest = self.manifest()
        model_set = self.model_set(mixtures)
        mmf = self.model_path(mixtures)
        vec = model_set.options.vec_size
        if vec != manifest.vec_size:
            raise HTKFormatError(f"the models have vector size {vec}, but the model folder's "
                                 f"{self.MANIFEST} has {manifest.vec_size} dimensions "
                                 f"({manifest.n_static} statics, {manifest.parm_kind})",
                                 mmf)
        kind = getattr(model_set.options, "parm_kind", None)
        if kind and str(kind).upper() != manifest.parm_kind.upper():
            raise HTKFormatError(f"the models are of parameter kind {kind}, the model "
                                 f"folder's {self.MANIFEST} {manifest.parm_kind}", mmf)
        missing = [lab for lab in manifest.labels if lab not in model_set.names]
        if missing:
            raise HTKFormatError(f"no model for the step label {missing[0]!r} of the "
                                 f"model folder's {self.MANIFEST}", mmf)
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
        self.install_model(self.hmm(iteration))

    def install_model(self, source, target=None) -> None:
        """Copy the model set `source` to `target` (default the final ``hmmdefs``),
        atomically."""
        with open(source, "rb") as src, atomic_write(target or self.hmmdefs, "wb") as dst:
            shutil.copyfileobj(src, dst)

