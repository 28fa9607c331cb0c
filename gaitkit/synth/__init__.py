"""Synthesis: covariance-based mapping, MLPG (batch and reactive), HMGenS.

* :mod:`~gaitkit.synth.windows` — dynamic-feature windows (HTS ``.win``).
* :mod:`~gaitkit.synth.mlpg` — batch MLPG, banded Cholesky, diagonal and
  full covariance, HMGenS's edge rule.
* :mod:`~gaitkit.synth.mapping` — per-state conditional Gaussians of the
  synthesised dimensions given the observed ones, precomputed per mask.
* :mod:`~gaitkit.synth.mixmap` — the mixture-of-regressions mapping of
  mixture states (GMR inside each state, moment-matched or best component).
* :mod:`~gaitkit.synth.queue` — the P/C/F state queue (ring buffer).
* :mod:`~gaitkit.synth.reactive` — streaming engines: MAGE-style window
  MLPG and recursive (Kalman-style) MLPG, one ``push`` interface.
* :mod:`~gaitkit.synth.hmgens` — HMGenS: parameter generation from a
  model set and labels.
"""
from gaitkit.synth.windows import (Window, read_window, hts_windows, regression_windows,
                                   as_windows, edge_mask, window_matrix)
from gaitkit.synth.mlpg import MLPGSystem, mlpg, mlpg_weighted, pdf_sequence, weight_means
from gaitkit.synth.queue import StateQueue, QueueWindow
from gaitkit.synth.reactive import (WindowMLPG, RecursiveMLPG, RecursiveFullMLPG, ReactiveEngine,
                                    ReactiveSynthesiser)
from gaitkit.synth.mapping import StateMapping, stacked_dims, state_gaussian
from gaitkit.synth.mixmap import MixtureMapping, mapping_of_model_set

__all__ = ["Window", "read_window", "hts_windows", "regression_windows", "as_windows",
           "edge_mask", "window_matrix", "MLPGSystem", "mlpg", "mlpg_weighted",
           "pdf_sequence", "weight_means", "StateQueue", "QueueWindow", "WindowMLPG",
           "RecursiveMLPG", "RecursiveFullMLPG", "ReactiveEngine", "ReactiveSynthesiser", "StateMapping",
           "stacked_dims", "state_gaussian", "MixtureMapping", "mapping_of_model_set"]
