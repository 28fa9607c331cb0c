"""HVite parity figures: gaitkit hvite against the HTK reference MLFs.

For each reference run (diag / full models; steps, states, forced-aligned
states; the HTS 36-dim alignment when ../shared is present) prints whether
label sequences, boundaries and state alignments are identical, and the
largest score difference per frame (|score - HTK score| / frames of the
segment) and in absolute terms, for HVite's float32 output probabilities
(what ``gaitkit hvite`` uses) and for the library's float64 default.

Run from the project root::

    python tools/hvite_parity.py
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "fixtures" / "decode"
SHARED_HTK = ROOT.parent / "shared" / "fixtures" / "htk"
P = 333333
MODELS = {"diag": "diag/hmm4/hmmdefs", "full": "full/hmm3/hmmdefs"}
RUNS = {
    "steps": (["-w", "lists/wdnet"], False),
    "states": (["-f", "-w", "lists/wdnet"], True),
    "align_states": (["-a", "-f", "-I", "labels/test_ref.mlf"], True),
}


def compare(ours, theirs):
    from gaitkit.htk.label import read_mlf
    a, b = read_mlf(ours).immediate(), read_mlf(theirs).immediate()
    same = list(a) == list(b)
    per_frame = absolute = 0.0
    for name in a:
        la, lb = a[name].labels, b.get(name, None)
        if lb is None:
            same = False
            continue
        lb = lb.labels
        same &= [(x.start, x.end, x.name, [y.name for y in x.aux]) for x in la] == \
                [(x.start, x.end, x.name, [y.name for y in x.aux]) for x in lb]
        for x, y in zip(la, lb):
            d = abs(x.score - y.score)
            absolute = max(absolute, d)
            per_frame = max(per_frame, d / max(1, round((x.end - x.start) / P)))
    return same, per_frame, absolute


def float64_run(mmf, args, states, out):
    """The library path with float64 output probabilities."""
    from gaitkit.decode import network as netmod
    from gaitkit.decode.viterbi import decode, transcription_labels
    from gaitkit.htk.label import Transcription, find_labels, write_mlf
    from gaitkit.htk.mmf import read_mmf
    from gaitkit.htk.dictionary import read_dict
    from gaitkit.htk.lattice import read_lattice
    from gaitkit.htk.param import read_param
    ms = read_mmf(mmf, hmm_list=["L", "R"])
    dictionary = read_dict("lists/dict")
    net = None if "-a" in args else netmod.from_lattice(read_lattice("lists/wdnet"),
                                                        dictionary, ms)
    entries = {}
    for path in Path("lists/test.scp").read_text().split():
        n = net
        if n is None:
            words = [lab.name for lab in find_labels(path, mlfs=["labels/test_ref.mlf"]).labels]
            n = netmod.linear(words, dictionary, ms)
        al = decode(n, read_param(path).data)
        entries[path[:path.rfind(".")] + ".rec"] = Transcription.from_labels(
            transcription_labels(al, P, states=states))
    write_mlf(out, entries)


def main():
    from click.testing import CliRunner
    from gaitkit.cli.hvite import hvite
    print(f"{'models':<6s} {'run':<13s} {'arithmetic':<10s} {'identical':>9s} "
          f"{'max diff/frame':>15s} {'max |diff|':>11s}")
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        try:
            os.chdir(FIXTURES)
            for flavour, mmf in MODELS.items():
                for kind, (args, states) in RUNS.items():
                    ref = Path(flavour) / "hvite" / f"{kind}.mlf"
                    out = Path(tmp) / f"{flavour}_{kind}.mlf"
                    r = CliRunner().invoke(hvite, ["-H", mmf, "-S", "lists/test.scp", "-i",
                                                   str(out), *args, "lists/dict",
                                                   "lists/models.list"])
                    if r.exit_code != 0:
                        raise SystemExit(r.output)
                    same, pf, ab = compare(out, ref)
                    print(f"{flavour:<6s} {kind:<13s} {'htk f32':<10s} {str(same):>9s} "
                          f"{pf:15.2e} {ab:11.2e}")
                    out64 = Path(tmp) / f"{flavour}_{kind}_64.mlf"
                    float64_run(mmf, args, states, out64)
                    same, pf, ab = compare(out64, ref)
                    print(f"{flavour:<6s} {kind:<13s} {'float64':<10s} {str(same):>9s} "
                          f"{pf:15.2e} {ab:11.2e}")
            if SHARED_HTK.is_dir():
                os.chdir(SHARED_HTK)
                out = Path(tmp) / "hts.mlf"
                r = CliRunner().invoke(hvite, ["-a", "-f", "-H", "hts/hmm2/hmmdefs", "-S",
                                               "hts/test.scp", "-I", "labels/test_ref.mlf",
                                               "-i", str(out), "lists/dict",
                                               "lists/models.list"])
                if r.exit_code != 0:
                    raise SystemExit(r.output)
                same, pf, ab = compare(out, "hts/align/states.mlf")
                print(f"{'hts':<6s} {'align_states':<13s} {'htk f32':<10s} {str(same):>9s} "
                      f"{pf:15.2e} {ab:11.2e}")
        finally:
            os.chdir(cwd)


if __name__ == "__main__":
    main()
