"""HTK model files (MMFs): text and binary, read into :mod:`gaitkit.hmm` and written back.

``read_mmf`` loads one or several MMFs (HTK's ``-H`` files) into one
:class:`~gaitkit.hmm.ModelSet`; ``write_mmf`` saves a model set the way
HTK's ``SaveHMMSet`` does, byte for byte (see :mod:`gaitkit.htk.mmf_write`).

What is read
------------
* ``~o`` global options: ``<STREAMINFO>``, ``<MSDINFO>`` (HTS),
  ``<VECSIZE>``, the parameter kind, the duration kind (``<NULLD>`` ...)
  and the covariance kind (``<DIAGC>``, ``<FULLC>``, ``<LLTC>``,
  ``<INVDIAGC>``).  Options may also appear inside ``<BEGINHMM>``.
* ``~h`` models and the shared macros ``~s`` (state), ``~m`` (Gaussian),
  ``~u`` (mean), ``~v`` (variance), ``~i`` (inverse covariance), ``~c``
  (Choleski factor), ``~x`` (transform matrix), ``~t`` (transition
  matrix), ``~w`` (stream weights), ``~d`` (duration vector).  A macro is
  one Python object: every state, Gaussian or model that references it
  holds that same object, and ``ModelSet.macros[kind][name]`` is it.
* Keywords are case-insensitive; text and binary keywords may be mixed.

Numbers are held as HTK holds them: every value is rounded to float32
(then kept as float64); GCONST is the file's value when given, else
``None`` (computed on use or when written, as HTK's ``FixGConsts``).
Transition matrices are linear probabilities (HTK holds their float32
logarithms; :mod:`gaitkit.htk.mmf_write` reproduces that on output).
A full covariance is held as HTK holds it, the inverse (``<INVCOVAR>``,
upper triangle row by row in the file); ``<LLTCOVAR>`` (HTK's ``L`` with
``Sigma = L L'``, written column by column) is converted to it.

Every error in a file is an :class:`~gaitkit.errors.HTKFormatError`
naming the file and the place (line:column, or byte offset in a binary
file).
"""
from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field

import numpy as np

from gaitkit.errors import GaitkitWarning, HTKFormatError
from gaitkit.hmm.model import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream
from gaitkit.htk.hmmlist import read_hmm_entries
from gaitkit.htk.mmf_scan import Scanner
from gaitkit.htk.mmf_write import format_mmf, htk_transitions, write_mmf

__all__ = ["read_mmf", "parse_mmf", "write_mmf", "format_mmf", "load_mmfs", "LoadResult",
           "htk_transitions", "MINMIX"]

#: HTK's smallest mixture weight that is used: a lighter component is
#: defunct (not scored), but kept and written, as HTK writes it.
MINMIX = 1.0e-5

_DUR_KINDS = ("NULLD", "POISSOND", "GAMMAD", "RELD", "GEND")
_COV_KEYWORDS = {"DIAGC": "DIAGC", "FULLC": "FULLC", "INVDIAGC": "INVDIAGC",
                 "LLTC": "LLTC", "XFORMC": "XFORMC"}
_OPTION_KEYWORDS = frozenset(("NUMSTATES", "STREAMINFO", "VECSIZE", "MSDINFO", "PROJSIZE",
                              "HMMSETID") + _DUR_KINDS + tuple(_COV_KEYWORDS))
_MACRO_NAMES = {"s": "state", "m": "Gaussian", "u": "mean", "v": "variance",
                "i": "inverse covariance", "c": "Choleski covariance", "x": "transform",
                "t": "transition matrix", "w": "stream weights", "d": "duration"}
_UNSUPPORTED_MACROS = {"r": "regression trees", "a": "adaptation transforms",
                       "b": "base classes", "g": "transform sets", "f": "linear transforms",
                       "y": "bias vectors", "j": "input transforms", "q": "HTS question macros",
                       "z": "HTS macros", "F": "ANN features", "L": "ANN layers",
                       "M": "ANN matrices", "N": "ANN models", "V": "ANN vectors"}
_MAX_STREAMS = 32


def _read_bytes(path: str, what: str) -> bytes:
    """The whole of file `path`; `what` it is names it in the error."""
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError as exc:
        raise HTKFormatError(f"cannot read the {what}: {exc.strerror}", path) from None


# ====================================================================== loading

@dataclass
class _OptionState:
    """The global options while files are being read (HTK's HMMSet fields)."""
    vec_size: int = 0
    stream_widths: tuple = ()
    parm_kind: str | None = None
    cov_kind: str | None = None
    dur_kind: str = "NULLD"
    msd_info: tuple | None = None
    num_states: int = 0
    frozen: bool = False


@dataclass
class LoadResult:
    """What :func:`load_mmfs` found: the model set and where each part came from.

    Attributes
    ----------
    model_set : ModelSet
    origin : dict
        ``(kind, name) -> index`` of the file (0-based, in the order
        given) each macro (``kind`` ``"v"``, ``"s"`` ...) or model
        (``kind`` ``"h"``, physical name) was defined in.
    order : dict
        ``(kind, name) -> n``: HTK's creation order (models of the HMM
        list first, then macros as met in the files), which decides the
        order inside a hash bucket when the set is saved.
    """
    model_set: ModelSet
    origin: dict = field(default_factory=dict)
    order: dict = field(default_factory=dict)


class _Loader:
    """Reads MMFs into one model set (no module state: one loader per call)."""

    def __init__(self, wanted):
        self.opt = _OptionState()
        self.macros = {}          # kind -> name -> object
        self.macro_place = {}     # (kind, name) -> "file:line"
        self.hmms = {}            # physical name -> HMM (file order)
        self.origin = {}
        self.order = {}
        self.wanted = wanted      # set of physical names, or None for all
        self.sc = None
        self.tok = None
        self.file_index = 0
        if wanted is not None:
            for name in wanted:
                self.order.setdefault(("h", name), len(self.order))

    # ---------------------------------------------------------------- helpers
    def error(self, message, pos=None):
        return self.sc.error(message, pos)

    def advance(self):
        self.tok = self.sc.next_token()
        return self.tok

    def place(self, pos):
        e = self.sc.error("", pos)
        return f"{e.path}:{e.place}"

    def expect_kw(self, *names):
        if not self.tok.is_kw(*names):
            want = " or ".join(f"<{n}>" for n in names)
            raise self.error(f"expected {want}, found {self.tok.describe()}", self.tok.pos)

    def lookup(self, kind, pos):
        name = self.sc.read_string(f"~{kind} macro name")
        try:
            obj = self.macros[kind][name]
        except KeyError:
            raise self.error(f"unknown macro ~{kind} {name!r} (a {_MACRO_NAMES.get(kind, kind)} "
                             f"macro must be defined before it is used)", pos) from None
        self.advance()
        return obj

    # ---------------------------------------------------------------- files
    def load_file(self, path, index):
        path = os.fspath(path)
        data = _read_bytes(path, "MMF")
        self.load_data(data, path, index)

    def load_data(self, data, path, index):
        self.sc = Scanner(data, path)
        self.file_index = index
        self.advance()
        while self.tok.kind != "eof":
            tok = self.tok
            if tok.kind != "macro":
                raise self.error(f"macro (~o, ~h, ~s, ...) expected, found {tok.describe()}",
                                 tok.pos)
            kind = tok.value
            if kind == "o":
                self.advance()
                self.parse_options(top_level=True)
                continue
            if kind in _UNSUPPORTED_MACROS:
                raise self.error(f"macro type ~{kind} ({_UNSUPPORTED_MACROS[kind]}) is not "
                                 f"supported by gaitkit", tok.pos)
            name = self.sc.read_string(f"~{kind} macro name")
            self.advance()
            if kind == "h":
                self.parse_model(name, tok.pos)
            else:
                if not self.opt.frozen:
                    raise self.error(f"macro ~{kind} {name!r} comes before the global options: "
                                     f"HTK needs ~o (or a model) first", tok.pos)
                self.define(kind, name, tok.pos)

    def define(self, kind, name, pos):
        table = self.macros.setdefault(kind, {})
        if name in table:
            raise self.error(f"macro ~{kind} {name!r} defined twice (first at "
                             f"{self.macro_place[(kind, name)]})", pos)
        if kind == "s":
            obj = self.parse_state(None, definition=True)
        elif kind == "m":
            obj = self.parse_gaussian(None, definition=True)
        elif kind in ("u", "v", "w", "d"):
            keyword = {"u": "MEAN", "v": "VARIANCE", "w": "SWEIGHTS", "d": "DURATION"}[kind]
            self.expect_kw(keyword)
            obj = self.parse_vector(keyword)
        elif kind in ("i", "c"):
            self.expect_kw("INVCOVAR" if kind == "i" else "LLTCOVAR")
            obj = self.parse_trimat(f"macro ~{kind} {name!r}")
        elif kind == "t":
            self.expect_kw("TRANSP")
            obj = self.parse_transp(None)
        elif kind == "x":
            self.expect_kw("XFORM")
            obj = self.parse_xform()
        else:  # pragma: no cover - the scanner only returns known types
            raise self.error(f"macro type ~{kind} is not supported by gaitkit", pos)
        table[name] = obj
        self.macro_place[(kind, name)] = self.place(pos)
        self.origin[(kind, name)] = self.file_index
        self.order.setdefault((kind, name), len(self.order))

    # ---------------------------------------------------------------- options
    def parse_options(self, top_level):
        """Options until a token that is not one (``~o`` or inside a model)."""
        seen_any = False
        while True:
            tok = self.tok
            if tok.kind == "parmkind":
                if self.opt.parm_kind not in (None, tok.value):
                    self.warn_change("parameter kind", self.opt.parm_kind, tok.value, tok.pos)
                self.opt.parm_kind = tok.value
            elif tok.kind == "keyword" and tok.value in _OPTION_KEYWORDS:
                self.parse_option(tok)
            else:
                break
            seen_any = True
            self.advance()
        if top_level and not seen_any:
            raise self.error(f"~o: global options expected, found {self.tok.describe()}",
                             self.tok.pos)
        if top_level:
            self.freeze(self.tok.pos)

    def warn_change(self, what, old, new, pos):
        warnings.warn(f"{self.place(pos)}: the {what} of the model set changes from "
                      f"{old} to {new}", GaitkitWarning, stacklevel=5)

    def read_stream_count(self, tag, tok) -> int:
        """The stream count after ``<STREAMINFO>`` or ``<MSDINFO>`` (`tag`), 1..max."""
        s = self.sc.read_int(tok.binary, f"<{tag}> stream count")
        if not 1 <= s <= _MAX_STREAMS:
            raise self.error(f"<{tag}> {s}: the number of streams must be "
                             f"1..{_MAX_STREAMS}", tok.pos)
        return s

    def parse_option(self, tok):
        b, value = tok.binary, tok.value
        sc = self.sc
        if value == "NUMSTATES":
            n = sc.read_int(b, "<NUMSTATES>")
            if n < 3:
                raise self.error(f"<NUMSTATES> {n}: a model needs at least 3 states "
                                 f"(entry, one emitting, exit)", tok.pos)
            self.opt.num_states = n
        elif value == "STREAMINFO":
            s = self.read_stream_count("STREAMINFO", tok)
            widths = tuple(sc.read_ints(s, b, "<STREAMINFO> stream widths"))
            if min(widths) < 1:
                raise self.error(f"<STREAMINFO>: stream widths must be positive, "
                                 f"got {list(widths)}", tok.pos)
            if self.opt.stream_widths not in ((), widths):
                self.warn_change("stream widths", self.opt.stream_widths, widths, tok.pos)
            self.opt.stream_widths = widths
        elif value == "MSDINFO":
            s = self.read_stream_count("MSDINFO", tok)
            flags = tuple(sc.read_ints(s, b, "<MSDINFO> flags"))
            if any(f not in (0, 1) for f in flags):
                raise self.error(f"<MSDINFO> flags must be 0 or 1, got {list(flags)}", tok.pos)
            self.opt.msd_info = flags
        elif value == "VECSIZE":
            n = sc.read_int(b, "<VECSIZE>")
            if n < 1:
                raise self.error(f"<VECSIZE> {n}: must be positive", tok.pos)
            if self.opt.vec_size not in (0, n):
                self.warn_change("vector size", self.opt.vec_size, n, tok.pos)
            self.opt.vec_size = n
        elif value in _DUR_KINDS:
            self.opt.dur_kind = "NULLD" if value == "NULLD" else value
        elif value in _COV_KEYWORDS:
            if value in ("XFORMC", "INVDIAGC"):
                raise self.error(f"<{value}> covariances are not supported by gaitkit", tok.pos)
            if self.opt.cov_kind not in (None, value):
                self.warn_change("covariance kind", self.opt.cov_kind, value, tok.pos)
            self.opt.cov_kind = value
        else:
            raise self.error(f"<{value}> is not supported by gaitkit", tok.pos)

    def freeze(self, pos):
        opt = self.opt
        if opt.frozen:
            return
        if opt.vec_size == 0:
            if not opt.stream_widths:
                raise self.error("the global options give neither <VECSIZE> nor <STREAMINFO>",
                                 pos)
            opt.vec_size = sum(opt.stream_widths)
        if not opt.stream_widths:
            opt.stream_widths = (opt.vec_size,)
        if sum(opt.stream_widths) != opt.vec_size:
            raise self.error(f"vector sizes disagree: <VECSIZE> {opt.vec_size} but the "
                             f"<STREAMINFO> widths {list(opt.stream_widths)} sum to "
                             f"{sum(opt.stream_widths)}", pos)
        if opt.msd_info is not None and len(opt.msd_info) != len(opt.stream_widths):
            raise self.error(f"<MSDINFO> has {len(opt.msd_info)} flags for "
                             f"{len(opt.stream_widths)} streams", pos)
        if opt.parm_kind is None:
            raise self.error("the global options give no parameter kind (e.g. <USER_D_A>)", pos)
        opt.frozen = True

    # ---------------------------------------------------------------- models
    def parse_model(self, name, pos):
        self.expect_kw("BEGINHMM")
        self.advance()
        if self.tok.is_kw("USE"):
            self.sc.read_string("<USE> macro name")
            self.advance()
        saved_states = self.opt.num_states
        self.parse_options(top_level=False)
        n_states = self.opt.num_states
        self.opt.num_states = saved_states if saved_states else 0
        if not self.tok.is_kw("STATE"):
            raise self.error(f"model {name!r}: expected <STATE> or an option, found "
                             f"{self.tok.describe()}", self.tok.pos)
        self.freeze(self.tok.pos)
        if n_states == 0:
            raise self.error(f"model {name!r}: <NUMSTATES> not given", self.tok.pos)
        states = [None] * (n_states - 2)
        while self.tok.is_kw("STATE"):
            tok = self.tok
            i = self.sc.read_int(tok.binary, "<STATE> index")
            if not 2 <= i <= n_states - 1:
                raise self.error(f"model {name!r}: state index {i} out of range 2..{n_states - 1}",
                                 tok.pos)
            if states[i - 2] is not None:
                raise self.error(f"model {name!r}: state {i} given twice", tok.pos)
            self.advance()
            states[i - 2] = self.parse_state(name, definition=False)
        missing = [i + 2 for i, s in enumerate(states) if s is None]
        if missing:
            raise self.error(f"model {name!r}: state {missing[0]} of {n_states} is missing",
                             self.tok.pos)
        tok = self.tok
        if tok.is_kw("TRANSP"):
            trans = self.parse_transp(name)
        elif tok.is_macro("t"):
            trans = self.lookup("t", tok.pos)
        else:
            raise self.error(f"model {name!r}: expected <TRANSP> or ~t, found {tok.describe()}",
                             tok.pos)
        if trans.shape != (n_states, n_states):
            raise self.error(f"model {name!r}: vector sizes disagree: transition matrix is "
                             f"{trans.shape[0]}x{trans.shape[1]} for <NUMSTATES> {n_states}",
                             tok.pos)
        duration = None
        if self.tok.is_kw("DURATION"):
            duration = self.parse_vector("DURATION")
        elif self.tok.is_macro("d"):
            duration = self.lookup("d", self.tok.pos)
        if not self.tok.is_kw("ENDHMM"):
            raise self.error(f"model {name!r}: expected <ENDHMM>, found {self.tok.describe()}",
                             self.tok.pos)
        self.advance()
        if self.wanted is not None and name not in self.wanted:
            return
        if name in self.hmms:
            # HTK re-reads a model it already has into the same definition: the last wins
            warnings.warn(f"{self.place(pos)}: model {name!r} defined again (first at "
                          f"{self.macro_place[('h', name)]}); the later definition is used, "
                          f"as HTK does", GaitkitWarning, stacklevel=4)
        self.hmms[name] = HMM(name, states, trans, duration)
        self.macro_place[("h", name)] = self.place(pos)
        self.origin[("h", name)] = self.file_index
        self.order.setdefault(("h", name), len(self.order))

    # ---------------------------------------------------------------- states
    def parse_state(self, model, definition):
        what = f"model {model!r}" if model else "~s macro"
        tok = self.tok
        if tok.is_macro("s"):
            if definition:
                raise self.error("a ~s macro must be defined by its contents, not by another ~s",
                                 tok.pos)
            return self.lookup("s", tok.pos)
        widths = self.opt.stream_widths
        n_streams = len(widths)
        n_mix = [1] * n_streams
        if tok.is_kw("NUMMIXES"):
            # HTK reads and writes the component counts as int32 in binary
            n_mix = self.sc.read_ints(n_streams, tok.binary, "<NUMMIXES>", int32=True)
            if min(n_mix) < 1:
                raise self.error(f"{what}: <NUMMIXES> must be positive, got {n_mix}", tok.pos)
            if max(n_mix) > 32767:
                # as the text form's 16-bit counts; a damaged int32 must not
                # make a billion empty components
                raise self.error(f"{what}: <NUMMIXES> {max(n_mix)} is more than 32767",
                                 tok.pos)
            self.advance()
        weights = None
        tok = self.tok
        if tok.is_kw("SWEIGHTS"):
            weights = self.parse_vector("SWEIGHTS")
        elif tok.is_macro("w"):
            weights = self.lookup("w", tok.pos)
        if weights is not None and weights.shape[0] != n_streams:
            raise self.error(f"{what}: vector sizes disagree: {weights.shape[0]} stream weights "
                             f"for {n_streams} streams", tok.pos)
        streams = [None] * n_streams
        first = True
        while first or self.tok.is_kw("STREAM"):
            tok = self.tok
            s = 1
            if tok.is_kw("STREAM"):
                s = self.sc.read_int(tok.binary, "<STREAM> index")
                if not 1 <= s <= n_streams:
                    raise self.error(f"{what}: stream index {s} out of range 1..{n_streams}",
                                     tok.pos)
                self.advance()
            elif not first:  # pragma: no cover - loop condition
                break
            first = False
            if streams[s - 1] is not None:
                raise self.error(f"{what}: stream {s} given twice", tok.pos)
            streams[s - 1] = self.parse_stream(what, s, n_mix[s - 1], widths[s - 1])
        missing = [i + 1 for i, st in enumerate(streams) if st is None]
        if missing:
            raise self.error(f"{what}: stream {missing[0]} is missing", self.tok.pos)
        duration = None
        if self.tok.is_kw("DURATION"):
            duration = self.parse_vector("DURATION")
        elif self.tok.is_macro("d"):
            duration = self.lookup("d", self.tok.pos)
        return State(streams, weights, duration)

    def parse_stream(self, what, s, n_mix, width):
        tok = self.tok
        if tok.is_kw("TMIX", "DPROB"):
            raise self.error(f"{what}: tied-mixture and discrete HMMs (<{tok.value}>) are not "
                             f"supported by gaitkit", tok.pos)
        comps = [None] * n_mix
        first = True
        while first or self.tok.is_kw("MIXTURE"):
            first = False
            tok = self.tok
            m, w = 1, 1.0
            if tok.is_kw("MIXTURE"):
                m = self.sc.read_int(tok.binary, "<MIXTURE> index")
                if not 1 <= m <= n_mix:
                    raise self.error(f"{what}: mixture index {m} out of range 1..{n_mix} "
                                     f"(stream {s})", tok.pos)
                w = self.sc.read_float(tok.binary, "<MIXTURE> weight")
                self.advance()
            if comps[m - 1] is not None:
                raise self.error(f"{what}: mixture {m} of stream {s} given twice", tok.pos)
            g = self.parse_gaussian(width, definition=False, where=f"{what}, stream {s}")
            comps[m - 1] = Mixture(w, g)
        for i, c in enumerate(comps):
            if c is None:  # HTK's EmptyMixPDF: a zero-weight unit Gaussian
                comps[i] = Mixture(0.0, Gaussian.diagonal(np.zeros(width), np.ones(width)))
        total = sum(c.weight for c in comps)
        if not 0.99 <= total <= 1.01:
            raise self.error(f"{what}: mixture weights of stream {s} sum to {total:g}, not 1",
                             tok.pos)
        return Stream(comps)

    # ---------------------------------------------------------------- Gaussians
    def parse_gaussian(self, width, definition, where="~m macro"):
        tok = self.tok
        if tok.is_macro("m"):
            if definition:
                raise self.error("a ~m macro must be defined by its contents", tok.pos)
            g = self.lookup("m", tok.pos)
            if width is not None and g.dim != width:
                raise self.error(f"{where}: vector sizes disagree: Gaussian ~m has dimension "
                                 f"{g.dim}, the stream {width}", tok.pos)
            return g
        if tok.is_kw("MEAN"):
            mean = self.parse_vector("MEAN")
        elif tok.is_macro("u"):
            mean = self.lookup("u", tok.pos)
        else:
            raise self.error(f"{where}: expected <MEAN> or ~u, found {tok.describe()}", tok.pos)
        dim = mean.shape[0] if width is None else width
        if mean.shape[0] != dim:
            raise self.error(f"{where}: vector sizes disagree: <MEAN> has {mean.shape[0]} "
                             f"values, the stream {dim}", tok.pos)
        tok = self.tok
        cov_kind = self.opt.cov_kind
        if tok.is_kw("VARIANCE") or tok.is_macro("v"):
            kind = "DIAGC"
            var = self.parse_vector("VARIANCE") if tok.is_kw("VARIANCE") else self.lookup("v", tok.pos)
            if var.shape[0] != dim:
                raise self.error(f"{where}: vector sizes disagree: <VARIANCE> has "
                                 f"{var.shape[0]} values, <MEAN> {dim}", tok.pos)
            if np.any(var <= 0):
                raise self.error(f"{where}: variances must be positive", tok.pos)
        elif tok.is_kw("INVCOVAR", "LLTCOVAR") or tok.is_macro("i", "c"):
            kind = "FULLC" if (tok.is_kw("INVCOVAR") or tok.is_macro("i")) else "LLTC"
            if tok.kind == "keyword":
                mat = self.parse_trimat(where)
            else:
                mat = self.lookup(tok.value, tok.pos)
            if mat.shape[0] != dim:
                raise self.error(f"{where}: vector sizes disagree: <{tok.value if tok.kind == 'keyword' else 'INVCOVAR'}> "
                                 f"is {mat.shape[0]}x{mat.shape[0]}, <MEAN> has {dim} values",
                                 tok.pos)
        elif tok.is_kw("XFORM") or tok.is_macro("x"):
            raise self.error(f"{where}: <XFORM> covariances (XFORMC) are not supported by "
                             f"gaitkit", tok.pos)
        else:
            raise self.error(f"{where}: expected <VARIANCE>, <INVCOVAR> or <LLTCOVAR>, found "
                             f"{tok.describe()}", tok.pos)
        if cov_kind not in (None, kind):
            raise self.error(f"{where}: a {kind} covariance in a {cov_kind} model set", tok.pos)
        gconst = None
        if self.tok.is_kw("GCONST"):
            gconst = self.sc.read_float(self.tok.binary, "<GCONST>")
            self.advance()
        if kind == "DIAGC":
            return Gaussian.diagonal(mean, var, gconst)
        return Gaussian.full(mean, mat, gconst)

    # ---------------------------------------------------------------- numbers
    def parse_vector(self, keyword):
        tok = self.tok
        n = self.sc.read_int(tok.binary, f"<{keyword}> size")
        if n < 1:
            raise self.error(f"<{keyword}> size {n}: must be positive", tok.pos)
        vec = self.sc.read_floats(n, tok.binary, f"<{keyword}> {n}")
        self.advance()
        return vec

    def parse_trimat(self, where):
        tok = self.tok
        n = self.sc.read_int(tok.binary, f"<{tok.value}> size")
        if n < 1:
            raise self.error(f"<{tok.value}> size {n}: must be positive", tok.pos)
        count = n * (n + 1) // 2
        vals = self.sc.read_floats(count, tok.binary, f"<{tok.value}> {n}")
        mat = np.zeros((n, n))
        iu = np.triu_indices(n)
        mat[iu] = vals
        if tok.value == "INVCOVAR":
            mat = mat + np.triu(mat, 1).T
            _check_positive_definite(mat, self, tok.pos, where)
        else:  # <LLTCOVAR>: held as the inverse covariance too
            mat = _llt_to_inverse(mat, self, tok.pos)
        self.advance()
        return mat

    def parse_xform(self):
        tok = self.tok
        rows = self.sc.read_int(tok.binary, "<XFORM> rows")
        cols = self.sc.read_int(tok.binary, "<XFORM> columns")
        if rows < 1 or cols < 1:
            raise self.error(f"<XFORM> {rows} {cols}: sizes must be positive", tok.pos)
        vals = self.sc.read_floats(rows * cols, tok.binary, f"<XFORM> {rows} {cols}")
        self.advance()
        return vals.reshape(rows, cols)

    def parse_transp(self, model):
        tok = self.tok
        what = f"model {model!r}: " if model else ""
        n = self.sc.read_int(tok.binary, "<TRANSP> size")
        if n < 1:
            raise self.error(f"{what}<TRANSP> size {n}: must be positive", tok.pos)
        mat = self.sc.read_floats(n * n, tok.binary, f"<TRANSP> {n}").reshape(n, n)
        if np.any(mat < 0):
            i, j = np.argwhere(mat < 0)[0]
            raise self.error(f"{what}<TRANSP>: negative probability {mat[i, j]:g} in row "
                             f"{i + 1}", tok.pos)
        sums = np.array([float(np.float32(np.sum(mat[i], dtype=np.float32))) for i in range(n - 1)])
        bad = np.flatnonzero((sums < 0.99) | (sums > 1.01))
        if bad.size:
            raise self.error(f"{what}<TRANSP>: row {bad[0] + 1} sums to {sums[bad[0]]:g}, not 1",
                             tok.pos)
        mat[n - 1] = 0.0
        self.advance()
        return mat

    # ---------------------------------------------------------------- result
    def result(self, entries) -> LoadResult:
        opt = self.opt
        if not opt.frozen:
            if not self.hmms and not self.macros:
                raise self.sc.error("the MMF holds no global options (~o) and no models",
                                    len(self.sc.data))
        cov_kind = opt.cov_kind
        if cov_kind is None:
            kinds = set()
            for hmm in self.hmms.values():
                for state in hmm.states:
                    for stream in state.streams:
                        for mix in stream.mixtures:
                            kinds.add("FULLC" if mix.gaussian.is_full else "DIAGC")
            cov_kind = kinds.pop() if len(kinds) == 1 else "DIAGC"
        options = Options(vec_size=opt.vec_size, stream_widths=opt.stream_widths,
                          parm_kind=opt.parm_kind, cov_kind=cov_kind, dur_kind=opt.dur_kind,
                          msd_info=opt.msd_info)
        if entries is None:
            hmms = dict(self.hmms)
        else:
            hmms = {}
            for logical, physical in entries:
                if physical not in self.hmms:
                    raise HTKFormatError(f"model {physical!r} of the HMM list is in none of "
                                         f"the MMFs", self.list_path)
                hmms[logical] = self.hmms[physical]
        ms = ModelSet(options=options, hmms=hmms, macros=self.macros)
        return LoadResult(ms, self.origin, self.order)


def _check_positive_definite(inv_covar, loader, pos, where):
    """An ``<INVCOVAR>`` must be positive definite to be an inverse covariance.

    HTK reads any symmetric matrix and fails later (or scores with a
    negative determinant); gaitkit's Gaussian bank needs the Cholesky
    factor of each one, so a matrix without one is a format error here,
    at the file and line that hold it.
    """
    try:
        np.linalg.cholesky(inv_covar)
    except np.linalg.LinAlgError:
        lowest = float(np.linalg.eigvalsh(inv_covar)[0])
        raise loader.error(f"{where}: <INVCOVAR> {inv_covar.shape[0]} is not positive definite "
                           f"(smallest eigenvalue {lowest:.6g}), so it is no inverse "
                           f"covariance and has no Gaussian density", pos) from None


def _llt_to_inverse(upper, loader, pos):
    """HTK's ``<LLTCOVAR>`` (Choleski factor ``L``, ``Sigma = L L'``) to the inverse."""
    lower = upper.T
    diag = np.diag(lower)
    if np.any(diag <= 0):
        raise loader.error("<LLTCOVAR>: the Choleski factor needs a positive diagonal", pos)
    inv_lower = np.linalg.inv(lower)
    inv = inv_lower.T @ inv_lower
    return 0.5 * (inv + inv.T)


def _as_paths(paths):
    if isinstance(paths, (str, bytes, os.PathLike)):
        return [paths]
    paths = list(paths)
    if not paths:
        raise HTKFormatError("no MMF given", None)
    return paths


def load_mmfs(paths, hmm_list=None) -> LoadResult:
    """Load MMFs as HTK does; also say which file each part came from.

    See :func:`read_mmf` for the parameters.  Used by HHEd's mirror,
    which saves each part back into the file it came from.
    """
    paths = _as_paths(paths)
    entries = None
    list_path = None
    if hmm_list is not None:
        if isinstance(hmm_list, (str, bytes, os.PathLike)):
            list_path = os.fspath(hmm_list)
            entries = read_hmm_entries(list_path)
        else:
            entries = [(n, n) if isinstance(n, str) else tuple(n) for n in hmm_list]
    wanted = None if entries is None else {p for _, p in entries}
    loader = _Loader(wanted)
    loader.list_path = list_path
    if entries is not None:
        # HTK creates the models of the list before it reads any file
        loader.order.clear()
        for _, physical in entries:
            loader.order.setdefault(("h", physical), len(loader.order))
    for index, path in enumerate(paths):
        loader.load_file(path, index)
    return loader.result(entries)


def parse_mmf(data: bytes, path="<bytes>", hmm_list=None) -> ModelSet:
    """Read an MMF held in memory (text or binary); `path` names it in errors.

    See :func:`read_mmf`.
    """
    entries = None if hmm_list is None else [(n, n) for n in hmm_list]
    loader = _Loader(None if entries is None else {n for n, _ in entries})
    loader.list_path = None
    loader.load_data(bytes(data), path, 0)
    return loader.result(entries).model_set


def read_mmf(paths, hmm_list=None) -> ModelSet:
    """Read one or several MMFs (text or binary) into one model set.

    Parameters
    ----------
    paths : str or os.PathLike, or a sequence of them
        HTK's ``-H`` files, read in order; each may hold ``~o``, macros
        and models.  A macro must be defined before it is used.
    hmm_list : str or os.PathLike or sequence, optional
        An HMM list file (``logical [physical]`` per line) or a sequence
        of names: only these models are kept, in this order, under their
        logical names (several logical names may share one physical
        model object).  Without it every model found is kept, in file
        order.

    Returns
    -------
    ModelSet
        Tied parts are shared objects; ``macros[kind][name]`` holds every
        macro read (``"v"``: ``varFloor1`` ...).

    Raises
    ------
    HTKFormatError
        Anything HTK would refuse (unknown keyword or macro, missing
        ``<ENDHMM>``, sizes that disagree, bad numbers, truncation, a
        listed model missing), with the file and place.
    """
    return load_mmfs(paths, hmm_list).model_set


