"""Word networks in HTK's Standard Lattice Format (SLF)."""
from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.errors import HTKFormatError
from gaitkit.htk.lattice import Lattice, LatticeArc, LatticeNode, format_lattice, parse_lattice, read_lattice, write_lattice


@pytest.fixture
def lists(fixtures_dir):
    return fixtures_dir / "labels" / "lists"


# ------------------------------------------------------------ HParse's wdnet


def test_wdnet_reads(lists):
    lat = read_lattice(lists / "wdnet")
    assert (lat.num_nodes, lat.num_arcs) == (9, 13)
    assert lat.header == (("VERSION", "1.0"),)
    assert [n.word for n in lat.nodes] == ["R", None, "L", "R", "L", "R", "L", None, None]
    assert (lat.start, lat.end) == (8, 7)
    assert lat.arcs[0] == LatticeArc(2, 0)
    assert lat.successors(8) == [3, 6]
    assert lat.words == ["R", "L"]


def test_wdnet_writes_back_byte_identical(lists, tmp_path):
    lat = read_lattice(lists / "wdnet")
    out = tmp_path / "wdnet"
    write_lattice(out, lat)
    assert out.read_bytes() == (lists / "wdnet").read_bytes()


def test_wdnet_language_is_the_grammar(lists):
    # ( < L R > [ L ] | < R L > [ R ] ): alternating steps, at least two
    lat = read_lattice(lists / "wdnet")
    lang = lat.language(5)
    expected = set()
    for n in range(2, 6):
        for first in "LR":
            other = "R" if first == "L" else "L"
            expected.add(tuple(first if k % 2 == 0 else other for k in range(n)))
    assert lang == expected


# ------------------------------------------------------------ lattice fields


def test_all_fields_read_and_write_back():
    text = (
        "VERSION=1.0\n"
        "UTTERANCE=take1\n"
        "base=10.0\n"
        "N=3    L=2    \n"
        "I=0    t=0.00  W=!NULL               \n"
        "I=1    t=0.50  W=a\\040b              v=2  s=tag                 \n"
        "I=2    t=1.00  W=!NULL               \n"
        "J=0     S=0    E=1    a=-12.50    l=-1.00    r=-0.50  \n"
        "J=1     S=1    E=2    a=-3.00     l=-2.00    r=0.00   \n"
    )
    lat = parse_lattice(text)
    assert lat.nodes[1] == LatticeNode("a b", 0.5, 2, "tag")
    assert lat.log_base == 10.0
    assert lat.arcs[0].log_acoustic == pytest.approx(-12.5 * math.log(10), rel=1e-12)
    assert lat.arcs[0].lm == lat.arcs[0].log_lm
    assert format_lattice(lat) == text


def test_words_on_arcs():
    text = "VERSION=1.0\nN=3    L=2    \nJ=0     S=0    E=1    W=x                   \n" \
           "J=1     S=1    E=2    W=y                   \n"
    lat = parse_lattice(text)
    assert [n.word for n in lat.nodes] == [None, None, None]
    assert lat.language(3) == {("x", "y")}
    assert format_lattice(lat) == text


def test_nodes_are_sorted_by_time_and_arcs_by_end_then_start_on_output():
    lat = Lattice(
        nodes=(LatticeNode("b", 2.0), LatticeNode(None, 0.0), LatticeNode("a", 1.0),
               LatticeNode(None, 3.0)),
        arcs=(LatticeArc(0, 3), LatticeArc(2, 0), LatticeArc(1, 2)))
    back = parse_lattice(format_lattice(lat))
    assert [n.word for n in back.nodes] == [None, "a", "b", None]
    assert [(a.start, a.end) for a in back.arcs] == [(0, 1), (1, 2), (2, 3)]
    assert back.language(3) == lat.language(3) == {("a", "b")}


def test_sublattices():
    text = ("VERSION=1.0\nSUBLAT=step\nN=2    L=1    \nI=0    W=L                   \n"
            "I=1    W=R                   \nJ=0     S=0    E=1    \n.\n\n"
            "N=3    L=2    \nI=0    W=!NULL               \nI=1    L=step                \n"
            "I=2    W=!NULL               \nJ=0     S=0    E=1    \nJ=1     S=1    E=2    \n")
    lat = parse_lattice(text)
    assert [s.name for s in lat.sublattices] == ["step"]
    assert lat.nodes[1].sublat == "step"
    assert lat.header == (("VERSION", "1.0"),)
    assert format_lattice(lat) == text


_words = st.sampled_from(["L", "R", "sil", "a b", "x\\y", "\"q"])


@st.composite
def _lattices(draw):
    n = draw(st.integers(2, 7))
    nodes = [LatticeNode(None)] + [LatticeNode(draw(st.one_of(st.none(), _words)))
                                  for _ in range(n - 2)] + [LatticeNode(None)]
    arcs = [LatticeArc(k, k + 1) for k in range(n - 1)]   # a chain: one start, one end
    for _ in range(draw(st.integers(0, 6))):
        s = draw(st.integers(0, n - 2))
        e = draw(st.integers(1, n - 1))
        lm = draw(st.one_of(st.none(), st.integers(-500, 0).map(lambda v: v / 100)))
        arcs.append(LatticeArc(s, e, log_lm=lm))
    return Lattice(tuple(nodes), tuple(arcs))


@settings(max_examples=150, deadline=None)
@given(_lattices())
def test_lattice_round_trip(lat):
    text = format_lattice(lat)
    back = parse_lattice(text)
    assert format_lattice(back) == text
    assert back.language(6) == lat.language(6)
    assert (back.num_nodes, back.num_arcs) == (lat.num_nodes, lat.num_arcs)


@pytest.mark.parametrize("text, place, match", [
    ("VERSION=1.0\n", "1:1", "no N= and L= size line"),
    ("N=2 L=1\nI=0 W=a\nI=2 W=b\nJ=0 S=0 E=1\n", "3:3", r"node 2 is outside 0\.\.1"),
    ("N=2 L=1\nI=0 W=a\nI=0 W=b\nJ=0 S=0 E=1\n", "3:3", "node 0 is given twice"),
    ("N=2 L=1\nI=0 W=a\nI=1 W=b\nJ=0 S=0\n", "4:1", "needs both S= and E="),
    ("N=2 L=1\nI=0 W=a\nI=1 W=b\nJ=0 S=0 E=5\n", "4:11", "end node 5 is outside"),
    ("N=2 L=2\nI=0 W=a\nI=1 W=b\nJ=0 S=0 E=1\n", "1:1", "1 of L=2 arcs are not given"),
    ("N=3 L=1\nI=0 W=a\nI=1 W=b\nJ=0 S=0 E=1\n", "1:1", "1 of N=3 nodes"),
    ("N=3 L=1\nI=0\nI=1\nI=2\nJ=0 S=0 E=1\n", "1:1", "one start and one end node"),
    ("N=x L=1\n", "1:3", "N= expects an integer"),
    ("N=2 L=1\nI=0 t=abc\n", "2:7", "t= expects a number"),
    ("N=2 L=1\nI=0 W=\"a\nI=1\nJ=0 S=0 E=1\n", "2:7", "unterminated quoted string"),
    ("N=2 L=1\nI=0 W\n", "2:6", "'=' expected"),
    ("N=2 L=1\nI=0 W=a\n@\n", "3:1", "field name expected"),
    ("N=2 L=1\nK=0\n", "2:1", "unexpected line type"),
    ("N=2 L=1\nI=0 W~a\n", "2:6", "binary lattice fields"),
    ("N=2 L=1\nI=0 W=\n", "2:7", "value expected"),
    ("I=0 W=a\nN=1 L=0\n", "1:1", "before the N= L= size line"),
    ("N=2 L=1\nI=0\nI=1\nJ=0 S=0 E=1 l=-1 l=-2\n", "4:18", "given twice"),
    ("base=0\nN=2 L=1\nI=0\nI=1\nJ=0 S=0 E=1 l=-1\n", "5:15", "linear likelihood"),
])
def test_corrupt_lattices(text, place, match):
    with pytest.raises(HTKFormatError, match=rf"^net:{place}: .*{match}"):
        parse_lattice(text, "net")


def test_generated_corrupt_lattices_only_raise_format_errors(lists):
    seed = 777
    rng = random.Random(seed)
    base = (lists / "wdnet").read_text()
    pieces = ["=", "~", "\"", "\\", "-1", "99", "x", "\n", " ", "#", ".", "I=0 ", "J=3 ",
              "S=", "E=", "W=", "l=", "t=1e999", "N=", "\t"]
    raised = 0
    for _ in range(2000):
        op = rng.randrange(4)
        text = base
        i = rng.randrange(len(text))
        if op == 0:
            text = text[:i] + rng.choice(pieces) + text[i:]
        elif op == 1:
            text = text[:i] + text[i + rng.randrange(1, 10):]
        elif op == 2:
            text = text[:i] + rng.choice("0123456789=~\"' LRJIS.#") + text[i + 1:]
        else:
            lines = text.split("\n")
            del lines[rng.randrange(len(lines))]
            text = "\n".join(lines)
        try:
            lat = parse_lattice(text, "net")
        except HTKFormatError as err:
            raised += 1
            assert err.line is not None and err.column is not None, (seed, text)
        else:
            out = format_lattice(lat)
            assert format_lattice(parse_lattice(out)) == out, (seed, text)
    assert raised > 500, f"seed {seed}: only {raised} corruptions were detected"
