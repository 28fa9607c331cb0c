"""Train stages are skipped by content: the stamps hold the SHA-256 of the
input files and the settings, not their paths, sizes or times (issue 15)."""
import json
import os
import shutil
import warnings

import pytest

from gaitkit.errors import GaitkitWarning
from gaitkit.recipe.train import _file_digest, train_models
from tiny_recipe import prepare_tiny, train_config


@pytest.fixture(autouse=True)
def _quiet_regularisation():
    # tiny data, 72 full-covariance dims: the trainers regularise and say so
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        yield


def test_digest_is_of_the_content_not_the_time(tmp_path):
    a = tmp_path / "a.htk"
    a.write_bytes(b"\x00\x01\x02")
    first = _file_digest([a, tmp_path / "missing"])
    assert first[1] == ("missing", None)
    os.utime(a, ns=(1, 1))                      # another time, same bytes
    assert _file_digest([a]) == first[:1]
    a.write_bytes(b"\x00\x01\x03")              # same size, other bytes
    assert _file_digest([a]) != first[:1]


def test_digest_cache_hashes_each_file_once(tmp_path):
    a = tmp_path / "a.htk"
    a.write_bytes(b"abc")
    cache = {}
    first = _file_digest([a, a], cache)
    assert len(cache) == 1 and first[0] == first[1]
    # a rewrite (new inode, new time) is hashed again
    b = tmp_path / "b.htk"
    b.write_bytes(b"abd")
    os.replace(b, a)
    assert _file_digest([a], cache) != first[:1]


def test_a_corpus_prepared_again_keeps_its_models(tiny, tmp_path):
    corpus, models = tmp_path / "corpus", tmp_path / "models"
    shutil.copytree(tiny.corpus, corpus)
    config = train_config()
    first = train_models(corpus, models, config)
    assert not any(v == "skipped" for v in first["stages"].values())
    # the same settings again: byte-identical files with new times
    prepare_tiny(corpus)
    second = train_models(corpus, models, config)
    assert second["stages"] == {s: "skipped" for s in first["stages"]}
    stamp = json.loads((models / ".stamps" / "hmm1.json").read_text())
    assert set(stamp) == {"key", "seconds", "engine"}

    # one parameter file's bytes changed (same size): every stage reading it reruns
    manifest = json.loads((corpus / "manifest.json").read_text())
    take = next(f for f in manifest["files"] if f["split"] == "train")
    path = corpus / take["param"]
    data = bytearray(path.read_bytes())
    data[-1] ^= 0x01
    path.write_bytes(bytes(data))
    third = train_models(corpus, models, config)
    assert not any(v == "skipped" for v in third["stages"].values())
