"""Gaussian-process regression with ARD kernels and evidence maximisation."""

from __future__ import annotations

import json
from typing import Any, Optional, Union

import numpy as np

from . import _native
from ._util import as_2d
from .mixture import NotFittedError

_Bounds = tuple[float, float]


class GaussianProcess:
    """GP regression with one ARD kernel shared by all outputs (the paper's Sect. 4.1).

    Hyperparameters (signal variance σ_f², one length scale per input, noise variance σ_ω²)
    maximise the log marginal likelihood by L-BFGS in log space with seeded restarts, in Rust
    with the GIL released. A value given for a hyperparameter fixes it; ``None`` optimises it
    within its bounds (scikit-learn's kernel bounds by default).

    Parameters
    ----------
    kernel : {"se", "matern32", "matern52"}, default "se"
        ARD squared exponential (RBF) or Matérn ν = 3/2, 5/2.
    normalize : bool, default True
        Standardise each output column (scikit-learn's ``normalize_y=True``).
    restarts : int, default 2
        Restarts after the first start (scikit-learn's ``n_restarts_optimizer``).
    seed : int, default 0
        Seed of the restarts.
    max_iter : int, default 200
        L-BFGS iterations per start.
    signal_variance, length_scale, noise_variance : float or None
        Fixed values (scaled units), or None to optimise.
    signal_bounds, length_scale_bounds, noise_bounds : (float, float), default (1e-5, 1e5)
        Bounds of the optimised hyperparameters.

    Attributes (after ``fit``)
    --------------------------
    log_marginal_likelihood_ : float (Eq. (12), in the scaled units of ``normalize``);
    hyperparameters_ : dict with ``signal_variance``, ``length_scales``, ``noise_variance``;
    report_ : dict (restarts, evaluations, rejected evaluations, jitter, gradient norm).

    Examples
    --------
    >>> import numpy as np, mpfuse
    >>> X = np.linspace(0, 4, 9).reshape(-1, 1)
    >>> gp = mpfuse.GaussianProcess().fit(X, np.sin(X).ravel())
    >>> mean, std = gp.predict([[2.0]], return_std=True)
    >>> abs(mean[0] - np.sin(2.0)) < 0.05
    True
    """

    def __init__(
        self,
        kernel: str = "se",
        *,
        normalize: bool = True,
        restarts: int = 2,
        seed: int = 0,
        max_iter: int = 200,
        signal_variance: Optional[float] = None,
        length_scale: Optional[float] = None,
        noise_variance: Optional[float] = None,
        signal_bounds: _Bounds = (1e-5, 1e5),
        length_scale_bounds: _Bounds = (1e-5, 1e5),
        noise_bounds: _Bounds = (1e-5, 1e5),
    ) -> None:
        self.kernel = kernel
        self.normalize = normalize
        self.restarts = restarts
        self.seed = seed
        self.max_iter = max_iter
        self.signal_variance = signal_variance
        self.length_scale = length_scale
        self.noise_variance = noise_variance
        self.signal_bounds = signal_bounds
        self.length_scale_bounds = length_scale_bounds
        self.noise_bounds = noise_bounds
        self._model: Optional[_native.NativeGp] = None
        self._y_1d = False

    _PARAMS = (
        "kernel", "normalize", "restarts", "seed", "max_iter", "signal_variance",
        "length_scale", "noise_variance", "signal_bounds", "length_scale_bounds", "noise_bounds",
    )

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={getattr(self, k)!r}" for k in self._PARAMS)
        return f"GaussianProcess({args})"

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The constructor's parameters (scikit-learn's convention)."""
        return {k: getattr(self, k) for k in self._PARAMS}

    def set_params(self, **params: Any) -> "GaussianProcess":
        """Sets constructor parameters; returns ``self``."""
        for k, v in params.items():
            if k not in self._PARAMS:
                raise _native.InputError(f"unknown parameter {k!r}")
            setattr(self, k, v)
        return self

    def fit(self, X: Any, y: Any) -> "GaussianProcess":
        """Fits inputs ``X`` (n × d) to outputs ``y`` ((n,) or (n × p)); returns ``self``."""
        X = as_2d(X)
        y_arr = np.asarray(y, dtype=np.float64)
        self._y_1d = y_arr.ndim == 1
        Y = as_2d(y_arr.reshape(-1, 1) if self._y_1d else y_arr, "y")

        def opt(v: Optional[float]) -> Optional[float]:
            return None if v is None else float(v)

        def bounds(b: _Bounds) -> _Bounds:
            return (float(b[0]), float(b[1]))

        self._model = _native.gp_fit(
            X, Y, str(self.kernel), bool(self.normalize), int(self.restarts), int(self.seed),
            int(self.max_iter), opt(self.signal_variance), opt(self.length_scale),
            opt(self.noise_variance), bounds(self.signal_bounds),
            bounds(self.length_scale_bounds), bounds(self.noise_bounds),
        )
        return self

    def _native_model(self) -> _native.NativeGp:
        if self._model is None:
            raise NotFittedError("this GaussianProcess is not fitted yet: call fit(X, y) first")
        return self._model

    def predict(
        self, X: Any, return_std: bool = False, return_cov: bool = False, *, noisy: bool = False
    ) -> Union[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """Predictive mean (Eq. (10)), optionally with its standard deviation or covariance.

        Shapes follow scikit-learn: mean (m,) for a 1-D ``y`` or (m, p); std the same; cov
        (m, m) or (m, m, p). ``noisy=True`` adds the noise variance (predicting observations
        rather than the latent function). At most one of ``return_std``, ``return_cov``.
        """
        if return_std and return_cov:
            raise _native.InputError("at most one of return_std and return_cov may be True")
        X = as_2d(X)
        m = self._native_model()
        if return_cov:
            mean, latent, scale, noise = m.predict_covariance(X)
            lat = latent + (noise * np.eye(len(latent)) if noisy else 0.0)
            cov = lat[:, :, None] * (scale**2)[None, None, :]
            if self._y_1d:
                return mean[:, 0], cov[:, :, 0]
            return mean, cov
        mean, var, noisy_var = m.predict(X)
        if self._y_1d:
            mean, var, noisy_var = mean[:, 0], var[:, 0], noisy_var[:, 0]
        if return_std:
            return mean, np.sqrt(noisy_var if noisy else var)
        return mean

    @property
    def log_marginal_likelihood_(self) -> float:
        """Log marginal likelihood of the fit (Eq. (12), scaled units)."""
        return self._native_model().log_marginal_likelihood

    @property
    def hyperparameters_(self) -> dict[str, Any]:
        """``signal_variance``, ``length_scales`` (array, one per input), ``noise_variance``."""
        s, ls, n = self._native_model().hyperparameters
        return {"signal_variance": s, "length_scales": np.array(ls), "noise_variance": n}

    @property
    def report_(self) -> dict[str, Any]:
        """The Rust fit report."""
        return json.loads(self._native_model().report_json)

    def save(self, path: Any) -> None:
        """Writes a model file in the CLI's GP format."""
        self._native_model().save(str(path))

    @classmethod
    def load(cls, path: Any) -> "GaussianProcess":
        """Reads a GP model file; predictions are 2-D (m, p) unless it has one output."""
        g = cls()
        g._model = _native.NativeGp.load(str(path))
        g.kernel = g._model.kernel
        g._y_1d = g._model.dims[1] == 1
        return g

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        m = state.pop("_model")
        state["_model_bytes"] = None if m is None else bytes(m.to_bytes())
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        b = state.pop("_model_bytes")
        self.__dict__.update(state)
        self._model = None if b is None else _native.NativeGp.from_bytes(b)
