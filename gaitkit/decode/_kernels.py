"""The compiled partial-Viterbi decisions of a whole take (numba); imported
only through :func:`gaitkit.decode._jit.kernels`, which falls back to the
numpy loop of :meth:`gaitkit.decode.online.OnlineDecoder.viterbi_states`
when numba is missing.  A module-level function so that numba's on-disk
cache holds it (``cache=True``): a new process loads it instead of
compiling.
"""
import numba
import numpy as np

_njit = numba.njit(cache=True, nogil=True)


@_njit
def _argmax(v):
    # numpy's argmax on values without NaN: the first of the largest
    k = 0
    for i in range(1, v.shape[0]):
        if v[i] > v[k]:
            k = i
    return k


@_njit
def viterbi_run(log_init, log_b, pred, log_trans, bounded, within, dmin_pred, dmax_pred,
                follow, margin, succ, succ_within, same_inst, onward, behind, early_barred,
                hold_first, dmin_state, dmax_state, dur0, out):
    # log_b (T, S) per network state; pred, log_trans, within, dmin_pred,
    # dmax_pred (S, K); succ, succ_within, same_inst, onward, behind,
    # early_barred (S, S) bool; hold_first: early_barred applies in the
    # take's first step too; dmin_state, dmax_state, dur0 (S,); out (T,)
    # the decided states.
    # OnlineDecoder._best_predecessor (with the step-duration bounds when
    # `bounded`) and _follow (re-synchronising when `follow`), per frame.
    # Returns (-1 or the first frame no state can emit, re-synchronisations).
    T, S = log_b.shape
    K = pred.shape[1]
    delta = log_init + log_b[0]
    new = np.empty(S)
    dur = dur0.copy()
    new_dur = np.ones(S, np.int64)
    cand = np.empty(K)
    masked = np.empty(K)
    row = np.empty(S)
    ok = np.empty(S, np.bool_)
    decided, decided_dur, resyncs = -1, 0, 0
    first_step = True
    for t in range(T):
        if t:
            for i in range(S):
                for k in range(K):
                    cand[k] = delta[pred[i, k]] + log_trans[i, k]
                if not bounded:
                    kb = _argmax(cand)
                else:
                    for k in range(K):
                        d = dur[pred[i, k]]
                        allowed = d < dmax_pred[i, k] if within[i, k] else d >= dmin_pred[i, k]
                        masked[k] = cand[k] if allowed else -np.inf
                    kb = _argmax(masked)
                    d = dur[pred[i, kb]]
                    allowed = d < dmax_pred[i, kb] if within[i, kb] else d >= dmin_pred[i, kb]
                    if not (allowed and np.isfinite(cand[kb])):
                        kb = _argmax(cand)
                    new_dur[i] = dur[pred[i, kb]] + 1 if within[i, kb] else 1
                new[i] = cand[kb] + log_b[t, i]
            delta[:] = new
            if bounded:
                dur[:] = new_dur
        best = -np.inf
        for i in range(S):
            if np.isnan(delta[i]):
                return t, resyncs
            if delta[i] > best:
                best = delta[i]
        if not np.isfinite(best):
            return t, resyncs
        for i in range(S):
            delta[i] -= best
        b = _argmax(delta)
        if not follow:
            out[t] = b
            continue
        j = decided
        if j < 0:
            nxt = b
        else:
            if decided_dur >= dmax_state[j]:
                # the step must end, and a re-synchronisation may not restart it
                for i in range(S):
                    ok[i] = (not succ_within[j, i]) and succ[j, i]
                    row[i] = -np.inf if same_inst[j, i] else delta[i]
                b = _argmax(row)
            else:
                long_enough = decided_dur >= dmin_state[j]
                held = not long_enough and (hold_first or not first_step)
                for i in range(S):
                    ok[i] = (succ_within[j, i] or long_enough) and succ[j, i]
                    # nor re-synchronise back inside the step (nor, with
                    # resync_hold, out of it before its shortest duration)
                    barred = early_barred[j, i] if held else behind[j, i]
                    row[i] = -np.inf if barred else delta[i]
                b = _argmax(row)
            for i in range(S):
                row[i] = delta[i] if ok[i] else -np.inf
            local = _argmax(row)
            nxt = local
            if not ok[local] or delta[b] - delta[local] > margin:
                nxt = b
                resyncs += 1
        # a re-synchronisation forward inside the step keeps its count; the
        # first decision counts the frames its entry has spent in the step
        if j < 0:
            decided_dur = dur0[nxt]
        elif onward[j, nxt]:
            decided_dur += 1
        else:
            decided_dur = 1
            first_step = False
        decided = nxt
        out[t] = nxt
    return -1, resyncs


def warm_up():
    """One tiny call: loads the machine code from numba's cache (or
    compiles it) now, not inside a caller's first timed replay."""
    one = np.zeros((1, 1))
    ione = np.zeros((1, 1), np.int64)
    bone = np.ones((1, 1), np.bool_)
    viterbi_run(np.zeros(1), np.zeros((2, 1)), ione, one, True, bone, ione + 1, ione + 9,
                True, 1.0, bone, bone, bone, bone, ~bone, ~bone, True, np.ones(1, np.int64),
                np.ones(1, np.int64) * 9, np.ones(1, np.int64), np.empty(2, np.int64))
