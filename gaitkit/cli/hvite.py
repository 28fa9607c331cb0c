"""``gaitkit hvite``: HVite's Viterbi recognition and forced alignment.

``gaitkit hvite [options] dictFile hmmList dataFiles...``

Switches (as HVite's): ``-H mmf`` (repeatable), ``-S scp``, ``-w wdnet``
(recognise with a word network), ``-a`` (align to the label files found
through ``-I mlf`` / ``-L dir`` / ``-X ext``), ``-i mlf`` (write an MLF),
``-l dir`` (label output directory), ``-y ext`` (output extension,
``rec``), ``-f`` (state-level output), ``-m`` (model-level output),
``-o NSCTWM`` (output formatting), ``-t f [i l]`` (beam), ``-p f`` (word
insertion log penalty), ``-s f`` (word-network score scale), and the
standard ``-A -C -D -S -T -V``.

Output is HVite's: entries named after the data files with the extension
replaced (``"param/USER_D_A/<take>.rec"``), lines ``start end label
score``; with ``-f`` one line per state (``L[2]``) with the word on the
first state of each word.
"""
from __future__ import annotations

import sys

import click

from gaitkit.cli.htkargs import Switch, htk_command, parse
from gaitkit.errors import ConvergenceError, GaitkitError, HTKFormatError, UsageError

__all__ = ["hvite", "run"]

SWITCHES = (
    Switch("H", (str,), repeat=True, help="load an HMM macro file"),
    Switch("w", (str,), help="recognise with this word network"),
    Switch("a", help="align to the label files"),
    Switch("I", (str,), repeat=True, help="load a master label file"),
    Switch("L", (str,), help="input label file directory"),
    Switch("X", (str,), help="input label file extension (lab)"),
    Switch("i", (str,), help="write the transcriptions to this MLF"),
    Switch("l", (str,), help="directory to store label files"),
    Switch("y", (str,), help="output label file extension (rec)"),
    Switch("f", help="output the full state alignment"),
    Switch("m", help="output the model alignment"),
    Switch("o", (str,), help="output label formatting NSCTWM"),
    Switch("t", (float, float, float), min_values=1, low=0.0, help="beam threshold"),
    Switch("p", (float,), low=-1000.0, high=1000.0, help="word insertion log penalty"),
    Switch("s", (float,), low=0.0, high=1000.0, help="word network score scale"),
)

_FORMAT_LETTERS = set("NSCTWMX")


def _echo(text=""):
    click.echo(text)


def run(argv) -> int:
    """Run HVite with HTK-style arguments; returns the exit status."""
    from gaitkit.decode import network as netmod
    from gaitkit.decode.viterbi import StateScorer, decode, transcription_labels
    from gaitkit.htk.config import read_config
    from gaitkit.htk.label import Transcription, find_labels, label_file_name, write_lab, \
        write_mlf
    from gaitkit.htk.mmf import read_mmf
    from gaitkit.htk.dictionary import read_dict
    from gaitkit.htk.hmmlist import read_hmm_list
    from gaitkit.htk.lattice import read_lattice
    from gaitkit.htk import param as P
    from gaitkit.htk.deltas import convert_kind
    from gaitkit.htk.param import read_param
    from gaitkit.htk.script import read_script

    args = parse("HVite", argv, SWITCHES, min_positional=2,
                 usage="gaitkit hvite [options] dictFile hmmList dataFiles...")
    if "a" in args and "w" in args:
        raise UsageError("HVite: -a (align to labels) and -w (word network) exclude each other")
    if "a" not in args and "w" not in args:
        raise UsageError("HVite: give a word network with -w, or -a to align to label files")
    if not args.get("H"):
        raise UsageError("HVite: no model file given (-H)")
    fmt = args.get("o", "")
    bad = set(fmt) - _FORMAT_LETTERS
    if bad:
        raise UsageError(f"HVite: -o {fmt}: unknown formatting letter(s) "
                         f"{''.join(sorted(bad))} (HVite takes N S C T W M X)")
    # -t f [i l]: beam f; when no path survives, HVite tries again with the
    # beam widened by i, up to l
    beam = args.get("t")
    beam_inc, beam_lim = 0.0, None
    if isinstance(beam, tuple):
        if len(beam) == 3:
            beam_inc, beam_lim = float(beam[1]), float(beam[2])
        elif len(beam) == 2:
            raise UsageError("HVite: -t takes 1 or 3 values (f [i l])")
        beam = beam[0]
    beam = None if not beam else float(beam)
    if beam is None or beam_lim is None or beam_lim < beam + beam_inc:
        beam_inc, beam_lim = 0.0, beam
    penalty = float(args.get("p", 0.0))
    lm_scale = float(args.get("s", 1.0))
    trace = args.trace

    config = read_config(args.configs, tool="HVITE")
    if "A" in args:
        _echo("HVite " + " ".join(argv) + " ")
    if "D" in args:
        click.echo(config.format(), nl=False)

    dict_path, list_path, *data_files = args.positional
    hmm_names = read_hmm_list(list_path)
    model_set = read_mmf(args.get("H"), hmm_list=hmm_names)
    dictionary = read_dict(dict_path)
    if trace & 1:
        n_phys = len({id(h) for h in model_set})
        _echo(f"Read {n_phys} physical / {len(hmm_names)} logical HMMs")

    entries = []
    for script in args.scripts:
        for e in read_script(script):
            entries.append((e.logical, e.physical, e.start, e.end))
    entries += [(f, f, None, None) for f in data_files]
    if not entries:
        raise UsageError("HVite: no data files given (positional or -S)")

    def scaled(graph):
        arcs = []
        for s, e, lp in graph.arcs:
            lp = lm_scale * lp
            if graph.words[e] is not None:
                lp += penalty
            arcs.append((s, e, lp))
        graph.arcs = arcs
        return graph

    network = None
    if "w" in args:
        lattice = read_lattice(args.get("w"))
        graph = netmod.word_graph_from_lattice(lattice)
        if trace & 1:
            _echo(f"Read lattice with {len(graph.words)} nodes / {len(graph.arcs)} arcs")
        network = netmod.build(scaled(graph), dictionary, model_set)
        if trace & 1:
            nodes, links = _hnet_size(graph, dictionary)
            _echo(f"Created network with {nodes} nodes / {links} links")
    elif trace & 1:
        _echo("Label file will be used to align each file")

    scorer = None
    out_entries = {}
    out_ext = args.get("y", "rec")
    label_dir = args.get("l")
    vec_size = model_set.options.vec_size
    storage = P.HASCOMPX | P.HASCRCC
    target_kind = None
    if model_set.options.parm_kind:
        target_kind = P.parse_kind(model_set.options.parm_kind) & ~storage
    delta_window = config.get_int("DELTAWINDOW", 2)
    acc_window = config.get_int("ACCWINDOW", 2)
    for logical, physical, start, end in entries:
        param = read_param(physical)
        data = param.data
        if target_kind is not None and (param.parm_kind & ~storage) != target_kind:
            # as HParm: the models' kind is the target; differentials are
            # added (or dropped) with the configured windows
            try:
                data, _ = convert_kind(data, param.parm_kind, target_kind,
                                       delta_window=delta_window, acc_window=acc_window)
            except ValueError as exc:
                raise GaitkitError(f"{physical}: cannot convert {param.kind_name} to the "
                                   f"models' {model_set.options.parm_kind}: {exc}") from None
        if start is not None or end is not None:
            data = data[(start or 0):(None if end is None else end + 1)]
        if data.ndim != 2 or data.shape[1] != vec_size:
            raise GaitkitError(f"{physical}: frames have {data.shape[1]} values, the models "
                               f"{vec_size}")
        if "a" in args:
            if trace & 1:
                _echo(f"Aligning File: {logical}")
            trans = find_labels(logical, mlfs=args.get("I", []), label_dir=args.get("L"),
                                label_ext=args.get("X", "lab"))
            words = [lab.name for lab in trans.labels]
            n = len(words)
            graph = netmod.WordGraph([None] + words + [None],
                                     [(k, k + 1, 0.0) for k in range(n + 1)], 0, n + 1)
            net = netmod.build(scaled(graph), dictionary, model_set)
            if trace & 1:
                _echo(f"Created lattice with {n} nodes / {max(n - 1, 0)} arcs from label file")
        else:
            if trace & 1:
                _echo(f"File: {logical}")
            net = network
        if scorer is None or scorer[0] is not net.pdfs:
            # HTK's float32 output probabilities where gaitkit emulates them
            # (scores then match HVite's to ~1e-4 per frame), else float64
            widths = model_set.options.stream_widths
            try:
                state_scorer = StateScorer(net.pdfs, widths, arithmetic="htk")
            except GaitkitError:
                state_scorer = StateScorer(net.pdfs, widths)
            scorer = (net.pdfs, state_scorer)
        b = beam
        alignment = None
        while alignment is None:
            try:
                alignment = decode(net, data, beam=b, scorer=scorer[1])
            except ConvergenceError:
                if b is None or beam_inc <= 0 or b + beam_inc > beam_lim:
                    break
                b += beam_inc
                if trace & 1:
                    _echo(f"Retrying with beam {b:.1f}")
        if alignment is None:
            # as HVite: a warning, no transcription for this file, go on
            click.echo(f"WARNING: HVite: no tokens survived to the end of the network "
                       f"for {logical} (beam {b:g}); no transcription written", err=True)
            continue
        labels = transcription_labels(
            alignment, param.samp_period, states="f" in args, models="m" in args,
            norm_scores="N" in fmt, kill_scores="S" in fmt, centre_times="C" in fmt,
            kill_times="T" in fmt, kill_words="W" in fmt, kill_models="M" in fmt)
        if trace & 1:
            words = " ".join(alignment.words())
            T = alignment.n_frames
            lm = float(alignment.frame_lm.sum())
            ac = alignment.log_score - lm
            _echo(f"{words}  ==  [{T} frames] {alignment.log_score / T:.4f} "
                  f"[Ac={ac:.1f} LM={lm:.1f}] (Act={alignment.n_active:.1f})")
        name = label_file_name(logical, label_dir=label_dir, label_ext=out_ext)
        trans = Transcription.from_labels(labels)
        if "i" in args:
            out_entries[name] = trans
        else:
            write_lab(name, trans)
    if "i" in args:
        write_mlf(args.get("i"), out_entries)
    if "D" in args:
        config.mark_all_seen()
        click.echo(config.format(), nl=False)
    return 0


def _hnet_size(graph, dictionary):
    """Node and link counts of the network HNet would build (for the -T 1 line).

    HNet makes one node per model of every pronunciation, one word-end node
    per word and per ``!NULL``, plus an entry and an exit node; links join
    the models of a pronunciation and its last model to the word end,
    every lattice arc to each pronunciation of the word it enters, and the
    entry and exit.
    """
    n_prons = [1 if w is None else len(dictionary.get(w, ())) for w in graph.words]
    nodes = 2 + sum(1 if w is None else sum(len(p) for p in dictionary.get(w, ())) + 1
                    for w in graph.words)
    links = 2 + sum(n_prons[e] for _, e, _ in graph.arcs) + sum(
        sum(len(p) for p in dictionary.get(w, ())) for w in graph.words if w is not None)
    return nodes, links


def _run_checked(argv):
    try:
        return run(argv)
    except OSError as exc:
        # a file that cannot be opened is bad input, named like any other
        raise HTKFormatError(f"cannot open: {exc.strerror}", exc.filename) from None


@htk_command("hvite", "HVite", __doc__)
def hvite(argv):
    sys.exit(_run_checked(argv))
