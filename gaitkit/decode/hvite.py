"""HVite: Viterbi recognition with a word network, and forced alignment to labels.

:func:`run` is the whole tool: the models, dictionary and network are read
once; each data file is converted to the models' parameter kind (as HParm:
differentials added or dropped with the configured windows), decoded
(recognition with the ``-w`` network, or alignment with a network built
from the file's own labels), retried with a wider beam when no path
survives (``-t f i l``), and its transcription written (a label file, or
an entry of the ``-i`` MLF).  Output is HVite's: entries named after the
data files with the extension replaced (``"param/USER_D_A/<take>.rec"``),
lines ``start end label score``; with ``-f`` one line per state (``L[2]``)
with the word on the first state of each word.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np

from gaitkit.decode import network as netmod
from gaitkit.decode.viterbi import StateScorer, decode, transcription_labels
from gaitkit.errors import ConvergenceError, GaitkitError, HTKFormatError, UsageError
from gaitkit.htk import param as P
from gaitkit.htk.args import ToolOptions, beam_triple, beam_values, flag, positional, switch
from gaitkit.htk.config import read_config
from gaitkit.htk.deltas import convert_kind
from gaitkit.htk.dictionary import read_dict
from gaitkit.htk.hmmlist import read_hmm_list
from gaitkit.htk.label import Transcription, find_labels, label_file_name, write_lab, \
    write_mlf
from gaitkit.htk.lattice import read_lattice
from gaitkit.htk.mmf import read_mmf
from gaitkit.htk.param import read_param
from gaitkit.htk.script import read_script

__all__ = ["HViteOptions", "run", "FORMAT_LETTERS"]

#: HVite's ``-o`` output formatting letters.
FORMAT_LETTERS = frozenset("NSCTWMX")


def _format_letters(value, tool):
    bad = set(value) - FORMAT_LETTERS
    if bad:
        raise UsageError(f"{tool}: -o {value}: unknown formatting letter(s) "
                         f"{''.join(sorted(bad))} (HVite takes N S C T W M X)")
    return value


@dataclass(frozen=True, kw_only=True)
class HViteOptions(ToolOptions):
    """HVite's options: ``hvite [options] dictFile hmmList dataFiles...``.

    Attributes
    ----------
    macro_files : tuple of str
        ``-H`` model files.
    word_network : str, optional
        ``-w``: recognise with this word network (SLF).
    align : bool
        ``-a``: align each file to its labels (``-I -L -X``) instead.
    mlfs, label_dir, label_ext
        ``-I``, ``-L``, ``-X`` (None: ``lab``): where the labels of ``-a`` are.
    out_mlf : str, optional
        ``-i``: write the transcriptions into this MLF.
    out_dir : str, optional
        ``-l``: the label files' directory (without ``-i``).
    out_ext : str
        ``-y``: the output extension.
    states, models : bool
        ``-f`` (state-level output), ``-m`` (model-level output).
    format : str
        ``-o``: output formatting letters of ``NSCTWMX``.
    beam : tuple (f, i, l), optional
        ``-t f [i l]``: beam f; when no path survives the beam is widened
        by i up to l.  f = 0: no pruning.
    penalty : float
        ``-p``: word insertion log penalty.
    lm_scale : float
        ``-s``: word network score scale.
    dict_file, hmm_list : str
    data_files : tuple of str
        After those of the ``-S`` scripts.
    """
    TOOL = "HVite"
    USAGE = "gaitkit hvite [options] dictFile hmmList dataFiles..."
    MIN_POSITIONAL = 2
    macro_files: tuple = switch("H", (), repeat=True, help="load an HMM macro file")
    word_network: str | None = switch("w", help="recognise with this word network")
    align: bool = flag("a", "align to the label files")
    mlfs: tuple = switch("I", (), repeat=True, help="load a master label file")
    label_dir: str | None = switch("L", help="input label file directory")
    label_ext: str | None = switch("X", help="input label file extension (lab)")
    out_mlf: str | None = switch("i", help="write the transcriptions to this MLF")
    out_dir: str | None = switch("l", help="directory to store label files")
    out_ext: str = switch("y", "rec", help="output label file extension (rec)")
    states: bool = flag("f", "output the full state alignment")
    models: bool = flag("m", "output the model alignment")
    format: str = switch("o", "", help="output label formatting NSCTWM",
                         convert=_format_letters)
    beam: tuple | None = switch("t", types=(float, float, float), min_values=1, low=0.0,
                                help="beam threshold", convert=beam_triple,
                                to_text=beam_values)
    penalty: float = switch("p", 0.0, types=(float,), low=-1000.0, high=1000.0,
                            help="word insertion log penalty")
    lm_scale: float = switch("s", 1.0, types=(float,), low=0.0, high=1000.0,
                             help="word network score scale")
    dict_file: str = positional()
    hmm_list: str = positional()
    data_files: tuple = positional(rest=True)


def _beam_schedule(beam):
    """(first beam or None, increment, limit) of ``-t f [i l]``."""
    if beam is None or not beam[0]:
        return None, 0.0, None
    b, inc, lim = beam
    if lim < b + inc:
        inc, lim = 0.0, b
    return b, inc, lim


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


def _no_path(physical, first_frame, data, scorer, net, exc):
    """The error of a file no token gets through without a beam: the first frame
    no state can output (a value like 1e30 or NaN), else the decoder's reason."""
    with np.errstate(all="ignore"):
        log_b = scorer.log_output(data)[:, net.state_pdf]
    dead = np.flatnonzero(~np.isfinite(log_b).any(axis=1))
    if dead.size:
        t = int(dead[0])
        bad = ~np.isfinite(data[t])
        what = (f"non-finite value(s) in dimension(s) {np.flatnonzero(bad)[:5].tolist()}"
                if bad.any() else f"values up to {float(np.max(np.abs(data[t]))):g}")
        return HTKFormatError(f"HVite: no state of the models can output this frame "
                              f"({what}); no token survives", physical,
                              frame=first_frame + t)
    return HTKFormatError(f"HVite: no token survived to the end of the network ({exc})",
                          physical)


class _Decoder:
    """The per-file part of HVite: networks, the cached scorer, the beam retry."""

    def __init__(self, options, model_set, dictionary, say):
        self.options = options
        self.model_set = model_set
        self.dictionary = dictionary
        self.say = say if options.trace & 1 else None
        self.beam, self.beam_inc, self.beam_lim = _beam_schedule(options.beam)
        self.network = None
        self._scorer = None
        if options.word_network is not None:
            graph = netmod.word_graph_from_lattice(read_lattice(options.word_network))
            if self.say:
                self.say(f"Read lattice with {len(graph.words)} nodes / "
                         f"{len(graph.arcs)} arcs")
            self.network = netmod.build(self._scaled(graph), dictionary, model_set)
            if self.say:
                nodes, links = _hnet_size(graph, dictionary)
                self.say(f"Created network with {nodes} nodes / {links} links")
        elif self.say:
            self.say("Label file will be used to align each file")

    def _scaled(self, graph):
        """`graph` with HVite's ``-s`` scale and ``-p`` penalty on its arcs."""
        opts = self.options
        arcs = []
        for s, e, lp in graph.arcs:
            lp = opts.lm_scale * lp
            if graph.words[e] is not None:
                lp += opts.penalty
            arcs.append((s, e, lp))
        graph.arcs = arcs
        return graph

    def network_for(self, logical):
        """The recognition network, or (``-a``) the one of the file's labels."""
        opts = self.options
        if not opts.align:
            if self.say:
                self.say(f"File: {logical}")
            return self.network
        if self.say:
            self.say(f"Aligning File: {logical}")
        trans = find_labels(logical, mlfs=list(opts.mlfs), label_dir=opts.label_dir,
                            label_ext=opts.label_ext or "lab")
        words = [lab.name for lab in trans.labels]
        n = len(words)
        graph = netmod.WordGraph([None] + words + [None],
                                 [(k, k + 1, 0.0) for k in range(n + 1)], 0, n + 1)
        net = netmod.build(self._scaled(graph), self.dictionary, self.model_set)
        if self.say:
            self.say(f"Created lattice with {n} nodes / {max(n - 1, 0)} arcs from label file")
        return net

    def scorer(self, net):
        """The state scorer of `net`'s pdfs, kept while the pdfs are the same."""
        if self._scorer is None or self._scorer[0] is not net.pdfs:
            # HTK's float32 output probabilities where gaitkit emulates them
            # (scores then match HVite's to ~1e-4 per frame), else float64
            widths = self.model_set.options.stream_widths
            try:
                state_scorer = StateScorer(net.pdfs, widths, arithmetic="htk")
            except GaitkitError:
                state_scorer = StateScorer(net.pdfs, widths)
            self._scorer = (net.pdfs, state_scorer)
        return self._scorer[1]

    def decode(self, net, data, scorer):
        """(alignment or None, the last beam tried): None when no path survives the
        widest beam (HVite then warns and writes nothing for the file)."""
        b = self.beam
        while True:
            try:
                return decode(net, data, beam=b, scorer=scorer), b
            except ConvergenceError:
                if b is None:
                    raise
                if self.beam_inc <= 0 or b + self.beam_inc > self.beam_lim:
                    return None, b
                b += self.beam_inc
                if self.say:
                    self.say(f"Retrying with beam {b:.1f}")


def _check(options):
    if options.align and options.word_network is not None:
        raise UsageError("HVite: -a (align to labels) and -w (word network) exclude each other")
    if not options.align and options.word_network is None:
        raise UsageError("HVite: give a word network with -w, or -a to align to label files")
    if not options.macro_files:
        raise UsageError("HVite: no model file given (-H)")
    if options.dict_file is None or options.hmm_list is None:
        raise UsageError(f"HVite: a dictionary and an HMM list are needed; "
                         f"usage: {options.USAGE}")


def run(options: HViteOptions, out=None, err=None) -> int:
    """Run HVite: decode (or align) every data file and write the transcriptions.

    Parameters
    ----------
    options : HViteOptions
    out : file, optional
        The trace (standard output).
    err : file, optional
        Warnings of files no path survived (standard error).

    Returns
    -------
    int
        0.

    Raises
    ------
    HTKFormatError
        A file that cannot be read, or (no ``-t``) a file no token gets
        through, naming the file and the frame.
    """
    try:
        return _run(options, out or sys.stdout, err or sys.stderr)
    except OSError as exc:
        # a file that cannot be opened is bad input, named like any other
        raise HTKFormatError(f"cannot open: {exc.strerror}", exc.filename) from None


def _run(options, out, err):
    def say(text=""):
        out.write(text + "\n")

    _check(options)
    config = read_config(list(options.configs), tool="HVITE")
    if options.echo_command:
        say(options.echo_line())
    if options.show_config:
        out.write(config.format())

    hmm_names = read_hmm_list(options.hmm_list)
    model_set = read_mmf(list(options.macro_files), hmm_list=hmm_names)
    dictionary = read_dict(options.dict_file)
    if options.trace & 1:
        n_phys = len({id(h) for h in model_set})
        say(f"Read {n_phys} physical / {len(hmm_names)} logical HMMs")

    entries = []
    for script in options.scripts:
        for e in read_script(script):
            entries.append((e.logical, e.physical, e.start, e.end))
    entries += [(f, f, None, None) for f in options.data_files]
    if not entries:
        raise UsageError("HVite: no data files given (positional or -S)")

    decoder = _Decoder(options, model_set, dictionary, say)
    fmt = options.format
    out_entries = {}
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
        net = decoder.network_for(logical)
        scorer = decoder.scorer(net)
        try:
            # a value like 1e30 overflows to an infinite distance: that state
            # cannot output the frame, which the search handles (or _no_path names)
            with np.errstate(over="ignore"):
                alignment, b = decoder.decode(net, data, scorer)
        except ConvergenceError as exc:
            raise _no_path(physical, start or 0, data, scorer, net, exc) from None
        if alignment is None:
            # as HVite: a warning, no transcription for this file, go on
            err.write(f"WARNING: HVite: no tokens survived to the end of the network "
                      f"for {logical} (beam {b:g}); no transcription written\n")
            err.flush()
            continue
        labels = transcription_labels(
            alignment, param.samp_period, states=options.states, models=options.models,
            norm_scores="N" in fmt, kill_scores="S" in fmt, centre_times="C" in fmt,
            kill_times="T" in fmt, kill_words="W" in fmt, kill_models="M" in fmt)
        if options.trace & 1:
            words = " ".join(alignment.words())
            T = alignment.n_frames
            lm = float(alignment.frame_lm.sum())
            ac = alignment.log_score - lm
            say(f"{words}  ==  [{T} frames] {alignment.log_score / T:.4f} "
                f"[Ac={ac:.1f} LM={lm:.1f}] (Act={alignment.n_active:.1f})")
        name = label_file_name(logical, label_dir=options.out_dir, label_ext=options.out_ext)
        trans = Transcription.from_labels(labels)
        if options.out_mlf is not None:
            out_entries[name] = trans
        else:
            write_lab(name, trans)
    if options.out_mlf is not None:
        write_mlf(options.out_mlf, out_entries)
    if options.show_config:
        config.mark_all_seen()
        out.write(config.format())
    out.flush()
    return 0
