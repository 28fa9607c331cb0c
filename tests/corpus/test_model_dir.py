"""gaitkit.corpus.ModelDir: one definition of the model folder's layout."""
import json
import os

import numpy as np
import pytest

from gaitkit.corpus import ModelDir, TrainStats
from gaitkit.errors import HTKFormatError, UsageError


def test_the_layout():
    m = ModelDir(os.path.join("runs", "models"))
    j = lambda *p: os.path.join("runs", "models", *p)          # noqa: E731
    assert (m.hmmdefs, m.models_list, m.manifest_path, m.train_stats_path, m.recipe_path) == (
        j("hmmdefs"), j("models.list"), j("manifest.json"), j("train_stats.json"),
        j("recipe.json"))
    assert (m.proto, m.train_scp, m.empty_hed, m.decode_dir) == (
        j("proto"), j("work", "train.scp"), j("work", "empty.hed"), j("decode"))
    assert m.hmm(3) == j("hmm3", "hmmdefs") and m.hmm_dir(0) == j("hmm0")
    assert m.stage_dir("hcompv") == j("hcompv") and m.stamp("hmm1") == j(".stamps", "hmm1.json")


def test_not_a_model_folder(tmp_path):
    with pytest.raises(UsageError, match=r"is not a gaitkit model folder: hmmdefs is missing "
                                         r"\(make one with 'gaitkit train'\)"):
        ModelDir(tmp_path).load()
    (tmp_path / "hmmdefs").write_text("")
    with pytest.raises(UsageError, match=r"manifest\.json is missing"):
        ModelDir(tmp_path).manifest()


def test_a_corpus_given_as_model_folder_gets_a_hint(tmp_path):
    (tmp_path / "param").mkdir()
    (tmp_path / "manifest.json").write_text("{}")
    with pytest.raises(UsageError, match=r"hmmdefs is missing \(it is a prepared corpus: are "
                                         r"the corpus and model folder arguments swapped\?\)"):
        ModelDir(tmp_path).check()


def test_train_stats_round_trip_and_damage(tmp_path):
    folder = ModelDir(tmp_path)
    assert folder.train_stats() is None
    stats = TrainStats(10, np.array([0.5, -1.0]), np.array([1.0, 2.0]))
    folder.write_train_stats(stats)
    back = folder.train_stats()
    assert back.frames == 10 and back.mean.tolist() == [0.5, -1.0] and back.std.tolist() == [
        1.0, 2.0]
    (tmp_path / "train_stats.json").write_text(json.dumps({"frames": 3, "mean": [1.0],
                                                           "std": [1.0, 2.0]}))
    with pytest.raises(HTKFormatError, match=r"train_stats\.json: key 'std': has 2 values, "
                                             r"'mean' 1"):
        folder.train_stats()
    (tmp_path / "train_stats.json").write_text(json.dumps({"frames": 3, "mean": ["a"],
                                                           "std": [1.0]}))
    with pytest.raises(HTKFormatError, match=r"train_stats\.json: key 'mean': expected a list "
                                             r"of finite numbers"):
        folder.train_stats()
