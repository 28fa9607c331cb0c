"""Collecting and summarising repeated warnings (gaitkit.warnlog)."""
import warnings

import pytest

from gaitkit.errors import GaitkitWarning
from gaitkit.warnlog import WarningLog, WarningSummary, summarise

REG = ("HRest: {p}: covariance singular or too ill-conditioned to stay positive definite "
       "when written; regularised with {r} x variance floor on the diagonal")


def test_repeats_become_one_line_with_places_and_ranges():
    msgs = [REG.format(p=f"R[{k}]", r=r) for k, r in
            ((2, "0.005"), (3, "0.02"), (4, "0.01"), (6, "0.02"))]
    msgs.append(REG.format(p="L[2]", r="0.01"))
    ((text, details),) = summarise(msgs, see="models/hrest/R.log")
    assert text == ("HRest: R[2-4,6], L[2] (5 warnings): covariance singular or too "
                    "ill-conditioned to stay positive definite when written; regularised "
                    "with 0.005 to 0.02 x variance floor on the diagonal; all in "
                    "models/hrest/R.log")
    assert details == tuple(msgs)


def test_different_kinds_and_single_warnings_stay_apart():
    msgs = ["HERest: UpdateModels: L[1] copied: only 135 egs",
            "HERest: walk_001.htk: no path through the labels; skipped",
            "HERest: walk_002.htk: no path through the labels; skipped"]
    out = summarise(msgs)
    assert [t for t, _ in out] == msgs       # file names differ: not one kind


def test_a_numbers_only_repeat_is_counted():
    ((text, _),) = summarise(["took 3 s", "took 5 s", "took 4 s"])
    assert text == "3 warnings: took 3 to 5 s"


def test_the_log_collects_gaitkit_warnings_and_passes_others_on():
    log = WarningLog()
    with pytest.warns(RuntimeWarning, match="overflow"):
        with log:
            for k in (2, 3):
                warnings.warn(f"HInit: proto[{k}]: left unchanged", GaitkitWarning)
            warnings.warn("overflow in exp", RuntimeWarning)
    assert log.messages == ["HInit: proto[2]: left unchanged", "HInit: proto[3]: left unchanged"]
    assert log.text() == "".join(f"warning: {m}\n" for m in log.messages)
    with pytest.warns(WarningSummary, match=r"HInit: proto\[2-3\] \(2 warnings\): left "
                                            r"unchanged; all in x.log") as record:
        log.reissue(see="x.log")
    assert record[0].message.details == tuple(log.messages)
    assert record[0].filename == __file__
