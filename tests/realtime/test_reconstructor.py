"""The realtime reconstructor (gaitkit.realtime.reconstructor) on the tiny
synthetic corpus of tests/recipe/tiny_recipe.py."""
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from gaitkit.errors import GaitkitError, GaitkitWarning, UsageError
from gaitkit.realtime.reconstructor import Calibration, Reconstructor, calibration_prior, \
    corpus_windows, load_model_dir
from gaitkit.synth.mlpg import mlpg

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "recipe"))
from tiny_recipe import TinyRecipe, tiny_recipe_fixture  # noqa: E402

TAKE = "walk_tired_002"


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory) -> TinyRecipe:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        return tiny_recipe_fixture(tmp_path_factory)


@pytest.fixture(scope="module")
def loaded(tiny_model):
    """(model_set, manifest, train_stats) of the tiny model folder."""
    return load_model_dir(tiny_model.models)


@pytest.fixture(scope="module")
def take(tiny_model):
    """The test take's input statics, shape (T, 12)."""
    return tiny_model.inputs(TAKE)


def make(loaded, **options):
    model_set, manifest, stats = loaded
    return Reconstructor(model_set, manifest, train_mean=stats.mean, **options)


def stream(rec, inputs):
    """Push every frame, then flush: (per-push frame lists, flushed frames)."""
    rec.reset()
    per_push = [rec.push(x) for x in inputs]
    return per_push, rec.flush()


def outputs_of(frames, n):
    assert [f.index for f in frames] == list(range(n))
    return np.stack([f.values for f in frames])


CONFIGS = [
    pytest.param({}, id="P20-C1-F0"),
    pytest.param({"past": 5, "current": 3, "future": 2}, id="P5-C3-F2"),
    pytest.param({"past": 0, "current": 1, "future": 0}, id="P0-C1-F0"),
    pytest.param({"strategy": "fixed-lag", "lag": 2}, id="fixed-lag-L2"),
    pytest.param({"strategy": "filter"}, id="filter"),
    pytest.param({"input_deltas": True}, id="input-deltas"),
    pytest.param({"input_deltas": True, "strategy": "fixed-lag", "lag": 2, "past": 10,
                  "current": 3, "future": 2}, id="deltas-L2-C3-F2"),
    pytest.param({"engine": "recursive", "future": 3}, id="recursive-F3"),
    pytest.param({"mapping": False, "future": 1}, id="no-mapping-F1"),
    pytest.param({"assignment": "soft", "current": 2}, id="soft-C2"),
]


@pytest.mark.parametrize("options", CONFIGS)
def test_one_output_frame_per_input_frame_in_order(loaded, take, options):
    rec = make(loaded, **options)
    per_push, tail = stream(rec, take)
    frames = [f for fs in per_push for f in fs] + tail
    assert len(frames) == len(take) == rec.frames_out == rec.frames_in
    values = outputs_of(frames, len(take))
    assert values.shape == (len(take), rec.output_dim) == (len(take), 12)
    assert np.all(np.isfinite(values))
    assert {f.label for f in frames} <= {"L", "R"}
    assert all(2 <= f.state <= 6 and f.score <= 1e-9 for f in frames)
    # nothing for `delay` frames (plus the C - 1 frames a block of C waits
    # for), then blocks of C frames
    C = options.get("current", 1)
    sizes = [len(fs) for fs in per_push]
    first = next(i for i, s in enumerate(sizes) if s)
    assert first == rec.delay + C - 1
    assert set(sizes[first:]) <= {0, C}
    if C == 1:
        assert sizes[first:] == [1] * (len(take) - first)
    assert len(tail) == rec.delay + (len(take) - rec.delay) % C


@pytest.mark.parametrize("options, delay", [
    ({}, 0), ({"future": 2}, 2), ({"strategy": "fixed-lag", "lag": 2}, 2),
    ({"input_deltas": True}, 2),
    ({"input_deltas": True, "strategy": "fixed-lag", "lag": 1, "future": 3}, 6),
])
def test_delay_is_the_frames_before_the_first_output(loaded, take, options, delay):
    rec = make(loaded, **options)
    assert rec.delay == delay
    assert rec.describe()["delay"] == delay
    per_push, _ = stream(rec, take[:20])
    assert [len(fs) for fs in per_push[:delay + 1]] == [0] * delay + [1]


def test_memory_stays_constant_over_a_long_stream(loaded, take):
    rec = make(loaded, input_deltas=True, strategy="fixed-lag", lag=2, past=8, current=2,
               future=1)
    # 5000 frames: the take forwards and backwards, over and over (no jumps)
    cycle = np.concatenate([take, take[::-1]])
    inputs = np.tile(cycle, (5000 // len(cycle) + 1, 1))[:5000]

    def sizes():
        return (len(rec._raw), len(rec._obs), len(rec._decisions),
                len(rec.engine._systems), len(rec.engine.queue),
                {k: v.shape for k, v in rec.decoder.arrays.items()})

    rec.reset()
    seen, n_out = [], 0
    for t, x in enumerate(inputs):
        n_out += len(rec.push(x))
        if t in (999, 2999, 4999):
            seen.append(sizes())
    assert seen[0] == seen[1] == seen[2]
    raw, obs, pending, systems, queued, _ = seen[-1]
    assert raw == 5                           # the delta window's 2W + 1 frames
    assert obs <= rec.options["lag"] + 1
    assert pending <= rec.options["current"] + rec.options["future"]
    assert queued <= rec.engine.queue.capacity
    assert systems <= rec.engine.queue.capacity
    assert n_out + len(rec.flush()) == 5000


def test_reset_makes_a_rerun_identical(loaded, tiny_model, take):
    rec = make(loaded, future=2, strategy="fixed-lag", lag=1, input_deltas=True)
    first, frames = rec.run(take)
    rec.run(tiny_model.inputs("walk_normal_002"))           # another take in between
    again, frames2 = rec.run(take)
    np.testing.assert_array_equal(again, first)
    assert [(f.label, f.state) for f in frames2] == [(f.label, f.state) for f in frames]
    # by hand: a new take stopped after 40 frames, reset, the whole take
    rec.reset()
    for x in take[:40]:
        rec.push(x)
    per_push, tail = stream(rec, take)
    np.testing.assert_array_equal(outputs_of([f for fs in per_push for f in fs] + tail,
                                             len(take)), first)


@pytest.mark.parametrize("covariance", ["diag", "full"])
def test_all_past_and_future_equals_batch_mlpg(loaded, take, covariance):
    take = take[:60]  # P and F are at most 150 and 60 frames
    T = len(take)
    rec = make(loaded, past=T, future=T, covariance=covariance, causal_deltas="off",
               assignment="hard")
    values, frames = rec.run(take)
    idx = [rec.mapping.index(f.label, f.state) for f in frames]
    means, precisions = rec.mapping.map_sequence(idx, take)
    batch = mlpg(means, precisions, corpus_windows(loaded[1]))
    np.testing.assert_allclose(values, batch, rtol=0, atol=1e-9)


def test_no_mapping_gives_state_means_whatever_the_input(loaded, take):
    take = take[:60]  # P and F are at most 150 and 60 frames
    T = len(take)
    rec = make(loaded, mapping=False, past=T, future=T, assignment="hard")
    values, frames = rec.run(take)
    idx = [rec.mapping.index(f.label, f.state) for f in frames]
    # the state means of y, through batch MLPG
    np.testing.assert_allclose(values, mlpg(rec.mapping.mu_y[idx], rec.mapping.precisions[idx],
                                            corpus_windows(loaded[1])), rtol=0, atol=1e-9)
    # a small change of the input that keeps the decoded states: the same
    # outputs without mapping, other outputs with it
    rng = np.random.default_rng(7)                           # seed 7
    nudged = take + rng.normal(scale=1e-7, size=take.shape)
    values2, frames2 = rec.run(nudged)
    assert [(f.label, f.state) for f in frames2] == [(f.label, f.state) for f in frames]
    np.testing.assert_array_equal(values2, values)
    mapped = make(loaded, past=T, future=T, causal_deltas="off", assignment="hard")
    m1, f1 = mapped.run(take)
    m2, f2 = mapped.run(nudged)
    assert [(f.label, f.state) for f in f1] == [(f.label, f.state) for f in f2]
    assert np.abs(m2 - m1).max() > 1e-10


def test_offset_calibration_removes_a_constant_input_shift(loaded, take):
    shift = np.full(take.shape[1], 0.25)                     # radians on every input
    # the decoder observes the mapping's input here: its own ("phase") input
    # is calibrated towards the training mean, which `own` changes below
    plain = make(loaded, decoder_input="mapping")
    base, _ = plain.run(take)
    shifted, _ = plain.run(take + shift)
    assert np.abs(shifted - base).max() > 0.05               # the shift matters
    # calibrated: the shift is gone at every frame (running mean, then the
    # mean of the first second)
    cal = make(loaded, calibration="offset", calibration_seconds=1.0)
    a, _ = cal.run(take)
    b, _ = cal.run(take + shift)
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)
    # with the training mean equal to the take's own first-second mean, the
    # calibrated shifted take reconstructs like the plain take once the
    # calibration window and the state queue have passed
    n = cal.calibration.n_frames
    model_set, manifest, stats = loaded
    mean = np.array(stats.mean)
    mean[manifest.input_static] = take[:n].mean(axis=0)
    own = Reconstructor(model_set, manifest, train_mean=mean, calibration="offset",
                        calibration_seconds=1.0, decoder_input="mapping")
    c, _ = own.run(take + shift)
    later = slice(n + 20, None)
    np.testing.assert_allclose(c[later], base[later], rtol=0, atol=1e-6)
    assert np.abs(c[:n] - base[:n]).max() > 1e-6              # the window itself differs


def test_adaptive_calibration_is_shift_invariant_too(loaded, take):
    cal = make(loaded, calibration="adaptive", calibration_seconds=0.5)
    a, _ = cal.run(take)
    b, _ = cal.run(take - 0.4)
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)


def test_calibration_object():
    cal = Calibration("offset", np.zeros(2), frame_rate=10.0, seconds=0.3)
    assert cal.n_frames == 3
    out = [cal(np.array([v, -v])) for v in (1.0, 2.0, 3.0, 10.0)]
    # running mean 1, 1.5, 2 then frozen at 2
    np.testing.assert_allclose([o[0] for o in out], [0.0, 0.5, 1.0, 8.0])
    with pytest.raises(UsageError, match=r"unknown calibration 'auto'"):
        Calibration("auto", np.zeros(2), 10.0)
    with pytest.raises(UsageError, match=r"calibration seconds must be > 0"):
        Calibration("offset", np.zeros(2), 10.0, seconds=0)


def test_calibration_prior_worked_example():
    # prior n0 = 2 frames in dim 0, none in dim 1; target 0; frames 2, 4, 6
    cal = Calibration("offset", np.zeros(2), frame_rate=10.0, seconds=0.2,
                      prior_frames=[2.0, 0.0])
    out = np.array([cal(np.array([v, v])) for v in (2.0, 4.0, 6.0)])
    # running means 2, 3 (then frozen at 3): offsets 2*1/3, 3*2/4, 3*2/4 in
    # dim 0; 2, 3, 3 in dim 1
    np.testing.assert_allclose(out[:, 0], [2.0 - 2.0 / 3.0, 4.0 - 1.5, 6.0 - 1.5], rtol=1e-12)
    np.testing.assert_allclose(out[:, 1], [0.0, 1.0, 3.0], rtol=0, atol=1e-12)
    cal.reset()
    np.testing.assert_allclose(cal.apply_all(np.array([[2.0, 2.0], [4.0, 4.0], [6.0, 6.0]])),
                               out, rtol=1e-12)
    with pytest.raises(UsageError, match=r"calibration prior frames must be finite and >= 0"):
        Calibration("offset", np.zeros(2), 10.0, prior_frames=[-1.0, 0.0])


def test_calibration_prior_from_takes():
    # dim 0: take means 1 and 3 (variance 1), within-take variance 1 -> n0 1;
    # dim 1: the same mean in both takes -> no calibration (1e6 frames)
    a = np.array([[0.0, 5.0], [2.0, 7.0]])
    b = np.array([[2.0, 7.0], [4.0, 5.0]])
    np.testing.assert_allclose(calibration_prior([a, b]), [1.0, 1e6], rtol=1e-12)
    with pytest.raises(GaitkitError, match="needs two takes or more, got 1"):
        calibration_prior([a])


def test_the_decoders_first_frames_keep_the_input_swing(loaded, take):
    # main at 83a3183 calibrated the decoder's input with the running mean
    # from the first frame on: the first frame became the training mean
    # itself and the first steps had almost no swing, so the decoder sat on
    # one model until its longest step forced it on (the demo's 4.42 deg
    # against the paper's 4.11).  With the prior the first frames keep most
    # of the input's deviation from the training mean.
    rec = make(loaded)
    target = rec._phase_calibration.target
    n0 = rec._phase_calibration.prior
    assert rec._phase and np.all(n0 > 0)
    first = slice(0, 15)
    kept = rec._phase_calibration.apply_all(take)[first] - target
    raw = take[first] - target
    running = Calibration("offset", target, rec.frame_rate, 2.0).apply_all(take)[first] - target
    np.testing.assert_allclose(running[0], 0.0, atol=1e-12)         # the collapse
    swing = np.abs(raw).sum(axis=1)
    assert np.all(np.abs(kept).sum(axis=1)[1:] > 0.25 * swing[1:])
    assert np.abs(kept).sum() > 1.5 * np.abs(running).sum()


def test_decoder_input_phase_raw_is_uncalibrated(loaded, take):
    raw = make(loaded, decoder_input="phase-raw")
    assert raw._phase and raw._phase_calibration.mode == "none"
    assert make(loaded)._phase_calibration.mode == "offset"
    # an explicit calibration (a new performer) calibrates the decoder's input too
    cal = make(loaded, calibration="adaptive", calibration_seconds=0.5)
    assert cal._phase_calibration.mode == "adaptive" and not cal._phase_calibration.prior.any()


def test_bad_frames(loaded, take):
    rec = make(loaded)
    rec.reset()
    with pytest.raises(GaitkitError, match=r"frame 0: expected 12 input values, got shape "
                                           r"\(11,\)"):
        rec.push(take[0, :11])
    with pytest.raises(GaitkitError, match=r"frame 0: expected 12 input values, got shape "
                                           r"\(2, 12\)"):
        rec.push(take[:2])
    bad = take[0].copy()
    bad[3] = np.nan
    with pytest.raises(GaitkitError, match=r"frame 0: input has NaN or infinite values"):
        rec.push(bad)
    bad[3] = np.inf
    with pytest.raises(GaitkitError, match=r"NaN or infinite"):
        rec.push(bad)
    # a refused frame leaves the stream as it was
    assert rec.frames_in == 0
    assert [f.index for f in rec.push(take[0])] == [0]


def test_bad_options(loaded):
    with pytest.raises(UsageError, match=r"unknown engine 'kalman'"):
        make(loaded, engine="kalman")
    with pytest.raises(UsageError, match=r"current must be within 1\.\.30 frames .*got 0"):
        make(loaded, current=0)
    with pytest.raises(UsageError, match=r"past must be within 0\.\.150 frames .*got -1"):
        make(loaded, past=-1)
    with pytest.raises(UsageError, match=r"network 'grammar' is for offline decoding only"):
        make(loaded, network="grammar")
    model_set, manifest, _ = loaded
    with pytest.raises(UsageError, match=r"a calibration needs the training data's mean"):
        Reconstructor(model_set, manifest, calibration="offset")


def test_configure_rebuilds_with_new_options(loaded, take):
    rec = make(loaded)
    rec.configure(future=2, mapping=False)
    assert rec.delay == 2 and rec.options["mapping"] is False
    values, _ = rec.run(take)
    np.testing.assert_array_equal(values, make(loaded, future=2, mapping=False).run(take)[0])
    with pytest.raises(UsageError, match=r"unknown reconstructor option\(s\): speed"):
        rec.configure(speed=2)


def test_from_model_dir_and_names(tiny_model):
    rec = Reconstructor.from_model_dir(tiny_model.models)
    assert rec.input_names[:3] == ["Spine.rx", "Spine.ry", "Spine.rz"]
    assert [n.rsplit(".", 1)[0] for n in rec.output_names[::3]] == \
        ["LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg"]
    assert rec.frame_rate == pytest.approx(30.0)
    with pytest.raises(UsageError, match=r"is not a gaitkit model folder: hmmdefs is missing"):
        Reconstructor.from_model_dir(tiny_model.corpus)


def test_push_after_flush_needs_a_reset(loaded, take):
    rec = make(loaded, input_deltas=True)
    rec.run(take[:30])
    with pytest.raises(GaitkitError, match=r"reset"):
        rec.push(take[0])


@pytest.mark.parametrize("options", [
    {"input_deltas": True, "strategy": "fixed-lag", "lag": 2, "past": 10, "current": 3,
     "future": 2},
    {"engine": "recursive", "future": 3},
    {"strategy": "filter", "lag": 2, "assignment": "soft"},
])
@pytest.mark.parametrize("n", [1, 2, 4])
def test_short_takes_down_to_one_frame(loaded, take, options, n):
    # delays 6, 3 and 2 frames: most of these takes end inside the delay
    rec = make(loaded, **options)
    values, frames = rec.run(take[:n])
    assert [f.index for f in frames] == list(range(n))
    assert values.shape == (n, 12) and np.all(np.isfinite(values))


def test_reset_after_flush_starts_a_new_take(loaded, take):
    rec = make(loaded)
    rec.run(take[:5])
    with pytest.raises(GaitkitError, match=r"flushed: call reset\(\)"):
        rec.push(take[5])
    assert rec.flush() == []
    rec.reset()
    assert [f.index for f in rec.push(take[5])] == [0]


def test_causal_deltas_add_no_delay_and_central_ones_the_window_reach(loaded):
    assert make(loaded, causal_deltas="on").delay == 0
    central = make(loaded, input_deltas=True)
    assert central.delay == corpus_windows(loaded[1])[1].right > 0
    with pytest.raises(UsageError, match="choose one"):
        make(loaded, causal_deltas="on", input_deltas=True)


def test_decoder_options_are_checked(loaded):
    with pytest.raises(UsageError, match="unknown decoder_input"):
        make(loaded, decoder_input="legs")
