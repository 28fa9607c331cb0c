"""``gaitkit hresults``: HResults' scoring of recognised label files.

``gaitkit hresults [options] labelList recFiles...``

Each recognised file (an MLF's entries, or label files) is matched with its
reference through ``-I mlf`` / ``-L dir`` / ``-X ext`` (HTK's lookup of the
rec file name with the extension replaced), the label sequences aligned by
dynamic programming, and the statistics printed as HResults prints them.

Switches: ``-I mlf`` (repeatable), ``-L dir``, ``-X ext`` (``lab``),
``-e s t`` (label t counts as s; repeatable), ``-c`` (ignore case), ``-f``
(per-file results), ``-n`` (NIST alignment), ``-p`` (confusion matrix),
``-t`` (aligned transcriptions of files with errors), ``-z s`` (null class
name, ``???``), ``-a s`` / ``-b s`` (the SENT / WORD names), and the
standard ``-A -C -D -S -T -V``.
"""
from __future__ import annotations

import sys

import click

from gaitkit.cli.htkargs import Switch, htk_command, parse
from gaitkit.errors import GaitkitError, HTKFormatError, UsageError

__all__ = ["hresults", "run"]

SWITCHES = (
    Switch("I", (str,), repeat=True, help="load a reference master label file"),
    Switch("L", (str,), help="reference label directory"),
    Switch("X", (str,), help="reference label file extension (lab)"),
    Switch("e", (str, str), repeat=True, help="label t is equivalent to s"),
    Switch("c", help="ignore case differences"),
    Switch("f", help="enable full (per-file) results"),
    Switch("n", help="use NIST alignment"),
    Switch("p", help="output the confusion matrix"),
    Switch("t", help="output time-aligned transcriptions"),
    Switch("z", (str,), help="null class name"),
    Switch("a", (str,), help="sentence-level label (SENT)"),
    Switch("b", (str,), help="unit-level label (WORD)"),
)


def _is_mlf(path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(7) == b"#!MLF!#"
    except OSError as exc:
        raise GaitkitError(f"cannot open {path}: {exc.strerror}") from None


def run(argv) -> int:
    """Run HResults with HTK-style arguments; returns the exit status."""
    from gaitkit.decode.results import Scorer
    from gaitkit.htk.config import read_config
    from gaitkit.htk.label import find_labels, label_file_name, read_lab, read_mlf
    from gaitkit.htk.hmmlist import read_hmm_list

    args = parse("HResults", argv, SWITCHES, min_positional=2,
                 usage="gaitkit hresults [options] labelList recFiles...")
    config = read_config(args.configs, tool="HRESULTS")
    if "A" in args:
        click.echo("HResults " + " ".join(argv) + " ")
    if "D" in args:
        click.echo(config.format(), nl=False)
    list_path, *rec_files = args.positional
    labels = read_hmm_list(list_path)
    equiv = {t: s for s, t in args.get("e", [])}
    scorer = Scorer(labels, null_class=args.get("z", "???"), equivalences=equiv,
                    ignore_case="c" in args, nist="n" in args, confusion="p" in args,
                    transcriptions="t" in args, full="f" in args,
                    phrase_name=args.get("a", "SENT"), unit_name=args.get("b", "WORD"))
    refs = [read_mlf(p) for p in args.get("I", [])]
    label_dir, label_ext = args.get("L"), args.get("X", "lab")
    ref_id = args.get("I", [None])[0] or label_dir or ""

    def score(rec_name, rec_trans):
        ref = find_labels(rec_name, mlfs=refs, label_dir=label_dir, label_ext=label_ext)
        scorer.add(rec_name, [lab.name for lab in ref.labels],
                   [lab.name for lab in rec_trans.labels],
                   lab_name=label_file_name(rec_name, label_dir=label_dir,
                                            label_ext=label_ext))

    count = 0
    for path in rec_files:
        if _is_mlf(path):
            for name, trans in read_mlf(path).immediate().items():
                score(name, trans)
                count += 1
        else:
            score(path, read_lab(path))
            count += 1
    if count == 0:
        click.echo("No transcriptions found")
    else:
        click.echo(scorer.report(ref_id, rec_files), nl=False)
    if "D" in args:
        config.mark_all_seen()
        click.echo(config.format(), nl=False)
    return 0


@htk_command("hresults", "HResults", __doc__)
def hresults(argv):
    if not argv:
        raise UsageError("HResults: no arguments")
    try:
        status = run(argv)
    except OSError as exc:
        # a file that cannot be opened is bad input, named like any other
        raise HTKFormatError(f"cannot open: {exc.strerror}", exc.filename) from None
    sys.exit(status)
