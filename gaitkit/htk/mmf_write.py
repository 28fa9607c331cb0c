"""Writing MMFs exactly as HTK's ``SaveHMMSet`` does, text or binary.

The rules, learnt from HTK's behaviour and its saved files:

* The file starts with ``~o`` and the global options: ``<STREAMINFO> S
  w1 .. wS`` on one line (then HTS's ``<MSDINFO>`` line when a stream is
  multi-space), then ``<VECSIZE> n<NULLD><USER_D_A><DIAGC>`` on one line.
* Then the macros, in HTK's hash-table order (a bucket per name,
  ``hash = c + 31 * hash`` over the name's bytes, modulo 250007; inside a
  bucket the newest first): first the "atomic" ones (``~u ~v ~i ~c ~w ~d
  ~t`` together, in one pass), then ``~m``, then ``~s``, then the models
  ``~h`` in the same order.  ``~x`` macros are not saved (HTK does not).
* Text numbers are ``" %e"`` of the float32 value, a vector or matrix row
  per line; counts are ``" %d"``; macro names are written quoted.  Binary
  keywords are ``:`` + one byte, counts big-endian int16, values
  big-endian float32; macro headers and the parameter/covariance kinds
  stay text, and no newlines are written.
* A part that is a macro is written as a reference (``~v "name"``)
  wherever it is used.  ``<GCONST>`` is written for every Gaussian (the
  stored value, else computed as HTK's ``FixGConsts``).  ``<NUMMIXES>`` only
  when a stream has more than one component, ``<MIXTURE> m w`` only then,
  and components with weight <= 1e-5 are dropped.  ``<STREAM> s`` only
  with several streams.  ``<DURATION>`` only when the duration kind is
  not ``<NULLD>``.
* **Transition probabilities** (quirk 10): HTK holds ``log p`` in float32
  and writes ``exp(log p)``, each row renormalised in float32.  With
  ``htk_transitions=True`` (the default) this module does the same, so
  that a model read from an HTK file is written back byte for byte as
  HTK writes it; ``False`` writes ``float32(p)`` unchanged.
"""
from __future__ import annotations

import os

import numpy as np

from gaitkit.errors import GaitkitError
from gaitkit.fileio import atomic_write
from gaitkit.htk.mmf_scan import BINARY_CODES

__all__ = ["write_mmf", "format_mmf", "htk_hash", "htk_transitions", "MACHASHSIZE"]

#: Size of HTK's macro hash table (HModel's MACHASHSIZE).
MACHASHSIZE = 250007
_LZERO = -1.0e10
_LSMALL = -0.5e10
_MINLARG = 2.45e-308
_ATOMIC = ("u", "v", "i", "c", "w", "d", "t")


def htk_hash(name: str) -> int:
    """HTK's macro hash bucket of `name` (``hash = c + 31 * hash``, C ``char``)."""
    h = 0
    for byte in name.encode("utf-8", "surrogateescape"):
        c = byte - 256 if byte >= 128 else byte
        h = (c + 31 * h) & 0xFFFFFFFF
    return h % MACHASHSIZE


def htk_transitions(trans_mat) -> np.ndarray:
    """The transition matrix HTK writes for `trans_mat` (linear probabilities).

    HTK stores ``float32(log p)`` (``LZERO`` for p <= 2.45e-308), and when
    saving takes ``float32(exp(log p))`` and divides each row but the
    last by its float32 sum (added in order); the last row is zero.

    Parameters
    ----------
    trans_mat : array-like, shape (N, N)

    Returns
    -------
    ndarray of float32, shape (N, N)

    Raises
    ------
    GaitkitError
        A row (but the last) that is all zero or does not sum to 1 +- 0.01.
    """
    mat = np.asarray(trans_mat, dtype=np.float64)
    n = mat.shape[0]
    out = np.zeros((n, n), dtype=np.float32)
    p32 = mat.astype(np.float32).astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_p = np.where(p32 <= _MINLARG, _LZERO, np.log(np.where(p32 > 0, p32, 1.0)))
    log_p = log_p.astype(np.float32).astype(np.float64)
    with np.errstate(under="ignore"):
        lin = np.where(log_p < _LSMALL, 0.0, np.exp(log_p)).astype(np.float32)
    for i in range(n - 1):
        row_sum = np.add.accumulate(lin[i], dtype=np.float32)[-1]
        if row_sum == 0:
            raise GaitkitError(f"row {i + 1} of the transition matrix is all zero")
        if not 0.99 <= row_sum <= 1.01:
            raise GaitkitError(f"row {i + 1} of the transition matrix sums to {row_sum:g}, not 1")
        out[i] = lin[i] / row_sum
    return out


def _quote(name: str) -> str:
    """HTK's ``ReWriteString(name, NULL, DBL_QUOTE)``."""
    out = ['"']
    for ch in name:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 32 or ord(ch) == 127:
            out.append("\\%03o" % ord(ch))
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


class _Text:
    """Text output pieces."""
    binary = False

    def __init__(self):
        self.parts = []

    def sym(self, name):
        self.parts.append(f"<{name}>")

    def ints(self, values):
        self.parts.append("".join(f" {int(v)}" for v in values))

    def floats(self, values):
        vals = np.asarray(values, dtype=np.float64).astype(np.float32).astype(np.float64)
        self.parts.append((" %e" * vals.size) % tuple(vals.ravel().tolist()))

    def nl(self):
        self.parts.append("\n")

    def raw(self, text):
        self.parts.append(text)

    def header(self, kind, name):
        self.parts.append(f"~{kind} {_quote(name)}\n")

    def getvalue(self) -> bytes:
        return "".join(self.parts).encode("utf-8", "surrogateescape")


class _Binary:
    """Binary (``-B``) output pieces."""
    binary = True

    def __init__(self):
        self.parts = []

    def sym(self, name):
        self.parts.append(b":" + bytes((BINARY_CODES[name],)))

    def ints(self, values):
        self.parts.append(np.asarray(values, dtype=">i2").tobytes())

    def ints32(self, values):
        self.parts.append(np.asarray(values, dtype=">i4").tobytes())

    def floats(self, values):
        self.parts.append(np.asarray(values, dtype=np.float64).astype(">f4").tobytes())

    def nl(self):
        pass

    def raw(self, text):
        self.parts.append(text.encode("utf-8", "surrogateescape"))

    def header(self, kind, name):
        self.raw(f"~{kind} {_quote(name)}")

    def getvalue(self) -> bytes:
        return b"".join(self.parts)


class _Writer:
    def __init__(self, model_set, out, htk_trans):
        self.ms = model_set
        self.opt = model_set.options
        self.out = out
        self.htk_trans = htk_trans
        self.refs = {}
        for kind, table in model_set.macros.items():
            if kind in ("h", "o", "x"):
                continue
            for name, obj in table.items():
                self.refs.setdefault((kind, id(obj)), name)

    def ref(self, kind, obj, in_macro):
        """Write the reference ``~k "name"`` if `obj` is a macro; True if done."""
        if in_macro:
            return False
        name = self.refs.get((kind, id(obj)))
        if name is None:
            return False
        self.out.header(kind, name)
        return True

    # ------------------------------------------------------------ options
    def options(self):
        o, opt = self.out, self.opt
        if not opt.parm_kind:
            raise GaitkitError("the model set has no parameter kind (Options.parm_kind)")
        o.raw("~o\n")
        o.sym("STREAMINFO")
        o.ints([len(opt.stream_widths)] + list(opt.stream_widths))
        o.nl()
        if opt.msd_info is not None and any(opt.msd_info):
            o.sym("MSDINFO")
            o.ints([len(opt.msd_info)] + list(opt.msd_info))
            o.nl()
        o.sym("VECSIZE")
        o.ints([opt.vec_size])
        o.sym(opt.dur_kind or "NULLD")
        o.raw(f"<{opt.parm_kind}>")
        if opt.cov_kind:
            o.raw(f"<{opt.cov_kind}>")
        o.nl()

    # ------------------------------------------------------------ parts
    def vector(self, kind, keyword, vec, in_macro=False):
        if self.ref(kind, vec, in_macro):
            return
        vec = np.asarray(vec, dtype=np.float64)
        o = self.out
        o.sym(keyword)
        o.ints([vec.shape[0]])
        o.nl()
        o.floats(vec)
        o.nl()

    def trimat(self, kind, keyword, mat, in_macro=False):
        if self.ref(kind, mat, in_macro):
            return
        mat = np.asarray(mat, dtype=np.float64)
        if keyword == "LLTCOVAR":
            cov = np.linalg.inv(mat)
            mat = np.linalg.cholesky(0.5 * (cov + cov.T)).T
        n = mat.shape[0]
        o = self.out
        o.sym(keyword)
        o.ints([n])
        o.nl()
        if o.binary:
            o.floats(mat[np.triu_indices(n)])
        else:
            for i in range(n):
                o.floats(mat[i, i:])
                o.nl()

    def transp(self, mat, in_macro=False):
        if self.ref("t", mat, in_macro):
            return
        mat = np.asarray(mat, dtype=np.float64)
        n = mat.shape[0]
        if self.htk_trans:
            rows = htk_transitions(mat)
        else:
            rows = mat.astype(np.float32)
            rows[n - 1] = 0.0
        o = self.out
        o.sym("TRANSP")
        o.ints([n])
        o.nl()
        if o.binary:
            o.floats(rows)
        else:
            for i in range(n):
                o.floats(rows[i])
                o.nl()

    def gaussian(self, g, in_macro=False):
        if self.ref("m", g, in_macro):
            return
        self.vector("u", "MEAN", g.mean)
        if g.is_full:
            if self.opt.cov_kind == "LLTC":
                self.trimat("c", "LLTCOVAR", g.inv_covar)
            else:
                self.trimat("i", "INVCOVAR", g.inv_covar)
        else:
            self.vector("v", "VARIANCE", g.variance)
        gconst = g.gconst if g.gconst is not None else g.compute_gconst()
        o = self.out
        o.sym("GCONST")
        o.floats([gconst])
        o.nl()

    def state(self, st, in_macro=False):
        if self.ref("s", st, in_macro):
            return
        o = self.out
        n_mix = [len(s.mixtures) for s in st.streams]
        if any(m > 1 for m in n_mix):
            o.sym("NUMMIXES")
            if o.binary:
                o.ints32(n_mix)     # HTK writes the component counts as int32
            else:
                o.ints(n_mix)
            o.nl()
        if st.stream_weights is not None:
            self.vector("w", "SWEIGHTS", st.stream_weights)
        many = len(st.streams) > 1
        for s, stream in enumerate(st.streams, 1):
            if many:
                o.sym("STREAM")
                o.ints([s])
                o.nl()
            for m, mix in enumerate(stream.mixtures, 1):
                # HTK's PutStreamInfo writes every component, a defunct one
                # (weight <= MINMIX) too: HInit keeps its mean and variance
                w = float(np.float32(mix.weight))
                if len(stream.mixtures) > 1:
                    o.sym("MIXTURE")
                    o.ints([m])
                    o.floats([w])
                    o.nl()
                self.gaussian(mix.gaussian)
        if self.opt.dur_kind not in (None, "NULLD") and st.duration is not None:
            self.vector("d", "DURATION", st.duration)

    def hmm(self, hmm):
        o = self.out
        o.header("h", hmm.name)
        o.sym("BEGINHMM")
        o.nl()
        o.sym("NUMSTATES")
        o.ints([hmm.num_states])
        o.nl()
        for i, st in enumerate(hmm.states, 2):
            o.sym("STATE")
            o.ints([i])
            o.nl()
            self.state(st)
        self.transp(hmm.trans_mat)
        if self.opt.dur_kind not in (None, "NULLD") and hmm.duration is not None:
            self.vector("d", "DURATION", hmm.duration)
        o.sym("ENDHMM")
        o.nl()

    def macro(self, kind, name, obj):
        self.out.header(kind, name)
        if kind == "u":
            self.vector("u", "MEAN", obj, True)
        elif kind == "v":
            self.vector("v", "VARIANCE", obj, True)
        elif kind == "w":
            self.vector("w", "SWEIGHTS", obj, True)
        elif kind == "d":
            self.vector("d", "DURATION", obj, True)
        elif kind == "i":
            self.trimat("i", "INVCOVAR", obj, True)
        elif kind == "c":
            self.trimat("c", "LLTCOVAR", obj, True)
        elif kind == "t":
            self.transp(obj, True)
        elif kind == "m":
            self.gaussian(obj, True)
        elif kind == "s":
            self.state(obj, True)


def _select_hmms(model_set, names):
    unique, seen = [], set()
    if names is None:
        candidates = list(model_set.hmms.values())
    else:
        by_physical = {h.name: h for h in model_set.hmms.values()}
        candidates = []
        for n in names:
            hmm = model_set.hmms.get(n) or by_physical.get(n)
            if hmm is None:
                raise GaitkitError(f"no model named {n!r} in the model set")
            candidates.append(hmm)
    for hmm in candidates:
        if id(hmm) not in seen:
            seen.add(id(hmm))
            unique.append(hmm)
    return unique


def _htk_order(items, order):
    """Sort ``(name, ...)`` items into HTK's hash-table order.

    `order` gives each item's creation rank; in a bucket the newest comes first.
    """
    return sorted(items, key=lambda it: (htk_hash(it[0]), -order[it[1]]))


def format_mmf(model_set, *, binary=False, names=None, macros=True, order=None,
               htk_transitions=True) -> bytes:
    """The bytes :func:`write_mmf` writes (see there)."""
    out = _Binary() if binary else _Text()
    w = _Writer(model_set, out, htk_transitions)
    w.options()
    hmms = _select_hmms(model_set, names)
    if order is None:
        rank = {}
        for hmm in model_set.hmms.values():
            rank.setdefault(("h", hmm.name), len(rank))
        for kind, table in model_set.macros.items():
            for name in table:
                rank.setdefault((kind, name), len(rank))
    else:
        rank = dict(order)
        for hmm in model_set.hmms.values():
            rank.setdefault(("h", hmm.name), len(rank))
        for kind, table in model_set.macros.items():
            for name in table:
                rank.setdefault((kind, name), len(rank))
    if macros:
        table = model_set.macros
        if macros is not True:
            wanted = set(macros)
            table = {k: {n: o for n, o in t.items() if (k, n) in wanted} for k, t in table.items()}
        atomic = [(name, (kind, name), obj) for kind in _ATOMIC
                  for name, obj in table.get(kind, {}).items()]
        for name, key, obj in _htk_order(atomic, rank):
            w.macro(key[0], name, obj)
        for kind in ("m", "s"):
            items = [(name, (kind, name), obj) for name, obj in table.get(kind, {}).items()]
            for name, key, obj in _htk_order(items, rank):
                w.macro(kind, name, obj)
    models = [(hmm.name, ("h", hmm.name), hmm) for hmm in hmms]
    for _, _, hmm in _htk_order(models, rank):
        w.hmm(hmm)
    return out.getvalue()


def write_mmf(path, model_set, *, binary=False, names=None, macros=True, order=None,
              htk_transitions=True):
    """Write `model_set` to `path` as HTK's ``SaveHMMSet`` would.

    Parameters
    ----------
    path : str or os.PathLike
        Written atomically.
    model_set : ModelSet
    binary : bool
        HTK's ``-B`` binary form.
    names : sequence of str, optional
        The models to write (logical or physical names); default all.
        ``[]`` writes only ``~o`` and the macros (HInit's ``macros`` file).
    macros : bool or iterable of (kind, name)
        Write the macro definitions (all, none, or these).  Parts that are
        macros are written as references either way, as HTK does; a file
        of one model with ``macros=False`` is HInit's/HRest's model file.
    order : dict, optional
        ``(kind, name) -> creation rank``, deciding the order inside a hash
        bucket (as :func:`gaitkit.htk.mmf.load_mmfs` reports it); default:
        the model set's order, models first.
    htk_transitions : bool
        Write transitions through HTK's float32 log round trip (default),
        or as ``float32(p)``.

    Raises
    ------
    GaitkitError
        No parameter kind, an unknown model name, a transition row that
        does not sum to 1.
    """
    data = format_mmf(model_set, binary=binary, names=names, macros=macros, order=order,
                      htk_transitions=htk_transitions)
    with atomic_write(os.fspath(path), "wb") as f:
        f.write(data)
