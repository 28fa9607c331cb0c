"""HHEd, HTK's model set editor: load MMFs, apply an edit script, save.

With an empty edit script HHEd only merges the ``-H`` files and saves
them, which is how HTK builds one ``hmmdefs`` from HCompV's ``macros``
and HRest's models.  This module does the same, byte for byte:

* the HMM list decides which models are kept (models of the MMFs not in
  the list are skipped, as HTK does); every macro of every file is kept;
* ``-w FILE`` saves everything into one file; ``-M DIR`` saves each input
  MMF under its own name in ``DIR``, holding the macros and models it
  was loaded from; with neither the input MMFs are overwritten (HTK's
  behaviour);
* saving goes through :func:`gaitkit.htk.mmf_write.write_mmf` with HTK's
  transition round trip (quirk 10), so ``HHEd`` changes the last digit of
  some transition probabilities exactly as HTK does.

Edit commands: ``MU`` (mixture splitting, HTK's rules, see
:func:`mix_up`).  Any other command is a :class:`~gaitkit.errors.UsageError`
naming it.
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass

import numpy as np

from gaitkit.errors import HTKFormatError, UsageError
from gaitkit.hmm.model import Gaussian, Mixture
from gaitkit.htk.args import ToolOptions, flag, positional, switch
from gaitkit.htk.config import Config, read_config
from gaitkit.htk.hhed_items import parse_item_list
from gaitkit.htk.mmf import LoadResult, load_mmfs
from gaitkit.htk.mmf_write import format_mmf
from gaitkit.fileio import atomic_write

__all__ = ["EditCommand", "read_edit_script", "apply_edits", "mix_up", "save_model_set",
           "run_hhed", "HHED_COMMANDS", "HHEdOptions", "run"]

_MINMIX = 1.0e-5
_PERTURB_DEPTH = float(np.float32(0.2))

#: HHEd's edit commands (HTK 3.4 and HTS 2.3), for telling "unknown" from "unsupported".
HHED_COMMANDS = frozenset((
    "AT", "AU", "CL", "CM", "CO", "CT", "DP", "DR", "DV", "FA", "FC", "FV", "HK", "JO",
    "LS", "LT", "MD", "MM", "MT", "MU", "NC", "PR", "PS", "QS", "RC", "RM", "RN", "RO",
    "RT", "SH", "SK", "SS", "ST", "SU", "SW", "TB", "TC", "TI", "TR", "UF", "XF",
    "AX", "DM", "GE", "IX", "MN", "PX", "TW", "CX",
))


@dataclass(frozen=True)
class EditCommand:
    """One command of an HHEd edit script.

    Attributes
    ----------
    name : str
        The two-letter command (``"MU"``).
    args : tuple of str
        Its arguments as written (item lists kept whole).
    line : int
        1-based line of the script where it starts.
    """
    name: str
    args: tuple
    line: int


def read_edit_script(path) -> list:
    """The commands of an HHEd edit script, in order.

    A command is a word of capital letters at the start of a line, its
    arguments the rest of the line (a ``{...}`` item list may go on over
    several lines).

    Raises
    ------
    HTKFormatError
        The script cannot be read, or a line does not start with a command.
    """
    path = os.fspath(path)
    try:
        with open(path, encoding="latin-1") as f:
            lines = f.read().splitlines()
    except OSError as exc:
        raise HTKFormatError(f"cannot read the edit script: {exc.strerror}", path) from None
    commands, i = [], 0
    while i < len(lines):
        text = lines[i].strip()
        start = i
        i += 1
        if not text:
            continue
        # an item list may continue on the next lines until its braces close
        while text.count("{") > text.count("}") and i < len(lines):
            text += " " + lines[i].strip()
            i += 1
        words = text.split()
        name = words[0]
        if not (name.isalpha() and name.isupper()):
            raise HTKFormatError(f"HHEd command (e.g. MU, TI, CL) expected, found {name!r}",
                                 path, line=start + 1, column=lines[start].find(name) + 1)
        commands.append(EditCommand(name, tuple(words[1:]), start + 1))
    return commands


def apply_edits(loaded: LoadResult, commands, *, script_path=None, log=None) -> LoadResult:
    """Apply edit commands to a loaded model set (in place).

    Raises
    ------
    UsageError
        An unknown command, a command gaitkit does not implement (all but
        ``MU``), or bad arguments.
    """
    where = f"{script_path}:" if script_path else "line "
    for cmd in commands:
        place = f"{where}{cmd.line}"
        if cmd.name not in HHED_COMMANDS:
            raise UsageError(f"{place}: unknown HHEd command {cmd.name}")
        if cmd.name == "MU":
            target, items = _mu_arguments(cmd, place)
            before, after = mix_up(loaded.model_set, target, items, where=place)
            if log is not None:
                log("")
                log(f"MU {target} {{}}")
                if isinstance(target, int):
                    log(f" Mixup to {target} components per stream")
                else:
                    log(f" Mixup by {target[1:]} components per stream")
                log(f" MU: Number of mixes increased from {before} to {after}")
            continue
        raise UsageError(f"{place}: HHEd command {cmd.name} is not supported by gaitkit "
                         f"(only MU is; an empty edit script merges and saves)")
    return loaded


def _mu_arguments(cmd, place):
    args = list(cmd.args)
    if args and args[0] == "+" and len(args) > 1:
        args = ["+" + args[1]] + args[2:]
    if len(args) < 2:
        raise UsageError(f"{place}: MU needs a number of mixtures and an item list")
    text = args[0]
    digits = text[1:] if text.startswith("+") else text
    if not digits.isdigit() or int(digits) < 1:
        raise UsageError(f"{place}: MU: mixture target must be a positive integer "
                         f"(or +n), got {text!r}")
    return (text if text.startswith("+") else int(text)), " ".join(args[1:])


def _unique_gaussians(model_set):
    seen, out = set(), []
    for _, _, state in model_set.emitting_states():
        for stream in state.streams:
            for mix in stream.mixtures:
                if id(mix.gaussian) not in seen:
                    seen.add(id(mix.gaussian))
                    out.append(mix)
    return out


def mix_up(model_set, target, items, *, where="MU"):
    """HHEd's ``MU``: split mixture components until each stream has `target`.

    HTK's rules: all GCONSTs are first recomputed; per stream the split
    counters are reset; the component to split is the one with the
    highest ``weight - times split`` (minus 5000 when its GCONST is more
    than 4 standard deviations below the model set's mean GCONST); it is
    replaced by two copies with half its weight whose means are moved by
    ``+-0.2`` standard deviations (the first copy up, in its place; the
    second down, appended).  Defunct components (weight <= 1e-5) are
    restored first by the same splitting.  Values are float32 as in HTK.

    Parameters
    ----------
    model_set : ModelSet
        Edited in place.
    target : int or str
        The number of components wanted, or ``"+n"`` for n more.
    items : str
        An item list of streams, e.g. ``"{*.state[2-4].mix}"``.

    Returns
    -------
    (int, int)
        Total components before and after, over the streams named.
    """
    picked = parse_item_list(items, model_set, where=where)
    if any(it.kind != "p" for it in picked):
        raise UsageError(f"{where}: MU needs stream items such as {{*.state[2-4].mix}}, "
                         f"got {items!r}")
    increment = isinstance(target, str)
    amount = int(str(target).lstrip("+"))
    # SetGCStats: every GCONST recomputed (FixAllGConsts), then their mean and spread
    gconsts = []
    for mix in _unique_gaussians(model_set):
        g = mix.gaussian
        g.gconst = float(np.float32(g.compute_gconst()))
        gconsts.append(g.gconst)
    mean_gc = math.fsum(gconsts) / len(gconsts)
    var_gc = math.fsum(x * x for x in gconsts) / len(gconsts) - mean_gc * mean_gc
    # HTK takes sqrt of a rounding-negative variance as NaN: then nothing is penalised
    std_gc = math.sqrt(var_gc) if var_gc >= 0 else math.nan
    threshold = float(np.float32(mean_gc - 4.0 * std_gc))
    done, before, after = set(), 0, 0
    for it in picked:
        stream = model_set.hmms[it.model].states[it.state - 2].streams[it.stream - 1]
        if id(stream) in done:
            continue
        done.add(id(stream))
        old = len(stream.mixtures)
        want = old + amount if increment else amount
        counts = [0] * old
        defunct = [i for i, m in enumerate(stream.mixtures) if m.weight <= _MINMIX]
        n_fix = min(len(defunct), want - old + len(defunct)) if want > old - len(defunct) else 0
        for _ in range(n_fix):
            slot = next(i for i, m in enumerate(stream.mixtures) if m.weight <= _MINMIX)
            m = _heaviest(stream.mixtures, counts, threshold, where, it.model)
            first, second = _split(stream.mixtures[m])
            stream.mixtures[m], stream.mixtures[slot] = first, second
            counts[m] += 1
            counts[slot] = counts[m]
        while len(stream.mixtures) < want:
            m = _heaviest(stream.mixtures, counts, threshold, where, it.model)
            first, second = _split(stream.mixtures[m])
            counts[m] += 1
            stream.mixtures[m] = first
            stream.mixtures.append(second)
            counts.append(counts[m])
        before += old
        after += want
    return before, after


def _heaviest(mixtures, counts, threshold, where, model):
    best, best_score = 0, None
    for i, mix in enumerate(mixtures):
        score = np.float32(np.float32(mix.weight) - np.float32(counts[i]))
        if counts[i] < 5000 and mix.gaussian.gconst < threshold:
            score = np.float32(score - np.float32(5000.0))
            counts[i] = 5000
        if best_score is None or score > best_score:
            best, best_score = i, score
    if mixtures[best].weight <= _MINMIX:
        raise UsageError(f"{where}: MU: the heaviest component of a stream of {model!r} "
                         f"is defunct")
    return best


def _split(mix):
    """Two copies of `mix`, half weight, means moved by +-0.2 standard deviations."""
    g = mix.gaussian
    if g.is_full:
        cov = np.linalg.inv(g.inv_covar)
        sd = np.sqrt(np.diag(cov))
    else:
        sd = np.sqrt(g.variance)
    step = (sd * _PERTURB_DEPTH).astype(np.float32)
    mean32 = g.mean.astype(np.float32)
    weight = float(np.float32(np.float32(mix.weight) / np.float32(2.0)))
    halves = []
    for sign in (1, -1):
        mean = (mean32 + np.float32(sign) * step).astype(np.float64)
        if g.is_full:
            clone = Gaussian.full(mean, g.inv_covar.copy(), g.gconst)
        else:
            clone = Gaussian.diagonal(mean, g.variance.copy(), g.gconst)
        halves.append(Mixture(weight, clone))
    return halves


def _part_of_file(loaded, index):
    """The model names and macro keys that were loaded from file `index`."""
    ms = loaded.model_set
    names = [n for n, h in ms.hmms.items() if loaded.origin.get(("h", h.name)) == index]
    macro_keys = [(k, n) for k, t in ms.macros.items() for n in t
                  if loaded.origin.get((k, n)) == index]
    return names, macro_keys


def save_model_set(loaded: LoadResult, mmf_paths, *, out_file=None, out_dir=None,
                   binary=False) -> list:
    """Save a loaded model set as HHEd does; return the files written.

    Parameters
    ----------
    loaded : LoadResult
        From :func:`gaitkit.htk.mmf.load_mmfs` (it knows each part's file).
    mmf_paths : sequence of str
        The ``-H`` files, in the order they were loaded.
    out_file : str, optional
        HHEd's ``-w``: everything into this one file.
    out_dir : str, optional
        HHEd's ``-M``: each MMF into this folder under its own name.
    binary : bool
        HHEd's ``-B``.
    """
    ms = loaded.model_set
    written = []
    if out_file is not None:
        data = format_mmf(ms, binary=binary, order=loaded.order)
        with atomic_write(out_file, "wb") as f:
            f.write(data)
        return [os.fspath(out_file)]
    for index, src in enumerate(mmf_paths):
        src = os.fspath(src)
        dest = os.path.join(out_dir, os.path.basename(src)) if out_dir is not None else src
        names, macro_keys = _part_of_file(loaded, index)
        data = format_mmf(ms, binary=binary, names=names, macros=macro_keys, order=loaded.order)
        with atomic_write(dest, "wb") as f:
            f.write(data)
        written.append(dest)
    return written


def run_hhed(mmf_paths, edit_script, hmm_list, *, out_file=None, out_dir=None, binary=False,
             log=None) -> LoadResult:
    """Load, edit and save: one run of HHEd.

    Parameters
    ----------
    mmf_paths : sequence of str
        The ``-H`` files.
    edit_script : str
        The edit command file.
    hmm_list : str
        The HMM list file.
    out_file, out_dir, binary
        As :func:`save_model_set`.
    log : callable, optional
        Receives HHEd's trace lines (``-T 1``).

    Returns
    -------
    LoadResult
    """
    if out_file is not None and out_dir is not None:
        raise UsageError("HHEd: give either -w FILE or -M DIR, not both")
    if not mmf_paths:
        raise UsageError("HHEd: no model files given (-H)")
    commands = read_edit_script(edit_script)
    loaded = load_mmfs(list(mmf_paths), hmm_list)
    ms = loaded.model_set
    if log is not None:
        physical = {id(h): h for h in ms.hmms.values()}
        max_states = max((h.num_states for h in physical.values()), default=0)
        max_mix = max((len(st.mixtures) for h in physical.values() for s in h.states
                       for st in s.streams), default=0)
        log("HHEd")
        log(f" {len(physical)}/{len(ms.hmms)} Models Loaded [{max_states} states max, "
            f"{max_mix} mixes max]")
    apply_edits(loaded, commands, script_path=os.fspath(edit_script), log=log)
    if log is not None:
        log("")
        log("Saving new HMM files ...")
    save_model_set(loaded, mmf_paths, out_file=out_file, out_dir=out_dir, binary=binary)
    if log is not None:
        log("Edit Complete")
    return loaded


# ---------------------------------------------------------------- the tool

@dataclass(frozen=True, kw_only=True)
class HHEdOptions(ToolOptions):
    """HHEd's options: ``hhed [options] edCmdFile hmmList``.

    Attributes
    ----------
    binary : bool
        ``-B`` (or ``SAVEBINARY`` in the configuration): save in binary.
    macro_files : tuple of str
        ``-H`` MMFs, in order.
    out_dir : str, optional
        ``-M``: save each MMF into this folder.
    out_file : str, optional
        ``-w``: save the whole model set into this one MMF.
    edit_script, hmm_list : str
    """
    TOOL = "HHEd"
    USAGE = "hhed [options] edCmdFile hmmList"
    MIN_POSITIONAL = 2
    MAX_POSITIONAL = 2
    binary: bool = flag("B", "save the models in binary")
    macro_files: tuple = switch("H", (), repeat=True, help="load this MMF (several allowed)")
    out_dir: str | None = switch("M", help="save each MMF into this folder")
    out_file: str | None = switch("w", help="save the whole model set into this one MMF")
    edit_script: str = positional()
    hmm_list: str = positional()


def run(options: HHEdOptions, out=None) -> int:
    """Run HHEd: load the MMFs, apply the edit script, save.

    Parameters
    ----------
    options : HHEdOptions
    out : file, optional
        The trace (standard output).

    Returns
    -------
    int
        0.
    """
    out = out or sys.stdout

    def say(line=""):
        out.write(line + "\n")
        out.flush()

    if options.scripts:
        raise UsageError("HHEd: -S is not used by HHEd")
    if options.version:
        say("gaitkit HHEd (HTK 3.4.1 / HTS 2.3 compatible model files)")
        return 0
    if options.edit_script is None or options.hmm_list is None:
        raise UsageError(f"HHEd: an edit script and an HMM list are needed; usage: "
                         f"{options.USAGE}")
    if options.echo_command:
        say(options.echo_line())
    config = (read_config(list(options.configs), tool="HHED") if options.configs
              else Config(tool="HHED"))
    binary = options.binary or bool(config.get_bool("SAVEBINARY", False, module="HMODEL"))
    if options.show_config:
        out.write(config.format())
    run_hhed(list(options.macro_files), options.edit_script, options.hmm_list,
             out_file=options.out_file, out_dir=options.out_dir, binary=binary,
             log=say if options.trace > 0 else None)
    if options.show_config:
        out.write(config.format())
    out.flush()
    return 0
