"""HCopy's work: read, convert (SOURCEKIND -> TARGETKIND), cut, concatenate, save.

The conversion follows HTK's ``HParm``: the target kind comes from
``TARGETKIND`` (the source's kind when unset), differentials are computed
on the whole (or ``[s,e]``-selected) source file before ``-s``/``-e``
cut it, and the file is saved with ``_C`` when ``SAVECOMPRESSED = T`` and
with ``_K`` when ``SAVEWITHCRC`` (true by default in HTK 3.4.1) is set.

One deliberate difference: ``_C``/``_K`` written in TARGETKIND are ignored
(only SAVECOMPRESSED / SAVEWITHCRC decide), where HTK's HCopy would write a
header saying ``_C`` over uncompressed floats (an unreadable file).
"""
from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass

import numpy as np

from gaitkit import __version__
from gaitkit.errors import GaitkitError, HTKFormatError, UsageError
from gaitkit.htk import deltas as D
from gaitkit.htk import param as P
from gaitkit.htk.args import ToolOptions, positional, switch
from gaitkit.htk.config import ParamConfig, param_config, read_config
from gaitkit.htk.script import ScriptEntry, parse_extended_name, read_script, select_frames

__all__ = ["Converted", "load_converted", "chop", "copy_files", "target_kind_of",
           "HCopyOptions", "run", "MAXTIME"]


class Converted:
    """A source file after conversion: ``data`` (T, n), ``kind``, ``samp_period``."""

    def __init__(self, source: P.ParamFile, data, kind: int, path: str):
        self.source = source
        self.data = data
        self.kind = kind
        self.samp_period = source.samp_period
        self.path = path


def target_kind_of(source_kind: int, pc: ParamConfig, *, path=None) -> int:
    """The kind HCopy converts `source_kind` to (without ``_C``/``_K``)."""
    storage = P.HASCOMPX | P.HASCRCC
    try:
        tgt = P.parse_kind(pc.target_kind)
    except ValueError as exc:
        raise HTKFormatError(f"TARGETKIND: {exc}", path) from None
    if tgt == P.ANON:
        tgt = source_kind
    return tgt & ~storage


def load_converted(name, pc: ParamConfig) -> Converted:
    """Read one source (a name, possibly ``logical=physical[s,e]``) and convert it.

    Raises
    ------
    HTKFormatError
        A bad file, a SOURCEKIND that contradicts the file, or a
        conversion HTK cannot make.
    """
    entry = name if isinstance(name, ScriptEntry) else parse_extended_name(str(name))
    path = entry.physical
    source = P.read_param(path, byte_order=pc.read_order)
    src_kind = source.parm_kind & ~(P.HASCOMPX | P.HASCRCC)
    if pc.source_kind not in ("ANON", ""):
        try:
            declared = P.parse_kind(pc.source_kind) & ~(P.HASCOMPX | P.HASCRCC)
        except ValueError as exc:
            raise HTKFormatError(f"SOURCEKIND: {exc}", path) from None
        if declared != src_kind:
            raise HTKFormatError(f"SOURCEKIND is {pc.source_kind} but the file is "
                                 f"{P.kind_name(source.parm_kind)}", path, offset=10)
    data = select_frames(source.data, entry.start, entry.end, path=path)
    tgt = target_kind_of(src_kind, pc, path=path)
    if src_kind & P.BASEMASK == P.WAVEFORM:
        if tgt & P.BASEMASK != P.WAVEFORM:
            raise HTKFormatError(f"cannot code WAVEFORM as {P.kind_name(tgt)}: gaitkit's "
                                 "HCopy does no signal processing", path)
        return Converted(source, np.asarray(data), tgt, path)
    try:
        out, kind = D.convert_kind(data, src_kind, tgt, delta_window=pc.delta_window,
                                   acc_window=pc.acc_window, third_window=pc.third_window,
                                   simple=pc.simple_diffs)
    except ValueError as exc:
        raise HTKFormatError(str(exc), path) from None
    return Converted(source, out, kind, path)


def chop(data, samp_period: float, start: float | None, end: float | None, *,
         path=None, wave: bool = False):
    """HCopy's ``-s``/``-e`` cut, times in 100 ns.

    As HCopy: the times are read as float32; ``end`` > 0 is absolute,
    < 0 relative to the end of the file, 0 or None means the end; both
    are clamped to the file; frames ``int(start/P)`` up to (excluding)
    ``int(end/P)`` are kept.

    Raises
    ------
    HTKFormatError
        The start lies beyond the end of the file, or nothing is left.
    """
    data = np.asarray(data)
    st = float(np.float32(start or 0.0))
    en = float(np.float32(end or 0.0))
    period = float(samp_period)
    length = data.shape[0] * period
    if wave and st >= length:
        raise HTKFormatError(f"source too short to get data from {st:.0f}", path)
    if st < 0:
        st = 0.0
    if en < 0:
        en = length + en
        if en >= length:
            en = length
        if en < st:
            en = st
    elif en == 0:
        en = length
    if en >= length:
        en = length
    if en < st:
        en = st
    if not wave and st >= length:
        raise HTKFormatError(f"source too short to get data from {st:.0f}", path)
    first = int(st / period)
    stop = int(en / period)
    if stop - first <= 0:
        raise HTKFormatError("the -s/-e options leave a zero-length file", path)
    return data[first:stop]


def copy_files(sources, target: str, pc: ParamConfig, *, start: float | None = None,
               end: float | None = None) -> P.ParamHeader:
    """Convert and concatenate `sources` into `target`, as ``HCopy s1 + s2 ... t``.

    Parameters
    ----------
    sources : list of str or ScriptEntry
    target : str
    pc : ParamConfig
    start, end : float, optional
        ``-s``/``-e`` in 100 ns, applied to every source.

    Returns
    -------
    ParamHeader
        The header written.
    """
    parts = []
    first = None
    for name in sources:
        conv = load_converted(name, pc)
        data = conv.data
        if start is not None or end is not None:
            data = chop(data, conv.samp_period, start, end, path=conv.path,
                        wave=conv.kind & P.BASEMASK == P.WAVEFORM)
        if first is None:
            first = conv
        else:
            if conv.samp_period != first.samp_period:
                raise HTKFormatError(f"sample period {conv.samp_period} differs from "
                                     f"{first.samp_period} of {first.path}", conv.path)
            if conv.kind != first.kind or data.shape[1] != parts[0].shape[1]:
                raise HTKFormatError(f"{P.kind_name(conv.kind)} with {data.shape[1]} "
                                     f"components cannot be appended to "
                                     f"{P.kind_name(first.kind)} with {parts[0].shape[1]}",
                                     conv.path)
        parts.append(data)
    if first is None:
        raise ValueError("copy_files needs at least one source")
    data = parts[0] if len(parts) == 1 else np.concatenate(parts, axis=0)
    kind = first.kind
    compress = pc.save_compressed
    base = kind & P.BASEMASK
    if compress and base in (P.WAVEFORM, P.IREFC, P.DISCRETE):
        compress = False    # HTK saves LPREFC compressed as IREFC; others stay as they are
    try:
        return P.write_param(target, data, first.samp_period, kind, compress=compress,
                             crc=pc.save_with_crc, byte_order=pc.write_order)
    except ValueError as exc:
        raise HTKFormatError(f"cannot save: {exc}", target) from None


# ---------------------------------------------------------------- the tool

#: HCopy's largest -s/-e time (100 ns).
MAXTIME = 1e13


def _unsupported(what):
    def refuse(value, tool):
        raise UsageError(f"{tool}: {what} is not supported by gaitkit (label files)")
    return refuse


def _label_switch(letter, types, what):
    """One of HCopy's label switches, which gaitkit refuses."""
    sw = switch(letter, types=types, min_values=1 if len(types) > 1 else None,
                help=what + " (not supported)", convert=_unsupported(what))
    sw.metadata = {**sw.metadata, "unsupported": what}
    return sw


@dataclass(frozen=True, kw_only=True)
class HCopyOptions(ToolOptions):
    """HCopy's options: ``hcopy [options] src [+ src ...] tgt ...``.

    Reads ``SOURCEKIND``, ``TARGETKIND``, ``DELTAWINDOW``, ``ACCWINDOW``,
    ``THIRDWINDOW``, ``SIMPLEDIFFS``, ``SAVECOMPRESSED``, ``SAVEWITHCRC``,
    ``NATURALREADORDER`` and ``NATURALWRITEORDER`` from the ``-C`` files.
    The label switches (``-a -i -l -m -n -x -G -I -L -P -X``) are refused.

    Attributes
    ----------
    end, start : float, optional
        ``-e t``, ``-s t``: end and start of the copy (100 ns).
    trace_width : int
        ``-t n``: trace line width.
    source_format, target_format : str, optional
        ``-F``, ``-O``: HTK only.
    words : tuple of str
        ``src [+ src ...] tgt`` groups, before those of the ``-S`` scripts.
    """
    TOOL = "HCopy"
    USAGE = "gaitkit hcopy [options] src [+ src ...] tgt ..."
    end: float | None = switch("e", types=(float,), low=-MAXTIME, high=MAXTIME,
                               help="end copy at time t (100 ns)")
    start: float | None = switch("s", types=(float,), low=0, high=MAXTIME,
                                 help="start copy at time t (100 ns)")
    trace_width: int = switch("t", 70, types=(int,), low=10, high=100000,
                              help="trace line width (70)")
    source_format: str | None = switch("F", help="source file format (HTK only)")
    target_format: str | None = switch("O", help="target file format (HTK only)")
    aux_labels: int | None = _label_switch("a", (int,), "-a (auxiliary labels)")
    out_mlf: str | None = _label_switch("i", (str,), "-i (output MLF)")
    label_out_dir: str | None = _label_switch("l", (str,), "-l (label output dir)")
    label_margin: float | None = _label_switch("m", (float,), "-m (label margins)")
    label_index: tuple | None = _label_switch("n", (int, int), "-n (label index extraction)")
    extract_label: tuple | None = _label_switch("x", (str, int), "-x (label extraction)")
    label_format: str | None = _label_switch("G", (str,), "-G (label format)")
    in_mlf: str | None = _label_switch("I", (str,), "-I (input MLF)")
    label_dir: str | None = _label_switch("L", (str,), "-L (label dir)")
    out_label_format: str | None = _label_switch("P", (str,), "-P (label format)")
    label_ext: str | None = _label_switch("X", (str,), "-X (label extension)")
    words: tuple = positional(rest=True)


def _groups(words):
    """Split ``s1 + s2 t1 s3 t2`` into ([s1, s2], t1), ([s3], t2)."""
    groups = []
    i = 0
    while len(words) - i > 1:
        sources = [words[i]]
        i += 1
        target = words[i]
        i += 1
        while target.text == "+":
            if i >= len(words):
                raise UsageError("HCopy: append file name expected after +")
            sources.append(words[i])
            i += 1
            if i >= len(words):
                raise UsageError("HCopy: target file or + operator expected")
            target = words[i]
            i += 1
        groups.append((sources, target))
    if i < len(words):
        raise UsageError("HCopy: target file or + operator expected")
    return groups


def _trace_line(items, width):
    out, linelen = [], 0
    for k, item in enumerate(items):
        out.append(item + " ")
        linelen += len(item) + 1
        if linelen > width and k + 2 < len(items):
            out.append("\n    ")
            linelen = 0
    if linelen > 0:
        out.append("\n")
    return "".join(out)


def run(options: HCopyOptions, out=None) -> int:
    """Run HCopy: convert and copy every ``src [+ src ...] tgt`` group.

    Parameters
    ----------
    options : HCopyOptions
    out : file, optional
        The trace (standard output).

    Returns
    -------
    int
        0.
    """
    out = out or sys.stdout
    for f in dataclasses.fields(options):
        if "unsupported" in f.metadata and getattr(options, f.name) is not None:
            _unsupported(f.metadata["unsupported"])(None, "HCopy")
    for fmt in (options.source_format, options.target_format):
        if fmt is not None and fmt.upper() != "HTK":
            raise UsageError(f"HCopy: file format {fmt} is not supported "
                             "(gaitkit reads and writes HTK format only)")
    cmdline = options.echo_line() + "\n"
    if options.echo_command:
        out.write(cmdline)
    if options.version:
        out.write(f"\ngaitkit {__version__}: HCopy mirror\n\n")
    config = read_config(list(options.configs), tool="HCOPY")
    if options.show_config:
        out.write(config.format())
    words = [parse_extended_name(w) for w in options.words]
    for scp in options.scripts:
        words.extend(read_script(scp))
    groups = _groups(words)
    if not groups:
        raise UsageError("HCopy: no source and target files given")
    pc = param_config(config)
    trace = options.trace or config.get_int("TRACE", 0)
    for sources, target in groups:
        if trace & 2:
            first = sources[0]
            try:
                head = P.read_header(first.physical, byte_order=pc.read_order)
            except OSError:
                head = None
            if head is not None:
                tk = target_kind_of(head.parm_kind & ~(P.HASCOMPX | P.HASCRCC), pc)
                out.write(f"Source file format: HTK [{P.kind_name(head.parm_kind)}]\n")
                out.write(f"Target file format: HTK [{P.kind_name(tk)}]\n")
                out.write(f"Source rate: {head.samp_period:.0f} Target rate: "
                          f"{head.samp_period:.0f} \n")
        try:
            copy_files(sources, target.text, pc, start=options.start, end=options.end)
        except OSError as exc:
            raise GaitkitError(f"HCopy: cannot open {exc.filename}: {exc.strerror}") from None
        if trace & 1:
            items = [sources[0].text]
            for s in sources[1:]:
                items += ["+", s.text]
            items += ["->", target.text]
            out.write(_trace_line(items, options.trace_width))
    # HTS 2.3's HCopy prints the command line and the configuration once more
    # after the last file, then HShell's Exit prints the configuration again
    # (see ../shared/fixtures/htk/logs/hcopy/*.log).
    if options.echo_command:
        out.write(cmdline)
    if options.show_config:
        out.write(config.format())
        out.write(config.format())
    out.flush()
    return 0
