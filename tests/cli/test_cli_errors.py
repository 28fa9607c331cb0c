"""Bad input ends in ``gaitkit: error: FILE:PLACE: ...`` and exit 1, never a traceback
(issue 15, "No tracebacks"); a low frame rate is not bad input."""
import re

import numpy as np
import pytest
from click.testing import CliRunner

from gaitkit.cli.main import cli
from gaitkit.errors import GaitkitWarning
from gaitkit.htk import param as P
from gaitkit.mocap import synthetic
from gaitkit.mocap.bvh import Motion, write_bvh


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def assert_gaitkit_error(result, pattern):
    """Exit 1, one ``gaitkit: error:`` line matching `pattern`, no traceback."""
    assert result.exit_code == 1, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.output
    lines = [l for l in result.stderr.splitlines() if l.startswith("gaitkit: error: ")]
    assert len(lines) == 1, result.stderr
    assert re.search(pattern, lines[0]), lines[0]


def test_prepare_a_take_at_five_frames_a_second(tmp_path):
    walk = synthetic.walk("normal", seconds=8.0, fps=30.0)
    # the same frames, stamped 0.2 s apart: a 5 fps take
    write_bvh(tmp_path / "slow.bvh", Motion(walk.skeleton, 0.2, walk.values, "slow"))
    result = run("prepare", tmp_path / "slow.bvh", "-o", tmp_path / "corpus")
    assert result.exit_code == 0, result.output
    assert "at 5 fps into" in result.output
    assert "gaitkit: warning: sample period above 1000000 x 100 ns" in result.stderr
    pf = P.read_param(next((tmp_path / "corpus").rglob("slow.htk")))
    assert pf.samp_period == 2_000_000


def _chain_bvh(depth):
    lines = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    for i in range(depth):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["}"] * (depth + 1) + ["MOTION", "Frames: 1", "Frame Time: 0.0333",
                                    " ".join(["0"] * 3 * (depth + 1))]
    return "\n".join(lines) + "\n"


def test_prepare_a_hierarchy_nested_a_thousand_deep(tmp_path):
    (tmp_path / "deep.bvh").write_text(_chain_bvh(1000))
    result = run("prepare", tmp_path / "deep.bvh", "-o", tmp_path / "corpus")
    # read whole; refused for what it is (no leg joints), not for its depth
    assert_gaitkit_error(result, r"deep.bvh: no joint recognised as 'upper_leg_l'")


FIXED = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\n" \
        "Frames: {n}\nFrame Time: 0.0333\n"


@pytest.mark.parametrize("count, pattern", [
    ("20000000", r"fixed.bvh:13: 'Frames: 20000000' but the file has 0 frame lines"),
    ("1e23", r"fixed.bvh:11: expected a whole number of frames, found '1e23'"),
])
def test_prepare_a_frame_count_the_file_cannot_hold(tmp_path, count, pattern):
    (tmp_path / "fixed.bvh").write_text(FIXED.replace("{n}", count))
    assert (tmp_path / "fixed.bvh").stat().st_size < 120
    assert_gaitkit_error(run("prepare", tmp_path / "fixed.bvh", "-o", tmp_path / "c"), pattern)


PROTO = """~o <VecSize> 3 <USER> <NullD> <{kind}>
~h "proto"
<BeginHMM>
<NumStates> 3
<State> 2
<Mean> 3
 0 0 0
{covar}
<TransP> 3
 0 1 0
 0 0.5 0.5
 0 0 0
<EndHMM>
"""
FULL = "<InvCovar> 3\n 1 0 0\n 1 0\n 1"
DIAG = "<Variance> 3\n 1 1 1"


def _frames_with_nan(tmp_path):
    # seed 15: any finite frames will do; then one NaN in frame 7
    data = np.random.default_rng(15).normal(size=(40, 3)).astype(np.float32)
    path = tmp_path / "walk.htk"
    header = P.write_param(path, data, 333333, "USER")
    raw = bytearray(path.read_bytes())
    at = P.HEADER_SIZE + header.samp_size * 7 + 4
    raw[at:at + 4] = np.array([np.nan], ">f4").tobytes()
    path.write_bytes(bytes(raw))
    return path, at


@pytest.mark.parametrize("kind, covar", [("FullC", FULL), ("DiagC", DIAG)])
def test_hcompv_refuses_a_nan_frame_with_file_and_frame(tmp_path, kind, covar):
    data, at = _frames_with_nan(tmp_path)
    (tmp_path / "proto").write_text(PROTO.format(kind=kind, covar=covar))
    (tmp_path / "out").mkdir()
    result = run("hcompv", "-m", "-M", tmp_path / "out", tmp_path / "proto", data)
    assert_gaitkit_error(result, rf"walk.htk \(byte {at}, frame 7\): component 1 is nan")
    assert list((tmp_path / "out").iterdir()) == []      # no NaN proto or vFloors


def test_an_indefinite_inverse_covariance_is_refused_at_its_line(tmp_path):
    data = tmp_path / "walk.htk"
    P.write_param(data, np.random.default_rng(15).normal(size=(40, 3)), 333333, "USER")
    (tmp_path / "proto").write_text(PROTO.format(kind="FullC",
                                                 covar="<InvCovar> 3\n 1 2 0\n 1 0\n 1"))
    result = run("hcompv", "-m", "-M", tmp_path, tmp_path / "proto", data)
    assert_gaitkit_error(result, r"proto:8:1: model 'proto', stream 1: <INVCOVAR> 3 is not "
                                 r"positive definite")


def test_a_huge_delta_window_names_its_config_line(tmp_path):
    src = tmp_path / "a.htk"
    P.write_param(src, np.zeros((5, 2)), 333333, "USER")
    (tmp_path / "hcopy.cfg").write_text("TARGETKIND = USER_D\n\nDELTAWINDOW = 100000000\n")
    result = run("hcopy", "-C", tmp_path / "hcopy.cfg", src, tmp_path / "b.htk")
    assert_gaitkit_error(result, r"hcopy.cfg:3:15: DELTAWINDOW = 100000000 is outside 1..1000")
    assert not (tmp_path / "b.htk").exists()


def test_an_mlf_on_one_line_is_refused_near_its_start(tmp_path):
    data = tmp_path / "walk.htk"
    P.write_param(data, np.zeros((5, 3)), 333333, "USER")
    body = " ".join(f"{i * 333333} {(i + 1) * 333333} L" for i in range(50_000))
    (tmp_path / "steps.mlf").write_text(f'#!MLF!#\n"*/walk.lab"\n{body}\n.\n')
    (tmp_path / "proto").write_text(PROTO.format(kind="DiagC", covar=DIAG))
    result = run("hinit", "-I", tmp_path / "steps.mlf", "-l", "L", "-M", tmp_path,
                 tmp_path / "proto", data)
    assert_gaitkit_error(result, r"steps.mlf:3:19: auxiliary label name expected, found the "
                                 r"number '666666'")


def test_library_warnings_keep_their_stacklevel(tmp_path):
    # the formatter is the CLI's; the library warns the standard way, pointing
    # at its caller
    with pytest.warns(GaitkitWarning, match="below 10 frames/s") as record:
        P.write_param(tmp_path / "slow.htk", np.zeros((2, 1)), 2_000_000, "USER")
    assert record[0].filename == __file__


def test_synthesise_an_unknown_step_lists_the_models(tmp_path, monkeypatch):
    from gaitkit.hmm import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream
    from gaitkit.recipe import synthesise as S

    tm = np.array([[0, 1, 0], [0, 0.5, 0.5], [0, 0, 0]], dtype=float)
    models = ModelSet(Options(vec_size=1, parm_kind="USER", cov_kind="DIAGC"),
                      {n: HMM(n, [State([Stream([Mixture(1.0, Gaussian.diagonal([0.0], [1.0]))])])],
                              tm) for n in ("R", "L")}, {})
    monkeypatch.setattr(S, "load_model_dir", lambda d: (models, {"samp_period": 333333}, None))
    result = run("synthesise", tmp_path, "--steps", "LRXR", "-o", tmp_path / "walk")
    assert_gaitkit_error(result, r"no model named X; the model set has L, R$")
