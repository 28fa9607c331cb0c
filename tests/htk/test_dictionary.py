"""Pronunciation dictionaries (HDict)."""
from __future__ import annotations

import pytest

from gaitkit.errors import HTKFormatError, UsageError
from gaitkit.htk.dictionary import Pronunciation, format_dict, parse_dict, read_dict, write_dict


@pytest.fixture
def lists(fixtures_dir):
    return fixtures_dir / "labels" / "lists"


# ------------------------------------------------------------ dictionaries


def test_fixture_dict(lists):
    d = read_dict(lists / "dict")
    assert d == {"L": [["L"]], "R": [["R"]]}
    assert d["L"][0].outsym == "L" and d["L"][0].prob is None


def test_dict_fields():
    d = parse_dict("A [] \nB [b] 0.5 x y\nB z\n\"C D\" 1 c\n!NULL []\n")
    assert d["A"] == [Pronunciation([], None)]
    assert d["B"] == [Pronunciation(["x", "y"], "b", 0.5), Pronunciation(["z"], "B")]
    assert d["C D"][0].prob is None  # 1 is HTK's default
    assert d["B"][0].phones == ("x", "y")
    assert parse_dict(format_dict(d)) == d


def test_dict_write_matches_hdict_layout(tmp_path):
    d = {"R": [Pronunciation(["R"], "R")], "L": [Pronunciation(["L"], "L")]}
    write_dict(tmp_path / "d", d)
    assert (tmp_path / "d").read_text() == "L                L\nR                R\n"


@pytest.mark.parametrize("text, place, match", [
    ("A x [o]\n", "1:5", "only one output symbol"),
    ("A 1.5 x\n", "1:3", r"outside \(0, 1\]"),
    ("A 0 x\n", "1:3", r"outside \(0, 1\]"),
    ("A 1x y\n", "1:3", "malformed pronunciation probability"),
    ("A \"x\n", "1:3", "unterminated"),
    ("!NULL a\n", "1:7", "cannot have a pronunciation"),
])
def test_corrupt_dicts(text, place, match):
    with pytest.raises(HTKFormatError, match=rf"^dict:{place}: .*{match}"):
        parse_dict(text, "dict")


def test_pronunciation_is_immutable():
    p = Pronunciation(["a"], "w", 0.5)
    with pytest.raises(AttributeError, match="immutable"):
        p.prob = 1.0
    with pytest.raises(UsageError, match=r"in \(0, 1\]"):
        Pronunciation(["a"], "w", 2.0)
