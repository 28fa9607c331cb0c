"""HMM lists: the one reader used by the tools and the MMF loader."""
from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.errors import HTKFormatError
from gaitkit.htk.hmmlist import read_hmm_entries, read_hmm_list, read_hmm_map, write_hmm_list


@pytest.fixture
def lists(fixtures_dir):
    return fixtures_dir / "labels" / "lists"


# ------------------------------------------------------------ HMM lists


def test_hmm_list(lists, tmp_path):
    assert read_hmm_list(lists / "models.list") == ["L", "R"]
    path = tmp_path / "tied.list"
    path.write_text("a\nb a\n\n  c  \n")
    assert read_hmm_list(path) == ["a", "b", "c"]
    assert read_hmm_map(path) == {"a": "a", "b": "a", "c": "c"}


@pytest.mark.parametrize("text, place, match", [
    ("a\na\n", "2:1", "listed twice"),
    ("a b c\n", "1:5", "found 3 names"),
    ("'a\n", "1:1", "unterminated"),
])
def test_corrupt_hmm_lists(tmp_path, text, place, match):
    path = tmp_path / "list"
    path.write_text(text)
    with pytest.raises(HTKFormatError, match=rf"list:{place}: .*{match}"):
        read_hmm_list(path)


def test_mmf_loader_uses_the_same_reader(tmp_path, fixtures_dir):
    from gaitkit.htk.mmf import read_mmf
    path = tmp_path / "list"
    path.write_text("L\nL\n")
    hmmdefs = fixtures_dir / "mmf" / "full" / "hmm3_bin" / "hmmdefs"
    with pytest.raises(HTKFormatError, match=r"list:2:1: HMM 'L' is listed twice \(first on line 1\)"):
        read_mmf([hmmdefs], hmm_list=path)


def test_unreadable_list_is_named(tmp_path):
    with pytest.raises(HTKFormatError, match=r"missing\.list: cannot read the HMM list"):
        read_hmm_list(tmp_path / "missing.list")


def test_written_list_reads_back(tmp_path):
    path = tmp_path / "models.list"
    write_hmm_list(path, ["L", ("R2", "R"), "with space"])
    assert path.read_text() == "L\nR2 R\nwith\\040space\n"
    assert read_hmm_map(path) == {"L": "L", "R2": "R", "with space": "with space"}


_name = st.text(st.characters(min_codepoint=33, max_codepoint=0x2FF), min_size=1, max_size=6)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(_name, _name), max_size=6, unique_by=lambda e: e[0]))
def test_write_read_round_trip(tmp_path_factory, entries):
    """Law: reading back what write_hmm_list wrote gives the same pairs."""
    path = tmp_path_factory.mktemp("hl") / "list"
    write_hmm_list(path, entries)
    assert read_hmm_entries(path) == entries
