"""Comparison of gaitkit's trainer outputs with HTK's files (parity tests)."""
from __future__ import annotations

import io
import os
import re
from contextlib import contextmanager

import numpy as np

from gaitkit.htk.mmf import read_mmf


@contextmanager
def cwd(path):
    old = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


def run_tool(run, root, argv):
    """Run a CLI mirror's `run_*` function from `root`; return its trace text."""
    out = io.StringIO()
    with cwd(root):
        run(argv, out=out)
    return out.getvalue()


def global_std(root, flavour):
    """Per-dimension global standard deviation (HCompV's variance)."""
    proto = read_mmf([os.path.join(root, flavour, "hcompv", "proto")])
    g = next(iter(proto)).states[0].gaussian
    return np.sqrt(np.diag(g.covariance()))


def model_errors(ours, theirs, sd):
    """Max errors between two model sets: transitions (abs), means (in units of
    the global std), variances/covariances (relative; full: scaled by
    sqrt(S_ii S_jj))."""
    err = {"trans": 0.0, "mean": 0.0, "var": 0.0}
    for name in theirs.hmms:
        a, b = ours[name], theirs[name]
        err["trans"] = max(err["trans"], float(np.max(np.abs(a.trans_mat - b.trans_mat))))
        for sa, sb in zip(a.states, b.states):
            ga, gb = sa.gaussian, sb.gaussian
            err["mean"] = max(err["mean"], float(np.max(np.abs(ga.mean - gb.mean) / sd)))
            if gb.is_full:
                ca, cb = ga.covariance(), gb.covariance()
                s = np.sqrt(np.diag(cb))
                err["var"] = max(err["var"], float(np.max(np.abs(ca - cb) / np.outer(s, s))))
            else:
                err["var"] = max(err["var"], float(np.max(np.abs(ga.variance - gb.variance)
                                                          / gb.variance)))
    return err


_AVG = re.compile(r"average log prob per frame = (\S+)")
_UTT = re.compile(r"Utterance prob per frame = (\S+)")


def herest_log_probs(text):
    """(per-utterance values, overall value) from a HERest trace."""
    return [float(v) for v in _UTT.findall(text)], float(_AVG.search(text).group(1))


def iteration_log_probs(text):
    """Per-iteration averages from an HInit ("Average LogP") or HRest trace."""
    return [float(v) for v in re.findall(r"(?:Average LogP =|Ave LogProb at iter \d+ =)\s*(\S+)",
                                         text)]

