"""Peak memory of reading master label files, as a multiple of the file size.

Usage: python tools/bench_mlf_memory.py [--mb N]

Writes three MLFs of about N MB (default 50) to a temporary folder and
reads each with :func:`gaitkit.htk.label.read_mlf` under
:mod:`tracemalloc`, printing the peak of Python allocations over the
file's size and the time taken:

* ``single line``: the whole body of one entry on one line (the line ends
  were lost): ``0 1 a 1 2 b ...``.  HTK stops at the fifth token; so
  must gaitkit, without tokenising the rest of the 50 MB line first.
* ``long names``: one label line per entry whose name is 1 MB long.
* ``typical``: entries of 40 state-level labels (``t0 t1 L[2] -123.4 L``),
  what HVite writes; here the parsed objects themselves dominate.
"""
import argparse
import os
import tempfile
import time
import tracemalloc

from gaitkit.errors import HTKFormatError
from gaitkit.htk.label import read_mlf


def _single_line(mb):
    labels = []
    size, i = 0, 0
    while size < mb * 1_000_000:
        item = f"{i * 333333} {(i + 1) * 333333} lab{i}"
        labels.append(item)
        size += len(item) + 1
        i += 1
    return '#!MLF!#\n"*/take.lab"\n' + " ".join(labels) + "\n.\n"


def _long_names(mb):
    name = "x" * 1_000_000
    return "#!MLF!#\n" + "".join(f'"*/take{i}.lab"\n0 333333 {name}\n.\n' for i in range(mb))


def _typical(mb):
    entry = []
    for k in range(40):
        entry.append(f"{k * 333333} {(k + 1) * 333333} L[{k % 5 + 2}] -{123.4 + k:.6f}"
                     + (" L" if k % 5 == 0 else ""))
    body = "\n".join(entry) + "\n.\n"
    n = max(1, mb * 1_000_000 // (len(body) + 20))
    return "#!MLF!#\n" + "".join(f'"*/take{i:06d}.rec"\n{body}' for i in range(n))


def measure(path):
    size = os.path.getsize(path)
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        read_mlf(path)
        outcome = "read"
    except HTKFormatError as exc:
        outcome = f"refused: {exc.message[:60]}"
    seconds = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return size, peak, seconds, outcome


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mb", type=int, default=50, help="size of each MLF, MB (default 50)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for name, make in (("single line", _single_line), ("long names", _long_names),
                           ("typical", _typical)):
            path = os.path.join(tmp, name.replace(" ", "_") + ".mlf")
            with open(path, "w", encoding="ascii") as f:
                f.write(make(args.mb))
            size, peak, seconds, outcome = measure(path)
            print(f"{name:12s} {size / 1e6:6.1f} MB: peak {peak / 1e6:7.1f} MB = "
                  f"{peak / size:5.2f} x the file, {seconds:6.2f} s ({outcome})")
            os.unlink(path)


if __name__ == "__main__":
    main()
