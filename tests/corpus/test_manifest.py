"""gaitkit.corpus.Manifest: a worked example, old manifests, damaged ones,
the compatibility check, and the write/read round trip."""
import json
import os
import pickle
import shutil
import string
import tempfile

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.corpus import (CorpusTake, IncompatibleCorpusError, Manifest, ExcludedTake,
                            FailedInput)
from gaitkit.errors import HTKFormatError, UsageError
from gaitkit.mocap.features import FeatureSpec
from gaitkit.mocap.joints import JointGroups
from gaitkit.mocap.skeleton import Skeleton
from gaitkit.mocap.steps import LegJoints

OLD = os.path.join(os.path.dirname(__file__), "..", "fixtures", "corpus",
                   "manifest_v1_01ba4e3.json")


def _skeleton(names=("Hips", "Spine", "LeftLeg", "RightLeg"), parents=(-1, 0, 0, 0)):
    n = len(names)
    channels = tuple(("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation",
                      "Yrotation") if p < 0 else ("Zrotation", "Xrotation", "Yrotation")
                     for p in parents)
    return Skeleton(tuple(names), np.array(parents), np.arange(3.0 * n).reshape(n, 3),
                    channels, tuple(None for _ in names))


def _spec(skeleton=None, joints=("Spine", "LeftLeg", "RightLeg"), root="none"):
    sk = skeleton or _skeleton()
    return FeatureSpec(sk, joints, root, sk.names[0], np.array([0.0, 0.0, 1.0]),
                       np.zeros((len(joints), 3)), np.zeros((sk.n_joints, 3)),
                       np.zeros((sk.n_joints, 3)))


def _manifest(**changes):
    args = dict(features=_spec(), frame_time=1.0 / 30, parm_kind="USER_D_A",
                groups=JointGroups(("Spine",), ("LeftLeg", "RightLeg"), ("Hips",)),
                labels=("L", "R"), delta_window=2, acc_window=2,
                takes=(CorpusTake("walk_001", "param/walk_001.htk", "train", 40,
                                  ((0, 20, "L"), (20, 40, "R"))),
                       CorpusTake("walk_002", "param/walk_002.htk", "test", 30,
                                  ((0, 30, "R"),))))
    args.update(changes)
    return Manifest(**args)


# ------------------------------------------------------------ worked example
def test_a_worked_example():
    m = _manifest()
    assert m.columns == ("Spine.rx", "Spine.ry", "Spine.rz", "LeftLeg.rx", "LeftLeg.ry",
                         "LeftLeg.rz", "RightLeg.rx", "RightLeg.ry", "RightLeg.rz")
    assert (m.n_static, m.blocks, m.vec_size) == (9, ("static", "delta", "accel"), 27)
    assert m.samp_period == 333333 and m.frame_rate == pytest.approx(30.0, rel=1e-12)
    assert m.input_static.tolist() == [0, 1, 2]
    assert m.output_static.tolist() == [3, 4, 5, 6, 7, 8]
    assert m.input.tolist() == [0, 1, 2, 9, 10, 11, 18, 19, 20]
    assert m.input_names == ["Spine.rx", "Spine.ry", "Spine.rz"]
    d = m.dimensions[13]
    assert (d.name, d.joint, d.axis, d.kind, d.group) == ("LeftLeg.ry.delta", "LeftLeg", "ry",
                                                          "delta", "output")
    static, delta, accel = m.windows()
    assert static.tolist() == [1.0]
    np.testing.assert_allclose(delta, [-0.2, -0.1, 0.0, 0.1, 0.2], rtol=0, atol=1e-15)
    # the regression of the regression: (k / 10) convolved with itself
    np.testing.assert_allclose(accel * 100, [4, 4, 1, -4, -10, -4, 1, 4, 4], rtol=0,
                               atol=1e-12)
    assert [t.name for t in m.takes_of("test")] == ["walk_002"]
    assert m.take("walk_001").steps == ((0, 20, "L"), (20, 40, "R"))
    with pytest.raises(UsageError, match="no take 'walk_003' in the corpus"):
        m.take("walk_003")


def test_hts_windows_and_fewer_blocks():
    m = _manifest(parm_kind="USER", delta_window=None, acc_window=None,
                  hts_windows=([1.0], [-0.5, 0.0, 0.5]))
    assert m.blocks == ("static", "delta") and m.vec_size == 18
    assert [w.tolist() for w in m.windows()] == [[1.0], [-0.5, 0.0, 0.5]]
    m = _manifest(parm_kind="USER_D", acc_window=None)
    assert m.blocks == ("static", "delta") and len(m.windows()) == 2
    with pytest.raises(UsageError, match="a corpus with HTS windows has parameter kind USER"):
        _manifest(hts_windows=([1.0],))
    with pytest.raises(UsageError, match="parameter kind is USER, USER_D or USER_D_A"):
        _manifest(parm_kind="MFCC")


def test_building_checks_its_values():
    with pytest.raises(UsageError, match="labels must be two different names"):
        _manifest(labels=("L", "L"))
    with pytest.raises(UsageError, match="frame_time must be a positive number"):
        _manifest(frame_time=0.0)
    take = CorpusTake("walk_001", "param/a.htk", "train", 1)
    with pytest.raises(UsageError, match="take 'walk_001' is listed twice"):
        _manifest(takes=(take, take))
    with pytest.raises(UsageError, match="split must be one of train, test"):
        CorpusTake("a", "param/a.htk", "dev", 1)
    with pytest.raises(UsageError, match="joint 'Spine' is in no group"):
        _manifest(groups=JointGroups((), ("LeftLeg", "RightLeg"), ("Hips",)))


def test_write_then_read(tmp_path):
    m = _manifest(legs=LegJoints("LeftLeg", "RightLeg", "LeftLeg", "RightLeg", "LeftLeg",
                                 "RightLeg", None),
                  excluded=(ExcludedTake("walk_003", "w3.bvh", "no complete step"),),
                  failed=(FailedInput("bad.bvh", "bad.bvh:3:1: expected 'OFFSET'"),),
                  extra={"synthetic": {"seed": 4}})
    path = m.write(tmp_path)
    assert path == str(tmp_path / "manifest.json") and os.listdir(tmp_path) == ["manifest.json"]
    text = (tmp_path / "manifest.json").read_text()
    assert text.endswith("}\n") and json.loads(text) == m.to_dict()
    back = Manifest.read(tmp_path)
    assert back == m and back.path == path
    assert back.excluded[0].reason == "no complete step" and back.extra["synthetic"]["seed"] == 4
    assert list(json.loads(text))[:3] == ["format", "version", "source"]


# ------------------------------------------------------------ old manifests
def test_the_manifest_prepare_wrote_before_the_corpus_package_loads(tmp_path):
    m = Manifest.read(OLD)
    assert m.version == 1 and m.n_static == 12 and m.vec_size == 36
    assert [t.name for t in m.takes_of("test")] == ["walk_normal_002"]
    assert m.input_static.tolist() == [0, 1, 2, 3, 4, 5]
    # what it reads is what it was: written again, the same bytes
    shutil.copy(OLD, tmp_path / "old.json")
    m.write(tmp_path / "new.json")
    assert (tmp_path / "new.json").read_bytes() == (tmp_path / "old.json").read_bytes()


def test_the_first_version_1_layout_loads(tmp_path):
    """Before the HTS windows option: no 'windows' key, no take 'origin'."""
    data = json.loads(open(OLD, encoding="utf-8").read())
    del data["windows"]
    for f in data["files"]:
        del f["origin"]
    (tmp_path / "manifest.json").write_text(json.dumps(data))
    m = Manifest.read(tmp_path)
    assert m.hts_windows is None and len(m.windows()) == 3
    assert all(t.origin is None for t in m.takes)
    assert Manifest.from_dict(m.to_dict()) == m


def test_the_htk_reference_manifest_is_refused_with_the_way_out(shared_htk):
    with pytest.raises(HTKFormatError, match=r"fixtures/htk/manifest\.json: not a gaitkit corpus "
                                             r"manifest: key 'format' is missing.*prepare the "
                                             r"corpus again with 'gaitkit prepare'"):
        Manifest.read(shared_htk / "manifest.json")


def test_a_newer_version_is_refused(tmp_path):
    data = _manifest().to_dict()
    data["version"] = 2
    (tmp_path / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(HTKFormatError, match=r"manifest\.json: key 'version' is 2: the corpus "
                                             r"was made by a newer gaitkit"):
        Manifest.read(tmp_path)


# ------------------------------------------------------------ damaged manifests
def _damaged(tmp_path, change):
    data = _manifest().to_dict()
    change(data)
    path = tmp_path / "manifest.json"
    path.write_text(json.dumps(data, indent=1))
    return path


def test_bad_json_names_the_file_line_and_column(tmp_path):
    path = tmp_path / "manifest.json"
    path.write_text('{"format": "gaitkit-corpus",\n "version": 1,\n "source": }')
    with pytest.raises(HTKFormatError, match=r"manifest\.json:3:12: not JSON: Expecting value"):
        Manifest.read(path)


def test_a_missing_manifest():
    with pytest.raises(UsageError, match=r"nowhere.manifest\.json: no such corpus manifest"):
        Manifest.read(os.path.join("nowhere", "manifest.json"))


@pytest.mark.parametrize("change, message", [
    (lambda d: d.pop("features"), r"key 'features' is missing"),
    (lambda d: d.pop("files"), r"key 'files' is missing"),
    (lambda d: d["groups"].pop("output"), r"key 'groups\.output' is missing"),
    (lambda d: d["files"][1].pop("param"), r"key 'files\[1\]\.param' is missing"),
    (lambda d: d["features"]["skeleton"].pop("joints"),
     r"key 'features': not a feature spec: key 'joints' is missing"),
])
def test_a_missing_key_is_named(tmp_path, change, message):
    with pytest.raises(HTKFormatError, match=r"manifest\.json: " + message):
        Manifest.read(_damaged(tmp_path, change))


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(frame_time="fast"),
     r"key 'frame_time': expected a finite number, found a string \"fast\""),
    (lambda d: d.update(parm_kind=7), r"key 'parm_kind': expected a string, found a number 7"),
    (lambda d: d.update(labels="LR"), r"key 'labels': expected a list of strings"),
    (lambda d: d.update(groups=[]), r"key 'groups': expected an object, found a list"),
    (lambda d: d.update(delta_window=1.5), r"key 'delta_window': expected a whole number"),
    (lambda d: d.update(delta_window=0), r"key 'delta_window': expected a whole number >= 1"),
    (lambda d: d["files"][0].update(frames=True),
     r"key 'files\[0\]\.frames': expected a whole number, found true/false"),
    (lambda d: d["files"][0].update(split="dev"),
     r"key 'files\[0\]\.split': expected one of train, test, found 'dev'"),
    (lambda d: d["files"][0].update(steps=[[0, "x", "L"]]),
     r"key 'files\[0\]\.steps\[0\]': expected \[start, end, label\]"),
    (lambda d: d["mask"].update(input_static=["0"]),
     r"key 'mask\.input_static': expected a list of whole numbers"),
    (lambda d: d.update(windows=[[1.0], "x"]),
     r"key 'windows\[1\]': expected a list of finite coefficients"),
])
def test_a_key_of_the_wrong_type_is_named(tmp_path, change, message):
    with pytest.raises(HTKFormatError, match=r"manifest\.json: " + message):
        Manifest.read(_damaged(tmp_path, change))


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(vec_size=99), r"key 'vec_size' is 99, but the feature spec and "
                                      r"parm_kind give 27"),
    (lambda d: d.update(samp_period=400000), r"key 'samp_period' is 400000"),
    (lambda d: d["columns"].reverse(), r"key 'columns' is"),
    (lambda d: d["mask"].update(output_static=[3, 4]),
     r"key 'mask\.output_static' does not agree with the feature spec and groups"),
    (lambda d: d["dimensions"][0].update(group="output"),
     r"key 'dimensions' does not agree"),
    (lambda d: d.update(frame_rate=25.0), r"key 'frame_rate' is 25\.0, but frame_time gives"),
    (lambda d: d.update(format="other-tool"), r"key 'format' is 'other-tool', not "
                                              r"'gaitkit-corpus'"),
    (lambda d: d.update(labels=["L"]), r"not a consistent corpus manifest: labels must be two"),
])
def test_keys_that_disagree_are_named(tmp_path, change, message):
    with pytest.raises(HTKFormatError, match=r"manifest\.json: " + message):
        Manifest.read(_damaged(tmp_path, change))


def test_not_an_object(tmp_path):
    (tmp_path / "manifest.json").write_text("[1, 2]")
    with pytest.raises(HTKFormatError, match=r"manifest\.json: expected a JSON object, found "
                                             r"a list \[1, 2\]"):
        Manifest.read(tmp_path)


# ------------------------------------------------------------ compatibility
def test_the_same_features_with_other_takes_are_compatible():
    model = _manifest()
    other = _manifest(takes=(CorpusTake("x_001", "param/x_001.htk", "test", 9),))
    assert model.differences(other) == []
    model.check_compatible(other)


@pytest.mark.parametrize("changes, what, message", [
    (dict(features=_spec(joints=("Spine", "LeftLeg"))), "dimensions",
     r"with 27 dimensions \(9 statics, USER_D_A\); 9 feature columns "
     r"\(RightLeg\.rx, RightLeg\.ry, RightLeg\.rz not in this corpus\); the corpus c has 18 "
     r"dimensions \(6 statics, USER_D_A\); 6 feature columns\."),
    (dict(frame_time=1.0 / 60), "frame rate", r"with 30 fps; the corpus c has 60 fps"),
    (dict(delta_window=3), "windows", r"regression deltas \(DELTAWINDOW 2, ACCWINDOW 2\); "
                                      r"the corpus c has regression deltas \(DELTAWINDOW 3"),
    (dict(features=_spec(_skeleton(parents=(-1, 0, 1, 0)))), "skeleton",
     r"with LeftLeg under Hips; the corpus c has LeftLeg under Spine"),
    (dict(groups=JointGroups(("Spine", "LeftLeg"), ("RightLeg",), ("Hips",))), "masks",
     r"input joints Spine and output joints LeftLeg, RightLeg; the corpus c has input joints "
     r"Spine, LeftLeg"),
    (dict(labels=("left", "right")), "labels", r"step labels L R; the corpus c has step labels "
                                               r"left right"),
])
def test_what_differs_is_said(changes, what, message):
    model, corpus = _manifest(), _manifest(**changes)
    assert what in [d[0] for d in model.differences(corpus)]
    with pytest.raises(IncompatibleCorpusError, match=r"^this model \(m\) was trained on a "
                                                      r"corpus .*" + message):
        model.check_compatible(corpus, model="m", corpus="c")


def test_check_skeleton():
    m = _manifest()
    m.check_skeleton(_skeleton(), "take t")
    with pytest.raises(IncompatibleCorpusError, match=r"take t has another skeleton than the "
                                                      r"model's corpus: a skeleton of 3 joints"):
        m.check_skeleton(_skeleton(("Hips", "Spine", "Leg"), (-1, 0, 0)), "take t")


# ------------------------------------------------------------ round trip (hypothesis)
_names = st.text(string.ascii_letters + "_", min_size=1, max_size=8)
_float = st.floats(-10.0, 10.0, allow_nan=False, width=64)


@st.composite
def manifests(draw):
    n = draw(st.integers(2, 6))
    names = draw(st.lists(_names, min_size=n, max_size=n, unique=True))
    parents = [-1] + [draw(st.integers(0, k - 1)) for k in range(1, n)]
    sk = _skeleton(names, parents)
    feat = draw(st.lists(st.sampled_from(names[1:]), min_size=1, unique=True))
    joints = tuple(j for j in names if j in feat)
    root = draw(st.sampled_from(("none", "position", "height_velocity")))
    vec = lambda rows: np.array(draw(st.lists(_float, min_size=3 * rows,   # noqa: E731
                                              max_size=3 * rows))).reshape(rows, 3)
    spec = FeatureSpec(sk, joints, root, names[0], np.array([0.0, 0.0, 1.0]), vec(len(joints)),
                       vec(n), vec(n))
    where = draw(st.lists(st.sampled_from(("input", "output", "other")), min_size=n,
                          max_size=n))
    groups = JointGroups(*(tuple(j for j, w in zip(names, where) if w == g)
                           for g in ("input", "output", "other")))
    labels = tuple(draw(st.lists(_names, min_size=2, max_size=2, unique=True)))
    hts = draw(st.booleans())
    if hts:
        windows = draw(st.lists(st.lists(_float, min_size=1, max_size=3).filter(
            lambda w: len(w) % 2 == 1), min_size=1, max_size=4))
        kind, dw, aw = "USER", None, None
    else:
        windows = None
        kind = draw(st.sampled_from(("USER", "USER_D", "USER_D_A")))
        dw = draw(st.integers(1, 5)) if kind != "USER" else None
        aw = draw(st.integers(1, 5)) if kind == "USER_D_A" else None
    take_names = draw(st.lists(_names, max_size=4, unique=True))
    takes = tuple(CorpusTake(t, f"param/{t}.htk", draw(st.sampled_from(("train", "test"))),
                             draw(st.integers(0, 500)),
                             tuple((s, s + 5, draw(st.sampled_from(labels)))
                                   for s in range(0, draw(st.integers(0, 20)), 5)),
                             origin=draw(st.none() | st.tuples(_float, _float, _float)),
                             style=draw(st.none() | _names),
                             extra=draw(st.dictionaries(st.sampled_from(("take_note", "q")),
                                                        st.integers())))
                  for t in take_names)
    return Manifest(features=spec, frame_time=draw(st.floats(1e-3, 1.0)), parm_kind=kind,
                    groups=groups, labels=labels, takes=takes, delta_window=dw, acc_window=aw,
                    hts_windows=windows, source=draw(st.sampled_from(("bvh", "synthetic"))),
                    extra=draw(st.dictionaries(st.sampled_from(("synthetic", "note")),
                                               st.integers())))


@settings(max_examples=60, deadline=None)
@given(manifests())
def test_write_read_is_the_identity(m):
    with tempfile.TemporaryDirectory() as tmp:
        back = Manifest.read(m.write(tmp))
    assert back == m
    assert back.columns == m.columns and back.vec_size == m.vec_size
    np.testing.assert_array_equal(back.input_static, m.input_static)
    assert all(np.array_equal(a, b) for a, b in zip(back.windows(), m.windows()))
    np.testing.assert_array_equal(back.features.reference, m.features.reference)
    assert back.takes == m.takes


def test_paths_in_the_corpus_folder(tmp_path):
    m = _manifest()
    assert m.list_path(tmp_path, "grammar") == os.path.join(str(tmp_path), "lists", "grammar")
    with pytest.raises(UsageError, match=r"the corpus has no list 'wdnet' \(lists: train, "):
        m.list_path(tmp_path, "wdnet")
    (tmp_path / "param").mkdir()
    (tmp_path / "param" / "walk_001.htk").write_bytes(b"")
    assert m.param_path(tmp_path, m.takes[0]) == os.path.join(str(tmp_path), "param",
                                                              "walk_001.htk")
    with pytest.raises(UsageError, match=r"the parameter file param/walk_002\.htk of take "
                                         r"walk_002 is missing: the corpus folder is incomplete"):
        m.param_path(tmp_path, m.takes[1])


def test_a_manifest_pickles(tmp_path):
    """Worker processes (the server's builder, Dask) receive manifests by pickle."""
    m = Manifest.read(OLD)
    back = pickle.loads(pickle.dumps(m))
    assert back == m and back.path == m.path
    take = m.takes[0]
    assert pickle.loads(pickle.dumps(take)) == take
