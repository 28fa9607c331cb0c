"""Typed, addable, saveable training statistics (HTK's accumulators).

One :class:`ModelStats` per model holds what an E-step collects for it:
the number of label occurrences, the expected transition counts, and per
emitting state the occupancy, the sum of the frames and the sum of their
outer products (the diagonal for diagonal covariances).  Sums are taken
around a reference mean (the model's mean when the pass started), as HTK
does, so that variances do not lose digits to cancellation.

:class:`Accumulators` (one per model set) add with ``+``: the statistics of
data shards computed with the same model set merge exactly, which is what
HERest's parallel mode does (``-p N`` saves a shard, ``-p 0`` merges the
shards and updates).  They are saved as ``.npz`` files, written atomically.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from gaitkit.errors import GaitkitError, HTKFormatError, UsageError
from gaitkit.fileio import atomic_write

__all__ = ["ModelStats", "Accumulators", "parse_update_flags", "UPDATE_FLAGS"]

#: HTK's update letters: transitions, means, variances, mixture weights.
UPDATE_FLAGS = frozenset("tmvw")


def parse_update_flags(text: str, tool: str = "gaitkit") -> frozenset:
    """Parse ``-u tmvw`` into a validated set of letters.

    Raises
    ------
    UsageError
        An unknown or repeated letter, or an empty string.
    """
    letters = list(text)
    if not letters:
        raise UsageError(f"{tool}: -u needs at least one of t m v w")
    bad = [c for c in letters if c not in UPDATE_FLAGS]
    if bad:
        raise UsageError(f"{tool}: -u {text}: unknown update flag(s) {''.join(bad)!r}"
                         " (allowed: t m v w)")
    if len(set(letters)) != len(letters):
        raise UsageError(f"{tool}: -u {text}: a letter is repeated")
    return frozenset(letters)


@dataclass
class ModelStats:
    """The statistics of one model.

    Attributes
    ----------
    name : str
    occurrences : int
        Label occurrences seen (HERest's "number of occurrences").
    trans : ndarray, shape (N, N)
        Expected transition counts; row 0 the entry state.
    occ : ndarray, shape (E,)
        Expected occupancy of each emitting state (sum of gamma).
    gauss_occ : ndarray, shape (E,)
        Occupancy that went into the Gaussian sums (after pruning).
    ref_mean : ndarray, shape (E, n)
        The reference (old) means the sums are taken around.
    sum_x : ndarray, shape (E, n)
        ``sum_t gamma_t (x_t - ref)``.
    sum_xx : ndarray, shape (E, n) or (E, n, n)
        ``sum_t gamma_t (x_t - ref)^2`` (diag) or the outer products (full).
    """
    name: str
    occurrences: int
    trans: np.ndarray
    occ: np.ndarray
    gauss_occ: np.ndarray
    ref_mean: np.ndarray
    sum_x: np.ndarray
    sum_xx: np.ndarray

    @classmethod
    def zeros(cls, hmm, full: bool) -> "ModelStats":
        """Empty statistics for `hmm` (single-Gaussian states)."""
        means = []
        for k, state in enumerate(hmm.states):
            try:
                means.append(state.gaussian.mean)
            except GaitkitError as exc:
                raise GaitkitError(f"model {hmm.name!r} state {k + 2}: {exc}; the trainer "
                                   "handles one stream with one Gaussian per state") from None
        ref = np.stack(means).astype(np.float64)
        e, n = ref.shape
        return cls(hmm.name, 0, np.zeros((hmm.num_states, hmm.num_states)),
                   np.zeros(e), np.zeros(e), ref.copy(), np.zeros((e, n)),
                   np.zeros((e, n, n)) if full else np.zeros((e, n)))

    @property
    def full(self) -> bool:
        return self.sum_xx.ndim == 3

    def _check_compatible(self, other):
        if (self.name != other.name or self.trans.shape != other.trans.shape
                or self.sum_xx.shape != other.sum_xx.shape):
            raise GaitkitError(f"statistics of model {self.name!r} and {other.name!r} "
                               "have different shapes and cannot be added")
        if not np.array_equal(self.ref_mean, other.ref_mean):
            raise GaitkitError(f"statistics of model {self.name!r} were collected with "
                               "different models (reference means differ); shards must "
                               "come from the same model set")

    def __add__(self, other: "ModelStats") -> "ModelStats":
        self._check_compatible(other)
        return ModelStats(self.name, self.occurrences + other.occurrences,
                          self.trans + other.trans, self.occ + other.occ,
                          self.gauss_occ + other.gauss_occ, self.ref_mean.copy(),
                          self.sum_x + other.sum_x, self.sum_xx + other.sum_xx)


@dataclass
class Accumulators:
    """The statistics of a model set over some data.

    Attributes
    ----------
    models : dict of str to ModelStats
    log_prob : float
        Sum of the utterances' ``log P``.
    n_frames : int
        Frames of the utterances counted in `log_prob`.
    n_utterances : int
    """
    models: dict = field(default_factory=dict)
    log_prob: float = 0.0
    n_frames: int = 0
    n_utterances: int = 0
    _pending: dict = field(default_factory=dict, repr=False, compare=False)

    #: Weighted, centred frames kept per state before one Gram product
    #: (bounds the memory of the buffer; makes the products BLAS-sized).
    BUFFER_ROWS = 2048

    def add_outer(self, name: str, k: int, zw) -> None:
        """Add ``zw^T zw`` to ``models[name].sum_xx[k]`` (full covariance).

        The rows (``sqrt(gamma) (x - ref)``) are buffered and multiplied in
        blocks of up to :attr:`BUFFER_ROWS`; :meth:`flush` empties the buffer
        (every reader of ``sum_xx`` in gaitkit calls it).
        """
        rows = self._pending.setdefault((name, k), [])
        rows.append(zw)
        if sum(r.shape[0] for r in rows) >= self.BUFFER_ROWS:
            self._flush_one(name, k)

    def _flush_one(self, name, k):
        rows = self._pending.pop((name, k), None)
        if rows:
            z = np.concatenate(rows) if len(rows) > 1 else rows[0]
            self.models[name].sum_xx[k] += z.T @ z

    def flush(self) -> "Accumulators":
        """Fold buffered outer products into the sums; returns self."""
        for name, k in list(self._pending):
            self._flush_one(name, k)
        return self

    @classmethod
    def zeros(cls, model_set) -> "Accumulators":
        full = model_set.options.cov_kind == "FULLC"
        return cls({h.name: ModelStats.zeros(h, full) for h in model_set})

    def __add__(self, other: "Accumulators") -> "Accumulators":
        self.flush()
        other.flush()
        if list(self.models) != list(other.models):
            raise GaitkitError("accumulators of different model lists cannot be added: "
                               f"{list(self.models)} vs {list(other.models)}")
        return Accumulators({k: self.models[k] + other.models[k] for k in self.models},
                            self.log_prob + other.log_prob,
                            self.n_frames + other.n_frames,
                            self.n_utterances + other.n_utterances)

    # -- files ---------------------------------------------------------
    _FORMAT = "gaitkit-accumulators-1"

    def save(self, path) -> None:
        """Write the statistics to `path` (``.npz``, atomically)."""
        self.flush()
        meta = {"format": self._FORMAT, "names": list(self.models),
                "occurrences": [m.occurrences for m in self.models.values()],
                "log_prob": self.log_prob, "n_frames": self.n_frames,
                "n_utterances": self.n_utterances}
        arrays = {"meta": np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)}
        for k, m in enumerate(self.models.values()):
            for attr in ("trans", "occ", "gauss_occ", "ref_mean", "sum_x", "sum_xx"):
                arrays[f"m{k}_{attr}"] = getattr(m, attr)
        with atomic_write(path, "wb") as f:
            np.savez(f, **arrays)

    @classmethod
    def load(cls, path) -> "Accumulators":
        """Read statistics written by :meth:`save`.

        Raises
        ------
        HTKFormatError
            Not an accumulator file, or one that is damaged.
        """
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(bytes(z["meta"]).decode("utf-8"))
                if meta.get("format") != cls._FORMAT:
                    raise HTKFormatError(f"not a gaitkit accumulator file (format "
                                         f"{meta.get('format')!r})", path)
                models = {}
                for k, name in enumerate(meta["names"]):
                    a = {attr: z[f"m{k}_{attr}"] for attr in
                         ("trans", "occ", "gauss_occ", "ref_mean", "sum_x", "sum_xx")}
                    models[name] = ModelStats(name, int(meta["occurrences"][k]), **a)
        except HTKFormatError:
            raise
        except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
            raise HTKFormatError(f"cannot read accumulators: {exc}", path) from None
        return cls(models, float(meta["log_prob"]), int(meta["n_frames"]),
                   int(meta["n_utterances"]))
