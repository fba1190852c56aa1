"""Type stubs of the compiled module ``mpfuse._native`` (the Rust half of the package).

Users import the classes of :mod:`mpfuse`; these stubs document what they call.
"""

from typing import Any, Optional, Sequence

import numpy as np
import numpy.typing as npt

__version__: str

_F64 = npt.NDArray[np.float64]
_Frame = tuple[list[list[float]], list[float]]

class MpfuseError(ValueError): ...
class InputError(MpfuseError): ...
class ModelFileError(MpfuseError): ...
class NotConvergedError(MpfuseError): ...
class NumericalError(MpfuseError): ...
class InternalError(MpfuseError): ...

def gmm_fit(
    x: _F64, n_components: int, init: str, reg_covar: float, tol: float, max_iter: int,
    n_init: int, seed: int, columns: Optional[list[str]] = None,
    given: Optional[tuple[list[float], _F64, _F64]] = None,
) -> NativeGmm: ...
def gp_fit(
    x: _F64, y: _F64, kernel: str, normalize: bool, restarts: int, seed: int, max_iter: int,
    signal_variance: Optional[float], length_scale: Optional[float],
    noise_variance: Optional[float], signal_bounds: tuple[float, float],
    length_scale_bounds: tuple[float, float], noise_bounds: tuple[float, float],
) -> NativeGp: ...
def _panic_for_tests() -> None: ...

class NativeGmm:
    weights: _F64
    means: _F64
    covariances: _F64
    n_iter: Optional[int]
    converged: Optional[bool]
    lower_bound: Optional[float]
    report_json: Optional[str]
    columns: list[str]
    input_range: tuple[float, float]
    def score(self, x: _F64) -> float: ...
    def score_samples(self, x: _F64) -> _F64: ...
    def predict_proba(self, x: _F64) -> _F64: ...
    def bic(self, x: _F64) -> float: ...
    def aic(self, x: _F64) -> float: ...
    def sample(self, n: int, seed: int) -> _F64: ...
    def regress(self, x_in: _F64, in_dims: list[int], exact: bool) -> tuple[_F64, _F64]: ...
    def save(self, path: str) -> None: ...
    @staticmethod
    def load(path: str) -> NativeGmm: ...
    def to_bytes(self) -> bytes: ...
    @staticmethod
    def from_bytes(b: bytes, report_json: Optional[str] = None) -> NativeGmm: ...

class NativeGp:
    log_marginal_likelihood: float
    hyperparameters: tuple[float, list[float], float]
    scaling: tuple[list[float], list[float]]
    kernel: str
    dims: tuple[int, int]
    report_json: str
    def predict(self, x: _F64) -> tuple[_F64, _F64, _F64]: ...
    def predict_covariance(self, x: _F64) -> tuple[_F64, _F64, _F64, float]: ...
    def save(self, path: str) -> None: ...
    @staticmethod
    def load(path: str) -> NativeGp: ...
    def to_bytes(self) -> bytes: ...
    @staticmethod
    def from_bytes(b: bytes) -> NativeGp: ...

class NativeLibrary:
    n_experts: int
    n_components: int
    dataset_names: list[str]
    n_demos: list[int]
    task_dim: int
    task_names: list[str]
    columns: list[str]
    name: Optional[str]
    time_range: tuple[float, float]
    has_communication: bool
    hyperparameters: list[list[tuple[float, list[float], float]]]
    report_json: str
    summary_json: str
    @staticmethod
    def train(
        datasets: list[tuple[str, list[tuple[_F64, list[float], list[Any]]]]], n_components: int,
        preset: str, hyper: str, kernel: str, seed: int, n_threads: int,
        communication: Any = None, columns: Optional[list[str]] = None,
        task_names: Optional[list[str]] = None, name: Optional[str] = None,
        gmr_refit: Optional[str] = None, theta_end: Optional[str] = None,
        time_windows: Optional[str] = None, task_frame: Optional[str] = None,
        path_residual: Optional[int] = None, task_blend: Optional[bool] = None,
    ) -> NativeLibrary: ...
    @staticmethod
    def from_manifest(
        path: str, n_components: int, preset: str, hyper: str, kernel: str, seed: int,
        n_threads: int, communication: Any = None,
        gmr_refit: Optional[str] = None, theta_end: Optional[str] = None,
        time_windows: Optional[str] = None, task_frame: Optional[str] = None,
        path_residual: Optional[int] = None, task_blend: Optional[bool] = None,
    ) -> NativeLibrary: ...
    def predict(
        self, task: list[float], fusion: str, steps: int, band: bool,
        times: Optional[list[float]] = None,
    ) -> dict[str, Any]: ...
    def predict_batch(
        self, tasks: _F64, fusion: str, steps: int, band: bool,
        times: Optional[list[float]] = None,
    ) -> list[dict[str, Any]]: ...
    def add_dataset(self, name: str, demos: list[tuple[_F64, list[float], list[Any]]]) -> int: ...
    def into_shards(self, n: int) -> list[NativeLibrary]: ...
    def save(self, path: str) -> None: ...
    @staticmethod
    def load(path: str) -> NativeLibrary: ...
    def to_bytes(self) -> bytes: ...
    @staticmethod
    def from_bytes(b: bytes) -> NativeLibrary: ...

class NativeShardedLibrary:
    n_experts: int
    n_shards: int
    dataset_names: list[str]
    def __init__(self, shards: list[NativeLibrary]) -> None: ...
    @staticmethod
    def load(paths: list[str]) -> NativeShardedLibrary: ...
    def predict(
        self, task: list[float], fusion: str, steps: int, band: bool,
        times: Optional[list[float]] = None,
    ) -> dict[str, Any]: ...
    def predict_batch(
        self, tasks: _F64, fusion: str, steps: int, band: bool,
        times: Optional[list[float]] = None,
    ) -> list[dict[str, Any]]: ...
    def to_library(self) -> NativeLibrary: ...

class NativeTpGmm:
    n_components: int
    n_frames: int
    dim: int
    weights: _F64
    columns: list[str]
    input_range: tuple[float, float]
    report_json: str
    @staticmethod
    def fit(
        demos: list[tuple[_F64, list[_Frame]]], n_components: int, init: str, reg_covar: float,
        tol: float, max_iter: int, seed: int, columns: Optional[list[str]] = None,
    ) -> NativeTpGmm: ...
    @staticmethod
    def from_manifest(
        path: str, n_components: int, init: str, reg_covar: float, tol: float, max_iter: int,
        seed: int, dataset: Optional[str] = None,
    ) -> NativeTpGmm: ...
    def reproduce(
        self, frames: list[_Frame], steps: int, times: Optional[list[float]] = None
    ) -> tuple[_F64, _F64, _F64]: ...
    def save(self, path: str) -> None: ...
    @staticmethod
    def load(path: str) -> NativeTpGmm: ...
    def to_bytes(self) -> bytes: ...
    @staticmethod
    def from_bytes(b: bytes) -> NativeTpGmm: ...

class NativeYumi:
    def __init__(self) -> None: ...
    def fk(self, q: Sequence[float], arm: str, link: str) -> _F64: ...
    def ik(
        self, position: Sequence[float], quaternion: Optional[Sequence[float]], arm: str,
        seed: Optional[Sequence[float]] = None, must_converge: bool = True,
    ) -> dict[str, Any]: ...
    def check(
        self, points: _F64, arm: str, quaternion: Optional[Sequence[float]] = None,
        scene_json: Optional[str] = None, check_collisions: bool = True,
    ) -> str: ...
    def limits(self, arm: str) -> tuple[list[float], list[float]]: ...
    def preferred_posture(self, arm: str) -> list[float]: ...
    @staticmethod
    def quat_from_yaw(yaw: float) -> list[float]: ...
