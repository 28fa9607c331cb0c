"""HResults-style scoring of recognised against reference label sequences.

The two sequences are aligned by dynamic programming with HResults'
integer penalties (substitution 10, deletion 7, insertion 7; NIST: 4, 3,
3), preferring on ties a hit/substitution, then an insertion, then a
deletion (NIST: deletion, then diagonal, then insertion).  Labels of the
null class (``"???"``) are free to skip on either side.  From the alignment
come H (hits), D, S, I, N = H + D + S, ``%Correct = 100 H / N`` and
``%Accuracy = 100 (H - I) / N``, the sentence-level counts and, with
``-p``, the confusion matrix; :meth:`Scorer.report` prints them as
HResults does.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import numpy as np

from gaitkit.errors import GaitkitError, HTKFormatError
from gaitkit.htk.args import ToolOptions, flag, positional, switch
from gaitkit.htk.config import read_config
from gaitkit.htk.hmmlist import read_hmm_list
from gaitkit.htk.label import find_labels, label_file_name, read_lab, read_mlf

__all__ = ["Counts", "dp_align", "Scorer", "PENALTIES", "NIST_PENALTIES", "HResultsOptions",
           "run"]

#: (substitution, deletion, insertion) penalties of HResults.
PENALTIES = (10, 7, 7)
NIST_PENALTIES = (4, 3, 3)

_DIAG, _VERT, _HOR, _NIL = 0, 1, 2, 3
_WIDTH = 66


@dataclass
class Counts:
    """Hit, deletion, substitution and insertion counts."""
    hits: int = 0
    dels: int = 0
    subs: int = 0
    ins: int = 0

    @property
    def n(self) -> int:
        """N, the number of reference labels scored (H + D + S)."""
        return self.hits + self.dels + self.subs

    @property
    def errors(self) -> int:
        return self.dels + self.subs + self.ins

    def __iadd__(self, other):
        self.hits += other.hits
        self.dels += other.dels
        self.subs += other.subs
        self.ins += other.ins
        return self

    def percent_correct(self) -> float:
        """``100 H / N`` (float32 ratio, as HResults)."""
        return _pct(self.hits, self.n)

    def percent_accuracy(self) -> float:
        """``100 (H - I) / N``."""
        return _pct(self.hits - self.ins, self.n)


def _pct(a, b):
    if b == 0:
        return float("nan")
    return 100.0 * float(np.float32(np.float32(a) / np.float32(b)))


def dp_align(ref, test, *, null_class: str = "???", nist: bool = False):
    """Align a recognised sequence to a reference one.

    Parameters
    ----------
    ref, test : sequence of str
    null_class : str
    nist : bool
        NIST penalties and tie order.

    Returns
    -------
    counts : Counts
    pairs : list of (str or None, str or None)
        The alignment as (reference, recognised) pairs in order; ``None``
        on the side of a deletion or insertion.
    """
    sub_pen, del_pen, ins_pen = NIST_PENALTIES if nist else PENALTIES
    nt, nr = len(test), len(ref)
    # cell = (score, hit, del, sub, ins, dir)
    score = np.zeros((nt + 1, nr + 1), dtype=np.int64)
    cnt = np.zeros((nt + 1, nr + 1, 4), dtype=np.int64)   # hit, del, sub, ins
    dirs = np.full((nt + 1, nr + 1), _NIL, dtype=np.int8)
    for i in range(1, nt + 1):
        score[i, 0], cnt[i, 0] = score[i - 1, 0], cnt[i - 1, 0]
        dirs[i, 0] = _HOR
        if test[i - 1] != null_class:
            score[i, 0] += ins_pen
            cnt[i, 0, 3] += 1
    for j in range(1, nr + 1):
        score[0, j], cnt[0, j] = score[0, j - 1], cnt[0, j - 1]
        dirs[0, j] = _VERT
        if ref[j - 1] != null_class:
            score[0, j] += del_pen
            cnt[0, j, 1] += 1
    for i in range(1, nt + 1):
        tnull = test[i - 1] == null_class
        for j in range(1, nr + 1):
            rnull = ref[j - 1] == null_class
            if rnull and tnull:
                h, d, v = score[i - 1, j], score[i - 1, j - 1], score[i, j - 1]
                if nist:
                    choice = _VERT if (v <= d and v <= h) else (_DIAG if d <= h else _HOR)
                else:
                    choice = _DIAG if (d <= v and d <= h) else (_HOR if h < v else _VERT)
                src = {_DIAG: (i - 1, j - 1), _HOR: (i - 1, j), _VERT: (i, j - 1)}[choice]
                score[i, j], cnt[i, j], dirs[i, j] = score[src], cnt[src], choice
            elif rnull:
                score[i, j], cnt[i, j], dirs[i, j] = score[i, j - 1], cnt[i, j - 1], _VERT
            elif tnull:
                score[i, j], cnt[i, j], dirs[i, j] = score[i - 1, j], cnt[i - 1, j], _HOR
            else:
                h = score[i - 1, j] + ins_pen
                same = ref[j - 1] == test[i - 1]
                d = score[i - 1, j - 1] + (0 if same else sub_pen)
                v = score[i, j - 1] + del_pen
                if nist:
                    choice = _VERT if (v <= d and v <= h) else (_DIAG if d <= h else _HOR)
                else:
                    choice = _DIAG if (d <= h and d <= v) else (_HOR if h < v else _VERT)
                if choice == _DIAG:
                    score[i, j], cnt[i, j] = d, cnt[i - 1, j - 1]
                    cnt[i, j, 0 if same else 2] += 1
                elif choice == _HOR:
                    score[i, j], cnt[i, j] = h, cnt[i - 1, j]
                    cnt[i, j, 3] += 1
                else:
                    score[i, j], cnt[i, j] = v, cnt[i, j - 1]
                    cnt[i, j, 1] += 1
                dirs[i, j] = choice
    pairs = []
    i, j = nt, nr
    while (i, j) != (0, 0) and dirs[i, j] != _NIL:
        d = dirs[i, j]
        if d == _DIAG:
            pairs.append((ref[j - 1], test[i - 1]))
            i, j = i - 1, j - 1
        elif d == _HOR:
            pairs.append((None, test[i - 1]))
            i -= 1
        else:
            pairs.append((ref[j - 1], None))
            j -= 1
    pairs.reverse()
    h, dl, s, ins = (int(v) for v in cnt[nt, nr])
    return Counts(h, dl, s, ins), pairs


def _name_of(path: str) -> str:
    return path.replace("\\", "/").rsplit("/", 1)[-1]


def _bar(title: str, char: str, width: int = _WIDTH) -> str:
    """HResults' ``PrintBar``: `title` centred in a bar of `char`."""
    tlen = len(title) + 2 if title else 0
    k = (width - tlen) // 2
    out = char * k
    if tlen:
        out += f" {title} "
    out += char * (width - (k + tlen) + 1)
    return out


def _clip(text: str, n: int) -> str:
    if text is None:
        return ""
    if len(text) <= n:
        return text
    return ">" + text[len(text) - n + 1:]


@dataclass
class Scorer:
    """Accumulates HResults' statistics over files.

    Parameters
    ----------
    labels : sequence of str
        The label list (HResults' first positional argument), for the
        confusion matrix.
    null_class : str
    equivalences : dict of str to str
        ``-e``: label -> the class it counts as.
    ignore_case : bool
    nist : bool
    confusion : bool
        Collect the confusion matrix (``-p``).
    transcriptions : bool
        Keep the aligned transcriptions of files with errors (``-t``).
    full : bool
        Per-file lines (``-f``).
    """
    labels: list
    null_class: str = "???"
    equivalences: dict = field(default_factory=dict)
    ignore_case: bool = False
    nist: bool = False
    confusion: bool = False
    transcriptions: bool = False
    full: bool = False
    phrase_name: str = "SENT"
    unit_name: str = "WORD"

    def __post_init__(self):
        self.totals = Counts()
        self.n_sent = 0
        self.sent_correct = 0
        self.index = {name: k for k, name in enumerate(self.labels)}
        n = len(self.labels)
        self.con_mat = np.zeros((n, n), dtype=np.int64)
        self.con_del = np.zeros(n, dtype=np.int64)
        self.con_ins = np.zeros(n, dtype=np.int64)
        self.events = []          # ("file", ...) / ("trans", ...), in order

    def _normalise(self, names):
        out = []
        for name in names:
            name = self.equivalences.get(name, name)
            if self.ignore_case:
                name = name.upper()
            out.append(name)
        return out

    def _idx(self, name):
        try:
            return self.index[name]
        except KeyError:
            raise GaitkitError(f"label {name!r} is not in the label list "
                               f"({len(self.labels)} labels)") from None

    def add(self, rec_name: str, ref, test, *, lab_name: str = "") -> Counts:
        """Score one file.

        Parameters
        ----------
        rec_name : str
            The recognised file's name (for ``-f`` and ``-t``).
        ref, test : sequence of str
            Reference and recognised label names.
        lab_name : str
            The reference label file's name (for ``-t``).
        """
        ref, test = self._normalise(ref), self._normalise(test)
        counts, pairs = dp_align(ref, test, null_class=self.null_class, nist=self.nist)
        self.totals += counts
        self.n_sent += 1
        error = counts.errors > 0
        if not error:
            self.sent_correct += 1
        if self.full:
            self.events.append(("file", _name_of(rec_name), counts))
        if self.transcriptions and error:
            self.events.append(("trans", lab_name, rec_name, pairs))
        if self.confusion:
            for r, t in pairs:
                if r == self.null_class or t == self.null_class:
                    continue
                if r is not None and t is not None:
                    self.con_mat[self._idx(r), self._idx(t)] += 1
                elif r is not None:
                    self.con_del[self._idx(r)] += 1
                else:
                    self.con_ins[self._idx(t)] += 1
        return counts

    # -- printing ---------------------------------------------------------------
    def _header(self, ref_id, rec_ids, date):
        lines = [_bar("HTK Results Analysis", "="),
                 f"  Date: {date}",
                 f"  Ref : {_clip(ref_id, 70)}",
                 f"  Rec : {_clip(rec_ids[0] if rec_ids else '', 70)}"]
        lines += [f"      : {_clip(r, 70)}" for r in rec_ids[1:5]]
        return lines

    def report(self, ref_id: str, rec_ids, *, date: str | None = None) -> str:
        """HResults' output (without its command-line and configuration lines).

        Parameters
        ----------
        ref_id : str
            The ``-I`` MLF (or label directory) named in the header.
        rec_ids : sequence of str
            The recognised files named in the header (HResults names up to 5).
        date : str, optional
            The ``Date:`` text (default: now, in C's ``ctime`` format).
        """
        if date is None:
            date = time.strftime("%a %b %d %H:%M:%S %Y", time.localtime())
            # ctime pads the day of the month with a space, not a zero
            parts = date.split(" ")
            parts[2] = f"{int(parts[2]):2d}"
            date = " ".join(parts)
        rec_ids = list(rec_ids)
        out = []
        header_done = False
        for ev in self.events:
            if ev[0] == "file":
                if not header_done:
                    out += self._header(ref_id, rec_ids, date)
                    out.append(_bar("File Results", "-"))
                    header_done = True
                _, name, c = ev
                out.append("%s:  %6.2f(%6.2f)  [H=%4d, D=%3d, S=%3d, I=%3d, N=%3d]" % (
                    name, c.percent_correct(), c.percent_accuracy(),
                    c.hits, c.dels, c.subs, c.ins, c.n))
            else:
                _, lab, rec, pairs = ev
                rline, tline = " LAB: ", " REC: "
                for r, t in pairs:
                    if r == self.null_class or t == self.null_class:
                        continue
                    r, t = r or "", t or ""
                    w = max(len(r), len(t)) + 1
                    rline += r.ljust(w)
                    tline += t.ljust(w)
                out += [f"Aligned transcription: {lab} vs {rec}", rline, tline]
        if not header_done:
            out += self._header(ref_id, rec_ids, date)
        tot = self.totals
        out.append(_bar("Overall Results", "-"))
        sent_pct = _pct(self.sent_correct, self.n_sent)
        out.append("%s: %%Correct=%.2f [H=%d, S=%d, N=%d]" % (
            self.phrase_name, sent_pct, self.sent_correct,
            self.n_sent - self.sent_correct, self.n_sent))
        out.append("%s: %%Corr=%.2f, Acc=%.2f [H=%d, D=%d, S=%d, I=%d, N=%d]" % (
            self.unit_name, tot.percent_correct(), tot.percent_accuracy(),
            tot.hits, tot.dels, tot.subs, tot.ins, tot.n))
        if self.confusion:
            out += self._confusion_lines()
        out.append(_bar("", "="))
        return "\n".join(out) + "\n"

    def _confusion_lines(self, max_len: int = 5):
        names = self.labels
        n = len(names)
        out = [_bar("Confusion Matrix", "-")]
        seen = (self.con_ins + self.con_mat.sum(axis=0)) > 0
        width = min(max((len(s) for s in names), default=0), max_len)
        for c in range(width):
            line = " " * 5
            for j in range(n):
                if seen[j]:
                    s = names[j]
                    line += "  %s " % (s[c] if c < len(s) else " ")
            if c == width - 1:
                line += " Del [ %c / %e]"
            out.append(line)
        nsyms = self.totals.n
        for i in range(n):
            if self.con_del[i] + self.con_mat[i].sum() == 0:
                continue
            line = "%4s " % names[i][:4]
            rowerr = 0
            for j in range(n):
                if not seen[j]:
                    continue
                err = int(self.con_mat[i, j])
                if i != j:
                    rowerr += err
                line += (" %2d " % err) if err < 100 else ("%4d" % err)
            line += "%4d" % self.con_del[i]
            if rowerr > 0:
                hit = int(self.con_mat[i, i])
                correct = 100.0 * float(np.float32(np.float32(hit) / np.float32(hit + rowerr)))
                errprop = 100.0 * float(np.float32(np.float32(rowerr) / np.float32(nsyms)))
                line += " [%4.1f/%3.1f]" % (correct, errprop)
            out.append(line)
        line = "Ins "
        for j in range(n):
            if seen[j]:
                line += "%4d" % self.con_ins[j]
        out.append(line)
        return out


# ---------------------------------------------------------------- the tool

@dataclass(frozen=True, kw_only=True)
class HResultsOptions(ToolOptions):
    """HResults' options: ``hresults [options] labelList recFiles...``.

    Each recognised file (an MLF's entries, or a label file) is matched with
    its reference through ``-I`` / ``-L`` / ``-X`` (HTK's lookup of the rec
    file name with the extension replaced).

    Attributes
    ----------
    mlfs : tuple of str
        ``-I``: reference MLFs.
    label_dir, label_ext : str, optional
        ``-L``, ``-X`` (None: ``lab``).
    equivalences : tuple of (str, str)
        ``-e s t`` pairs: label t counts as s.
    ignore_case, full, nist, confusion, transcriptions : bool
        ``-c``, ``-f`` (per-file results), ``-n`` (NIST alignment), ``-p``
        (confusion matrix), ``-t`` (aligned transcriptions of files with
        errors).
    null_class : str
        ``-z``.
    phrase_name, unit_name : str
        ``-a``, ``-b``: the names printed for sentences and words.
    label_list : str
    rec_files : tuple of str
    """
    TOOL = "HResults"
    USAGE = "gaitkit hresults [options] labelList recFiles..."
    MIN_POSITIONAL = 2
    mlfs: tuple = switch("I", (), repeat=True, help="load a reference master label file")
    label_dir: str | None = switch("L", help="reference label directory")
    label_ext: str | None = switch("X", help="reference label file extension (lab)")
    equivalences: tuple = switch("e", (), types=(str, str), repeat=True,
                                 help="label t is equivalent to s")
    ignore_case: bool = flag("c", "ignore case differences")
    full: bool = flag("f", "enable full (per-file) results")
    nist: bool = flag("n", "use NIST alignment")
    confusion: bool = flag("p", "output the confusion matrix")
    transcriptions: bool = flag("t", "output time-aligned transcriptions")
    null_class: str = switch("z", "???", help="null class name")
    phrase_name: str = switch("a", "SENT", help="sentence-level label (SENT)")
    unit_name: str = switch("b", "WORD", help="unit-level label (WORD)")
    label_list: str = positional()
    rec_files: tuple = positional(rest=True)


def _is_mlf(path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(7) == b"#!MLF!#"
    except OSError as exc:
        raise GaitkitError(f"cannot open {path}: {exc.strerror}") from None


def run(options: HResultsOptions, out=None) -> int:
    """Run HResults: score every recognised file and print the statistics.

    Parameters
    ----------
    options : HResultsOptions
    out : file, optional
        Where the report goes (standard output).

    Returns
    -------
    int
        0.
    """
    out = out or sys.stdout
    try:
        _run(options, out)
    except OSError as exc:
        # a file that cannot be opened is bad input, named like any other
        raise HTKFormatError(f"cannot open: {exc.strerror}", exc.filename) from None
    out.flush()
    return 0


def _run(options, out):
    config = read_config(list(options.configs), tool="HRESULTS")
    if options.echo_command:
        out.write(options.echo_line() + "\n")
    if options.show_config:
        out.write(config.format())
    labels = read_hmm_list(options.label_list)
    equiv = {t: s for s, t in options.equivalences}
    scorer = Scorer(labels, null_class=options.null_class, equivalences=equiv,
                    ignore_case=options.ignore_case, nist=options.nist,
                    confusion=options.confusion, transcriptions=options.transcriptions,
                    full=options.full, phrase_name=options.phrase_name,
                    unit_name=options.unit_name)
    refs = [read_mlf(p) for p in options.mlfs]
    label_dir, label_ext = options.label_dir, options.label_ext or "lab"
    ref_id = (options.mlfs[0] if options.mlfs else None) or label_dir or ""

    def score(rec_name, rec_trans):
        ref = find_labels(rec_name, mlfs=refs, label_dir=label_dir, label_ext=label_ext)
        scorer.add(rec_name, [lab.name for lab in ref.labels],
                   [lab.name for lab in rec_trans.labels],
                   lab_name=label_file_name(rec_name, label_dir=label_dir,
                                            label_ext=label_ext))

    count = 0
    for path in options.rec_files:
        if _is_mlf(path):
            for name, trans in read_mlf(path).immediate().items():
                score(name, trans)
                count += 1
        else:
            score(path, read_lab(path))
            count += 1
    if count == 0:
        out.write("No transcriptions found\n")
    else:
        out.write(scorer.report(ref_id, list(options.rec_files)))
    if options.show_config:
        config.mark_all_seen()
        out.write(config.format())
