"""tools/evaluate_bandai.py counts the takes at 90% step accuracy from the
scorer's integer counts: 9 hits of 10 with no insertion is 90% exactly,
though the float32 %Acc is 89.99999..."""
import sys
from pathlib import Path

from gaitkit.decode.results import Counts

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from evaluate_bandai import accurate_enough  # noqa: E402


def _decoded(hits, ins, n):
    return {"hits": hits, "ins": ins, "n": n}


def test_nine_of_ten_is_ninety_percent():
    c = Counts(hits=10, ins=1)
    assert c.percent_accuracy() < 90.0          # the float test this replaces
    assert accurate_enough(_decoded(c.hits, c.ins, c.n))


def test_below_ninety_percent():
    assert not accurate_enough(_decoded(9, 1, 9))        # 88.9%
    assert not accurate_enough(_decoded(7, 1, 7))        # 85.7%
    assert accurate_enough(_decoded(14, 1, 14))          # 92.9%
    assert accurate_enough(_decoded(7, 0, 7), percent=100)
