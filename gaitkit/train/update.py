"""The M-step shared by HInit, HRest and HERest: new parameters from statistics.

HTK's rules (fixtures README quirks 5-9):

* means ``mu = ref + sum(x - ref) / occ``;
* variances ``sum((x - ref)^2) / occ - (mu - ref)^2``, floored element by
  element by the variance floor (``~v varFloor1``) when one applies;
* full covariances the same with outer products; the floor applies to the
  diagonal; the result is inverted (HTK keeps the inverse).  A covariance
  that is not positive definite, or too badly conditioned to stay so
  once written to an MMF, is regularised (see
  :func:`gaitkit.train.covariance.invert_covariance`) and reported;
* transitions ``a_ij = tran_ij / occ_i`` (HERest: no renormalisation, HInit
  and HRest renormalise the row); zero stays exactly zero;
* a model seen fewer than `min_examples` times is left unchanged; a state
  or row with zero occupancy is left unchanged, with a warning;
* GCONST is recomputed for every updated Gaussian.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from gaitkit.errors import GaitkitWarning
from gaitkit.train.covariance import invert_covariance, regularised_message

__all__ = ["UpdateReport", "update_model_set", "updatable_models", "update_gaussian",
           "update_transitions", "invert_covariance"]


@dataclass
class UpdateReport:
    """What an update did.

    Attributes
    ----------
    floored_elements, floored_mixes : int
        Variance elements raised to the floor, and the Gaussians that had any
        (HERest's "Total N floored variance elements in M different mixes").
    copied : list of (str, int)
        Models left unchanged for too few examples, with their count.
    regularised : list of (str, int, float)
        Full covariances that needed a ridge: model, state, ridge scale.
    unchanged : list of str
        Parts left unchanged for lack of data or a degenerate estimate.
    """
    floored_elements: int = 0
    floored_mixes: int = 0
    copied: list = field(default_factory=list)
    regularised: list = field(default_factory=list)
    unchanged: list = field(default_factory=list)


def _floor_of(var_floor, n):
    if var_floor is None:
        return None
    f = np.asarray(var_floor, dtype=np.float64)
    return np.broadcast_to(f, (n,)) if f.ndim == 0 else f



def updatable_models(model_set, acc, min_examples, report):
    """The ``(hmm, stats)`` of every model seen at least `min_examples` times.

    The others are recorded in ``report.copied`` with their count: HERest's
    "copied: only N egs" (a model never seen is never updated).
    """
    updatable = []
    for hmm in model_set:
        st = acc.models.get(hmm.name)
        if st is None:
            continue
        if st.occurrences < min_examples or st.occurrences == 0:
            report.copied.append((hmm.name, st.occurrences))
            continue
        updatable.append((hmm, st))
    return updatable


def update_model_set(model_set, acc, *, flags=frozenset("tmv"), min_examples=0,
                     var_floor=None, renormalise=False, tool="gaitkit") -> UpdateReport:
    """Update `model_set` in place from `acc` (an :class:`Accumulators`).

    Parameters
    ----------
    model_set : ModelSet
    acc : Accumulators
        Collected with `model_set` (its reference means are the current means).
    flags : frozenset of str
        Which of ``t m v w`` to update.
    min_examples : int
        Models with fewer label occurrences are copied unchanged (HERest -m).
    var_floor : ndarray, shape (n,), or float, optional
        Variance floor; ``None`` = none.
    renormalise : bool
        Divide transition rows by their sum (HInit/HRest) rather than by the
        state occupancy (HERest).

    Returns
    -------
    UpdateReport
    """
    report = UpdateReport()
    if hasattr(acc, "flush"):
        acc.flush()
    updatable = updatable_models(model_set, acc, min_examples, report)

    # Gaussians, pooled over the states that share them (tying); the sums
    # of a shared Gaussian are taken around the same reference (its mean)
    pools = {}
    for hmm, st in updatable:
        for k, state in enumerate(hmm.states):
            g = state.gaussian
            pool = pools.get(id(g))
            if pool is None:
                pools[id(g)] = pool = {"g": g, "where": f"{hmm.name}[{k + 2}]",
                                       "ref": st.ref_mean[k], "occ": 0.0, "sx": 0.0, "sxx": 0.0}
            pool["occ"] = pool["occ"] + st.gauss_occ[k]
            pool["sx"] = pool["sx"] + st.sum_x[k]
            pool["sxx"] = pool["sxx"] + st.sum_xx[k]
    for pool in pools.values():
        if not ({"m", "v"} & flags):
            break
        update_gaussian(pool["g"], pool["where"], pool["ref"], pool["occ"], pool["sx"],
                        pool["sxx"], flags=flags, var_floor=var_floor, report=report, tool=tool,
                        stacklevel=4)

    if "t" in flags:
        update_transitions(updatable, renormalise=renormalise, report=report, tool=tool,
                           stacklevel=4)
    return report


def update_gaussian(g, where, ref, occ, sx, sxx, *, flags, var_floor, report, tool,
                    stacklevel=3) -> None:
    """Update one Gaussian in place from its statistics (HTK's rules, above).

    Parameters
    ----------
    g : Gaussian
    where : str
        Named in warnings (``"L[3]"``).
    ref : ndarray, shape (n,)
        The reference mean the sums were taken around.
    occ : float
        Its occupancy.
    sx : ndarray, shape (n,)
        ``sum gamma (x - ref)``.
    sxx : ndarray, shape (n,) or (n, n)
        ``sum gamma (x - ref)^2`` or the outer products.
    flags : frozenset of str
    var_floor : ndarray, shape (n,), or float, optional
    report : UpdateReport
        Counts floored elements, regularised and unchanged parts.
    tool : str
    """
    if occ <= 0.0:
        report.unchanged.append(where)
        warnings.warn(f"{tool}: {where} has no occupancy; its Gaussian is left unchanged",
                      GaitkitWarning, stacklevel=stacklevel)
        return
    new_mean = ref + sx / occ if "m" in flags else ref.copy()
    d = new_mean - ref
    floor = _floor_of(var_floor, g.dim)
    if "v" in flags:
        if not g.is_full:
            var = sxx / occ - d * d
            if floor is not None:
                low = var < floor
                if low.any():
                    report.floored_elements += int(low.sum())
                    report.floored_mixes += 1
                    var = np.where(low, floor, var)
            if not np.all(var > 0) or not np.all(np.isfinite(var)):
                report.unchanged.append(where)
                warnings.warn(f"{tool}: {where}: zero or negative variance "
                              f"({int(np.sum(~(var > 0)))} dims) and no floor; "
                              "variances left unchanged", GaitkitWarning, stacklevel=stacklevel)
            else:
                g.variance = var
        else:
            cov = sxx / occ - np.outer(d, d)
            cov = 0.5 * (cov + cov.T)
            if floor is not None:
                dg = np.diag(cov)
                low = dg < floor
                if low.any():
                    report.floored_elements += int(low.sum())
                    report.floored_mixes += 1
                    cov[np.diag_indices_from(cov)] = np.where(low, floor, dg)
            try:
                inv, ridge = invert_covariance(cov, floor)
            except np.linalg.LinAlgError:
                report.unchanged.append(where)
                warnings.warn(f"{tool}: {where}: covariance is singular; left unchanged",
                              GaitkitWarning, stacklevel=stacklevel)
                inv, ridge = None, None
            if inv is not None:
                if ridge:
                    report.regularised.append((where, ridge))
                    warnings.warn(regularised_message(tool, where, ridge,
                                                      floor_given=floor is not None),
                                  GaitkitWarning, stacklevel=stacklevel)
                g.inv_covar = inv
    if "m" in flags:
        g.mean = new_mean
    g.gconst = None
    g.gconst = g.compute_gconst()


def update_transitions(updatable, *, renormalise, report, tool, stacklevel=3) -> None:
    """Update the transition matrices of `updatable`, pooled over shared matrices.

    Parameters
    ----------
    updatable : sequence of (HMM, stats)
        Each stats object has ``trans`` (N, N) and ``occ`` (E,).
    renormalise : bool
        Divide by the row's count total (HInit/HRest) rather than by the
        state occupancy (HERest).
    report : UpdateReport
    tool : str
    """
    tpools = {}
    for hmm, st in updatable:
        e = tpools.setdefault(id(hmm.trans_mat), [hmm, 0.0, 0.0])
        e[1] = e[1] + st.trans
        occ = np.concatenate([[st.trans[0].sum()], st.occ, [0.0]])
        e[2] = e[2] + occ
    for hmm, tran, occ in tpools.values():
        tm = hmm.trans_mat
        n = tm.shape[0]
        new = tm.copy()
        for i in range(n - 1):
            denom = tran[i].sum() if renormalise else occ[i]
            if denom <= 0.0:
                report.unchanged.append(f"{hmm.name} transitions from state {i + 1}")
                warnings.warn(f"{tool}: model {hmm.name!r} state {i + 1} has no "
                              "occupancy; its transitions are left unchanged",
                              GaitkitWarning, stacklevel=stacklevel)
                continue
            row = tran[i] / denom
            row[tm[i] == 0.0] = 0.0
            new[i] = row
        tm[...] = new
