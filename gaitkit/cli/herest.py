"""``gaitkit herest``: HERest's command line over :mod:`gaitkit.train.herest`.

Usage: ``gaitkit herest [options] hmmList dataFiles...`` (or, with ``-p 0``,
``hmmList accFiles...``).  Switches as HERest: ``-c f`` forward-pass beam and
Gaussian-occupancy threshold (statistics where ``log gamma > -f``; 10), ``-m N`` minimum examples (3), ``-p N`` parallel mode
(N > 0: write the accumulators of this shard to ``-M``/HER<N>.acc and stop;
0: merge the accumulator files given and update), ``-s f`` statistics
file, ``-t f [i l]`` backward beam, ``-u tmvw`` what to update, ``-v f``
minimum variance (also turns variance flooring on), ``-w f`` (accepted;
single-Gaussian states have no weights), ``-B`` binary output, ``-H``
model files, ``-I`` MLFs, ``-L`` label directory, ``-X`` label extension,
``-M`` output directory, and the standard ``-A -C -D -S -T``.
"""
from __future__ import annotations

import math
import os
import warnings

import numpy as np

from gaitkit.cli._trainio import UPDATE_FLAGS, LabelSource, MacroFiles, Session, \
    check_out_dir, data_files, file_switches, frames_of
from gaitkit.cli.htkargs import Switch, htk_command, parse
from gaitkit.errors import GaitkitError, GaitkitWarning, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk.hmmlist import read_hmm_list
from gaitkit.train.herest import MIN_LOG_FWD, PreparedSet, \
    accumulate_utterance, reestimate
from gaitkit.train.stats import Accumulators, parse_update_flags

__all__ = ["herest", "run_herest", "SWITCHES", "format_stats"]

SWITCHES = (
    *file_switches(model_help="load model file"),
    Switch("c", (float,), low=0.0, high=1000.0, help="forward-pass pruning threshold (10)"),
    Switch("m", (int,), low=0, high=1000, help="minimum examples to update a model (3)"),
    Switch("p", (int,), low=0, high=500, help="parallel mode: shard number, 0 = merge"),
    Switch("s", (str,), help="write state occupation statistics"),
    Switch("t", (float, float, float), min_values=1, low=0.0, help="pruning f [i l]"),
    UPDATE_FLAGS,
    Switch("v", (float,), low=0.0, high=10.0, help="minimum variance"),
    Switch("w", (float,), low=0.0, high=10000.0, help="mixture weight floor"),
)

_FLAG_NAMES = (("t", "Transitions"), ("m", "Means"), ("v", "Variances"),
               ("w", "MixWeights"))


def format_stats(model_set, acc) -> str:
    """HERest's ``-s`` file: index, name, occurrences, each state's occupancy."""
    lines = []
    for k, hmm in enumerate(model_set, start=1):
        st = acc.models[hmm.name]
        occ = "".join(f" {np.float32(v):10f}" for v in st.occ)
        lines.append(f"{k:4d} {chr(34) + hmm.name + chr(34):>14s} {st.occurrences:4d} {occ}")
    return "\n".join(lines) + "\n"


def run_herest(argv, out=None) -> int:
    """Run HERest with HTK's command line `argv` (without the tool name)."""
    args = parse("HERest", argv, SWITCHES, min_positional=1,
                 usage="herest [options] hmmList dataFiles...")
    sess = Session("HERest", args, out)
    flags = parse_update_flags(args.get("u", "tmvw"), "HERest") if "u" in args \
        else frozenset("tmvw")
    out_dir = check_out_dir(args, "HERest")
    hmm_list = read_hmm_list(args.positional[0])
    if not args.get("H"):
        raise UsageError("HERest: no model files (-H)")
    files = MacroFiles(args.get("H"), hmm_list)
    ms = files.model_set
    files.check_covariances("HERest")
    apply_vfloor = sess.get_bool("APPLYVFLOOR", False) or "v" in args
    min_var = args.get("v")
    floor = ms.var_floor(1)
    if floor is None and min_var is not None:
        floor = np.full(ms.options.vec_size, float(min_var))
    var_floor = floor if apply_vfloor else None
    beam = args.get("t")
    if beam is not None and not isinstance(beam, tuple):
        beam = (beam,)
    if beam is not None:
        beam = (beam + (0.0, beam[0]))[:3] if len(beam) == 1 else beam
        if len(beam) == 2:
            raise UsageError("HERest: -t takes f or f i l")
    min_fwd = args.get("c", MIN_LOG_FWD)
    parallel = args.get("p")

    if sess.trace:
        sess.say("HMM:")
        upd = "".join(f"{name} " for k, name in _FLAG_NAMES
                      if k in flags and (k != "w" or _has_mixtures(ms)))
        sess.say(f"HERest  ML Updating: {upd}")
        sess.say(" System is PLAIN")
        sess.say(f"{len(ms.hmms)} Logical/{len(ms.hmms)} Physical Models Loaded, "
                 f"VecSize={ms.options.vec_size}")
        sess.say(f"{len(files.paths)} MMF input files")
        sess.say("")
        if beam is None:
            sess.say("Pruning-Off")
        else:
            sess.say(f"Pruning-On[{beam[0]:.1f} {beam[1]:.1f} {beam[2]:.1f}]")
        sess.say("")

    if parallel == 0:
        from gaitkit.htk.script import read_script
        accs = list(args.positional[1:])
        for path in args.scripts:
            accs += [e.physical for e in read_script(path)]
        if not accs:
            raise UsageError("HERest: -p 0 needs accumulator files")
        acc = None
        for path in accs:
            part = Accumulators.load(path)
            acc = part if acc is None else acc + part
            if sess.trace:
                sess.say(f" Loading accumulators from {path}")
        if list(acc.models) != list(ms.hmms):
            raise GaitkitError("HERest: the accumulators are of models "
                               f"{list(acc.models)}, the model list has {list(ms.hmms)}")
        for name, st in acc.models.items():
            ref = np.stack([s.gaussian.mean for s in ms.hmms[name].states])
            if not np.allclose(st.ref_mean, ref, rtol=0, atol=0):
                raise GaitkitError(f"HERest: accumulators of {name!r} were collected with "
                                   "other models than the -H files given")
    else:
        entries = data_files(args, first_positional=1)
        if not entries:
            raise UsageError("HERest: no data files (-S or arguments)")
        labels = LabelSource(args)
        prepared = PreparedSet(ms)
        acc = Accumulators.zeros(ms)
        for entry in entries:
            frames, samp_period = frames_of(entry)
            tr = labels.transcription(entry)
            names = [lab.name for lab in tr.labels]
            missing = sorted({n for n in names if n not in ms})
            if missing:
                raise GaitkitError(f"HERest: {entry.logical}: label(s) {', '.join(missing)} "
                                   "have no model")
            if frames.shape[1] != ms.options.vec_size:
                raise GaitkitError(f"HERest: {entry.physical} has {frames.shape[1]} dims, "
                                   f"the models {ms.options.vec_size}")
            res = accumulate_utterance(acc, prepared, frames, names, beam=beam,
                                       min_log_fwd=min_fwd, min_log_occ=-min_fwd)
            if sess.trace:
                lab_name = os.path.splitext(os.path.basename(entry.logical))[0] + "." + \
                    (args.get("X") or "lab")
                sess.say(f" Processing Data: {os.path.basename(entry.logical)}; "
                         f"Label {lab_name}")
                if res.skipped:
                    sess.say(f" Utterance skipped: no path (beam {beam})")
                else:
                    sess.say(f" Utterance prob per frame = {res.log_prob / res.n_frames:e}")
            if res.skipped:
                warnings.warn(f"HERest: {entry.logical}: no path through the labels; "
                              "file skipped", GaitkitWarning, stacklevel=2)
        if parallel is not None:
            target = os.path.join(out_dir or ".", f"HER{parallel}.acc")
            acc.save(target)
            if sess.trace:
                sess.say(f"Saving accumulators to {target}")
            sess.finish()
            return 0

    report = reestimate(ms, acc, flags=flags, min_examples=args.get("m", 3),
                        var_floor=var_floor)
    index = {name: k for k, name in enumerate(ms.hmms, start=1)}
    for name, n in report.copied:
        warnings.warn(f"HERest: UpdateModels: {name}[{index[name]}] copied: only {n} egs",
                      GaitkitWarning, stacklevel=2)
    if report.floored_elements and sess.trace:
        sess.say(f"Total {report.floored_elements} floored variance elements in "
                 f"{report.floored_mixes} different mixes")
    if "s" in args:
        with atomic_write(args.get("s"), "w") as f:
            f.write(format_stats(ms, acc))
    if sess.trace:
        sess.say(f"Saving hmm's to dir {out_dir if out_dir else 'Current'}")
    files.save(out_dir, binary="B" in args)
    if sess.trace:
        avg = acc.log_prob / acc.n_frames if acc.n_frames else -math.inf
        sess.say(f"Reestimation complete - average log prob per frame = {avg:e}")
        sess.say(f"     - total frames seen          = {float(acc.n_frames):e}")
    sess.finish()
    return 0


def _has_mixtures(ms):
    return any(len(st.streams[0].mixtures) > 1 for h in ms for st in h.states)


@htk_command("herest", "HERest", __doc__)
def herest(argv):
    run_herest(argv)
