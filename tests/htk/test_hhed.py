"""HHEd's mirror: merging -H files and saving them exactly as HHEd does."""
import shutil

import pytest
from click.testing import CliRunner

from gaitkit.cli.main import cli
from gaitkit.errors import HTKFormatError, UsageError
from gaitkit.htk.hhed import read_edit_script, run_hhed
from gaitkit.htk.mmf import read_mmf


@pytest.fixture()
def mmf_dir(fixtures_dir):
    return fixtures_dir / "mmf"


def _hhed(*args):
    return CliRunner().invoke(cli, ["hhed", *map(str, args)])


def test_merge_reproduces_hmm0_diag(mmf_dir, tmp_path):
    d = mmf_dir
    out = tmp_path / "hmmdefs"
    result = _hhed("-A", "-D", "-T", 1, "-H", d / "diag/hcompv/macros", "-H", d / "diag/hrest/L",
                   "-H", d / "diag/hrest/R", "-w", out, d / "config/empty.hed",
                   d / "lists/models.list")
    assert result.exit_code == 0, result.output
    assert out.read_bytes() == (d / "diag/hmm0/hmmdefs").read_bytes()
    lines = result.output.splitlines()
    assert lines[0].startswith("HHEd -A -D -T 1 -H ")
    assert " 2/2 Models Loaded [7 states max, 1 mixes max]" in lines
    assert lines.index("Saving new HMM files ...") < lines.index("Edit Complete")
    assert lines[-2:] == ["No HTK Configuration Parameters Set", ""]


def test_merge_reproduces_hts_duration_mmf(mmf_dir, tmp_path):
    d = mmf_dir
    out = tmp_path / "dur.mmf"
    result = _hhed("-H", d / "hts/dur/L", "-H", d / "hts/dur/R", "-w", out,
                   d / "config/empty.hed", d / "lists/models.list")
    assert result.exit_code == 0, result.output
    assert out.read_bytes() == (d / "hts/dur/dur.mmf").read_bytes()


@pytest.mark.parametrize("flavour", ["diag", "full", "hts"])
def test_merge_reproduces_every_shared_hmm0(shared_htk, tmp_path, flavour):
    h = shared_htk
    out = tmp_path / "hmmdefs"
    run_hhed([h / flavour / "hcompv/macros", h / flavour / "hrest/L", h / flavour / "hrest/R"],
             h / "config/empty.hed", h / "lists/models.list", out_file=out)
    assert out.read_bytes() == (h / flavour / "hmm0/hmmdefs").read_bytes()


def test_hmm_list_drops_models_not_listed(mmf_dir, tmp_path):
    lst = tmp_path / "only_r"
    lst.write_text("R\n")
    out = tmp_path / "r.mmf"
    result = _hhed("-H", mmf_dir / "diag/hmm0/hmmdefs", "-w", out, mmf_dir / "config/empty.hed",
                   lst)
    assert result.exit_code == 0, result.output
    ms = read_mmf(out)
    assert ms.names == ["R"] and ms.var_floor() is not None


def test_save_per_file_into_folder(mmf_dir, tmp_path):
    d = mmf_dir
    for name in ("macros", "L", "R"):
        src = d / ("diag/hcompv/macros" if name == "macros" else f"diag/hrest/{name}")
        shutil.copy(src, tmp_path / name)
    out_dir = tmp_path / "new"
    out_dir.mkdir()
    result = _hhed("-H", tmp_path / "macros", "-H", tmp_path / "L", "-H", tmp_path / "R",
                   "-M", out_dir, d / "config/empty.hed", d / "lists/models.list")
    assert result.exit_code == 0, result.output
    # each MMF keeps what it held; HTK rewrites the hand-made macros file in its own form
    assert (out_dir / "L").read_bytes().startswith(b"~o\n<STREAMINFO> 1 63\n")
    assert read_mmf(out_dir / "macros").names == []
    assert read_mmf(out_dir / "macros").var_floor() is not None
    assert read_mmf([out_dir / "macros", out_dir / "L"]).names == ["L"]
    assert b'~h "R"' not in (out_dir / "L").read_bytes()


def test_binary_output(mmf_dir, tmp_path):
    out = tmp_path / "bin"
    result = _hhed("-B", "-H", mmf_dir / "diag/hmm4_bin/hmmdefs", "-w", out,
                   mmf_dir / "config/empty.hed", mmf_dir / "lists/models.list")
    assert result.exit_code == 0, result.output
    data = out.read_bytes()
    assert data.startswith(b"~o\n:\x05\x00\x01\x00\x3f:\x06\x00\x3f:\x08<USER_D_A><DIAGC>")
    a, b = read_mmf(out), read_mmf(mmf_dir / "diag/hmm4_bin/hmmdefs")
    for name in ("L", "R"):
        for sa, sb in zip(a[name].states, b[name].states):
            assert (sa.gaussian.mean == sb.gaussian.mean).all()


def test_edit_command_is_refused(mmf_dir, tmp_path):
    script = tmp_path / "ti.hed"
    script.write_text("\nCL tri.list\n")
    result = _hhed("-H", mmf_dir / "diag/hmm0/hmmdefs", "-w", tmp_path / "x", script,
                   mmf_dir / "lists/models.list")
    assert result.exit_code == 2
    assert "ti.hed:2: HHEd command CL is not supported by gaitkit" in result.output
    assert not (tmp_path / "x").exists()
    with pytest.raises(UsageError, match=r"unknown HHEd command ZZ"):
        script.write_text("ZZ 1\n")
        run_hhed([mmf_dir / "diag/hmm0/hmmdefs"], script, mmf_dir / "lists/models.list",
                 out_file=tmp_path / "x")


def test_edit_script_commands_are_read_with_their_lines(tmp_path):
    script = tmp_path / "e.hed"
    script.write_text("TI T_all {*.transP}\n\nMU 3 {L.state[2-4].mix,\n R.state[2].mix}\n")
    cmds = read_edit_script(script)
    assert [(c.name, c.line) for c in cmds] == [("TI", 1), ("MU", 3)]
    assert cmds[1].args[-1] == "R.state[2].mix}"
    script.write_text("mu 2 {*}\n")
    with pytest.raises(HTKFormatError, match=r"HHEd command \(e.g. MU, TI, CL\) expected"):
        read_edit_script(script)


@pytest.mark.parametrize("args, message", [
    (["-x", "mmf", "a.hed", "list"], "unknown or unsupported switch -x"),
    (["-H", "a", "-w", "o", "-M", "d", "a.hed", "list"], "either -w FILE or -M DIR"),
    (["a.hed", "list"], "no model files given"),
    (["-H", "a", "a.hed"], "expected 2 file argument"),
])
def test_usage_errors(mmf_dir, tmp_path, args, message):
    (tmp_path / "a.hed").write_text("")
    (tmp_path / "list").write_text("L\n")
    with CliRunner().isolated_filesystem(temp_dir=tmp_path):
        shutil.copy(tmp_path / "a.hed", "a.hed")
        shutil.copy(tmp_path / "list", "list")
        shutil.copy(mmf_dir / "diag/hmm0/hmmdefs", "a")
        result = CliRunner().invoke(cli, ["hhed", *args])
    assert result.exit_code == 2
    assert message in result.output


def test_bad_mmf_is_a_format_error(mmf_dir, tmp_path):
    bad = tmp_path / "bad"
    bad.write_bytes((mmf_dir / "diag/hmm0/hmmdefs").read_bytes().replace(b"<ENDHMM>", b"", 1))
    result = _hhed("-H", bad, "-w", tmp_path / "o", mmf_dir / "config/empty.hed",
                   mmf_dir / "lists/models.list")
    assert result.exit_code == 1
    assert "expected <ENDHMM>" in result.output


def test_log_is_hhed_log_and_config_savebinary(mmf_dir, tmp_path):
    d = mmf_dir
    cfg = tmp_path / "bin.cfg"
    cfg.write_text("SAVEBINARY = T\n")
    out = tmp_path / "hmmdefs"
    result = _hhed("-A", "-D", "-T", 1, "-C", cfg, "-H", d / "diag/hmm0/hmmdefs", "-w", out,
                   d / "config/empty.hed", d / "lists/models.list")
    assert result.exit_code == 0, result.output
    assert out.read_bytes().startswith(b"~o\n:\x05")
    assert "HTK Configuration Parameters[1]" in result.output
    assert "SAVEBINARY" in result.output


def test_log_matches_htk_without_config(shared_htk, tmp_path, monkeypatch):
    monkeypatch.chdir(shared_htk)
    out = tmp_path / "hmmdefs"
    args = ["-A", "-D", "-T", "1", "-H", "diag/hcompv/macros", "-H", "diag/hrest/L", "-H",
            "diag/hrest/R", "-w", str(out), "config/empty.hed", "lists/models.list"]
    result = CliRunner().invoke(cli, ["hhed", *args])
    assert result.exit_code == 0, result.output
    expected = (shared_htk / "diag/hmm0/hhed.log").read_text()
    assert result.output == expected.replace("diag/hmm0/hmmdefs", str(out))


def test_without_w_or_m_the_inputs_are_rewritten(mmf_dir, tmp_path):
    src = tmp_path / "hmmdefs"
    shutil.copy(mmf_dir / "diag/hrest/L", src)
    (tmp_path / "list").write_text("L\n")
    result = _hhed("-H", src, mmf_dir / "config/empty.hed", tmp_path / "list")
    assert result.exit_code == 0, result.output
    # HHEd's float32-log round trip changes last digits of transitions (quirk 10):
    # exactly as in the HHEd merge diag/hmm0/hmmdefs
    merged = (mmf_dir / "diag/hmm0/hmmdefs").read_text()
    block = merged[merged.index("<TRANSP>"):merged.index("<ENDHMM>")]
    new = src.read_text()
    assert new[new.index("<TRANSP>"):new.index("<ENDHMM>")] == block
    old = (mmf_dir / "diag/hrest/L").read_text()
    assert old[old.index("<TRANSP>"):old.index("<ENDHMM>")] != block
