"""Gaussian mixture models fitted by EM, with Gaussian mixture regression (GMR)."""

from __future__ import annotations

import json
import warnings
from typing import Any, Optional, Sequence

import numpy as np

from . import _native
from ._util import as_2d


class ConvergenceWarning(UserWarning):
    """EM stopped at ``max_iter`` before the log-likelihood change fell below ``tol``."""


class NotFittedError(_native.InputError):
    """The estimator is used before ``fit`` (an :class:`mpfuse.InputError`)."""


class GaussianMixture:
    """A Gaussian mixture model with full covariances, fitted by EM (scikit-learn's API).

    Parameters follow ``sklearn.mixture.GaussianMixture`` and its defaults; EM runs in Rust with
    the GIL released, the E-step in log space (log-sum-exp), parallel over fixed chunks of
    samples so that results are identical for any thread count.

    Parameters
    ----------
    n_components : int, default 1
        Number of components K.
    init : {"kmeans", "time"}, default "kmeans"
        k-means++ seeding and Lloyd iterations (as scikit-learn's ``init_params="kmeans"``, with
        its own RNG), or equal-width bins of column 0 (pbdlib's time-based initialisation, for
        demonstrations ``[t, x...]``; deterministic).
    reg_covar : float, default 1e-6
        Added to the diagonal of every covariance at each M-step.
    tol : float, default 1e-3
        Stop when the mean log-likelihood per sample changes by less than ``tol``.
    max_iter : int, default 100
        EM iterations cap.
    n_init : int, default 1
        k-means++ restarts; the best final log-likelihood is kept.
    seed : int, default 0
        Seed of the initialisation (scikit-learn's ``random_state``).
    weights_init, means_init, covariances_init, precisions_init : array-like, optional
        Start EM from this mixture instead (all of weights and means, and covariances or
        precisions, as scikit-learn's ``*_init``); ``init`` and ``n_init`` are then unused.

    Attributes (after ``fit``)
    --------------------------
    weights_ : ndarray (K,); means_ : ndarray (K, D); covariances_ : ndarray (K, D, D);
    n_iter_ : int; converged_ : bool; lower_bound_ : float (mean log-likelihood per sample);
    report_ : dict (the Rust fit report: likelihood trace, regularisation, jitter, re-seeds).

    Examples
    --------
    >>> import numpy as np, mpfuse
    >>> X = np.r_[np.random.default_rng(0).normal(-4, 1, (200, 1)),
    ...           np.random.default_rng(1).normal(4, 1, (200, 1))]
    >>> gmm = mpfuse.GaussianMixture(2, seed=0).fit(X)
    >>> sorted(np.round(gmm.means_.ravel()))
    [-4.0, 4.0]
    """

    def __init__(
        self,
        n_components: int = 1,
        *,
        init: str = "kmeans",
        reg_covar: float = 1e-6,
        tol: float = 1e-3,
        max_iter: int = 100,
        n_init: int = 1,
        seed: int = 0,
        weights_init: Any = None,
        means_init: Any = None,
        covariances_init: Any = None,
        precisions_init: Any = None,
    ) -> None:
        self.weights_init = weights_init
        self.means_init = means_init
        self.covariances_init = covariances_init
        self.precisions_init = precisions_init
        self.n_components = n_components
        self.init = init
        self.reg_covar = reg_covar
        self.tol = tol
        self.max_iter = max_iter
        self.n_init = n_init
        self.seed = seed
        self._model: Optional[_native.NativeGmm] = None

    def __repr__(self) -> str:
        return (
            f"GaussianMixture(n_components={self.n_components}, init={self.init!r}, "
            f"reg_covar={self.reg_covar}, tol={self.tol}, max_iter={self.max_iter}, "
            f"n_init={self.n_init}, seed={self.seed})"
        )

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The constructor's parameters (scikit-learn's convention)."""
        return {
            k: getattr(self, k)
            for k in (
                "n_components", "init", "reg_covar", "tol", "max_iter", "n_init", "seed",
                "weights_init", "means_init", "covariances_init", "precisions_init",
            )
        }

    def set_params(self, **params: Any) -> "GaussianMixture":
        """Sets constructor parameters; returns ``self``."""
        for k, v in params.items():
            if k not in self.get_params():
                raise _native.InputError(f"unknown parameter {k!r}")
            setattr(self, k, v)
        return self

    # -- fitting ---------------------------------------------------------------------------
    def fit(self, X: Any, y: Any = None, *, columns: Optional[Sequence[str]] = None) -> "GaussianMixture":
        """Fits the mixture to the rows of ``X`` (n_samples × n_features); returns ``self``.

        A C-contiguous float64 ``X`` is read in place; other layouts and dtypes are copied once.
        Warns with :class:`ConvergenceWarning` if EM stopped at ``max_iter``.
        """
        X = as_2d(X)
        self._model = _native.gmm_fit(
            X,
            int(self.n_components),
            str(self.init),
            float(self.reg_covar),
            float(self.tol),
            int(self.max_iter),
            int(self.n_init),
            int(self.seed),
            None if columns is None else list(columns),
            self._given(),
        )
        if not self._model.converged:
            warnings.warn(
                f"EM did not converge within max_iter={self.max_iter} iterations "
                f"(tol={self.tol}); increase max_iter or tol",
                ConvergenceWarning,
                stacklevel=2,
            )
        return self

    def _given(self) -> Optional[tuple[list[float], np.ndarray, np.ndarray]]:
        parts = (self.weights_init, self.means_init, self.covariances_init, self.precisions_init)
        if all(p is None for p in parts):
            return None
        if self.weights_init is None or self.means_init is None:
            raise _native.InputError("an initial mixture needs weights_init and means_init")
        if (self.covariances_init is None) == (self.precisions_init is None):
            raise _native.InputError("give exactly one of covariances_init and precisions_init")
        if self.covariances_init is not None:
            covs = np.ascontiguousarray(self.covariances_init, dtype=np.float64)
        else:
            covs = np.ascontiguousarray(np.linalg.inv(np.asarray(self.precisions_init, dtype=np.float64)))
        return (
            np.asarray(self.weights_init, dtype=np.float64).ravel().tolist(),
            as_2d(self.means_init, "means_init"),
            covs,
        )

    def fit_predict(self, X: Any, y: Any = None) -> np.ndarray:
        """Fits, then returns the most likely component of every sample."""
        return self.fit(X).predict(X)

    def _native_model(self) -> _native.NativeGmm:
        if self._model is None:
            raise NotFittedError("this GaussianMixture is not fitted yet: call fit(X) first")
        return self._model

    # -- fitted attributes -----------------------------------------------------------------
    @property
    def weights_(self) -> np.ndarray:
        """Mixture weights, shape (K,)."""
        return self._native_model().weights

    @property
    def means_(self) -> np.ndarray:
        """Component means, shape (K, D)."""
        return self._native_model().means

    @property
    def covariances_(self) -> np.ndarray:
        """Component covariances, shape (K, D, D)."""
        return self._native_model().covariances

    @property
    def precisions_cholesky_(self) -> np.ndarray:
        """Cholesky factors of the precision matrices (scikit-learn's attribute), (K, D, D)."""
        out = []
        for c in self.covariances_:
            lc = np.linalg.cholesky(c)
            out.append(np.linalg.solve(lc, np.eye(len(c))).T)
        return np.array(out)

    @property
    def n_iter_(self) -> Optional[int]:
        """EM iterations of the fit (None for a model loaded from a file)."""
        return self._native_model().n_iter

    @property
    def converged_(self) -> Optional[bool]:
        """Whether EM converged (None for a loaded model)."""
        return self._native_model().converged

    @property
    def lower_bound_(self) -> Optional[float]:
        """Mean log-likelihood per sample of the fitted model (None for a loaded model)."""
        return self._native_model().lower_bound

    @property
    def report_(self) -> Optional[dict[str, Any]]:
        """The Rust fit report (trace, regularisation, jitter and re-seed events)."""
        r = self._native_model().report_json
        return None if r is None else json.loads(r)

    @property
    def n_features_in_(self) -> int:
        """Number of features D."""
        return int(self.means_.shape[1])

    # -- evaluation ------------------------------------------------------------------------
    def score(self, X: Any, y: Any = None) -> float:
        """Mean log-likelihood per sample of ``X``."""
        return self._native_model().score(as_2d(X))

    def score_samples(self, X: Any) -> np.ndarray:
        """Log-density ``ln p(x_i)`` of every sample, shape (N,)."""
        return self._native_model().score_samples(as_2d(X))

    def predict_proba(self, X: Any) -> np.ndarray:
        """Responsibilities ``p(k | x_i)``, shape (N, K); rows sum to one."""
        return self._native_model().predict_proba(as_2d(X))

    def predict(self, X: Any) -> np.ndarray:
        """The most likely component of every sample, shape (N,)."""
        return np.argmax(self.predict_proba(X), axis=1)

    def bic(self, X: Any) -> float:
        """Bayesian information criterion ``-2 ln L + p ln N`` (lower is better)."""
        return self._native_model().bic(as_2d(X))

    def aic(self, X: Any) -> float:
        """Akaike information criterion ``-2 ln L + 2 p`` (lower is better)."""
        return self._native_model().aic(as_2d(X))

    def sample(self, n_samples: int = 1, *, seed: int = 0) -> np.ndarray:
        """Draws ``n_samples`` points with a seeded RNG, shape (n_samples, D).

        Unlike scikit-learn, only the samples are returned (no component labels).
        """
        if n_samples < 1:
            raise _native.InputError(f"n_samples must be at least 1, got {n_samples}")
        return self._native_model().sample(int(n_samples), int(seed))

    def regress(
        self, t: Any, in_dims: Sequence[int] = (0,), *, covariance: str = "exact"
    ) -> tuple[np.ndarray, np.ndarray]:
        """Gaussian mixture regression on the input dims ``in_dims`` (Eqs. (1)-(3)).

        ``t`` is a 1-D array of inputs (for one input dim, e.g. time) or (N, |I|). Returns the
        means (N, |O|) and covariances (N, |O|, |O|) of the other dims, in increasing order.
        ``covariance="exact"`` (the law of total covariance) or ``"paper"`` (Eq. (3)).
        """
        in_dims = [int(i) for i in in_dims]
        t = np.asarray(t, dtype=np.float64)
        if t.ndim == 1:
            t = t.reshape(-1, 1) if len(in_dims) == 1 else t.reshape(1, -1)
        if covariance not in ("exact", "paper"):
            raise _native.InputError(f'covariance must be "exact" or "paper", got {covariance!r}')
        return self._native_model().regress(as_2d(t, "t"), in_dims, covariance == "exact")

    # -- files and pickling ----------------------------------------------------------------
    def save(self, path: Any) -> None:
        """Writes a model file in the CLI's GMM format (``mpfuse gmm``)."""
        self._native_model().save(str(path))

    @classmethod
    def load(cls, path: Any) -> "GaussianMixture":
        """Reads a GMM model file (written by ``save`` or the CLI)."""
        g = cls()
        g._model = _native.NativeGmm.load(str(path))
        g.n_components = int(g._model.weights.shape[0])
        return g

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        m = state.pop("_model")
        state["_model_bytes"] = None if m is None else bytes(m.to_bytes())
        state["_model_report"] = None if m is None else m.report_json
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        b = state.pop("_model_bytes")
        report = state.pop("_model_report")
        self.__dict__.update(state)
        self._model = None if b is None else _native.NativeGmm.from_bytes(b, report)
