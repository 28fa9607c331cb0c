"""The compiled MLPG kernels (numba); imported only through
:func:`gaitkit.synth._jit.kernels`, which falls back to numpy when numba is
missing.  Module-level functions so that numba's on-disk cache holds them
(``cache=True``): a new process loads them instead of compiling.
"""
import numba
import numpy as np

_njit = numba.njit(cache=True, nogil=True)

BLOCK = 4          # dimensions per pass of band_mlpg: a band of 4 x T x (kd + 1) values



@_njit
def band_mlpg(left, coef, keep, x, p, weighted, kd, out):
    # left (nw,), coef (nw, J) taps from `left`, keep (n, nw) uint8,
    # x (n, nw*d) means or weighted means, p (n, nw*d), out (n, d).
    # Returns -1, or the flat index (dim * n + frame) of a non-positive
    # pivot.  Dimensions go BLOCK at a time, innermost, so that every
    # loop reads and writes contiguous memory.
    n, d = out.shape
    nw, J = coef.shape
    blk = min(d, BLOCK)
    band = np.empty((n, kd + 1, blk))
    rhs = np.empty((n, blk))
    for d0 in range(0, d, blk):
        nb = min(blk, d - d0)
        band[:, :, :] = 0.0
        rhs[:, :] = 0.0
        for tau in range(n):
            for w in range(nw):
                if keep[tau, w] == 0:
                    continue
                c0 = w * d + d0
                for jj in range(J):
                    cj = coef[w, jj]
                    if cj == 0.0:
                        continue
                    tj = tau + left[w] + jj
                    if tj < 0 or tj >= n:
                        continue
                    for k in range(nb):
                        bw = x[tau, c0 + k] if weighted else x[tau, c0 + k] * p[tau, c0 + k]
                        rhs[tj, k] += cj * bw
                    for kk in range(jj + 1):
                        ck = coef[w, kk]
                        if ck == 0.0:
                            continue
                        tk = tau + left[w] + kk
                        if tk < 0:
                            continue
                        c = cj * ck
                        u = tj - tk
                        for k in range(nb):
                            band[tk, u, k] += c * p[tau, c0 + k]
        # band Cholesky in place: band[t, u] = L[t + u, t]
        for j in range(n):
            for k in range(nb):
                s = band[j, 0, k]
                for u in range(1, min(kd, j) + 1):
                    v = band[j - u, u, k]
                    s -= v * v
                if not s > 0.0:
                    return (d0 + k) * n + j
                band[j, 0, k] = np.sqrt(s)
            for u in range(1, min(kd, n - 1 - j) + 1):
                for k in range(nb):
                    a = band[j, u, k]
                    for v in range(1, min(kd - u, j) + 1):
                        a -= band[j - v, u + v, k] * band[j - v, v, k]
                    band[j, u, k] = a / band[j, 0, k]
        for i in range(n):                      # L y = b
            for k in range(nb):
                a = rhs[i, k]
                for u in range(1, min(kd, i) + 1):
                    a -= band[i - u, u, k] * rhs[i - u, k]
                rhs[i, k] = a / band[i, 0, k]
        for i in range(n - 1, -1, -1):          # L^T c = y
            for k in range(nb):
                a = rhs[i, k]
                for u in range(1, min(kd, n - 1 - i) + 1):
                    a -= band[i, u, k] * rhs[i + u, k]
                rhs[i, k] = a / band[i, 0, k]
                out[i, d0 + k] = rhs[i, k]
    return -1


@_njit
def lag_output(t, band, rhs, pend_c, pend_k, s, lags, out, work):
    # The values of filter s after push t at the given lags (see
    # lag_push); work (>= span * (span + 1) + ..., d) scratch.
    S, n1, _, d = band.shape
    span = n1 - 1
    R = pend_c.shape[1]
    m = band[s]
    r = rhs[s]
    low = work[:span * span].reshape((span, span, d))
    z = work[span * span:span * span + span]
    # the frontier's values: Cholesky solve of the Schur complement
    for j in range(span):
        for k in range(d):
            v = m[j, j, k]
            for q in range(j):
                v -= low[j, q, k] * low[j, q, k]
            low[j, j, k] = np.sqrt(v) if v > 0.0 else np.nan
        for k in range(d):
            if not low[j, j, k] > 0.0:
                return (t - span + 2 + j) * (S * d) + s * d + k
        for i in range(j + 1, span):
            for k in range(d):
                u = m[i, j, k]
                for q in range(j):
                    u -= low[i, q, k] * low[j, q, k]
                low[i, j, k] = u / low[j, j, k]
    for i in range(span):
        for k in range(d):
            u = r[i, k]
            for q in range(i):
                u -= low[i, q, k] * z[q, k]
            z[i, k] = u / low[i, i, k]
    for i in range(span - 1, -1, -1):
        for k in range(d):
            u = z[i, k]
            for q in range(i + 1, span):
                u -= low[q, i, k] * z[q, k]
            z[i, k] = u / low[i, i, k]
    for o in range(lags.size):
        L = lags[o]
        if L < span:
            for k in range(d):
                out[o, k] = z[span - 1 - L, k]
        else:
            q = (t - L) % R
            for k in range(d):
                v = pend_c[s, q, k]
                for j in range(span):
                    v += pend_k[s, q, j, k] * z[j, k]
                out[o, k] = v
    return -1


@_njit
def lag_push(t, p_new, b_new, hist_p, hist_b, left, right, coef, band, rhs, anchors,
             init_slot, pend_c, pend_k, out_slot, lags, out, prior, work):
    # One push (frame t) into S information-form filters at once; the
    # static dimensions are the innermost (contiguous) axis throughout.
    # p_new, b_new (nw, d): the frame's precisions and weighted means.
    # hist_p, hist_b (H, nw, d): recent frames (ring by frame % H).
    # band (S, n1, n1, d), rhs (S, n1, d), n1 = span + 1: between
    #   pushes indices 0..span-1 hold the Schur complement of the
    #   frames t-span+1..t (everything older eliminated); only its lower
    #   triangle (row >= column) is kept, the only one lag_output reads.
    # anchors (S,): first frame of each filter (rows reaching before it
    #   are dropped); init_slot restarts that filter at anchor t.
    # pend_c (S, R, d), pend_k (S, R, span, d): the finalised frames f
    #   as x_f = c + k . x_frontier (ring by f % R).
    # out: rows for `lags` of filter out_slot (if >= 0).
    # work (span * span + span + 1 + ..., d) scratch.
    # Returns -1, or (frame + 1) * S * d + slot * d + dim of a
    # non-positive pivot.
    S, n1, _, d = band.shape
    span = n1 - 1
    nw, J = coef.shape
    H = hist_p.shape[0]
    R = pend_c.shape[1]
    h = t % H
    for w in range(nw):
        for k in range(d):
            hist_p[h, w, k] = p_new[w, k]
            hist_b[h, w, k] = b_new[w, k]
    if init_slot >= 0:
        anchors[init_slot] = t
        for i in range(n1):
            for k in range(d):
                rhs[init_slot, i, k] = 0.0
            for j in range(n1):
                v = 1.0 if i == j else 0.0
                for k in range(d):
                    band[init_slot, i, j, k] = v
    row0 = work[span * span + span:span * span + span + n1]
    alpha = work[span * span + span + n1]
    for s in range(S):
        a = anchors[s]
        if a < 0 or a > t:
            continue
        m = band[s]
        r = rhs[s]
        for i in range(n1):
            for k in range(d):
                m[span, i, k] = 0.0
                m[i, span, k] = 0.0
        for k in range(d):
            r[span, k] = 0.0
        if prior > 0.0:
            for k in range(d):
                if p_new[0, k] <= 0.0:
                    m[span, span, k] = prior
        # rows completed by frame t: window w of frame t - right[w]
        for w in range(nw):
            tau = t - right[w]
            if tau < 0 or tau + left[w] < a:
                continue
            pw = hist_p[tau % H, w]
            bw = hist_b[tau % H, w]
            base = tau + left[w] - (t - span)
            for jj in range(J):
                cj = coef[w, jj]
                if cj == 0.0:
                    continue
                for k in range(d):
                    r[base + jj, k] += cj * bw[k]
                # the lower triangle only: nothing reads the upper one
                for kk in range(jj + 1):
                    c = cj * coef[w, kk]
                    if c != 0.0:
                        for k in range(d):
                            m[base + jj, base + kk, k] += c * pw[k]
        # eliminate frame t - span (no later row reaches it); a frame
        # before the anchor has no rows and a unit diagonal
        if t - span >= a:
            for k in range(d):
                if not m[0, 0, k] > 0.0:
                    return (t - span + 1) * (S * d) + s * d + k
        for k in range(d):
            inv = 1.0 / m[0, 0, k]
            for j in range(n1):
                row0[j, k] = m[j, 0, k] * inv          # column 0 (the lower triangle)
            alpha[k] = r[0, k] * inv
        for i in range(span):
            for k in range(d):
                r[i, k] = r[i + 1, k] - m[i + 1, 0, k] * alpha[k]
            for j in range(i + 1):
                for k in range(d):
                    m[i, j, k] = m[i + 1, j + 1, k] - m[i + 1, 0, k] * row0[j + 1, k]
        if R > 0:
            # earlier finalised frames: substitute x_{t-span}
            for q in range(R if span > 0 else 0):
                for k in range(d):
                    c0 = pend_k[s, q, 0, k]
                    pend_c[s, q, k] += c0 * alpha[k]
                    for j in range(span - 1):
                        pend_k[s, q, j, k] = pend_k[s, q, j + 1, k] - c0 * row0[j + 1, k]
                    pend_k[s, q, span - 1, k] = -c0 * row0[span, k]
            q = (t - span) % R
            for k in range(d):
                pend_c[s, q, k] = alpha[k]
            for j in range(span):
                for k in range(d):
                    pend_k[s, q, j, k] = -row0[j + 1, k]
    if out_slot >= 0:
        return lag_output(t, band, rhs, pend_c, pend_k, out_slot, lags, out, work)
    return -1


@_njit
def lag_run(P, B, hist_p, hist_b, left, right, coef, band, rhs, anchors, pend_c,
            pend_k, window, current, future, prior, work, out):
    # A whole stream (reset state in, every frame pushed, then the
    # flush): P, B (T, nw, d); out (T, d).  window: the filters are
    # those of WindowMLPG (one per anchor, `current` frames out every
    # `current` pushes, `future` frames late) if true, else the one
    # filter of RecursiveMLPG anchored at frame 0 (current == 1).
    # Returns -1 or an error code as lag_push.
    T = P.shape[0]
    S = band.shape[0]
    emitted = 0
    lags = np.empty(current + future, np.int64)
    for t in range(T):
        init = t % S if window else (0 if t == 0 else -1)
        out_slot = -1
        if t + 1 - emitted >= current + future:
            out_slot = max(0, t + 1 - S) % S if window else 0
        n_out = current if out_slot >= 0 else 0
        for o in range(n_out):
            lags[o] = t - emitted - o
        bad = lag_push(t, P[t], B[t], hist_p, hist_b, left, right, coef, band, rhs,
                       anchors, init, pend_c, pend_k, out_slot, lags[:n_out],
                       out[emitted:emitted + n_out], prior, work)
        if bad >= 0:
            return bad
        emitted += n_out
    left_over = T - emitted
    if left_over > 0:
        for o in range(left_over):
            lags[o] = T - 1 - emitted - o
        s = max(0, T - S) % S if window else 0
        bad = lag_output(T - 1, band, rhs, pend_c, pend_k, s, lags[:left_over],
                         out[emitted:], work)
        if bad >= 0:
            return bad
    return -1


@_njit
def _views(fs, ist):
    # the state arrays packed in one float and one int buffer (one
    # argument each: numba's call overhead grows with the arguments)
    S, n1, d, nw, J, H, R, wrows = ist[0], ist[1], ist[2], ist[3], ist[4], ist[5], \
        ist[6], ist[7]
    span = n1 - 1
    o = 0
    hist_p = fs[o:o + H * nw * d].reshape((H, nw, d))
    o += H * nw * d
    hist_b = fs[o:o + H * nw * d].reshape((H, nw, d))
    o += H * nw * d
    coef = fs[o:o + nw * J].reshape((nw, J))
    o += nw * J
    band = fs[o:o + S * n1 * n1 * d].reshape((S, n1, n1, d))
    o += S * n1 * n1 * d
    rhs = fs[o:o + S * n1 * d].reshape((S, n1, d))
    o += S * n1 * d
    pend_c = fs[o:o + S * R * d].reshape((S, R, d))
    o += S * R * d
    pk = max(span, 1)
    pend_k = fs[o:o + S * R * pk * d].reshape((S, R, pk, d))
    o += S * R * pk * d
    work = fs[o:o + wrows * d].reshape((wrows, d))
    left = ist[8:8 + nw]
    right = ist[8 + nw:8 + 2 * nw]
    anchors = ist[8 + 2 * nw:8 + 2 * nw + S]
    return hist_p, hist_b, coef, band, rhs, pend_c, pend_k, work, left, right, anchors


@_njit
def lag_step(t, p_flat, b_flat, fs, ist, init_slot, out_slot, lags, out, prior):
    # lag_push on the packed state (see _views); p_flat, b_flat (nw * d,)
    hist_p, hist_b, coef, band, rhs, pend_c, pend_k, work, left, right, anchors = \
        _views(fs, ist)
    nw, d = hist_p.shape[1], hist_p.shape[2]
    return lag_push(t, p_flat.reshape((nw, d)), b_flat.reshape((nw, d)), hist_p, hist_b,
                    left, right, coef, band, rhs, anchors, init_slot, pend_c, pend_k,
                    out_slot, lags, out, prior, work)


@_njit
def lag_emit(t, fs, ist, slot, lags, out):
    # lag_output on the packed state
    hist_p, hist_b, coef, band, rhs, pend_c, pend_k, work, left, right, anchors = \
        _views(fs, ist)
    return lag_output(t, band, rhs, pend_c, pend_k, slot, lags, out, work)


def warm_up():
    """One tiny call per kernel: loads its machine code from numba's cache
    (or compiles it) now, not inside a caller's first timed solve."""
    band_mlpg(np.zeros(1, np.int64), np.ones((1, 1)), np.ones((2, 1), np.uint8),
              np.ones((2, 1)), np.ones((2, 1)), True, 0, np.empty((2, 1)))
    d1 = np.ones((1, 1))
    lag_push(0, d1, d1, np.zeros((1, 1, 1)), np.zeros((1, 1, 1)), np.zeros(1, np.int64),
             np.zeros(1, np.int64), d1, np.zeros((1, 2, 2, 1)), np.zeros((1, 2, 1)),
             np.zeros(1, np.int64), 0, np.zeros((1, 1, 1)), np.zeros((1, 1, 1, 1)), 0,
             np.zeros(1, np.int64), np.empty((1, 1)), 0.0, np.empty((5, 1)))
    lag_run(np.ones((2, 1, 1)), np.ones((2, 1, 1)), np.zeros((1, 1, 1)), np.zeros((1, 1, 1)),
            np.zeros(1, np.int64), np.zeros(1, np.int64), d1, np.zeros((1, 2, 2, 1)),
            np.zeros((1, 2, 1)), np.zeros(1, np.int64), np.zeros((1, 1, 1)),
            np.zeros((1, 1, 1, 1)), True, 1, 0, 0.0, np.empty((5, 1)), np.empty((2, 1)))
    fs = np.zeros(14)
    fs[2] = 1.0                                           # coef
    ist = np.array([1, 2, 1, 1, 1, 1, 0, 5, 0, 0, -1], dtype=np.int64)
    lag_step(0, np.ones(1), np.ones(1), fs, ist, 0, 0, np.zeros(1, np.int64), np.empty((1, 1)),
             0.0)
    lag_emit(0, fs, ist, 0, np.zeros(1, np.int64), np.empty((1, 1)))
