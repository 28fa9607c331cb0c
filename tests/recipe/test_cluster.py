"""The Dask engine: the same statistics on any cluster, and its faults.

Skips when the ``cluster`` extra (dask.distributed) is not installed;
``.ci/run`` installs it.  Everything runs on loopback and is bounded in
time by the engine's own timeouts.
"""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import pytest

from gaitkit.errors import GaitkitError, UsageError
from gaitkit.recipe.cluster import DaskEngine, InProcessEngine, open_engine
from gaitkit.train.shards import collect_sharded, load_frames, utterances_of

distributed = pytest.importorskip(
    "distributed", reason="the cluster extra (pip install 'gaitkit[cluster]') is not installed")

SHARD = 700     # frames: the 25 fixture takes (4890 frames) in 7 shards


@pytest.fixture(scope="module")
def chain(diag_chain):
    return diag_chain


@pytest.fixture(scope="module")
def reference(chain):
    ms, entries = chain
    acc, _ = collect_sharded(ms, utterances_of(entries), shard_frames=SHARD)
    return acc


@pytest.fixture(scope="module")
def local2():
    with DaskEngine(workers=2, timeout=30) as engine:
        yield engine


def _bits(acc):
    return [getattr(m, a).tobytes() for m in acc.models.values()
            for a in ("trans", "occ", "gauss_occ", "sum_x", "sum_xx")] + \
        [acc.log_prob, acc.n_frames]


def test_no_options_run_in_process_without_dask(monkeypatch):
    monkeypatch.delenv("GAITKIT_SCHEDULER", raising=False)
    with open_engine() as engine:
        assert isinstance(engine, InProcessEngine)
    with pytest.raises(UsageError, match="--workers and --scheduler exclude each other"):
        open_engine(workers=2, scheduler="tcp://127.0.0.1:1")


def test_scheduler_comes_from_the_environment():
    engine = open_engine(environ={"GAITKIT_SCHEDULER": "tcp://127.0.0.1:9"})
    assert isinstance(engine, DaskEngine) and engine.scheduler == "tcp://127.0.0.1:9"


def test_local_cluster_of_two_gives_the_in_process_bits(chain, reference, local2):
    ms, entries = chain
    acc, results = collect_sharded(ms, utterances_of(entries), local2, shard_frames=SHARD)
    assert _bits(acc) == _bits(reference)
    assert len(results) == 25


def test_shipped_data_gives_the_same_bits(chain, reference, local2):
    ms, entries = chain
    acc, _ = collect_sharded(ms, utterances_of(entries, ship_data=True), local2,
                             shard_frames=SHARD)
    assert _bits(acc) == _bits(reference)


def test_killed_worker_is_replaced_and_the_result_is_the_same(chain, reference, tmp_path):
    """The first load of one file kills its worker; Dask reruns the shard elsewhere."""
    ms, entries = chain
    marker = str(tmp_path / "killed-once")
    victim = entries[10][0]

    def load(utt):          # pickled by value (a closure), so workers need no test module
        if utt.key == victim and not os.path.exists(marker):
            open(marker, "w").close()
            os._exit(1)
        return load_frames(utt)

    with DaskEngine(workers=2, timeout=30) as engine:
        acc, _ = collect_sharded(ms, utterances_of(entries), engine, shard_frames=SHARD,
                                 load=load)
    assert os.path.exists(marker)
    assert _bits(acc) == _bits(reference)


def test_file_a_worker_cannot_read_names_the_file_and_the_worker(chain, local2, tmp_path):
    ms, entries = chain
    utts = utterances_of(entries[:3])
    gone = tmp_path / "gone.htk"
    gone.write_bytes(open(entries[1][1], "rb").read())
    utts[1] = utts[1].__class__(utts[1].key, str(gone), utts[1].names, utts[1].n_frames)
    gone.unlink()
    with pytest.raises(GaitkitError, match=r"on worker tcp://127\.0\.0\.1:\d+: .*gone\.htk"):
        collect_sharded(ms, utts, local2, shard_frames=SHARD)


def test_workers_run_one_blas_thread_and_allocate_as_the_client_does(local2):
    """Inside a task: every BLAS library limited to one thread, and a 2 MB array
    freed and made again reuses its pages (the nanny's MALLOC_TRIM_THRESHOLD_
    would make each one a fresh mmap: 512 page faults per array)."""
    def state(_):
        import resource

        import numpy as np
        from threadpoolctl import threadpool_info
        before = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt
        for _ in range(100):
            a = np.ones(2 * 1024 * 1024 // 8)
            del a
        faults = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt - before
        return ([i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"],
                faults)

    for threads, faults in local2.map(state, [0, 1]):
        assert threads and set(threads) == {1}
        assert faults < 100 * 512 // 4


def test_unreachable_scheduler_is_named_within_the_timeout():
    with socket.socket() as s:          # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    t0 = time.monotonic()
    with pytest.raises(GaitkitError, match=rf"cannot reach the Dask scheduler at {address} "
                                           r"within 2 s"):
        with DaskEngine(scheduler=address, timeout=2):
            pass
    assert time.monotonic() - t0 < 20


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ------------------------------------------------------------ the recipe's train step

@pytest.fixture(scope="module")
def tiny_corpus(tmp_path_factory):
    from tiny_recipe import prepare_tiny
    corpus = tmp_path_factory.mktemp("cluster") / "corpus"
    prepare_tiny(corpus)
    return corpus


def _train(corpus, model_dir, **kw):
    import warnings

    from gaitkit.errors import GaitkitWarning
    from gaitkit.recipe.train import train_models
    from tiny_recipe import train_config
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)   # tiny corpus: regularised states
        return train_models(corpus, model_dir, train_config(herest_iterations=2),
                            shard_frames=400, **kw)


@pytest.fixture(scope="module")
def in_process_model(tiny_corpus, tmp_path_factory):
    model_dir = tmp_path_factory.mktemp("cluster") / "in-process"
    report = _train(tiny_corpus, model_dir)
    assert report["engine"] == "in process"
    return (model_dir / "hmmdefs").read_bytes()


def test_train_on_two_workers_writes_the_in_process_hmmdefs(tiny_corpus, in_process_model,
                                                            local2, tmp_path):
    report = _train(tiny_corpus, tmp_path / "m", engine=local2)
    assert (tmp_path / "m" / "hmmdefs").read_bytes() == in_process_model
    assert report["engine"] == "dask LocalCluster of 2 worker processes"
    stamp = (tmp_path / "m" / ".stamps" / "hmm2.json").read_text()
    assert "dask LocalCluster of 2 worker processes" in stamp


def test_train_with_shipped_data_writes_the_same_hmmdefs(tiny_corpus, in_process_model, local2,
                                                         tmp_path):
    _train(tiny_corpus, tmp_path / "m", engine=local2, ship_data=True)
    assert (tmp_path / "m" / "hmmdefs").read_bytes() == in_process_model


def test_train_command_on_a_local_cluster(tiny_corpus, in_process_model, tmp_path):
    from click.testing import CliRunner

    from gaitkit.cli.main import cli
    from tiny_recipe import TRAIN_OVERRIDES
    recipe = tmp_path / "recipe.toml"
    tr = dict(TRAIN_OVERRIDES["train"], herest_iterations=2)
    recipe.write_text("[train]\n" + "".join(f"{k} = {v}\n" for k, v in tr.items()))
    result = CliRunner().invoke(cli, ["-q", "train", str(tiny_corpus), "-o", str(tmp_path / "m"),
                                      "--config", str(recipe), "--workers", "1",
                                      "--shard-frames", "400"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "m" / "hmmdefs").read_bytes() == in_process_model


def test_train_command_names_an_unreachable_scheduler(tiny_corpus, tmp_path):
    from click.testing import CliRunner

    from gaitkit.cli.main import cli
    port = _free_port()
    result = CliRunner().invoke(cli, ["train", str(tiny_corpus), "-o", str(tmp_path / "m"),
                                      "--scheduler", f"tcp://127.0.0.1:{port}"])
    assert result.exit_code == 1
    assert f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}" in result.output
    assert not (tmp_path / "m" / "hmmdefs").exists()


def test_train_through_a_scheduler_and_worker_started_with_the_dask_command(
        tiny_corpus, in_process_model, tmp_path):
    """A real cluster: ``dask scheduler`` and ``dask worker`` as separate processes,
    used by ``gaitkit train --scheduler``."""
    from click.testing import CliRunner

    from gaitkit.cli.main import cli
    from tiny_recipe import TRAIN_OVERRIDES
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask_cmd = [sys.executable, "-m", "dask"]        # the `dask` command of the extra
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    logs = open(tmp_path / "dask.log", "w")
    procs = [subprocess.Popen(dask_cmd + ["scheduler", "--host", "127.0.0.1", "--port",
                                          str(port), "--no-dashboard"],
                              stdout=logs, stderr=subprocess.STDOUT, env=env)]
    try:
        procs.append(subprocess.Popen(
            dask_cmd + ["worker", address, "--nworkers", "1", "--nthreads", "1",
                        "--no-dashboard", "--host", "127.0.0.1"],
            stdout=logs, stderr=subprocess.STDOUT, env=env))
        with DaskEngine(scheduler=address, timeout=30) as engine:
            engine._client.wait_for_workers(1, timeout=60)
        recipe = tmp_path / "recipe.toml"
        tr = dict(TRAIN_OVERRIDES["train"], herest_iterations=2)
        recipe.write_text("[train]\n" + "".join(f"{k} = {v}\n" for k, v in tr.items()))
        result = CliRunner().invoke(cli, ["-q", "train", str(tiny_corpus), "-o",
                                          str(tmp_path / "m"), "--config", str(recipe),
                                          "--scheduler", address, "--shard-frames", "400"])
        assert result.exit_code == 0, result.output
        assert (tmp_path / "m" / "hmmdefs").read_bytes() == in_process_model
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        logs.close()
