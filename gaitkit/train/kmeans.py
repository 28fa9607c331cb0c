"""HTK's linear (flat) clustering of a state's vectors into mixture components.

HInit's uniform segmentation gives each state a pool of frames; a state
with M components is initialised by splitting that pool into M clusters
with HTK's modified k-means (HTrain ``FlatCluster``, the book's "linear
mode"), and each component takes its cluster's size (as the weight),
centre and covariance.  The algorithm, as HTK 3.4.1 runs it:

* all vectors start in cluster 1, whose centre is their mean;
* clusters are added one at a time: the cluster with the highest *average
  cost* (the mean distance of its vectors to its centre; the first time,
  cluster 1) is split by perturbing its centre: each element ``v`` moves
  by ``+-max(|0.01 v|, 1e-4)``, the ``+`` copy staying in place and the
  ``-`` copy becoming the new cluster;
* then the vectors are reallocated to their nearest centre (Euclidean
  distance; ties to the lower cluster) and the centres recomputed, until
  the total cost falls by less than 0.1 % of itself or after 11
  allocations (HTK's ``MAXCLUSTITER``, 10, counts from 0);
* a cluster left with fewer than 3 vectors (``MINCLUSTSIZE``) after an
  allocation is refilled by splitting the fullest cluster onto it, at
  most as many times as there are clusters; otherwise the clustering
  fails.

Distances, costs and centres are float32 as in HTK (the distance is
``sqrt`` of a float64 sum of squared float32 differences, rounded to
float32; centres are float32 running sums divided by the count); the
cluster covariances are float64 sums around the float32 centre, divided
by the count and rounded to float32.  The split choice among clusters
of equal size keeps HTK's first-found rule, and the choice of the cluster
to split keeps HTK's quirk: the running maximum of the average cost moves
even past a cluster too small to be chosen.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitkit.errors import GaitkitError

__all__ = ["ClusterSet", "flat_cluster", "MAX_CLUSTER_ITER", "MIN_CLUSTER_SIZE"]

#: HTrain's MAXCLUSTITER: reallocation passes per added cluster count from 0 to this.
MAX_CLUSTER_ITER = 10

#: HTrain's MINCLUSTSIZE: fewer vectors than this make a cluster empty.
MIN_CLUSTER_SIZE = 3

_F32 = np.float32


@dataclass(frozen=True)
class ClusterSet:
    """The result of :func:`flat_cluster`.

    Attributes
    ----------
    centres : ndarray, shape (M, n)
        Float32 values (held in float64).
    sizes : ndarray of int, shape (M,)
    assignment : ndarray of int, shape (N,)
        The cluster (0-based) of each vector.
    covariances : ndarray, shape (M, n) or (M, n, n)
        Diagonal variances or full covariances about each centre, divided
        by the cluster size (maximum likelihood), float32 values.
    """
    centres: np.ndarray
    sizes: np.ndarray
    assignment: np.ndarray
    covariances: np.ndarray


def _distances(x32, centres32):
    """Float32 Euclidean distances of every vector to every centre, (N, C)."""
    diff = (x32[:, None, :] - centres32[None, :, :]).astype(np.float64)
    # HTK adds the squares in order in float64 and rounds the root to float32
    sq = np.add.accumulate(diff * diff, axis=2)[:, :, -1]
    return np.sqrt(sq).astype(_F32)


def _centres(x32, assignment, n_clusters, sizes):
    """Float32 running sums in vector order, divided by the cluster size."""
    out = np.zeros((n_clusters, x32.shape[1]), dtype=_F32)
    for c in range(n_clusters):
        members = x32[assignment == c]
        if members.shape[0]:
            total = np.add.accumulate(members, axis=0, dtype=_F32)[-1]
            out[c] = total / _F32(sizes[c])
        else:
            # HTK divides a zero sum by a zero count; the centre is not used
            out[c] = np.nan
    return out


def _perturb(centres, source, target):
    """Split `source`: it moves by +x and `target` becomes it moved by -x."""
    v = centres[source].copy()
    x = np.abs(v.astype(np.float64) * 0.01).astype(_F32)
    x = np.where(x.astype(np.float64) < 0.0001, _F32(0.0001), x).astype(_F32)
    centres[target] = (v - x).astype(_F32)
    centres[source] = (v + x).astype(_F32)


def _allocate(x32, centres, n_current, min_size):
    """Nearest-centre allocation among the first `n_current` clusters.

    Returns (assignment, sizes, average costs, total cost, first cluster
    below `min_size` or None).  As HTK, the average costs of the clusters
    after an undersized one are left as sums.
    """
    d = _distances(x32, centres[:n_current])
    assignment = np.argmin(d, axis=1)                 # first minimum: lower cluster
    best = d[np.arange(d.shape[0]), assignment]
    total = np.add.accumulate(best, dtype=_F32)[-1]
    sizes = np.bincount(assignment, minlength=n_current)
    ave = np.zeros(n_current, dtype=_F32)
    for c in range(n_current):
        mine = best[assignment == c]
        if mine.size:
            ave[c] = np.add.accumulate(mine, dtype=_F32)[-1]
    for c in range(n_current):
        if sizes[c] < min_size:
            return assignment, sizes, ave, total, c
        ave[c] = ave[c] / _F32(sizes[c])
    return assignment, sizes, ave, total, None


def _biggest(ave, sizes, min_size):
    """HTK's BiggestCluster: highest average cost, with its running-maximum quirk."""
    top, biggest = ave[0], 0
    for c in range(1, len(ave)):
        if ave[c] > top:
            top = ave[c]
            if sizes[c] >= min_size:
                biggest = c
    return biggest


def _covariances(x32, centres, assignment, n_clusters, full):
    out = []
    for c in range(n_clusters):
        z = (x32[assignment == c] - centres[c]).astype(np.float64)
        n = z.shape[0]
        cov = (z.T @ z) / n if full else np.sum(z * z, axis=0) / n
        out.append(cov.astype(_F32).astype(np.float64))
    return np.stack(out)


def flat_cluster(vectors, n_clusters, *, full=False, max_iter=MAX_CLUSTER_ITER,
                 min_size=MIN_CLUSTER_SIZE, where="") -> ClusterSet:
    """Split `vectors` into `n_clusters` clusters as HTK's FlatCluster does.

    Parameters
    ----------
    vectors : ndarray, shape (N, n)
        In HTK's order (segment by segment, frame by frame): the order
        decides ties and float32 sums.
    n_clusters : int
    full : bool
        Full covariances (else diagonal variances).
    max_iter, min_size : int
        HTK's ``MAXCLUSTITER`` and ``MINCLUSTSIZE``.
    where : str
        Named in errors (``"HInit: model 'L' state 2"``).

    Returns
    -------
    ClusterSet

    Raises
    ------
    GaitkitError
        Fewer vectors than clusters, or a cluster that stays below
        `min_size` vectors after HTK's repairs.
    """
    x = np.asarray(vectors, dtype=np.float64)
    x32 = x.astype(_F32)
    n_items = x.shape[0]
    if n_clusters < 1:
        raise GaitkitError(f"{where}: {n_clusters} clusters asked for")
    if n_items < n_clusters:
        raise GaitkitError(f"{where}: only {n_items} frames for {n_clusters} mixture "
                           "components")
    centres = np.zeros((n_clusters, x.shape[1]), dtype=_F32)
    assignment = np.zeros(n_items, dtype=np.intp)
    sizes = np.array([n_items])
    centres[:1] = _centres(x32, assignment, 1, sizes)
    ave = np.array([1.0], dtype=_F32)
    for c in range(1, n_clusters):
        _perturb(centres, _biggest(ave, sizes, min_size), c)
        n_current = c + 1
        old_cost = _F32(1e10)
        it, converged = 0, False
        while not converged:
            repairs = 0
            while True:
                assignment, sizes, ave, cost, empty = _allocate(x32, centres, n_current,
                                                                min_size)
                if empty is None:
                    break
                repairs += 1
                if repairs > n_current:
                    raise GaitkitError(
                        f"{where}: cannot make {n_current} clusters of at least {min_size} "
                        f"frames from {n_items} frames (cluster {empty + 1} has "
                        f"{int(sizes[empty])}; HTK's FlatCluster fails too)")
                _perturb(centres, int(np.argmax(sizes)), empty)   # fullest, first found
            converged = it >= max_iter or \
                float(_F32(_F32(old_cost - cost) / old_cost)) < 0.001
            centres[:n_current] = _centres(x32, assignment, n_current, sizes)
            old_cost = cost
            it += 1
    covs = _covariances(x32, centres, assignment, n_clusters, full)
    return ClusterSet(centres.astype(np.float64), np.asarray(sizes, dtype=np.int64),
                      assignment, covs)
