"""The typed interface between the stages: what a corpus is, where a model folder keeps what.

* :mod:`gaitkit.corpus.manifest` -- :class:`Manifest`, the prepared corpus
  (features, columns, windows, joints, masks, takes and split; versioned
  ``manifest.json``; compatibility checks between a corpus and a model).
* :mod:`gaitkit.corpus.modeldir` -- :class:`ModelDir`, the layout of the
  folder ``gaitkit train`` writes, read and written in one place.
* :mod:`gaitkit.corpus.columns` -- the one parser of feature column names.

Below ``train`` and above ``mocap``: it imports only ``errors``, ``htk``
and ``mocap``.
"""
from gaitkit.corpus.columns import (Column, column_unit, parse_column, rotation_joints,
                                    split_column)
from gaitkit.corpus.manifest import (CORPUS_LISTS, MANIFEST_FORMAT, MANIFEST_NAME,
                                     MANIFEST_VERSION, CorpusTake, Dimension, ExcludedTake,
                                     FailedInput, IncompatibleCorpusError, Manifest)
from gaitkit.corpus.modeldir import ModelDir, Round, TrainStats

__all__ = ["Manifest", "CorpusTake", "ExcludedTake", "FailedInput", "Dimension",
           "IncompatibleCorpusError", "ModelDir", "Round", "TrainStats", "Column", "parse_column",
           "split_column", "column_unit", "rotation_joints", "MANIFEST_NAME",
           "MANIFEST_FORMAT", "MANIFEST_VERSION", "CORPUS_LISTS"]
