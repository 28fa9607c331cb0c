"""Frame-wise regression baselines for the reconstruction.

Two baselines any reviewer asks for, fitted on the same features as the
HMM reconstructor: ridge regression and Gaussian mixture regression (GMR)
from the input dimensions to the output dimensions, either from the
current frame only or from the last few input frames stacked (causal, no
added delay).
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import solve_triangular
from scipy.special import logsumexp

from gaitkit.errors import GaitkitError

__all__ = ["stack_context", "RidgeRegression", "GaussianMixtureRegression"]


def stack_context(x, context: int) -> np.ndarray:
    """Stack each frame with its `context` previous frames (causal).

    Parameters
    ----------
    x : array-like, shape (T, n)
    context : int
        Number of past frames; frames before the first repeat the first.

    Returns
    -------
    ndarray, shape (T, n * (context + 1))
        ``[x_t, x_{t-1}, ..., x_{t-context}]`` per row.
    """
    x = np.asarray(x, dtype=np.float64)
    if context < 0:
        raise GaitkitError(f"context must be >= 0, got {context}")
    idx = np.arange(x.shape[0])[:, None] - np.arange(context + 1)[None, :]
    return x[np.clip(idx, 0, None)].reshape(x.shape[0], -1)


class RidgeRegression:
    """Ridge regression on standardised inputs, penalty chosen by grouped CV.

    Parameters
    ----------
    alphas : sequence of float
        Candidate penalties; the one with the lowest held-out squared error
        over the training groups (leave-one-group-out) is used.
    """

    def __init__(self, alphas=(1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0, 1000.0)):
        self.alphas = tuple(float(a) for a in alphas)
        self.alpha = None

    @staticmethod
    def _solve(gram, cross, alpha):
        n = gram.shape[0]
        return np.linalg.solve(gram + alpha * np.eye(n), cross)

    def fit(self, xs, ys):
        """Fit on a list of takes.

        Parameters
        ----------
        xs, ys : sequences of arrays, shapes (T_k, nx) and (T_k, ny)
        """
        xs = [np.asarray(a, dtype=np.float64) for a in xs]
        ys = [np.asarray(a, dtype=np.float64) for a in ys]
        if not xs or len(xs) != len(ys):
            raise GaitkitError("ridge regression needs as many output takes as input takes (>= 1)")
        x_all, y_all = np.concatenate(xs), np.concatenate(ys)
        self.x_mean, self.x_std = x_all.mean(0), x_all.std(0) + 1e-12
        self.y_mean = y_all.mean(0)
        zs = [(a - self.x_mean) / self.x_std for a in xs]
        cs = [b - self.y_mean for b in ys]
        # the normal equations of every take, summed: a fold's are the sum
        # minus the held-out take's (no refit over the other takes' frames)
        grams = [z.T @ z for z in zs]
        crosses = [z.T @ c for z, c in zip(zs, cs)]
        gram, cross = sum(grams), sum(crosses)
        if len(xs) >= 2:
            errors = []
            for alpha in self.alphas:
                err = 0.0
                for k in range(len(zs)):
                    w = self._solve(gram - grams[k], cross - crosses[k], alpha)
                    err += float(np.sum((zs[k] @ w - cs[k]) ** 2))
                errors.append(err)
            self.alpha = self.alphas[int(np.argmin(errors))]
        else:
            self.alpha = self.alphas[len(self.alphas) // 2]
        self.coef = self._solve(gram, cross, self.alpha)
        return self

    def predict(self, x) -> np.ndarray:
        """Outputs for inputs of shape (T, nx)."""
        return ((np.asarray(x, dtype=np.float64) - self.x_mean) / self.x_std) @ self.coef + self.y_mean


class GaussianMixtureRegression:
    """Frame-wise GMR: a full-covariance GMM on ``[x, y]``, then ``E[y | x]``.

    Parameters
    ----------
    n_components : int
    n_iter : int
        Most EM iterations (k-means++ initialisation).
    tol : float
        Stop when the average log-likelihood per frame gains less.
    reg : float
        Added to the covariance diagonal (relative to each dimension's
        variance) so that no component becomes singular.
    seed : int
    """

    def __init__(self, n_components=8, n_iter=30, reg=1e-3, seed=0, tol=1e-4):
        self.n_components = int(n_components)
        self.n_iter = int(n_iter)
        self.reg = float(reg)
        self.seed = int(seed)
        self.tol = float(tol)

    def _log_resp(self, z):
        k = self.n_components
        out = np.empty((z.shape[0], k))
        for j in range(k):
            # |L^-1 d|^2 as one (T, n) x (n, n) product with the inverse
            # Cholesky factor: a GEMM, several times faster than a solve
            # with T right-hand sides
            sol = (z - self.means[j]) @ self._chol_inv[j].T
            out[:, j] = (np.log(self.weights[j]) - 0.5 * np.einsum("tn,tn->t", sol, sol)
                         - np.sum(np.log(np.diag(self._chol[j])))
                         - 0.5 * z.shape[1] * np.log(2 * np.pi))
        return out

    def fit(self, xs, ys):
        """Fit on a list of takes (see :meth:`RidgeRegression.fit`)."""
        x = np.concatenate([np.asarray(a, dtype=np.float64) for a in xs])
        y = np.concatenate([np.asarray(a, dtype=np.float64) for a in ys])
        if x.shape[0] != y.shape[0]:
            raise GaitkitError("GMR: inputs and outputs have different frame counts")
        self.nx = x.shape[1]
        z = np.hstack([x, y])
        self.z_mean, self.z_std = z.mean(0), z.std(0) + 1e-12
        z = (z - self.z_mean) / self.z_std
        rng = np.random.default_rng(self.seed)
        k = min(self.n_components, z.shape[0])
        self.n_components = k
        # k-means++ seeding
        centres = [z[rng.integers(z.shape[0])]]
        for _ in range(1, k):
            d2 = np.min([np.sum((z - c) ** 2, axis=1) for c in centres], axis=0)
            centres.append(z[rng.choice(z.shape[0], p=d2 / d2.sum())])
        labels = np.argmin(np.stack([np.sum((z - c) ** 2, axis=1) for c in centres], 1), 1)
        resp = np.eye(k)[labels]
        prev = -np.inf
        for _ in range(self.n_iter):
            self._m_step(z, resp)
            log_r = self._log_resp(z)
            log_norm = logsumexp(log_r, axis=1)
            ll = float(log_norm.mean())
            resp = np.exp(log_r - log_norm[:, None])
            if ll - prev < self.tol:
                break
            prev = ll
        self._m_step(z, resp)
        nx = self.nx
        self._regs, self._sxx_chol = [], []
        for j in range(k):
            c = self.covs[j]
            sxx, syx = c[:nx, :nx], c[nx:, :nx]
            self._regs.append(np.linalg.solve(sxx, syx.T).T)
            self._sxx_chol.append(np.linalg.cholesky(sxx))
        return self

    def _m_step(self, z, resp):
        nk = resp.sum(0) + 1e-10
        self.weights = nk / nk.sum()
        self.means = (resp.T @ z) / nk[:, None]
        self.covs = []
        eye = np.eye(z.shape[1])
        for j in range(resp.shape[1]):
            # sum_t r_tj d_t d_t^T as X^T X with X = sqrt(r) d: numpy's
            # matmul then runs the symmetric rank-k update (half the work)
            x = np.sqrt(resp[:, j, None]) * (z - self.means[j])
            self.covs.append((x.T @ x) / nk[j] + self.reg * eye)
        self._chol = [np.linalg.cholesky(c) for c in self.covs]
        self._chol_inv = [solve_triangular(c, eye, lower=True) for c in self._chol]

    def predict(self, x) -> np.ndarray:
        """``E[y | x]`` for inputs of shape (T, nx)."""
        nx = self.nx
        zx = (np.asarray(x, dtype=np.float64) - self.z_mean[:nx]) / self.z_std[:nx]
        log_w = np.empty((zx.shape[0], self.n_components))
        preds = []
        for j in range(self.n_components):
            d = zx - self.means[j, :nx]
            sol = solve_triangular(self._sxx_chol[j], d.T, lower=True)
            log_w[:, j] = (np.log(self.weights[j]) - 0.5 * np.sum(sol * sol, 0)
                           - np.sum(np.log(np.diag(self._sxx_chol[j]))))
            preds.append(self.means[j, nx:] + d @ self._regs[j].T)
        w = np.exp(log_w - logsumexp(log_w, axis=1, keepdims=True))
        zy = np.einsum("tk,kty->ty", w, np.stack(preds))
        return zy * self.z_std[nx:] + self.z_mean[nx:]
