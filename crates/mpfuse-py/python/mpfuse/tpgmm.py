"""Calinon's task-parametrised GMM (TP-GMM), the baseline of the paper's Sect. 5.1."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Optional, Sequence

import numpy as np

from . import _native
from ._util import as_1d, as_2d
from .frames import FrameLike, as_frame
from .library import Dataset, Demonstration, _as_demo
from .mixture import NotFittedError


@dataclass
class Reproduction:
    """A TP-GMM reproduction: times (S,), mean (S, D-1), covariances (S, D-1, D-1)."""

    times: np.ndarray
    mean: np.ndarray
    cov: np.ndarray


class TpGmm:
    """Task-parametrised GMM (pbdlib's defaults): one EM over the demonstrations seen from every
    task frame; :meth:`reproduce` adapts to new frames (product of Gaussians, then GMR on time).

    Parameters
    ----------
    n_components : int, default 3
    init : {"time", "kmeans"}, default "time"
    reg_covar : float, default 1e-8 (pbdlib)
    tol : float, default 1e-5 (pbdlib, on the mean log-likelihood)
    max_iter : int, default 100
    seed : int, default 0 (k-means initialisation only)
    """

    def __init__(
        self,
        n_components: int = 3,
        *,
        init: str = "time",
        reg_covar: float = 1e-8,
        tol: float = 1e-5,
        max_iter: int = 100,
        seed: int = 0,
    ) -> None:
        self.n_components = n_components
        self.init = init
        self.reg_covar = reg_covar
        self.tol = tol
        self.max_iter = max_iter
        self.seed = seed
        self._model: Optional[_native.NativeTpGmm] = None

    def __repr__(self) -> str:
        return (
            f"TpGmm(n_components={self.n_components}, init={self.init!r}, "
            f"reg_covar={self.reg_covar}, tol={self.tol}, max_iter={self.max_iter}, seed={self.seed})"
        )

    def _args(self) -> tuple[int, str, float, float, int, int]:
        return (
            int(self.n_components), str(self.init), float(self.reg_covar), float(self.tol),
            int(self.max_iter), int(self.seed),
        )

    def fit(self, demos: Any, *, columns: Optional[Sequence[str]] = None) -> "TpGmm":
        """Fits on demonstrations with frames: a :class:`Dataset`, a list of datasets, or a list
        of :class:`Demonstration` / ``(samples, frames)`` pairs. Returns ``self``."""
        items: list[tuple[np.ndarray, list[Any]]] = []
        for d in _flatten(demos):
            if not d.frames:
                raise _native.InputError("every TP-GMM demonstration needs its task frames")
            items.append((d.samples, [f._native() for f in d.frames]))
        self._model = _native.NativeTpGmm.fit(
            items, *self._args(), None if columns is None else list(columns)
        )
        return self

    @classmethod
    def from_manifest(
        cls, path: Any, n_components: int = 3, *, dataset: Optional[str] = None, **params: Any
    ) -> "TpGmm":
        """Fits on a manifest's demonstrations and frames, as ``mpfuse tpgmm fit``."""
        m = cls(n_components, **params)
        m._model = _native.NativeTpGmm.from_manifest(str(path), *m._args(), dataset)
        return m

    def _native_model(self) -> _native.NativeTpGmm:
        if self._model is None:
            raise NotFittedError("this TpGmm is not fitted yet: call fit(demos) first")
        return self._model

    def reproduce(
        self, frames: Sequence[FrameLike], steps: int = 100, *, times: Optional[Any] = None
    ) -> Reproduction:
        """The trajectory for new frames (one per model frame, same order) at ``steps`` uniform
        times over the training time range, or at ``times``."""
        fr = [as_frame(f)._native() for f in frames]
        t = None if times is None else as_1d(times, "times")
        times_, mean, cov = self._native_model().reproduce(fr, int(steps), t)
        return Reproduction(times_, mean, cov)

    @property
    def n_frames(self) -> int:
        """Number of task frames."""
        return self._native_model().n_frames

    @property
    def weights_(self) -> np.ndarray:
        """Component priors (K,)."""
        return self._native_model().weights

    @property
    def report_(self) -> dict[str, Any]:
        """The fit report (iterations, convergence, likelihood trace, jitter)."""
        return json.loads(self._native_model().report_json)

    @property
    def converged_(self) -> bool:
        """Whether EM met ``tol`` before ``max_iter``."""
        return bool(self.report_["converged"])

    @property
    def n_iter_(self) -> int:
        """EM iterations."""
        return int(self.report_["n_iter"])

    def save(self, path: Any) -> None:
        """Writes a model file in the format of ``mpfuse tpgmm fit``."""
        self._native_model().save(str(path))

    @classmethod
    def load(cls, path: Any) -> "TpGmm":
        """Reads a TP-GMM model file."""
        m = cls()
        m._model = _native.NativeTpGmm.load(str(path))
        m.n_components = m._model.n_components
        return m

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        mm = state.pop("_model")
        state["_model_bytes"] = None if mm is None else bytes(mm.to_bytes())
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        b = state.pop("_model_bytes")
        self.__dict__.update(state)
        self._model = None if b is None else _native.NativeTpGmm.from_bytes(b)


def _flatten(demos: Any) -> list[Demonstration]:
    if isinstance(demos, Dataset):
        return list(demos.demos)
    out: list[Demonstration] = []
    for d in demos:
        if isinstance(d, Dataset):
            out.extend(d.demos)
        elif isinstance(d, Demonstration):
            out.append(d)
        elif isinstance(d, (tuple, list)) and len(d) == 2:
            out.append(Demonstration(d[0], np.zeros(0), list(d[1])))
        else:
            out.append(_as_demo(d))
    return out
