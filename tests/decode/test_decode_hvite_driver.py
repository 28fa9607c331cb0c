"""decode.hvite.run called with typed options: the per-file loop of HVite."""
from __future__ import annotations

import io

import numpy as np
import pytest

from gaitkit.decode import hvite
from gaitkit.decode.hvite import HViteOptions
from gaitkit.errors import HTKFormatError, UsageError
from gaitkit.htk.label import read_mlf
from gaitkit.htk.param import read_param, write_param

TAKES = ("param/USER_D_A/dataset-1_walk_giant_002.htk",
         "param/USER_D_A/dataset-1_walk_old_002.htk")


@pytest.fixture
def decode_dir(fixtures_dir, monkeypatch):
    monkeypatch.chdir(fixtures_dir / "decode")
    return fixtures_dir / "decode"


def _options(**kw):
    base = dict(macro_files=("diag/hmm4/hmmdefs",), word_network="lists/wdnet",
                dict_file="lists/dict", hmm_list="lists/models.list", data_files=TAKES)
    base.update(kw)
    return HViteOptions(**base)


def test_recognition_equals_htk_s_labels(decode_dir, tmp_path):
    out = io.StringIO()
    assert hvite.run(_options(trace=1, out_mlf=str(tmp_path / "o.mlf")), out=out) == 0
    got = read_mlf(tmp_path / "o.mlf").immediate()
    ref = read_mlf("diag/hvite/steps.mlf").immediate()
    for name, trans in got.items():
        assert [(lab.start, lab.end, lab.name) for lab in trans.labels] == \
            [(lab.start, lab.end, lab.name) for lab in ref[name].labels]
    assert out.getvalue().startswith("Read 2 physical / 2 logical HMMs\n")


def test_the_beam_is_widened_until_a_path_survives(decode_dir, tmp_path):
    out, err = io.StringIO(), io.StringIO()
    hvite.run(_options(trace=1, beam=(0.5, 100.0, 1000.0), out_mlf=str(tmp_path / "o.mlf")),
              out=out, err=err)
    assert "Retrying with beam 100.5" in out.getvalue()
    assert err.getvalue() == ""
    assert len(read_mlf(tmp_path / "o.mlf").immediate()) == 2


def test_a_frame_no_state_can_output_is_named(decode_dir, tmp_path):
    pf = read_param(TAKES[1])
    path = tmp_path / "nan.htk"
    header = write_param(path, pf.data, pf.header.samp_period, pf.parm_kind)
    # the NaN put on disk (write_param refuses it); the reader stops at it
    raw = bytearray(path.read_bytes())
    at = 12 + header.samp_size * 40 + 4 * 3
    raw[at:at + 4] = np.array([np.nan], ">f4").tobytes()
    path.write_bytes(bytes(raw))
    with pytest.raises(HTKFormatError, match=rf"nan.htk \(byte {at}, frame 40\): component 3 "
                                             r"is nan; parameter files must hold finite"
                       ) as info:
        hvite.run(_options(data_files=(str(path),), out_mlf=str(tmp_path / "o.mlf")))
    assert info.value.frame == 40 and info.value.path == str(path)
    assert not (tmp_path / "o.mlf").exists()


@pytest.mark.parametrize("kw, message", [
    (dict(align=True), "exclude each other"),
    (dict(word_network=None), "give a word network with -w, or -a"),
    (dict(macro_files=()), r"no model file given \(-H\)"),
    (dict(data_files=()), "no data files given"),
])
def test_options_that_cannot_run_are_usage_errors(decode_dir, kw, message):
    with pytest.raises(UsageError, match=message):
        hvite.run(_options(**kw))
