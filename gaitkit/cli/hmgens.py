"""``gaitkit hmgens``: HTS's HMGenS, MLPG parameter generation.

``gaitkit hmgens [options] hmmList [dmList] labFiles...``

Switches (as HMGenS's): ``-s`` (durations from a state-level alignment;
then no ``dmList``), ``-N mmf`` (duration models; positional ``dmList``
follows ``hmmList``), ``-c 0`` (generation type: only 0, Cholesky with
state and mixture sequences given), ``-f f`` (frame period in 100 ns,
default 50000 = 5 ms), ``-H mmf`` (repeatable), ``-I mlf`` (repeatable),
``-L dir`` / ``-X ext`` (label directory and extension, default ``lab``),
``-M dir`` (output directory), ``-B`` (binary output), ``-p`` (also write
the pdf sequence ``<ext>_pdf``), and the standard ``-A -C -D -S -T -V``
(``-S`` lists label files).

Configuration (``-C``): ``PDFSTRSIZE``, ``PDFSTRORDER``, ``PDFSTREXT``,
``WINFN``, ``WINDIR``, ``WINEXT``; ``SAVEBINARY``, ``OUTPDF``,
``STATEALIGN`` as in HMGenS.

gaitkit extension: with neither ``-s`` nor ``-N`` the state durations are
the expected durations of the transition matrices (``1 / (1 - a_ii)``) and
the positional arguments are ``hmmList labFiles...``.
"""
from __future__ import annotations

import sys

from gaitkit.cli.htkargs import Switch, htk_command, parse
from gaitkit.errors import UsageError

__all__ = ["hmgens", "run"]

SWITCHES = (
    Switch("s", help="use the state alignment for durations"),
    Switch("c", (int,), low=0, high=2, help="parameter generation type (0 only)"),
    Switch("f", (float,), low=0.0, high=10000000.0, help="frame shift in 100 ns (50000)"),
    Switch("H", (str,), repeat=True, help="load an HMM macro file"),
    Switch("N", (str,), repeat=True, help="load a duration model macro file"),
    Switch("I", (str,), repeat=True, help="load a master label file"),
    Switch("L", (str,), help="label file directory"),
    Switch("X", (str,), help="label file extension (lab)"),
    Switch("M", (str,), help="directory for the generated files"),
    Switch("B", help="write the generated parameters in binary"),
    Switch("p", help="also write the pdf sequences"),
)

USAGE = "gaitkit hmgens [options] hmmList [dmList] labFiles..."


def _model_set_kind(model_set):
    shared = any(model_set.macros.get(k) for k in ("s", "m", "u", "t", "w", "d", "i"))
    return "SHARED" if shared else "PLAIN"


def run(argv, out=None) -> int:
    """Run HMGenS with HTK-style arguments; returns the exit status."""
    from gaitkit.htk.config import read_config
    from gaitkit.htk.label import find_labels, read_mlf
    from gaitkit.htk.mmf import read_mmf
    from gaitkit.htk.hmmlist import read_hmm_list
    from gaitkit.htk.script import read_script
    from gaitkit.synth.hmgens import (DEFAULT_FRAME_PERIOD, generate_files,
                                      pdf_streams_from_config)

    out = out or sys.stdout

    def say(line=""):
        out.write(line + "\n")
        out.flush()

    args = parse("HMGenS", argv, SWITCHES, min_positional=1, usage=USAGE)
    config = read_config(args.configs, tool="HMGENS") if args.configs else None
    if "A" in args:
        say("HMGenS " + " ".join(argv) + " ")
    if "D" in args:
        out.write(config.format() if config is not None
                  else "\nNo HTK Configuration Parameters Set\n\n")
    trace = args.trace
    if config is not None:
        trace = trace or config.get_int("TRACE", 0)
    cfg_bool = (lambda k, d: d if config is None else config.get_bool(k, d))
    binary = "B" in args or cfg_bool("SAVEBINARY", False)
    pdf_output = "p" in args or cfg_bool("OUTPDF", False)
    state_align = "s" in args or cfg_bool("STATEALIGN", False)
    gen_type = args.get("c", 0)
    if gen_type != 0:
        raise UsageError(f"HMGenS: -c {gen_type} (EM-based generation) is not supported; "
                         "gaitkit's HMGenS does -c 0 (state and mixture sequences given)")
    frame_period = int(args.get("f", DEFAULT_FRAME_PERIOD))
    if frame_period <= 0:
        raise UsageError("HMGenS: -f needs a positive frame period")
    if not args.get("H"):
        raise UsageError("HMGenS: no model file given (-H)")

    pos = list(args.positional)
    hmm_names = read_hmm_list(pos.pop(0))
    if state_align:
        durations, dm_list = "alignment", None
    elif args.get("N"):
        if not pos:
            raise UsageError(f"HMGenS: -N needs a duration model list; usage: {USAGE}")
        durations, dm_list = "models", read_hmm_list(pos.pop(0))
    else:
        durations, dm_list = "transitions", None
    labels = list(pos)
    for script in args.scripts:
        labels.extend(e.logical for e in read_script(script))
    if not labels:
        raise UsageError(f"HMGenS: no label files given; usage: {USAGE}")

    model_set = read_mmf(args.get("H"), hmm_list=hmm_names)
    duration_set = read_mmf(args.get("N"), hmm_list=dm_list) if durations == "models" else None
    pdf_streams = pdf_streams_from_config(config, model_set.options.stream_widths)
    if trace & 1:
        say("HGen  ML Generating: Transitions Durations Spaces Mixtures Parameters    ")
        say()
        n_phys = len({id(h) for h in model_set})
        say(f"HMMSet is {_model_set_kind(model_set)}")
        say(f"{len(hmm_names)} Logical/{n_phys} Physical Models Loaded, "
            f"VecSize={model_set.options.vec_size}")
        say(f"{len(args.get('H'))} MMF input files")
        if duration_set is not None:
            say(f"DurationModelSet is {_model_set_kind(duration_set)}")
            say(f"{len(dm_list)} Logical/{len({id(h) for h in duration_set})} Physical Models "
                f"Loaded, VecSize={duration_set.options.vec_size}")
            say(f"{len(args.get('N'))} MMF input files")
        elif durations == "transitions":
            say("State durations from the transition matrices (no -s, no -N)")
        widths = model_set.options.stream_widths
        for p, ps in enumerate(pdf_streams):
            say(f"PdfStream [{p + 1}]:")
            say(f"  #streams: {len(ps.streams)} (vSize={sum(widths[s] for s in ps.streams)})")
            say(f"  #order:   {ps.order}")
            say(f"  file ext: {ps.ext}")
            for d, f in enumerate(ps.window_files):
                say(f"  {d + 1}-th window: {f}")
        say()

    mlfs = [read_mlf(p) for p in args.get("I", [])]
    label_ext = args.get("X", "lab")
    label_dir = args.get("L")

    def utterances():
        for name in labels:
            trans = find_labels(name, mlfs=mlfs, label_dir=label_dir, label_ext=label_ext)
            yield name, trans.labels

    total_lp, total_t = generate_files(
        model_set, utterances(), pdf_streams, out_dir=args.get("M"), durations=durations,
        duration_set=duration_set, frame_period=frame_period, binary=binary,
        pdf_output=pdf_output, log=say if trace & 1 else None,
        log_durations=say if trace & 2 else None)
    if trace & 1:
        say(f"Generation complete - average log prob per frame = {total_lp / total_t:e} "
            f"({total_t} frames)")
    if "D" in args and config is not None:
        out.write(config.format())
    return 0


@htk_command("hmgens", "HMGenS", __doc__)
def hmgens(argv):
    sys.exit(run(argv))
