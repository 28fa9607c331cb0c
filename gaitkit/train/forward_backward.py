"""Forward-backward over one model or the concatenation of a label sequence's models.

The models of a label sequence are joined through their non-emitting entry
and exit states into one *composite* network of emitting states, as HTK's
HERest does (``HFB``): leaving model ``q`` from its emitting state ``i``
(``a_iN``) and entering model ``q + 1`` at its emitting state ``j``
(``a_1j``) is one arc consuming one frame, with probability ``a_iN a_1j``
(times ``a_1N`` of every "tee" model skipped in between).  A single model
on an isolated segment (HRest) is the one-model case.

Everything is computed in float64 and in the log domain: each arc's score
is added to the source's log alpha and the arcs into a state are summed
with a log-sum-exp, so long sequences never underflow, and a forbidden
transition (probability exactly 0) is never an arc: its expected count is
exactly 0.

Pruning follows HERest (see the fixtures README, quirk 8):

* ``beam`` (``-t f [i l]``): in the backward pass, at every frame only the
  model occurrences from the first to the last one whose best
  ``log beta + log b`` is within ``f`` of the frame's best are kept (HTK
  narrows its beam from the edges); when no path survives, the pass is
  retried with ``f + i``, ``f + 2i`` ... up to ``l``.
* ``min_log_fwd`` (HERest's ``-c``, default 10): at a frame, the model
  occurrences outside the band from the first to the last one whose best
  ``log alpha + log beta - log P`` reaches ``-min_log_fwd`` contribute no
  statistics at that frame.
* ``min_log_occ``: Gaussian statistics are accumulated only for frames
  whose occupancy ``log gamma`` exceeds it (HERest: -10, HRest: -708).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitkit.errors import ConvergenceError, GaitkitError
from gaitkit.train.covariance import smallest_unit_eigenvalue

__all__ = ["Composite", "FBResult", "forward_backward", "forward_backward_batch",
           "logsumexp", "GaussianScorer", "viterbi", "htk_full_log_likelihood"]

_NEG_INF = -np.inf


def logsumexp(a, axis=None):
    """``log(sum(exp(a)))`` that returns ``-inf`` (not NaN) for all ``-inf``."""
    a = np.asarray(a, dtype=np.float64)
    m = np.max(a, axis=axis, keepdims=True)
    m_safe = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        s = np.log(np.sum(np.exp(a - m_safe), axis=axis, keepdims=True)) + m_safe
    return np.squeeze(s, axis=axis) if axis is not None else float(s.reshape(()))


def _log(p):
    with np.errstate(divide="ignore"):
        return np.log(np.asarray(p, dtype=np.float64))


class GaussianScorer:
    """Log-likelihoods of all frames against a list of Gaussians in one call.

    Diagonal Gaussians use two matrix products; full ones one product of
    the frames with the side-by-side Cholesky factors of all precision
    matrices, ``(T, n) @ (n, G n)``.  The GCONST used is the Gaussian's
    own (the file's when it was read from one, as HTK does).

    Parameters
    ----------
    gaussians : sequence of Gaussian, length G, all diagonal or all full
    names : sequence of str, length G, optional
        What each Gaussian is (``"model 'L' state 2"``), for error messages;
        default ``"Gaussian k"``.

    Raises
    ------
    GaitkitError
        A full Gaussian whose inverse covariance is not positive definite
        (named, with the smallest eigenvalue of its unit-diagonal form).
    """

    #: Frames per product in the full-covariance case.
    BLOCK_ROWS = 256
    #: Column blocks of the triangular factors (full covariance): 4 is
    #: the fastest at 63-162 dimensions (fewer do more multiplications,
    #: more make smaller products).
    COL_BLOCKS = 4

    def __init__(self, gaussians, names=None):
        gaussians = list(gaussians)
        if not gaussians:
            raise GaitkitError("no Gaussians to score")
        names = [f"Gaussian {k}" for k in range(len(gaussians))] if names is None \
            else list(names)
        if len(names) != len(gaussians):
            raise GaitkitError(f"{len(names)} names for {len(gaussians)} Gaussians")
        kinds = {g.is_full for g in gaussians}
        if len(kinds) != 1:
            raise GaitkitError("cannot score diagonal and full Gaussians together")
        self.full = kinds.pop()
        self.size = len(gaussians)
        self.dim = gaussians[0].dim
        self.means = np.stack([g.mean for g in gaussians])
        if self.full:
            chols = []
            for name, g in zip(names, gaussians):
                try:
                    chols.append(np.linalg.cholesky(g.inv_covar))
                except np.linalg.LinAlgError:
                    low = smallest_unit_eigenvalue(g.inv_covar)
                    raise GaitkitError(f"{name}: the inverse covariance is not positive "
                                       "definite (smallest eigenvalue of its unit-diagonal "
                                       f"form {low:.3g}); it cannot be scored") from None
        self.gconsts = np.array([g.log_norm() for g in gaussians])
        if self.full:
            chol = np.stack(chols)                                   # (G, n, n)
            mean_chol = np.einsum("gi,gij->gj", self.means, chol)    # (G, n)
            # L is lower triangular: the columns c0..c1 of x L need only
            # the frames' dimensions c0.. .  In COL_BLOCKS column blocks,
            # each one product with the blocks of all G factors side by
            # side, (T, n - c0) @ (n - c0, G (c1 - c0)): 5/8 of the
            # multiplications of the whole (T, n) @ (n, G n) product
            n, g = self.dim, self.size
            edges = np.linspace(0, n, min(self.COL_BLOCKS, n) + 1).astype(int)
            self._col_blocks = [
                (c0, c1, np.ascontiguousarray(chol[:, c0:, c0:c1].transpose(1, 0, 2)
                                              .reshape(n - c0, g * (c1 - c0))),
                 np.ascontiguousarray(mean_chol[:, c0:c1]))
                for c0, c1 in zip(edges[:-1], edges[1:]) if c1 > c0]
        else:
            inv_var = 1.0 / np.stack([g.variance for g in gaussians])
            self._inv_var_t = np.ascontiguousarray(inv_var.T)
            self._mu_w_t = np.ascontiguousarray((self.means * inv_var).T)
            self._const = self.gconsts + np.sum(self.means ** 2 * inv_var, axis=1)

    def log_likelihoods(self, x) -> np.ndarray:
        """``log N(x_t; mu_g, Sigma_g)``.

        Parameters
        ----------
        x : ndarray, shape (T, n)

        Returns
        -------
        ndarray, shape (T, G)
        """
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise GaitkitError(f"frames have shape {x.shape}, the models {self.dim} dimensions")
        if not self.full:
            maha = (x * x) @ self._inv_var_t - 2.0 * (x @ self._mu_w_t)
            return -0.5 * (maha + self._const)
        # in blocks of frames: the (frames, G, n) product stays in cache
        maha = np.zeros((x.shape[0], self.size))
        for a in range(0, x.shape[0], self.BLOCK_ROWS):
            rows = x[a:a + self.BLOCK_ROWS]
            out = maha[a:a + self.BLOCK_ROWS]
            for c0, c1, chol_block, mean_block in self._col_blocks:
                z = (rows[:, c0:] @ chol_block).reshape(-1, self.size, c1 - c0)
                z -= mean_block
                out += np.einsum("tgi,tgi->tg", z, z)
        return -0.5 * (maha + self.gconsts)


@dataclass
class _Items:
    """Transition-matrix cells credited by each arc: (arc, occurrence, i, j)."""
    arc: np.ndarray
    occ: np.ndarray
    i: np.ndarray
    j: np.ndarray


def _distinct(idx) -> bool:
    """No value of the non-negative integers `idx` occurs twice."""
    return idx.size == 0 or int(np.bincount(idx).max()) == 1


class Composite:
    """The emitting states of a sequence of models, joined entry to exit.

    Parameters
    ----------
    hmms : sequence of HMM, length Q
        The models of the label sequence, in order (the same object may
        appear several times).
    gaussian_index : sequence of ndarray of int, length Q
        For each model, the index of each emitting state's output pdf in the
        caller's list of pdfs (the column of the log-likelihood matrix).

    Attributes
    ----------
    n_states : int
        S, the number of emitting states of the composite.
    state_occ, state_local : ndarray of int, shape (S,)
        Occurrence (0-based label index) and HTK state index (2-based) of
        each composite state.
    state_pdf : ndarray of int, shape (S,)
    log_init, log_final : ndarray, shape (S,)
        Log probability of starting in / ending from each state (through
        entry/exit and tee models).
    """

    def __init__(self, hmms, gaussian_index):
        hmms = list(hmms)
        if not hmms:
            raise GaitkitError("an empty label sequence has no composite model")
        self.hmms = hmms
        offsets = np.cumsum([0] + [len(h.states) for h in hmms])
        self.offsets = offsets
        s_total = int(offsets[-1])
        self.n_states = s_total
        self.state_occ = np.repeat(np.arange(len(hmms)), [len(h.states) for h in hmms])
        self.state_local = np.concatenate([np.arange(len(h.states)) + 2 for h in hmms])
        self.state_pdf = np.concatenate([np.asarray(g, dtype=np.intp) for g in gaussian_index])
        if self.state_pdf.shape[0] != s_total:
            raise GaitkitError("gaussian_index does not match the models' states")

        src, dst, logp = [], [], []
        items = ([], [], [], [])          # arc, occ, i, j (0-based matrix cells)

        def add_arc(s, d, lp, cells):
            k = len(src)
            src.append(s); dst.append(d); logp.append(lp)
            for (q, i, j) in cells:
                items[0].append(k); items[1].append(q); items[2].append(i); items[3].append(j)

        log_tm = [_log(h.trans_mat) for h in hmms]
        q_count = len(hmms)
        # Entry paths: from "before occurrence r" into emitting j of occurrence
        # m >= r, through tee models r..m-1; tee_lp[r][m] accumulated on the fly.
        def entries(r):
            """[(m, j_local0, logp, cells)] reachable from the entry of occurrence r."""
            out = []
            lp_tee, cells_tee = 0.0, []
            for m in range(r, q_count):
                tm = log_tm[m]
                n = hmms[m].num_states
                for j in range(1, n - 1):
                    if np.isfinite(tm[0, j]):
                        out.append((m, j - 1, lp_tee + tm[0, j], cells_tee + [(m, 0, j)]))
                if not np.isfinite(tm[0, n - 1]):
                    break
                lp_tee += tm[0, n - 1]
                cells_tee = cells_tee + [(m, 0, n - 1)]
            else:
                out.append((q_count, None, lp_tee, cells_tee))    # reaches the end
            return out

        entry_cache = [entries(r) for r in range(q_count + 1)] if q_count else []
        for q, h in enumerate(hmms):
            tm = log_tm[q]
            n = h.num_states
            base = offsets[q]
            for i in range(1, n - 1):
                for j in range(1, n - 1):
                    if np.isfinite(tm[i, j]):
                        add_arc(base + i - 1, base + j - 1, tm[i, j], [(q, i, j)])
                if np.isfinite(tm[i, n - 1]) and q + 1 < q_count:
                    for (m, j0, lp, cells) in entry_cache[q + 1]:
                        if j0 is None:
                            continue
                        add_arc(base + i - 1, offsets[m] + j0, tm[i, n - 1] + lp,
                                [(q, i, n - 1)] + cells)
        self.arc_src = np.asarray(src, dtype=np.intp)
        self.arc_dst = np.asarray(dst, dtype=np.intp)
        self.arc_logp = np.asarray(logp, dtype=np.float64)
        self.items = _Items(*(np.asarray(v, dtype=np.intp) for v in items))

        # start and end of the utterance
        self.log_init = np.full(s_total, _NEG_INF)
        init_cells = []
        for (m, j0, lp, cells) in entry_cache[0]:
            if j0 is not None:
                s = offsets[m] + j0
                self.log_init[s] = lp
                init_cells += [(s, *c) for c in cells]
        self.log_final = np.full(s_total, _NEG_INF)
        final_cells = []
        for q, h in enumerate(hmms):
            n = h.num_states
            tm = log_tm[q]
            tail = [e for e in entry_cache[q + 1] if e[1] is None]
            if not tail:
                continue
            lp_tail, cells_tail = tail[0][2], tail[0][3]
            for i in range(1, n - 1):
                if np.isfinite(tm[i, n - 1]):
                    s = offsets[q] + i - 1
                    self.log_final[s] = tm[i, n - 1] + lp_tail
                    final_cells += [(s, q, i, n - 1)] + [(s, *c) for c in cells_tail]
        self.init_cells = np.asarray(init_cells, dtype=np.intp).reshape(-1, 4)
        self.final_cells = np.asarray(final_cells, dtype=np.intp).reshape(-1, 4)

        # orderings for the scatter-log-sum-exp of both passes
        self._fwd = self._grouping(self.arc_dst)
        self._bwd = self._grouping(self.arc_src)
        # A chain (every arc a self loop or to the next state, no skips: the
        # usual left-to-right models) is stepped with one logaddexp per frame.
        self.chain = None
        sel_self = self.arc_src == self.arc_dst
        sel_next = self.arc_dst == self.arc_src + 1
        if np.all(sel_self | sel_next):
            self_lp = np.full(s_total, _NEG_INF)
            next_lp = np.full(s_total, _NEG_INF)
            # one self loop and one next arc per state at most (bincount, not
            # np.unique: that imports numpy.ma, ~10 ms of every tool's start)
            if _distinct(self.arc_src[sel_self]) and _distinct(self.arc_src[sel_next]):
                self_lp[self.arc_src[sel_self]] = self.arc_logp[sel_self]
                next_lp[self.arc_src[sel_next]] = self.arc_logp[sel_next]
                self.chain = (self_lp, next_lp)
                self_arc = np.full(s_total, -1, dtype=np.intp)
                next_arc = np.full(s_total, -1, dtype=np.intp)
                self_arc[self.arc_src[sel_self]] = np.flatnonzero(sel_self)
                next_arc[self.arc_src[sel_next]] = np.flatnonzero(sel_next)
                self.chain_arcs = (self_arc, next_arc)

    @staticmethod
    def _grouping(key):
        order = np.argsort(key, kind="stable")
        k = key[order]
        if k.size == 0:
            return order, np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0, np.intp)
        starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
        targets = k[starts]
        group_of = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, k.size]))
        return order, starts, targets, group_of


def _scatter_lse(values, grouping, n_out):
    order, starts, targets, group_of = grouping
    out = np.full(n_out, _NEG_INF)
    if starts.size == 0:
        return out
    v = values[order]
    mx = np.maximum.reduceat(v, starts)
    mx_safe = np.where(np.isfinite(mx), mx, 0.0)
    s = np.add.reduceat(np.exp(v - mx_safe[group_of]), starts)
    with np.errstate(divide="ignore"):
        out[targets] = np.log(s) + mx_safe
    return out


@dataclass
class FBResult:
    """What one forward-backward pass found.

    Attributes
    ----------
    log_prob : float
        ``log P(O | model sequence)``.
    log_alpha, log_beta : ndarray, shape (T, S)
    gamma : ndarray, shape (T, S)
        State occupancies (0 where pruned).
    arc_counts : ndarray, shape (E,)
        Expected number of times each arc was taken.
    init_counts, final_counts : ndarray, shape (S,)
    beam_used : float or None
    """
    log_prob: float
    log_alpha: np.ndarray
    log_beta: np.ndarray
    gamma: np.ndarray
    arc_counts: np.ndarray
    init_counts: np.ndarray
    final_counts: np.ndarray
    beam_used: float | None = None

    def transition_counts(self, composite: Composite, sizes):
        """Expected transition counts per occurrence.

        Parameters
        ----------
        composite : Composite
        sizes : sequence of int
            ``num_states`` of each occurrence's model.

        Returns
        -------
        list of ndarray, shape (N_q, N_q)
            Row 0 is the entry state, column N-1 the exit.
        """
        out = [np.zeros((n, n)) for n in sizes]
        it = composite.items
        if it.arc.size:
            c = self.arc_counts[it.arc]
            for q in np.unique(it.occ):
                sel = it.occ == q
                np.add.at(out[q], (it.i[sel], it.j[sel]), c[sel])
        for cells, counts in ((composite.init_cells, self.init_counts),
                              (composite.final_cells, self.final_counts)):
            for s, q, i, j in cells:
                out[q][i, j] += counts[s]
        return out


def _backward(comp, log_b, beam):
    t_len, s_n = log_b.shape
    log_beta = np.full((t_len, s_n), _NEG_INF)
    log_beta[-1] = comp.log_final
    occ_of = comp.state_occ
    n_occ = len(comp.hmms)
    chain = comp.chain
    if chain is not None and beam is None:
        # the usual case, stepped with preallocated buffers (the same
        # operations as below, without the temporaries)
        w, nxt = np.empty(s_n), np.full(s_n, _NEG_INF)
        self_lp, next_lp = chain[0], chain[1][:-1]
        for t in range(t_len - 2, -1, -1):
            np.add(log_beta[t + 1], log_b[t + 1], out=w)
            np.add(w[1:], next_lp, out=nxt[:-1])
            np.add(w, self_lp, out=w)
            np.logaddexp(w, nxt, out=log_beta[t])
        return log_beta, logsumexp(comp.log_init + log_b[0] + log_beta[0])
    for t in range(t_len - 1, -1, -1):
        if t < t_len - 1:
            w = log_beta[t + 1] + log_b[t + 1]
            if chain is not None:
                nxt = np.empty(s_n)
                nxt[-1] = _NEG_INF
                nxt[:-1] = w[1:] + chain[1][:-1]
                log_beta[t] = np.logaddexp(w + chain[0], nxt)
            else:
                log_beta[t] = _scatter_lse(w[comp.arc_dst] + comp.arc_logp, comp._bwd, s_n)
        if beam is not None:
            score = log_beta[t] + log_b[t]
            best = score.max()
            if not np.isfinite(best):
                return log_beta, _NEG_INF
            per_occ = np.full(n_occ, _NEG_INF)
            np.maximum.at(per_occ, occ_of, score)
            alive = np.flatnonzero(per_occ >= best - beam)
            # HTK narrows the beam from its edges only: every occurrence
            # between the first and the last one within the beam is kept
            dead = np.ones(n_occ, dtype=bool)
            dead[alive[0]:alive[-1] + 1] = False
            if dead.any():
                log_beta[t, dead[occ_of]] = _NEG_INF
    log_p = logsumexp(comp.log_init + log_b[0] + log_beta[0])
    return log_beta, log_p


def _forward(comp, log_b, log_beta=None):
    t_len, s_n = log_b.shape
    log_alpha = np.full((t_len, s_n), _NEG_INF)
    log_alpha[0] = comp.log_init + log_b[0]
    chain = comp.chain
    if chain is not None and log_beta is None:
        frm, tmp = np.full(s_n, _NEG_INF), np.empty(s_n)
        self_lp, next_lp = chain[0], chain[1][:-1]
        for t in range(1, t_len):
            prev = log_alpha[t - 1]
            np.add(prev[:-1], next_lp, out=frm[1:])
            np.add(prev, self_lp, out=tmp)
            np.logaddexp(tmp, frm, out=log_alpha[t])
            log_alpha[t] += log_b[t]
        return log_alpha, logsumexp(log_alpha[-1] + comp.log_final)
    alive = None if log_beta is None else np.isfinite(log_beta)
    for t in range(1, t_len):
        prev = log_alpha[t - 1]
        if alive is not None:
            prev = np.where(alive[t - 1], prev, _NEG_INF)
        if chain is not None:
            frm = np.empty(s_n)
            frm[0] = _NEG_INF
            frm[1:] = prev[:-1] + chain[1][:-1]
            log_alpha[t] = np.logaddexp(prev + chain[0], frm) + log_b[t]
        else:
            log_alpha[t] = _scatter_lse(prev[comp.arc_src] + comp.arc_logp, comp._fwd,
                                        s_n) + log_b[t]
    log_p = logsumexp(log_alpha[-1] + comp.log_final)
    return log_alpha, log_p


def forward_backward(comp: Composite, log_b, *, beam=None, min_log_fwd=None,
                     min_log_occ=None) -> FBResult:
    """Forward-backward over a composite model.

    Parameters
    ----------
    comp : Composite
    log_b : ndarray, shape (T, S)
        Output log-likelihood of every frame in every composite state
        (``log_pdf[:, comp.state_pdf]``).
    beam : tuple (f, i, l) or float, optional
        HERest's ``-t`` backward beam; ``None`` = no pruning.
    min_log_fwd : float, optional
        HERest's MINFORPROB (10): drop a model occurrence's statistics at
        frames where its best ``log alpha + log beta - log P`` is below
        ``-min_log_fwd``.
    min_log_occ : float, optional
        Occupancies with ``log gamma`` at or below this are set to 0.

    Returns
    -------
    FBResult

    Raises
    ------
    ConvergenceError
        No path through the sequence (too few frames for the models, or
        pruned away at every beam width tried).
    """
    log_b = np.asarray(log_b, dtype=np.float64)
    t_len = log_b.shape[0]
    if t_len == 0:
        raise ConvergenceError("no frames")
    beams = [None]
    if beam is not None:
        f, inc, lim = (beam, 0.0, beam) if np.isscalar(beam) else tuple(beam)
        beams = [f]
        if inc > 0:
            b = f + inc
            while b <= lim + 1e-9:
                beams.append(b)
                b += inc
    log_beta, log_p, used = None, _NEG_INF, None
    for b in beams:
        log_beta, log_p = _backward(comp, log_b, b)
        if np.isfinite(log_p):
            used = b
            break
    if not np.isfinite(log_p):
        raise ConvergenceError("no path through the label sequence"
                               + (f" within beam {beams[-1]:g}" if beam is not None else ""))
    log_alpha, log_p_fwd = _forward(comp, log_b, log_beta if used is not None else None)
    if not np.isfinite(log_p_fwd):
        raise ConvergenceError("no path through the label sequence (forward pass)")
    return _finish(comp, log_b, log_alpha, log_beta, log_p_fwd, used, min_log_fwd, min_log_occ)


def _forward_band(comp, log_gamma, min_log_fwd):
    """The frames x states kept by HERest's forward beam (``-c``), shape (T, S)."""
    t_len = log_gamma.shape[0]
    n_occ = len(comp.hmms)
    per = np.full((t_len, n_occ), _NEG_INF)
    for q in range(n_occ):
        a, b2 = comp.offsets[q], comp.offsets[q + 1]
        per[:, q] = log_gamma[:, a:b2].max(axis=1)
    inside = per >= -min_log_fwd
    # as HTK's forward beam: narrowed from its edges only
    q_idx = np.arange(n_occ)
    any_in = inside.any(axis=1)
    lo = np.where(any_in, np.argmax(inside, axis=1), n_occ)
    hi = np.where(any_in, n_occ - 1 - np.argmax(inside[:, ::-1], axis=1), -1)
    band = (q_idx >= lo[:, None]) & (q_idx <= hi[:, None])
    return band[:, comp.state_occ]


def _finish(comp, log_b, log_alpha, log_beta, log_p, used, min_log_fwd, min_log_occ):
    """Occupancies and arc counts from the two passes (one utterance)."""
    t_len = log_b.shape[0]
    log_gamma = log_alpha + log_beta - log_p
    keep = np.isfinite(log_gamma)
    if min_log_fwd is not None:
        keep &= _forward_band(comp, log_gamma, min_log_fwd)
    gamma = np.where(keep, np.exp(np.where(keep, log_gamma, 0.0)), 0.0)
    if min_log_occ is not None:
        gamma[log_gamma <= min_log_occ] = 0.0
    # arc counts: alpha_src(t) a b_dst(t+1) beta_dst(t+1) / P over t = 0..T-2
    if t_len > 1 and comp.chain is not None:
        la = np.where(keep[:-1], log_alpha[:-1], _NEG_INF) - log_p
        w1 = log_b[1:] + log_beta[1:]
        self_lp, next_lp = comp.chain
        arc_counts = np.zeros(comp.arc_src.size)
        self_arc, next_arc = comp.chain_arcs
        c_self = np.exp(la + self_lp + w1).sum(axis=0)
        c_next = np.exp(la[:, :-1] + next_lp[:-1] + w1[:, 1:]).sum(axis=0)
        ok = self_arc >= 0
        arc_counts[self_arc[ok]] = c_self[ok]
        ok = next_arc[:-1] >= 0
        arc_counts[next_arc[:-1][ok]] = c_next[ok]
    elif t_len > 1 and comp.arc_src.size:
        src_ok = keep[:-1][:, comp.arc_src]
        x = (log_alpha[:-1][:, comp.arc_src] + comp.arc_logp
             + (log_b[1:] + log_beta[1:])[:, comp.arc_dst] - log_p)
        arc_counts = np.where(src_ok, np.exp(np.where(src_ok, x, _NEG_INF)), 0.0).sum(axis=0)
    else:
        arc_counts = np.zeros(comp.arc_src.size)
    with np.errstate(invalid="ignore"):
        init_counts = np.where(keep[0], np.exp(log_alpha[0] + log_beta[0] - log_p), 0.0)
        final_counts = np.where(keep[-1], np.exp(log_alpha[-1] + comp.log_final - log_p), 0.0)
    init_counts = np.nan_to_num(init_counts, nan=0.0)
    final_counts = np.nan_to_num(final_counts, nan=0.0)
    return FBResult(log_p, log_alpha, log_beta, gamma, arc_counts, init_counts,
                    final_counts, used)


def _pad(arrays, shape, fill):
    out = np.full(shape, fill)
    for u, a in enumerate(arrays):
        out[(u,) + tuple(slice(0, k) for k in a.shape)] = a
    return out


def _chain_passes(comps, log_bs):
    """The backward then forward recursion of chain composites, all at once.

    The utterances are padded to the longest (frames) and the largest
    (states) with ``-inf``, and each frame step is one set of array
    operations over all of them: the per-frame cost of the Python loop is
    paid once per batch instead of once per utterance.  Every element goes
    through exactly the operations of :func:`_backward` and
    :func:`_forward` (a padded state adds ``-inf`` terms only, and
    ``logaddexp(x, -inf)`` is ``x``), so the results are those of the
    one-utterance passes, bit for bit.

    Returns
    -------
    log_alpha, log_beta : ndarray, shape (U, T, S)
    log_p_bwd, log_p_fwd : ndarray, shape (U,)
    """
    n_u = len(comps)
    lengths = np.array([lb.shape[0] for lb in log_bs])
    t_max, s_max = int(lengths.max()), max(c.n_states for c in comps)
    lb = _pad(log_bs, (n_u, t_max, s_max), _NEG_INF)
    self_lp = _pad([c.chain[0] for c in comps], (n_u, s_max), _NEG_INF)
    next_lp = _pad([c.chain[1] for c in comps], (n_u, s_max), _NEG_INF)
    log_init = _pad([c.log_init for c in comps], (n_u, s_max), _NEG_INF)
    log_final = _pad([c.log_final for c in comps], (n_u, s_max), _NEG_INF)
    last = lengths - 1
    log_beta = np.full((n_u, t_max, s_max), _NEG_INF)
    nxt = np.empty((n_u, s_max))
    nxt[:, -1] = _NEG_INF
    ends_here = [np.flatnonzero(last == t) for t in range(t_max)]
    w, nlp = np.empty((n_u, s_max)), next_lp[:, :-1]
    for t in range(t_max - 1, -1, -1):
        if t < t_max - 1:
            np.add(log_beta[:, t + 1], lb[:, t + 1], out=w)
            np.add(w[:, 1:], nlp, out=nxt[:, :-1])
            np.add(w, self_lp, out=w)
            np.logaddexp(w, nxt, out=log_beta[:, t])
        u_end = ends_here[t]
        if u_end.size:
            log_beta[u_end, t] = log_final[u_end]
    log_alpha = np.full((n_u, t_max, s_max), _NEG_INF)
    log_alpha[:, 0] = log_init + lb[:, 0]
    frm = np.empty((n_u, s_max))
    frm[:, 0] = _NEG_INF
    tmp = np.empty((n_u, s_max))
    for t in range(1, t_max):
        prev = log_alpha[:, t - 1]
        np.add(prev[:, :-1], nlp, out=frm[:, 1:])
        np.add(prev, self_lp, out=tmp)
        np.logaddexp(tmp, frm, out=log_alpha[:, t])
        log_alpha[:, t] += lb[:, t]
    if s_max < 8:
        # below 8 terms numpy sums one by one, so padded zeros change nothing
        u_idx = np.arange(n_u)
        log_p_bwd = logsumexp(log_init + lb[:, 0] + log_beta[:, 0], axis=1)
        log_p_fwd = logsumexp(log_alpha[u_idx, last] + log_final, axis=1)
        return log_alpha, log_beta, log_p_bwd, log_p_fwd, (lb, self_lp, next_lp, log_final)
    # the totals over each utterance's own states (a padded sum would group
    # the terms of numpy's pairwise summation differently)
    log_p_bwd, log_p_fwd = np.empty(n_u), np.empty(n_u)
    for u, c in enumerate(comps):
        s_n = c.n_states
        log_p_bwd[u] = logsumexp(c.log_init + log_bs[u][0] + log_beta[u, 0, :s_n])
        log_p_fwd[u] = logsumexp(log_alpha[u, last[u], :s_n] + c.log_final)
    return log_alpha, log_beta, log_p_bwd, log_p_fwd, (lb, self_lp, next_lp, log_final)


def _finish_chains(comps, log_bs, log_alpha, log_beta, log_p, padded, min_log_fwd,
                   min_log_occ):
    """:func:`_finish` for the padded chain utterances of :func:`_chain_passes`.

    The same element-wise operations on the padded arrays (padded cells
    are ``-inf`` and end up 0; the sums over frames add exact zeros), so
    each utterance's results equal :func:`_finish`'s bit for bit.
    """
    lb, self_lp, next_lp, log_final = padded
    n_u, t_max, s_max = log_alpha.shape
    lengths = np.array([b.shape[0] for b in log_bs])
    lp = log_p[:, None, None]
    log_gamma = log_alpha + log_beta - lp
    keep = np.isfinite(log_gamma)
    if min_log_fwd is not None:
        for u, c in enumerate(comps):
            t_len, s_n = lengths[u], c.n_states
            keep[u, :t_len, :s_n] &= _forward_band(c, log_gamma[u, :t_len, :s_n], min_log_fwd)
    gamma = np.where(keep, np.exp(np.where(keep, log_gamma, 0.0)), 0.0)
    if min_log_occ is not None:
        gamma[log_gamma <= min_log_occ] = 0.0
    la = np.where(keep[:, :-1], log_alpha[:, :-1], _NEG_INF) - lp
    w1 = lb[:, 1:] + log_beta[:, 1:]
    c_self = np.exp(la + self_lp[:, None, :] + w1).sum(axis=1)
    c_next = np.exp(la[:, :, :-1] + next_lp[:, None, :-1] + w1[:, :, 1:]).sum(axis=1)
    u_idx, last = np.arange(n_u), lengths - 1
    with np.errstate(invalid="ignore"):
        init_counts = np.where(keep[:, 0], np.exp(log_alpha[:, 0] + log_beta[:, 0]
                                                   - log_p[:, None]), 0.0)
        final_counts = np.where(keep[u_idx, last],
                                np.exp(log_alpha[u_idx, last] + log_final - log_p[:, None]), 0.0)
    init_counts = np.nan_to_num(init_counts, nan=0.0)
    final_counts = np.nan_to_num(final_counts, nan=0.0)
    out = []
    for u, c in enumerate(comps):
        t_len, s_n = lengths[u], c.n_states
        arc_counts = np.zeros(c.arc_src.size)
        if t_len > 1:
            self_arc, next_arc = c.chain_arcs
            ok = self_arc >= 0
            arc_counts[self_arc[ok]] = c_self[u, :s_n][ok]
            ok = next_arc[:-1] >= 0
            arc_counts[next_arc[:-1][ok]] = c_next[u, :s_n - 1][ok]
        out.append(FBResult(float(log_p[u]), log_alpha[u, :t_len, :s_n],
                            log_beta[u, :t_len, :s_n], gamma[u, :t_len, :s_n], arc_counts,
                            init_counts[u, :s_n], final_counts[u, :s_n], None))
    return out


def forward_backward_batch(comps, log_bs, *, beam=None, min_log_fwd=None,
                           min_log_occ=None):
    """:func:`forward_backward` over several utterances, the same results.

    Chain composites (the usual left-to-right models, see
    :class:`Composite`) without a backward beam are run together through
    one padded recursion (:func:`_chain_passes`); any other utterance goes
    through :func:`forward_backward` on its own.

    Parameters
    ----------
    comps : sequence of Composite, length U
    log_bs : sequence of ndarray, each (T_u, S_u)
    beam, min_log_fwd, min_log_occ
        As for :func:`forward_backward`.

    Returns
    -------
    list of FBResult or None, length U
        ``None`` for an utterance with no path (where
        :func:`forward_backward` raises :class:`ConvergenceError`).
    """
    comps = list(comps)
    log_bs = [np.asarray(lb, dtype=np.float64) for lb in log_bs]
    out = [None] * len(comps)
    together = [u for u, (c, lb) in enumerate(zip(comps, log_bs))
                if beam is None and c.chain is not None and lb.shape[0] > 0]
    for u in sorted(set(range(len(comps))) - set(together)):
        try:
            out[u] = forward_backward(comps[u], log_bs[u], beam=beam, min_log_fwd=min_log_fwd,
                                      min_log_occ=min_log_occ)
        except ConvergenceError:
            out[u] = None
    # utterances of similar size padded together (little padding), a few at
    # a time: the frame loop is shared, the padded cells stay few
    together.sort(key=lambda u: (log_bs[u].shape[0], comps[u].n_states))
    for start in range(0, len(together), BATCH):
        _batch(comps, log_bs, together[start:start + BATCH], out, min_log_fwd, min_log_occ)
    return out


#: Utterances per padded batch of :func:`forward_backward_batch`.
BATCH = 16


def _batch(comps, log_bs, together, out, min_log_fwd, min_log_occ):
    """One padded batch of :func:`forward_backward_batch` (fills `out`)."""
    if together:
        sel_c = [comps[u] for u in together]
        sel_b = [log_bs[u] for u in together]
        log_alpha, log_beta, p_bwd, p_fwd, padded = _chain_passes(sel_c, sel_b)
        ok = np.isfinite(p_bwd) & np.isfinite(p_fwd)
        if not ok.all():
            # an utterance with no path: leave it out (None) and redo the rest
            _batch(comps, log_bs, [u for u, k in zip(together, ok) if k], out,
                   min_log_fwd, min_log_occ)
            return
        if log_alpha.shape[2] < 8:
            # small models (HRest's segments): the padded arrays are small
            # and one pass over them beats many small ones
            for u, fb in zip(together, _finish_chains(sel_c, sel_b, log_alpha, log_beta,
                                                      p_fwd, padded, min_log_fwd, min_log_occ)):
                out[u] = fb
            return
        # label sequences (HERest): each utterance's arrays are large enough
        # already; padding would only add work
        for k, u in enumerate(together):
            t_len, s_n = sel_b[k].shape
            out[u] = _finish(sel_c[k], sel_b[k], log_alpha[k, :t_len, :s_n],
                             log_beta[k, :t_len, :s_n], float(p_fwd[k]), None,
                             min_log_fwd, min_log_occ)


def htk_full_log_likelihood(x, gaussian, block=256):
    """HTK 3.4.1's full-covariance log-likelihood, rounding as HTK does.

    For parity studies only (slow: one float32 product per term).  gaitkit's
    own scoring (:class:`GaussianScorer`) is exact to about 1e-10; HTK's
    differs from the exact value by up to tenths of a nat on the walking
    data's 162-dim models, which is what moves its HERest means (see
    tests/fixtures/README.md).

    HTK's ``FOutP`` (HModel) works in single precision: ``x - mu`` in
    float32, then one float32 running sum over the off-diagonal terms
    ``(x_i - mu_i)(x_j - mu_j) P_ij`` (``j`` outer, ``i > j`` inner), doubled,
    plus the float32 GCONST, plus the diagonal terms one by one, times -0.5.
    ``numpy.cumsum`` in float32 adds strictly in order, so the emulation
    rounds as HTK does (each product rounded to float32, then the sum).

    Parameters
    ----------
    x : ndarray, shape (T, n)
    gaussian : Gaussian (full)
    block : int
        Frames per step (memory: block x n (n - 1) / 2 floats).

    Returns
    -------
    ndarray, shape (T,), float32
    """
    n = x.shape[1]
    mean = gaussian.mean.astype(np.float32)
    inv = gaussian.inv_covar.astype(np.float32)
    cols = [(i, j) for j in range(n - 1) for i in range(j + 1, n)]
    rows_i = np.array([c[0] for c in cols])
    rows_j = np.array([c[1] for c in cols])
    off, diag = inv[rows_i, rows_j], np.diag(inv).copy()
    gconst = np.float32(gaussian.log_norm())
    out = np.empty(x.shape[0], np.float32)
    for a in range(0, x.shape[0], block):
        xmm = np.asarray(x[a:a + block], dtype=np.float32) - mean
        s = np.cumsum((xmm[:, rows_i] * xmm[:, rows_j]) * off, axis=1, dtype=np.float32)[:, -1]
        s = s * np.float32(2.0) + gconst
        terms = np.concatenate([s[:, None], (xmm * xmm) * diag], axis=1)
        out[a:a + block] = np.float32(-0.5) * np.cumsum(terms, axis=1, dtype=np.float32)[:, -1]
    return out


def viterbi(log_b, log_trans):
    """Best state sequence through one model (HInit's ``ViterbiAlign``).

    Ties go to the lower previous-state index, as in HTK.

    Parameters
    ----------
    log_b : ndarray, shape (T, E)
        Output log-likelihoods of the E emitting states.
    log_trans : ndarray, shape (E + 2, E + 2)
        Log transition matrix including entry (row 0) and exit (column -1).

    Returns
    -------
    log_prob : float
    states : ndarray of int, shape (T,)
        0-based emitting state indices (HTK state = index + 2).

    Raises
    ------
    ConvergenceError
        No path (segment shorter than the model allows).
    """
    t_len, e = log_b.shape
    inner = log_trans[1:-1, 1:-1]
    delta = log_trans[0, 1:-1] + log_b[0]
    back = np.zeros((t_len, e), dtype=np.intp)
    for t in range(1, t_len):
        cand = delta[:, None] + inner            # (prev, cur)
        back[t] = np.argmax(cand, axis=0)        # first maximum = lowest index
        delta = cand[back[t], np.arange(e)] + log_b[t]
    final = delta + log_trans[1:-1, -1]
    last = int(np.argmax(final))
    log_prob = float(final[last])
    if not np.isfinite(log_prob):
        raise ConvergenceError("no Viterbi path through the segment")
    states = np.empty(t_len, dtype=np.intp)
    states[-1] = last
    for t in range(t_len - 1, 0, -1):
        states[t - 1] = back[t, states[t]]
    return log_prob, states
