"""HResults-style DP alignment and statistics (hand-checked examples)."""
import pytest

from gaitkit.decode.results import Counts, Scorer, dp_align
from gaitkit.errors import GaitkitError


@pytest.mark.parametrize("ref, test, counts", [
    ("L R L R", "L R L R", Counts(4, 0, 0, 0)),
    ("L R L R", "L L L R", Counts(3, 0, 1, 0)),
    ("L R L", "L R R L", Counts(3, 0, 0, 1)),        # one insertion
    ("L R R L", "L R L", Counts(3, 1, 0, 0)),        # one deletion
    ("L R", "", Counts(0, 2, 0, 0)),
    ("", "L R", Counts(0, 0, 0, 2)),
    # a substitution (10) is cheaper than a deletion + insertion (14)
    ("A B C", "A X C", Counts(2, 0, 1, 0)),
    # null-class labels are skipped for free on either side
    ("A ??? B", "A B", Counts(2, 0, 0, 0)),
    ("A B", "A ??? B", Counts(2, 0, 0, 0)),
])
def test_dp_counts(ref, test, counts):
    got, _ = dp_align(ref.split(), test.split())
    assert got == counts


def test_dp_alignment_pairs():
    counts, pairs = dp_align("L R L R".split(), "L R R L R".split())
    assert counts == Counts(4, 0, 0, 1)
    assert pairs.count((None, "R")) == 1
    assert [r for r, _ in pairs if r is not None] == "L R L R".split()


def test_percentages_like_hresults():
    c = Counts(hits=54, dels=0, subs=0, ins=1)
    assert round(c.percent_correct(), 2) == 100.00
    assert round(c.percent_accuracy(), 2) == 98.15


def test_report_with_per_file_transcriptions_and_confusions():
    sc = Scorer(["L", "R"], confusion=True, transcriptions=True, full=True)
    sc.add("dir/a.rec", "L R L R".split(), "L R L R".split())
    sc.add("dir/b.rec", "L R L".split(), "L R R L".split(), lab_name="dir/b.lab")
    text = sc.report("ref.mlf", ["rec.mlf"], date="Sun Dec 13 20:04:44 2026")
    assert text.splitlines() == [
        "====================== HTK Results Analysis =======================",
        "  Date: Sun Dec 13 20:04:44 2026",
        "  Ref : ref.mlf",
        "  Rec : rec.mlf",
        "-------------------------- File Results ---------------------------",
        "a.rec:  100.00(100.00)  [H=   4, D=  0, S=  0, I=  0, N=  4]",
        "b.rec:  100.00( 66.67)  [H=   3, D=  0, S=  0, I=  1, N=  3]",
        "Aligned transcription: dir/b.lab vs dir/b.rec",
        " LAB: L   R L ",
        " REC: L R R L ",
        "------------------------ Overall Results --------------------------",
        "SENT: %Correct=50.00 [H=1, S=1, N=2]",
        "WORD: %Corr=100.00, Acc=85.71 [H=7, D=0, S=0, I=1, N=7]",
        "------------------------ Confusion Matrix -------------------------",
        "       L   R  Del [ %c / %e]",
        "   L   4   0    0",
        "   R   0   3    0",
        "Ins    0   1",
        "===================================================================",
    ]


def test_confusion_row_percentages():
    sc = Scorer(["L", "R"], confusion=True)
    sc.add("a.rec", "L L L R".split(), "L R L R".split())
    lines = sc.report("r", ["t"], date="x").splitlines()
    assert "   L   2   1    0 [66.7/25.0]" in lines


def test_equivalences_and_case():
    sc = Scorer(["L", "R"], equivalences={"l": "L"}, ignore_case=False)
    assert sc.add("a", ["L"], ["l"]) == Counts(1, 0, 0, 0)
    sc = Scorer(["L", "R"], ignore_case=True)
    assert sc.add("a", ["L"], ["l"]) == Counts(1, 0, 0, 0)


def test_unknown_label_in_confusion_matrix():
    sc = Scorer(["L", "R"], confusion=True)
    with pytest.raises(GaitkitError, match="label 'X' is not in the label list"):
        sc.add("a", ["L"], ["X"])
