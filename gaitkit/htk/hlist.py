"""The text HTK's HList prints for a parameter file.

:func:`list_param` returns, character for character, what ``HList``
prints for one file with the switches ``-h -t -o -r -z -s -e -i -n``:
the header box (``-h``, source; ``-t``, target after the configuration's
conversion), the observation structure (``-o``), the samples (numbered
``%8.3f`` lines of ``-i`` items, or ``%e`` lines with ``-r``) and the
closing ``END`` bar.  HList's conventions kept here:

* the bars are ``8 * (items + 1)`` characters wide (7 for waveforms); with
  fewer than 60 the header fields go one per line;
* ``-r`` prints no bars (but still the header lines) and only stream 1;
* the sample bar says ``Samples: s->e`` with e = -1 when ``-e`` is not
  given; ``-z`` suppresses the samples unless ``-s`` or ``-e`` is given;
* ``Num Samples`` counts frames (not the 4 A/B rows of ``_C``), ``Sample
  Bytes`` is 4 per component (2 when compressed), ``Sample Period`` is
  printed in microseconds with one decimal.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np

from gaitkit import __version__
from gaitkit.errors import GaitkitError, UsageError
from gaitkit.htk import param as P
from gaitkit.htk.args import ToolOptions, flag, positional, switch
from gaitkit.htk.config import param_config, read_config
from gaitkit.htk.deltas import _blocks
from gaitkit.htk.hcopy import load_converted
from gaitkit.htk.script import parse_extended_name, read_script

__all__ = ["HeadInfo", "format_heading", "format_bar", "format_observation",
           "explain_observation", "stream_widths", "list_param", "list_waveform",
           "HListOptions", "run"]

_OBMARGIN = 6


@dataclass(frozen=True)
class HeadInfo:
    """What HList's header box shows."""
    name: str
    is_source: bool
    kind: int
    samp_size: int
    num_comps: int
    samp_period: float     # 100 ns
    n_samples: int
    file_format: str = "HTK"


def format_bar(title: str, width: int) -> str:
    """A bar of `width` characters with `title` in the middle (``PrBar``)."""
    n = (width - len(title)) // 2
    left = "-" * max(n - 1, 0)
    right = "-" * max(width - n - len(title) - 1, 0)
    return f"{left} {title} {right}\n"


def format_heading(h: HeadInfo, width: int, *, raw: bool = False) -> str:
    """HList's header box (``PrintHeading``), without the closing bar."""
    title = f"Source: {h.name}" if h.is_source else "Target"
    out = [] if raw else [format_bar(title, width)]
    split = "\n" if width < 60 else ""
    out.append(f"  Sample Bytes:  {h.samp_size:<7d}{split}")
    out.append(f"  Sample Kind:   {P.kind_name(h.kind)}\n")
    out.append(f"  Num Comps:     {h.num_comps:<7d}{split}")
    out.append(f"  Sample Period: {h.samp_period / 10.0:.1f} us\n")
    out.append(f"  Num Samples:   {h.n_samples:<7d}{split}")
    out.append(f"  File Format:   {h.file_format}\n")
    return "".join(out)


def stream_widths(kind: int, size: int, n_streams: int) -> list:
    """The standard split of a `size`-component vector into streams.

    As HTK's ``SetStreamWidths`` for kinds without energy: 1 stream, or
    [statics, deltas] for ``_D``, or [statics, deltas, accs] for ``_A``.

    Raises
    ------
    ValueError
        A split HTK cannot make ("cant split USER into 2 streams").
    """
    kind = int(kind)
    if n_streams == 1:
        return [size]
    if kind & (P.HASENERGY | P.HASZEROC | P.HASNULLE | P.HASTHIRD):
        raise ValueError(f"gaitkit's HList cannot split {P.kind_name(kind)} into "
                         f"{n_streams} streams (energy/C0 streams are not supported)")
    if n_streams == 2 and kind & P.HASDELTA and not kind & P.HASACCS:
        return [size // 2, size - size // 2]
    if n_streams == 3 and kind & P.HASACCS:
        third = size // 3
        return [size - 2 * third, third, third]
    raise ValueError(f"cannot split {P.kind_name(kind)} into {n_streams} streams")


def _prefix(label: str) -> str:
    return label + " " * max(_OBMARGIN - len(label), 0)


def _wrap(out: list, cells, n_items: int, blank: str) -> None:
    """Append `cells` to `out`, `n_items` to a line, each line after the first
    indented by `blank` (HList's layout of one stream), and a final line break."""
    k = 0
    width = len(cells)
    for j, cell in enumerate(cells, start=1):
        out.append(cell)
        k += 1
        if k == n_items:
            out.append("\n" + (blank if j < width else ""))
            k = 0
    if k > 0:
        out.append("\n")


def format_observation(index: int, streams, n_items: int) -> str:
    """One numbered observation (``PrintObservation``), ``%8.3f`` values."""
    out = []
    multi = len(streams) > 1
    blank = " " * _OBMARGIN
    for s, values in enumerate(streams, start=1):
        label = f"{index}.{s}:" if multi else f"{index}:"
        out.append(_prefix(label))
        _wrap(out, [f"{float(v):8.3f}" for v in values], n_items, blank)
    return "".join(out)


def explain_observation(kind: int, widths, n_items: int) -> str:
    """The observation template HList ``-o`` prints (``ExplainObservation``).

    Components are named ``USER-1`` .. (base kind cut to 5 letters),
    ``Del-j``, ``Acc-j``; E / C0 as ``E``, ``DelE``, ``AccE``.
    """
    kind = int(kind)
    n_total = sum(widths) + (1 if kind & P.HASNULLE else 0)
    n_static = n_total // _blocks(kind)
    n_del = n_static * 2
    if kind & P.HASNULLE:
        n_del -= 1
        n_static -= 1
        n_total -= 1
    base = P.BASE_NAMES[kind & P.BASEMASK][:5]
    energy = "E" if kind & P.HASENERGY else "C0"
    multi = len(widths) > 1
    blank = " " * _OBMARGIN
    out = []
    for s, width in enumerate(widths, start=1):
        out.append(_prefix(f"x.{s}:" if multi else "x:"))
        cells = []
        for j in range(1, width + 1):
            n = j
            is_e = False
            if kind & (P.HASENERGY | P.HASZEROC):
                if s == 1:
                    is_e = ((not kind & P.HASNULLE and j == n_static) or j == n_del
                            or j == n_total)
                else:
                    is_e = j == width
            suffix = energy if is_e else ""
            name = ""
            if s == 1:
                if j <= n_static:
                    if not is_e:
                        name = base
                elif j <= n_del:
                    name = "Del"
                    n -= n_static
                else:
                    name = "Acc"
                    n -= n_del
            elif s == 2:
                name = "Del"
            elif s == 3:
                name = "Acc"
            name += suffix
            if not is_e:
                name += f"-{n}"
            cells.append(f"{name:>8s}")
        _wrap(out, cells, n_items, blank)
    return "".join(out)


def _data_bar(start: int, end: int, width: int) -> str:
    return format_bar(f"Samples: {max(start, 0)}->{end}", width)


def list_param(name: str, source: P.ParamFile, data, target_kind: int, *,
               header: bool = False, target_header: bool = False,
               obs_format: bool = False, print_data: bool = True,
               raw: bool = False, start: int = -1, end: int = -1,
               n_items: int = 10, n_streams: int = 1, trace: int = 0,
               target_period: float | None = None) -> str:
    """What HList prints for one parameter file.

    Parameters
    ----------
    name : str
        The file name as given on the command line.
    source : ParamFile
        The file as read (for the source header).
    data : ndarray, shape (T, n)
        The observations after the configuration's conversion.
    target_kind : int
        Their kind.
    header, target_header, obs_format, print_data, raw : bool
        ``-h``, ``-t``, ``-o``, not ``-z``, ``-r``.
    start, end : int
        ``-s``/``-e`` sample indices, -1 when not given.
    n_items : int
        ``-i``, values per line.
    n_streams : int
        ``-n``.
    trace : int
        ``-T``; bit 1 prints "Listing Parameter Vectors from".

    Returns
    -------
    str
    """
    width = 8 * (n_items + 1)
    out = []
    if trace & 1:
        out.append(f" Listing Parameter Vectors from {name}\n")
    h = source.header
    if h.parm_kind & P.BASEMASK == P.WAVEFORM:
        return list_waveform(name, source, header=header, print_data=print_data, raw=raw,
                             start=start, end=end, n_items=n_items, trace=trace)
    if header:
        comps = h.dim
        samp_size = comps * 4
        if h.compressed or h.parm_kind & P.BASEMASK in (P.IREFC, P.DISCRETE):
            samp_size //= 2
        out.append(format_heading(HeadInfo(name, True, h.parm_kind, samp_size, comps,
                                           h.samp_period, h.n_frames), width, raw=raw))
    n_obs, dim = data.shape
    if target_header:
        tk = int(target_kind)
        samp_size = dim * 4 // (2 if tk & P.BASEMASK == P.DISCRETE else 1)
        out.append(format_heading(HeadInfo("", False, tk, samp_size, dim,
                                           h.samp_period if target_period is None
                                           else target_period, n_obs), width, raw=raw))
    widths = stream_widths(target_kind, dim, n_streams)
    if obs_format:
        if not raw:
            out.append(format_bar("Observation Structure", width))
        out.append(explain_observation(target_kind, widths, n_items))
    if print_data or start > -1 or end > -1:
        if not raw:
            out.append(_data_bar(start, end, width))
        first = max(start, 0)
        last = n_obs - 1 if end == -1 else min(end, n_obs - 1)
        if first <= last:
            rows = np.asarray(data[first:last + 1], dtype=np.float32)
            if raw:
                w1 = widths[0]
                out.append(_raw_lines(rows[:, :w1]))
            else:
                cuts = np.cumsum(widths)[:-1]
                for i, row in enumerate(rows, start=first):
                    out.append(format_observation(i, np.split(row, cuts), n_items))
    if not raw:
        out.append(format_bar("END", width))
    return "".join(out)


def _raw_lines(rows) -> str:
    """``%e `` per value, one line per frame (``PrintRawVec``)."""
    lines = []
    for row in rows.astype(np.float64):
        lines.append("".join(f"{v:e} " for v in row) + "\n")
    return "".join(lines)


def list_waveform(name: str, source: P.ParamFile, *, header: bool = False,
                  print_data: bool = True, raw: bool = False, start: int = -1,
                  end: int = -1, n_items: int = 10, trace: int = 0) -> str:
    """What HList prints for a WAVEFORM file (``ListWavefromFile``)."""
    width = 7 * (n_items + 1)
    out = []
    if trace & 1:
        out.append(f" Listing Waveform from File {name}\n")
    samples = np.asarray(source.data).reshape(-1)
    if header:
        out.append(format_heading(HeadInfo(name, True, P.WAVEFORM, 2, 1,
                                           source.samp_period, samples.size), width, raw=raw))
    if print_data or start > -1 or end > -1:
        idx = 0
        ns = samples.size
        data = samples
        if start > -1:
            idx = start
            data = samples[start:]
            ns -= start
        if end > -1 and ns > end - start + 1:
            ns = end - start + 1
        ns = max(ns, 0)
        if not raw:
            out.append(format_bar(f"Samples: {idx}->{idx + ns - 1}", width))
        pos = 0
        while ns > 0:
            n = min(n_items, ns)
            line = "" if raw else f"{idx:5d}: "
            line += "".join(f"{int(v):7d}" for v in data[pos:pos + n])
            out.append(line + "\n")
            pos += n
            idx += n
            ns -= n
    if not raw:
        out.append(format_bar("END", width))
    return "".join(out)


# ---------------------------------------------------------------- the tool

@dataclass(frozen=True, kw_only=True)
class HListOptions(ToolOptions):
    """HList's options: ``hlist [options] file ...``.

    Attributes
    ----------
    vq, playback : bool
        ``-d``, ``-p``: refused (VQ symbols, audio playback).
    end, start : int
        ``-e N``, ``-s N``: the last and first sample listed (-1: not given).
    header, target_header, obs_format, raw, no_data : bool
        ``-h`` (source header), ``-t`` (target header), ``-o`` (observation
        structure), ``-r`` (``%e`` values, no numbering), ``-z`` (no data).
    items : int
        ``-i``: items per line.
    streams : int
        ``-n``: number of streams.
    source_format : str, optional
        ``-F``: HTK only.
    files : tuple of str
        Before those of the ``-S`` scripts.
    """
    TOOL = "HList"
    USAGE = "gaitkit hlist [options] file ..."
    vq: bool = flag("d", "coerce observations to VQ symbols (not supported)")
    end: int = switch("e", -1, types=(int,), low=0, help="end at sample N")
    header: bool = flag("h", "print the source header")
    items: int = switch("i", 10, types=(int,), low=1, high=100, help="items per line (10)")
    streams: int = switch("n", 1, types=(int,), low=1, high=4, help="number of streams (1)")
    obs_format: bool = flag("o", "print the observation structure")
    playback: bool = flag("p", "play back audio (not supported)")
    raw: bool = flag("r", "raw output: %e values, no numbering")
    start: int = switch("s", -1, types=(int,), low=0, help="start at sample N")
    target_header: bool = flag("t", "print the target header")
    no_data: bool = flag("z", "do not print the data")
    source_format: str | None = switch("F", help="source file format (HTK only)")
    files: tuple = positional(rest=True)


def _check(options):
    for given, what in ((options.vq, "-d (VQ symbols)"), (options.playback,
                                                         "-p (audio playback)")):
        if given:
            raise UsageError(f"HList: {what} is not supported by gaitkit")
    if options.source_format is not None and options.source_format.upper() != "HTK":
        raise UsageError(f"HList: source format {options.source_format} is not supported "
                         "(gaitkit reads HTK format only)")
    start, end = options.start, options.end
    words = list(options.command_line if options.command_line is not None
                 else options.to_argv())
    # as HList: -e is checked against a -s given before it
    if start >= 0 and end >= 0 and "-s" in words and "-e" in words \
            and words.index("-s") < words.index("-e") and end < start:
        raise UsageError(f"HList: -e {end} is before -s {start}")


def run(options: HListOptions, out=None) -> int:
    """Run HList: print every file (and every ``-S`` script's files).

    Parameters
    ----------
    options : HListOptions
    out : file, optional
        Where the listing goes (standard output).

    Returns
    -------
    int
        0.
    """
    out = out or sys.stdout
    _check(options)
    if options.echo_command:
        out.write(options.echo_line() + "\n")
    if options.version:
        out.write(f"\ngaitkit {__version__}: HList mirror\n\n")
    config = read_config(list(options.configs), tool="HLIST")
    if options.show_config:
        out.write(config.format())
    pc = param_config(config)
    config.get_int("TRACE", 0)
    files = [parse_extended_name(f) for f in options.files]
    for scp in options.scripts:
        files.extend(read_script(scp))
    for entry in files:
        try:
            conv = load_converted(entry, pc)
        except OSError as exc:
            raise GaitkitError(f"HList: cannot open {entry.physical}: {exc.strerror}") from None
        try:
            text = list_param(
                entry.logical if entry.start is None else entry.text, conv.source, conv.data,
                conv.kind, header=options.header, target_header=options.target_header,
                obs_format=options.obs_format, print_data=not options.no_data,
                raw=options.raw, start=options.start, end=options.end,
                n_items=options.items, n_streams=options.streams, trace=options.trace)
        except ValueError as exc:
            raise UsageError(f"HList: {exc}") from None
        out.write(text)
    if options.show_config:
        out.write(config.format())
    out.flush()
    return 0
