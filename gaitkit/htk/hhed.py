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

Edit commands:

* ``MU n|+n|*n items`` (mixture splitting, HTK's rules, see :func:`mix_up`);
* ``TI name items`` (tie states, transition matrices, mixture components,
  means or covariances into the macro ``~k name``, see :func:`tie`);
* ``AT i j prob items`` / ``RT i j items`` (add or remove the transition
  ``i -> j`` of the named transition matrices, see :func:`edit_transitions`);
* ``SH`` (HHEd's summary of the macros each model uses, see
  :func:`show_hmm_set`).

Any other HHEd command is a :class:`~gaitkit.errors.UsageError` naming it.
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass

import numpy as np

from gaitkit.errors import HTKFormatError, UsageError
from gaitkit.hmm.model import LOG_2PI, Gaussian, Mixture
from gaitkit.htk.args import ToolOptions, flag, positional, switch
from gaitkit.htk.config import Config, read_config
from gaitkit.htk.hhed_items import parse_item_list
from gaitkit.htk.mmf import LoadResult, load_mmfs
from gaitkit.htk.mmf_write import format_mmf, htk_hash
from gaitkit.fileio import atomic_write

__all__ = ["EditCommand", "read_edit_script", "apply_edits", "mix_up", "tie",
           "edit_transitions", "show_hmm_set", "save_model_set", "run_hhed", "HHED_COMMANDS",
           "HHEdOptions", "run"]

_MINMIX = 1.0e-5
_LZERO = -1.0e10
_LSMALL = -0.5e10
_MINLARG = 2.45e-308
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


class _EditSession:
    """What one HHEd run carries from command to command.

    HTK keeps these in file-level statics: whether the GCONSTs are stale
    after a covariance tie, the objects a tie left without users (purged
    before saving), and the last state/stream/component ``SH`` printed
    (it does not repeat a heading it printed last, even across models).
    """

    def __init__(self, loaded):
        self.loaded = loaded
        self.bad_gconst = False
        self.displaced = []
        self.shown = [None, None, None]

    def fix_gconsts(self):
        if self.bad_gconst:
            for mix in _unique_gaussians(self.loaded.model_set):
                mix.gaussian.gconst = _htk_gconst(mix.gaussian)
            self.bad_gconst = False


def apply_edits(loaded: LoadResult, commands, *, script_path=None, log=None, show=None,
                session=None) -> LoadResult:
    """Apply edit commands to a loaded model set (in place).

    Parameters
    ----------
    loaded : LoadResult
    commands : sequence of EditCommand
    script_path : str, optional
        Named in errors.
    log : callable, optional
        Receives HHEd's ``-T 1`` trace lines.
    show : callable, optional
        Receives the text ``SH`` prints (HHEd prints it whatever the trace).

    Raises
    ------
    UsageError
        An unknown command, a command gaitkit does not implement (all but
        ``MU``, ``TI``, ``AT``, ``RT`` and ``SH``), or bad arguments.
    """
    where = f"{script_path}:" if script_path else "line "
    session = session or _EditSession(loaded)
    for cmd in commands:
        place = f"{where}{cmd.line}"
        if cmd.name not in HHED_COMMANDS:
            raise UsageError(f"{place}: unknown HHEd command {cmd.name}")
        if cmd.name == "MU":
            target, items = _mu_arguments(cmd, place)
            session.bad_gconst = False   # SetGCStats recomputes every GCONST
            before, after = mix_up(loaded.model_set, target, items, where=place)
            if log is not None:
                log("")
                log(f"MU {target} {{}}")
                if isinstance(target, int):
                    log(f" Mixup to {target} components per stream")
                elif target.startswith("*"):
                    log(f" Mixup by {target[1:]} components per stream")
                else:
                    log(f" Mixup by {target[1:]} components per stream")
                log(f" MU: Number of mixes increased from {before} to {after}")
        elif cmd.name == "TI":
            if len(cmd.args) < 2:
                raise UsageError(f"{place}: TI needs a macro name and an item list")
            name = cmd.args[0].strip('"')
            items = " ".join(cmd.args[1:])
            if log is not None:
                log("")
                log(f"TI {name} {{}}")
                log(" Tie items")
            tie(loaded, name, items, where=place, session=session)
        elif cmd.name in ("AT", "RT"):
            adding = cmd.name == "AT"
            i, j, prob, items = _trans_arguments(cmd, place, adding, loaded.model_set)
            if log is not None:
                log("")
                if adding:
                    log(f"AT {i} {j} {prob:.3f} {{}}")
                    log(" Adding transitions to transP")
                else:
                    log(f"RT {i} {j} {{}}")
                    log(" Removing transitions from transP")
            n = edit_transitions(loaded.model_set, i, j, prob if adding else None, items,
                                 where=place)
            if log is not None:
                log(f" {cmd.name}: {n} transP matrices adjusted")
        elif cmd.name == "SH":
            text = show_hmm_set(loaded, session=session)
            if show is not None:
                show(text)
        else:
            raise UsageError(f"{place}: HHEd command {cmd.name} is not supported by gaitkit "
                             f"(MU, TI, AT, RT and SH are; an empty edit script merges "
                             f"and saves)")
    return loaded


def _trans_arguments(cmd, place, adding, model_set):
    """``AT i j prob items`` / ``RT i j items``, range-checked as HHEd does."""
    n_fixed = 3 if adding else 2
    if len(cmd.args) <= n_fixed:
        form = "AT i j prob {items}" if adding else "RT i j {items}"
        raise UsageError(f"{place}: {cmd.name} needs {form}")
    max_states = max(h.num_states for h in model_set.hmms.values())
    values = []
    for text, what, lo, hi in (
            (cmd.args[0], "from state", 1, max_states - 1),
            (cmd.args[1], "to state", 2, max_states)):
        if not text.lstrip("-").isdigit():
            raise UsageError(f"{place}: {cmd.name}: {what} must be an integer, got {text!r}")
        v = int(text)
        if not lo <= v <= hi:
            raise UsageError(f"{place}: {cmd.name}: {what} {v} out of range {lo}..{hi}")
        values.append(v)
    prob = 0.0
    if adding:
        try:
            prob = float(cmd.args[2])
        except ValueError:
            raise UsageError(f"{place}: AT: transition probability must be a number, "
                             f"got {cmd.args[2]!r}") from None
        if not 0.0 <= prob <= 0.999999:
            raise UsageError(f"{place}: AT: transition probability {prob} out of range "
                             f"0..0.999999")
    return values[0], values[1], prob, " ".join(cmd.args[n_fixed:])


def edit_transitions(model_set, from_state, to_state, prob, items, *, where="AT") -> int:
    """HHEd's ``AT`` (`prob` given) or ``RT`` (`prob` None) on transition matrices.

    The transition ``from_state -> to_state`` (HTK numbers, 1-based) is set
    to `prob` (0 for ``RT``) and the rest of the row is scaled so that the
    row sums to one again.  As HTK does, the arithmetic is float32 on the
    float32 logarithms the model file's values load as, and each shared
    matrix is edited once.

    Parameters
    ----------
    model_set : ModelSet
        Edited in place.
    from_state, to_state : int
    prob : float or None
    items : str
        An item list of transition matrices, e.g. ``"{*.transP}"``.

    Returns
    -------
    int
        The number of matrices changed.
    """
    picked = parse_item_list(items, model_set, where=where, htk_order=True)
    if any(it.kind != "t" for it in picked):
        raise UsageError(f"{where}: AT/RT need transition items such as {{*.transP}}, "
                         f"got {items!r}")
    p_new = np.float32(prob or 0.0)
    seen, edited = set(), 0
    for it in picked:
        hmm = model_set.hmms[it.model]
        mat = hmm.trans_mat
        if id(mat) in seen:
            continue
        seen.add(id(mat))
        n = hmm.num_states
        if not (1 <= from_state <= n - 1 and 2 <= to_state <= n):
            raise UsageError(f"{where}: states ({from_state}->{to_state}) out of range for "
                             f"{hmm.name!r} ({n} states)")
        # HTK's log and exp are double precision, stored in float32
        row = mat[from_state - 1].astype(np.float32).astype(np.float64)
        log_row = np.where(row <= _MINLARG, _LZERO,
                           np.log(np.where(row > 0, row, 1.0))).astype(np.float32)
        log_row = log_row.astype(np.float64)
        lin = np.where(log_row < _LSMALL, 0.0, np.exp(log_row)).astype(np.float32)
        total = np.float32(0.0)
        for k in range(n):
            if k != to_state - 1:
                total = np.float32(total + lin[k])
        total = np.float32(float(total) / (1.0 - float(p_new)))
        new_row = (lin / total).astype(np.float32)
        new_row[to_state - 1] = p_new
        # held as linear values whose float32 logarithm is HTK's stored one
        mat[from_state - 1] = np.where(new_row < _MINLARG, 0.0, new_row).astype(np.float64)
        edited += 1
    return edited


def tie(loaded: LoadResult, name, items, *, where="TI", session=None):
    """HHEd's ``TI``: tie the named parts into one macro ``~k name``.

    Which values the macro keeps follows HTK (items in HTK's order, see
    :func:`gaitkit.htk.hhed_items.parse_item_list`):

    * states (``~s``): the "typical" state, the one whose stream-1
      components have the largest sum of GCONSTs (a defunct component
      counts -200), the first such on equal sums;
    * transition matrices (``~t``), mixture components (``~m``) and full
      covariances (``~i``): the first item's;
    * means (``~u``): the average of the distinct means (in float32; a
      mean that was already a macro counts once per component using it);
    * diagonal variances (``~v``): the element-wise maximum; every GCONST
      is then recomputed before the next edit that needs them and before
      saving.

    A macro the tie leaves unused is dropped when the set is saved.

    Parameters
    ----------
    loaded : LoadResult
        Edited in place (the new macro is registered in its first file).
    name : str
        The macro name.
    items : str
        An item list of one kind: ``{(L,R).state[2]}``, ``{*.transP}``,
        ``{*.state[3].mix[1]}``, ``{*.state[4].mix[1].mean}``,
        ``{*.state[5].mix[1].cov}``.
    """
    ms = loaded.model_set
    session = session or _EditSession(loaded)
    picked = parse_item_list(items, ms, where=where, htk_order=True)
    if not picked:
        raise UsageError(f"{where}: TI {name}: the item list {items!r} names nothing to tie")
    kinds = {it.kind for it in picked}
    if len(kinds) != 1 or kinds & {"h", "p"}:
        raise UsageError(f"{where}: TI {name}: gaitkit ties states, transP, mix[...], "
                         f".mean or .cov items of one kind, got {items!r}")
    kind = kinds.pop()

    def mixture(it):
        return ms.hmms[it.model].states[it.state - 2].streams[it.stream - 1].mixtures[it.mix - 1]

    if kind == "s":
        session.fix_gconsts()
        macro_kind, best, best_sum = "s", None, np.float32(_LZERO)
        for it in picked:
            st = ms.hmms[it.model].states[it.state - 2]
            total = np.float32(0.0)
            for mix in st.streams[0].mixtures:
                g = mix.gaussian
                term = (g.gconst if g.gconst is not None else _htk_gconst(g)) \
                    if mix.weight > _MINMIX else -200.0
                total = np.float32(total + np.float32(term))
            if total > best_sum:
                best, best_sum = st, total
        kept = best if best is not None else ms.hmms[picked[0].model].states[picked[0].state - 2]
        for it in picked:
            hmm = ms.hmms[it.model]
            old = hmm.states[it.state - 2]
            if old is not kept:
                session.displaced.append(old)
            hmm.states[it.state - 2] = kept
    elif kind == "t":
        macro_kind = "t"
        kept = ms.hmms[picked[0].model].trans_mat
        for it in picked:
            hmm = ms.hmms[it.model]
            if hmm.trans_mat is not kept:
                session.displaced.append(hmm.trans_mat)
                hmm.trans_mat = kept
    elif kind == "m":
        macro_kind = "m"
        kept = mixture(picked[0]).gaussian
        for it in picked:
            mix = mixture(it)
            if mix.gaussian is not kept:
                session.displaced.append(mix.gaussian)
                mix.gaussian = kept
    elif kind == "u":
        macro_kind = "u"
        kept = mixture(picked[0]).gaussian.mean
        users = _users(ms, lambda g: g.mean, kept)
        use = users if _macro_name(ms, "u", kept) is not None else 1
        total = kept.astype(np.float32) * np.float32(use)
        for it in picked:
            g = mixture(it).gaussian
            if g.mean is not kept:
                if g.mean.shape != kept.shape:
                    raise UsageError(f"{where}: TI {name}: mean sizes differ "
                                     f"({kept.shape[0]} and {g.mean.shape[0]})")
                total = (total + g.mean.astype(np.float32)).astype(np.float32)
                session.displaced.append(g.mean)
                g.mean = kept
                use += 1
        kept[:] = (total / np.float32(use)).astype(np.float32)
    else:  # covariance
        first = mixture(picked[0]).gaussian
        full = first.is_full
        macro_kind = "i" if full else "v"
        kept = first.inv_covar if full else first.variance
        for it in picked:
            g = mixture(it).gaussian
            if g.is_full != full:
                raise UsageError(f"{where}: TI {name}: cannot tie diagonal and full "
                                 f"covariances together")
            cur = g.inv_covar if full else g.variance
            if cur is kept:
                continue
            if cur.shape != kept.shape:
                raise UsageError(f"{where}: TI {name}: covariance sizes differ "
                                 f"({kept.shape[0]} and {cur.shape[0]})")
            if full:
                g.inv_covar = kept
            else:
                kept[:] = np.maximum(kept.astype(np.float32), cur.astype(np.float32))
                g.variance = kept
            session.displaced.append(cur)
        session.bad_gconst = True
    _new_macro(loaded, macro_kind, name, kept, where)


def _users(model_set, part, obj) -> int:
    """How many distinct Gaussians of the set hold `obj` as ``part(g)``."""
    return sum(1 for mix in _unique_gaussians(model_set) if part(mix.gaussian) is obj)


def _macro_name(model_set, kind, obj):
    for name, value in model_set.macros.get(kind, {}).items():
        if value is obj:
            return name
    return None


def _new_macro(loaded, kind, name, obj, where):
    """Register `obj` as the macro ``~kind name`` (HTK: newest, in the first file)."""
    table = loaded.model_set.macros.setdefault(kind, {})
    old = _macro_name(loaded.model_set, kind, obj)
    if old is not None:         # a tie re-names the kept macro
        del table[old]
        loaded.order.pop((kind, old), None)
        loaded.origin.pop((kind, old), None)
    if name in table:
        raise UsageError(f"{where}: TI: the macro ~{kind} {name!r} already exists")
    table[name] = obj
    loaded.order[(kind, name)] = max(loaded.order.values(), default=-1) + 1
    loaded.origin[(kind, name)] = 0


def _purge_displaced(loaded, session):
    """Drop the macros whose objects a tie left without users (HTK's PurgeMacros)."""
    if not session.displaced:
        return
    ms = loaded.model_set
    used = set()
    for hmm in ms.hmms.values():
        used.add(id(hmm.trans_mat))
        for st in hmm.states:
            used.add(id(st))
            for stream in st.streams:
                for mix in stream.mixtures:
                    g = mix.gaussian
                    used.update((id(g), id(g.mean), id(g.variance), id(g.inv_covar)))
    gone = {id(obj) for obj in session.displaced} - used
    for kind, table in ms.macros.items():
        for name in [n for n, obj in table.items() if id(obj) in gone]:
            del table[name]
            loaded.order.pop((kind, name), None)
            loaded.origin.pop((kind, name), None)


def show_hmm_set(loaded: LoadResult, *, session=None) -> str:
    """The text of HHEd's ``SH``: each physical model and the macros it uses.

    Models come in HTK's hash-table order.  A heading (``State``,
    ``Stream``, ``Mix``) is printed only when it differs from the last one
    printed, as HHEd does, so a state tied in two models in a row is named
    once.  The text starts with ``Summary of Current HMM Set`` and ends
    with a ``------------`` line.
    """
    ms = loaded.model_set
    session = session or _EditSession(loaded)
    names = {}
    for kind, table in ms.macros.items():
        for name, obj in table.items():
            names.setdefault((kind, id(obj)), name)
    physical = {}
    for hmm in ms.hmms.values():
        physical.setdefault(hmm.name, hmm)
    rank = loaded.order
    order = sorted(physical, key=lambda n: (htk_hash(n), -rank.get(("h", n), 0)))
    out = ["Summary of Current HMM Set\n"]
    shown = session.shown

    def where(state, stream, mix):
        if state != shown[0]:
            out.append(f"\n  State {state}: ")
            shown[:] = [state, None, None]
        if stream is not None and stream != shown[1]:
            out.append(f"\n    Stream {stream}: ")
            shown[1], shown[2] = stream, None
        if mix is not None and mix != shown[2]:
            out.append(f"\n      Mix {mix}: ")
            shown[2] = mix

    for number, name in enumerate(order, 1):
        hmm = physical[name]
        out.append(f"\n{number}.Name: {name}")
        t_name = names.get(("t", id(hmm.trans_mat)))
        if t_name is not None:
            out.append(f"\n   TransP:  ~t:{t_name}")
        for i, st in enumerate(hmm.states, 2):
            for kind, obj in (("s", st), ("d", st.duration), ("w", st.stream_weights)):
                macro = names.get((kind, id(obj))) if obj is not None else None
                if macro is not None:
                    where(i, None, None)
                    out.append(f" ~{kind}:{macro}")
            for s, stream in enumerate(st.streams, 1):
                for m, mix in enumerate(stream.mixtures, 1):
                    if not mix.weight > _MINMIX:
                        continue
                    g = mix.gaussian
                    cov_kind = "i" if g.is_full else "v"
                    for kind, obj in (("m", g), ("u", g.mean),
                                      (cov_kind, g.inv_covar if g.is_full else g.variance)):
                        macro = names.get((kind, id(obj)))
                        if macro is not None:
                            where(i, s, m)
                            out.append(f" ~{kind}:{macro}")
    out.append("\n------------\n")
    return "".join(out)


def _mu_arguments(cmd, place):
    args = list(cmd.args)
    if args and args[0] in ("+", "*") and len(args) > 1:
        args = [args[0] + args[1]] + args[2:]
    if len(args) < 2:
        raise UsageError(f"{place}: MU needs a number of mixtures and an item list")
    text = args[0]
    digits = text[1:] if text[:1] in ("+", "*") else text
    if not digits.isdigit() or int(digits) < 1:
        raise UsageError(f"{place}: MU: mixture target must be a positive integer "
                         f"(or +n, *n), got {text!r}")
    return (text if text[:1] in ("+", "*") else int(text)), " ".join(args[1:])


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
        The number of components wanted, ``"+n"`` for n more or ``"*n"``
        for n times as many.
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
    mode = str(target)[0] if isinstance(target, str) else ""
    amount = int(str(target).lstrip("+*"))
    # SetGCStats: every GCONST recomputed (FixAllGConsts), then their mean and spread
    gconsts = []
    for mix in _unique_gaussians(model_set):
        g = mix.gaussian
        g.gconst = _htk_gconst(g)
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
        want = old + amount if mode == "+" else old * amount if mode == "*" else amount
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


def _htk_gconst(g) -> float:
    """GCONST as HTK's FixGConsts leaves it (float32).

    For a full covariance HTK rounds ``log|P|`` (from a Cholesky factor of
    the precision) to float32 before adding ``n log(2 pi)``.
    """
    if not g.is_full:
        return float(np.float32(g.compute_gconst()))
    log_det_prec = g.dim * LOG_2PI - g.compute_gconst()
    return float(np.float32(g.dim * LOG_2PI - float(np.float32(log_det_prec))))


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
        # HTK inverts the float32 precision by Cholesky in double and keeps
        # the covariance in float32 before taking the square root
        cov = np.linalg.inv(g.inv_covar)
        sd = np.sqrt(np.diag(cov).astype(np.float32).astype(np.float64))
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
             log=None, show=None) -> LoadResult:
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
    show : callable, optional
        Receives the text of each ``SH`` command.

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
    session = _EditSession(loaded)
    apply_edits(loaded, commands, script_path=os.fspath(edit_script), log=log, show=show,
                session=session)
    if log is not None:
        log("")
        log("Saving new HMM files ...")
    session.fix_gconsts()
    _purge_displaced(loaded, session)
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
             log=say if options.trace > 0 else None, show=out.write)
    if options.show_config:
        out.write(config.format())
    out.flush()
    return 0
