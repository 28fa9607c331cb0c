"""Label lines at the edges: a whole MLF body on one line, HTK's aux-label limit."""
import pytest

from gaitkit.errors import HTKFormatError
from gaitkit.htk import label as L


def _one_line_body(n):
    return " ".join(f"{i * 333333} {(i + 1) * 333333} lab{i}" for i in range(n))


def test_an_mlf_whose_line_ends_were_lost_fails_at_the_fifth_token(monkeypatch):
    data = f'#!MLF!#\n"*/take.lab"\n{_one_line_body(100_000)}\n.\n'
    seen = []
    real = L._is_numeric
    monkeypatch.setattr(L, "_is_numeric", lambda raw: seen.append(raw) or real(raw))
    with pytest.raises(HTKFormatError, match=r"take.mlf:3:22: auxiliary label name expected, "
                                             r"found the number '666666'"):
        L.parse_mlf(data, "take.mlf")
    # '0 333333 lab0 333333' is a label with a score; the tokens are read one by
    # one (plus one of look-ahead), so the other 299994 tokens of the line are never
    # looked at
    assert len(seen) == 6


def test_more_aux_labels_than_htk_holds_is_a_format_error():
    ok = "0 1 a " + " ".join(f"w{i} -1.5" for i in range(L.MAX_AUX_LABELS))
    lab = L.parse_transcription(ok, "ok.lab").labels[0]
    assert len(lab.aux) == 98 and lab.aux[-1] == L.AuxLabel("w97", -1.5)
    bad = ok + " w98"
    with pytest.raises(HTKFormatError, match=r"bad.lab:1:\d+: more than 98 auxiliary labels on "
                                             r"one line \(HTK's limit\)"):
        L.parse_transcription(bad, "bad.lab")


@pytest.mark.parametrize("text, message", [
    ("///\n", r"1:1: the alternative separator '///' comes before any label"),
    ("0 1 a\n/// x\n", r"2:5: the alternative separator '///' must stand alone"),
    (".\n", r"1:1: '.' line outside a master label file entry"),
    ("0 1\n", r"1:4: label name expected after the times"),
])
def test_line_shapes_still_name_their_column(text, message):
    with pytest.raises(HTKFormatError, match="x.lab:" + message):
        L.parse_transcription(text, "x.lab")


def test_a_label_named_dot_with_more_on_its_line_is_a_label():
    lab = L.parse_transcription(". 1.5 up\n", "x.lab").labels[0]
    assert (lab.name, lab.score, lab.aux) == (".", 1.5, (L.AuxLabel("up"),))
