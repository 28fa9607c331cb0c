"""A real take through ``gaitkit serve``: a Bandai-Namco walk streamed over
loopback gives exactly the frames of the file-replay reconstructor.

The model is trained here by the recipe on three Bandai takes (a few
joints, diagonal covariances: seconds); skips when ../shared/data/bandai-walk
is absent.
"""
import numpy as np
import pytest

from gaitkit.realtime.reconstructor import Reconstructor
from gaitkit.realtime.replay import load_take, read_manifest_spec, replay_file
from gaitkit.realtime.server import ServerConfig, StreamHub, UDPServer, model_dir_factory
from gaitkit.recipe.config import load_config
from gaitkit.recipe.prepare import PrepareConfig, prepare_corpus
from gaitkit.recipe.train import train_models

JOINTS = ("Chest", "Head", "UpperArm_L", "UpperArm_R",
          "UpperLeg_L", "LowerLeg_L", "UpperLeg_R", "LowerLeg_R")
TAKES = ("dataset-1_walk_active_001", "dataset-1_walk_happy_001", "dataset-1_walk_proud_002")


@pytest.fixture(scope="module")
def bandai_model(bandai_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("bandai_serve")
    prepare_corpus([bandai_dir / f"{t}.bvh" for t in TAKES], root / "corpus",
                   PrepareConfig(joints=JOINTS, joint_preset="bandai", test_pattern="*_002",
                                 windows=((1.0,), (-0.5, 0.0, 0.5), (1.0, -2.0, 1.0))))
    config = load_config(overrides={"train": {"covariance": "diag", "herest_iterations": 1,
                                              "hinit_iterations": 3, "hrest_iterations": 3}})
    train_models(root / "corpus", root / "models", config)
    return root


def test_a_bandai_take_streamed_through_serve_equals_file_replay(bandai_model, bandai_dir):
    models = bandai_model / "models"
    take_path = bandai_dir / f"{TAKES[-1]}.bvh"
    hub = StreamHub(model_dir_factory(models), ServerConfig(rate_limit=0))
    with UDPServer(hub, "127.0.0.1", 0) as server:
        thread = server.serve_in_thread()
        result = replay_file(take_path, server.address, fast=True, manifest=models)
        server.stop()
        thread.join(timeout=30)
    rec = Reconstructor.from_model_dir(models)
    take = load_take(take_path, input_names=rec.input_names,
                     spec=read_manifest_spec(models))
    # the server receives float32 (OSC 'f'), so the replay gets the same
    _, expected = rec.run(np.asarray(take.frames, dtype=np.float32).astype(np.float64))
    assert result.n_received == len(expected) > 100 and result.lost == 0
    for frame in expected:
        assert result.labels[frame.index] == frame.label
        assert result.states[frame.index] == frame.state
        np.testing.assert_array_equal(result.values[frame.index],
                                      frame.values.astype(np.float32))
    assert {f.label for f in expected} == {"L", "R"}
