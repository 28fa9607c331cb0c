"""The outcome of one utterance's E-step, shared by the single-Gaussian and
the mixture E-steps of HERest (:mod:`gaitkit.train.herest`,
:mod:`gaitkit.train.mixture`)."""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["UtteranceResult"]


@dataclass
class UtteranceResult:
    """One utterance's outcome: ``log P`` and its frame count (or skipped)."""
    log_prob: float
    n_frames: int
    skipped: bool = False
    beam_used: float | None = None
