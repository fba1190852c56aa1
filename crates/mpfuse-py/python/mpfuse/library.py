"""The distributed framework: a library of movement-primitive datasets, one GP expert per
dataset, fused by a Bayesian committee machine (the paper's Sects. 4-5)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np

from . import _native
from ._util import as_1d, as_2d
from .frames import Frame, FrameLike, as_frame

#: Fusion rules accepted by :meth:`Library.predict`.
FUSION_RULES = ("bcm", "rbcm", "gpoe", "poe", "grbcm")


@dataclass
class Demonstration:
    """One demonstration: samples ``[t, x...]`` (n_samples × D), its task parameters Q,
    for the TP-GMM baseline the task frames it was observed in, and optionally the tool's
    orientation per sample (n_samples × 4 quaternions ``w, x, y, z``; all or none of a
    library's demonstrations), which the library then learns and predicts."""

    samples: np.ndarray
    task: np.ndarray
    frames: list[Frame] = field(default_factory=list)
    orientation: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        self.samples = as_2d(self.samples, "samples")
        self.task = np.asarray(as_1d(self.task, "task"), dtype=np.float64)
        self.frames = [as_frame(f) for f in self.frames]
        if self.orientation is not None:
            self.orientation = as_2d(self.orientation, "orientation")


DemoLike = Union[Demonstration, Sequence[Any]]


def _as_demo(d: DemoLike) -> Demonstration:
    if isinstance(d, Demonstration):
        return d
    if not isinstance(d, (tuple, list)) or len(d) not in (2, 3):
        raise _native.InputError(
            "a demonstration is (samples, task) or (samples, task, frames), got "
            f"{type(d).__name__}"
        )
    return Demonstration(*d)


class Dataset:
    """A movement-primitive dataset: demonstrations of one primitive, one GP expert.

    ``demos`` are :class:`Demonstration` objects or tuples ``(samples, task)`` /
    ``(samples, task, frames)``; ``samples`` is ``[t, x...]`` (n_samples × D, time first).
    """

    def __init__(self, name: str, demos: Sequence[DemoLike]) -> None:
        self.name = str(name)
        self.demos = [_as_demo(d) for d in demos]

    def __repr__(self) -> str:
        return f"Dataset({self.name!r}, {len(self.demos)} demos)"

    def __len__(self) -> int:
        return len(self.demos)

    def _native(self) -> tuple[str, list[tuple[np.ndarray, list[float], list[Any], Any]]]:
        return (
            self.name,
            [
                (d.samples, d.task.tolist(), [f._native() for f in d.frames], d.orientation)
                for d in self.demos
            ],
        )


@dataclass
class ExpertPrediction:
    """One expert's prediction, as the paper's Fig. 6 plots it."""

    #: Dataset name.
    name: Optional[str]
    #: Predicted Θ (original units).
    theta: np.ndarray
    #: Latent predictive variance (standardised units; the same for every Θ entry).
    latent_variance: float
    #: Half-width of the 95 % interval, 1.96 √latent_variance (standardised units).
    interval_95: float
    #: The expert's normalised share of the committee's mean (sums to one over the experts; a
    #: monotone function of the interval, the same for PoE, gPoE and BCM).
    weight: float
    #: ``"dataset"``, ``"dataset+communication"`` (GRBCM's augmented experts) or ``"communication"``.
    kind: str
    #: The coefficient the rule really applies to the expert's mean, β_k σ_k⁻² σ_*² (mean over Θ;
    #: with ``Prediction.base_coefficient`` they sum to one, so BCM's sum to more than one).
    coefficient: float
    #: The expert's share of the information the committee adds over the prior (0 at its prior).
    information_share: float
    #: 1 − σ_k²/σ_**², mean over the Θ entries that vary with the task.
    variance_reduction: float
    #: The same for the expert's data alone (its linear basis dropped): what drives competence.
    local_reduction: float


@dataclass
class NearestDataset:
    """A dataset near the query: its demonstration nearest in task space."""

    dataset: Optional[str]
    #: Distance in standardised task units, and in the task vector's own units.
    distance: float
    distance_task_units: float
    #: That demonstration's task vector.
    task: np.ndarray


@dataclass
class Competence:
    """Whether any expert is informed at the query (``mpfuse predict`` warns when not)."""

    informed: bool
    #: The best expert's local variance reduction, and that expert.
    best_local_reduction: float
    best_expert: Optional[str]
    #: The threshold on ``best_local_reduction`` (``informed`` if at least this).
    threshold: float
    #: The nearest datasets, nearest first.
    nearest: list[NearestDataset]


@dataclass
class Band:
    """The trajectory with the committee's uncertainty about Θ propagated (sigma points)."""

    mean: np.ndarray
    cov: np.ndarray
    n_points: int
    #: The band's tangent covariance of the learned orientation, (S, 3, 3) rad², or ``None``.
    orientation_cov: Optional[np.ndarray] = None


@dataclass
class Prediction:
    """A fused prediction of :meth:`Library.predict`."""

    #: Time steps (S,).
    times: np.ndarray
    #: GMR mean of the fused GMM, (S, D-1).
    mean: np.ndarray
    #: GMR covariances, (S, D-1, D-1).
    cov: np.ndarray
    #: Per expert: name, prediction, interval, weight.
    experts: list[ExpertPrediction]
    #: The rule requested and the rule used where it failed (non-positive fused precision).
    rule: str
    fallback_rule: str
    #: Per Θ entry, whether the fallback rule ran; their count.
    fallback: list[bool]
    n_fallback: int
    #: β clamped to 0 (rBCM/GRBCM), variances floored before fusion, decode clamps.
    n_clamped_beta: int
    n_variance_floored: int
    n_decode_clamped: int
    #: Fused Θ and its variance (original units).
    theta: np.ndarray
    theta_var: np.ndarray
    #: The fused GMM as (weights (K,), means (K, D), covariances (K, D, D)), without the path
    #: residual and the blended task offset that :attr:`mean` includes.
    gmm: tuple[np.ndarray, np.ndarray, np.ndarray]
    #: The prior's (BCM, rBCM) or communication expert's (GRBCM) coefficient; negative for BCM.
    base_coefficient: float
    #: Whether the committee knows anything at the query.
    competence: Competence
    #: The communication expert's prediction (GRBCM only).
    communication: Optional[ExpertPrediction] = None
    #: The band (``band=True`` only).
    band: Optional[Band] = None
    #: The learned tool orientation per step, unit quaternions ``w, x, y, z`` (S, 4), if the
    #: demonstrations had orientation columns; else ``None``.
    orientation: Optional[np.ndarray] = None
    #: Its tangent covariance per step (S, 3, 3), rad² (half rotation vectors), or ``None``.
    orientation_cov: Optional[np.ndarray] = None

    @classmethod
    def _from_native(cls, d: dict[str, Any]) -> "Prediction":
        d = dict(d)
        d["experts"] = [ExpertPrediction(**e) for e in d["experts"]]
        c = dict(d["competence"])
        c["nearest"] = [NearestDataset(**n) for n in c["nearest"]]
        d["competence"] = Competence(**c)
        if d["communication"] is not None:
            d["communication"] = ExpertPrediction(**d["communication"])
        if d["band"] is not None:
            d["band"] = Band(**d["band"])
        return cls(**d)

    @property
    def weights(self) -> np.ndarray:
        """Every expert's weight, (M,)."""
        return np.array([e.weight for e in self.experts])


def _opt_int(v: Any, what: str) -> Optional[int]:
    """``None`` or a non-negative integer (else an :class:`InputError` naming ``what``)."""
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
        raise _native.InputError(f"{what} must be None or an integer >= 0, got {v!r}")
    return int(v)


def _task_frame_json(task_frame: Optional[Mapping[str, Any]]) -> Optional[str]:
    """A manifest-style task-frame dict as the JSON the native layer parses (and validates)."""
    if task_frame is None:
        return None
    if not isinstance(task_frame, Mapping):
        raise _native.InputError(
            'task_frame must be a dict like {"position": [0, 1], "yaw": [2, 3]}, got '
            f"{type(task_frame).__name__}"
        )

    def plain(v: Any) -> Any:
        if isinstance(v, np.ndarray):
            return v.tolist()
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        if isinstance(v, np.generic):
            return v.item()
        return v

    try:
        return json.dumps({str(k): plain(v) for k, v in task_frame.items()})
    except (TypeError, ValueError) as e:
        raise _native.InputError(f"task_frame: {e}") from None


def _model_kwargs(
    gmr_refit: str, theta_end: str, time_windows: str, task_frame: Optional[Mapping[str, Any]],
    path_residual: Optional[int], task_blend: Optional[bool],
) -> dict[str, Any]:
    """The modelling keywords every native training takes (``Library.train``,
    ``Library.from_manifest``, ``evaluate``, ``mpfuse.distributed``), checked and converted."""
    return dict(
        gmr_refit=str(gmr_refit), theta_end=str(theta_end), time_windows=str(time_windows),
        task_frame=_task_frame_json(task_frame),
        path_residual=_opt_int(path_residual, "path_residual"),
        task_blend=None if task_blend is None else bool(task_blend),
    )


class _Committee:
    """What a library and a sharded library share: fused predictions and their experts."""

    _lib: Any

    def predict(
        self,
        task: Any,
        fusion: str = "bcm",
        steps: int = 100,
        band: bool = False,
        *,
        times: Optional[Any] = None,
    ) -> Prediction:
        """The fused trajectory for task parameters ``task`` (Sect. 4.2).

        Every expert predicts Θ with its variance, the committee fuses them (``fusion``:
        ``"bcm"``, ``"rbcm"``, ``"gpoe"``, ``"poe"``, ``"grbcm"``), the fused Θ is decoded into
        a GMM and GMR gives the trajectory at ``steps`` uniform times over the training time
        range (or at ``times``). ``band=True`` also propagates the committee's uncertainty
        about Θ (sigma points) into :attr:`Prediction.band`.
        """
        t = None if times is None else as_1d(times, "times")
        d = self._lib.predict(as_1d(task, "task"), str(fusion), int(steps), bool(band), t)
        return Prediction._from_native(d)

    def predict_batch(
        self,
        tasks: Any,
        fusion: str = "bcm",
        steps: int = 100,
        band: bool = False,
        *,
        times: Optional[Any] = None,
    ) -> list[Prediction]:
        """:meth:`predict` for every row of ``tasks`` (M × task_dim), with the GIL released
        once for the whole batch."""
        t = None if times is None else as_1d(times, "times")
        ds = self._lib.predict_batch(as_2d(tasks, "tasks"), str(fusion), int(steps), bool(band), t)
        return [Prediction._from_native(d) for d in ds]

    @property
    def n_experts(self) -> int:
        """Number of GP experts (datasets)."""
        return self._lib.n_experts

    @property
    def dataset_names(self) -> list[str]:
        """Dataset names, in expert order (shard order for a :class:`ShardedLibrary`)."""
        return self._lib.dataset_names


class Library(_Committee):
    """A trained library of movement primitives: one GP expert per dataset mapping task
    parameters Q to GMM parameters Θ, fused by a committee (BCM by default).

    Build with :meth:`train` (arrays) or :meth:`from_manifest` (a library manifest, as
    ``mpfuse train``); :meth:`save` / :meth:`load` use the CLI's model-file format, so a file
    written by one is read by the other.
    """

    def __init__(self, native: _native.NativeLibrary) -> None:
        self._lib = native

    @classmethod
    def train(
        cls,
        datasets: Sequence[Dataset],
        n_components: int = 3,
        *,
        preset: str = "default",
        hyper: str = "preset",
        kernel: str = "se",
        seed: int = 0,
        n_threads: int = 0,
        communication: Union[None, str, int] = None,
        columns: Optional[Sequence[str]] = None,
        task_names: Optional[Sequence[str]] = None,
        name: Optional[str] = None,
        gmr_refit: str = "preset",
        theta_end: str = "preset",
        time_windows: str = "preset",
        task_frame: Optional[Mapping[str, Any]] = None,
        path_residual: Optional[int] = None,
        task_blend: Optional[bool] = None,
    ) -> "Library":
        """Trains a library: per demonstration a K-component GMM by EM, per dataset a GP expert.

        The defaults and options are those of ``mpfuse train`` and :meth:`from_manifest`: the
        same numbers with the same options train the same model, bit for bit.

        Parameters
        ----------
        datasets : list of :class:`Dataset` (each with ≥ 2 demonstrations).
        n_components : GMM components K per demonstration (default 3, the paper's).
        preset : ``"default"`` (as ``mpfuse train``: phase, the task blend and Θ in task frames
            where declared, shared time windows, the path residual, a library-wide trend, one
            zero-mean GP per Θ entry with library-shared hyperparameters, standardised task
            space) or ``"paper"`` (the paper's framework as written).
        hyper : ``"preset"`` (the preset's: shared for ``"default"``, per expert for
            ``"paper"``), ``"per_expert"`` (each expert maximises its own evidence, Eq. (12)) or
            ``"shared"`` (one set for all, Eq. (14)).
        kernel : ``"se"``, ``"matern32"`` or ``"matern52"``.
        seed : seed of every random choice (expert k uses seed + k).
        n_threads : rayon threads for training (0: all cores); results do not depend on it.
        communication : None (no GRBCM, as ``mpfuse train``), ``"auto"`` (as ``mpfuse train
            --grbcm``: half the demonstrations, at most 8, when there are ≥ 4), or a number of
            demonstrations.
        columns, task_names, name : metadata stored in the model file (defaults ``t, x, y[, z]``).
        gmr_refit : ``"preset"`` (``"end"`` for ``"default"``, ``"none"`` for ``"paper"``),
            ``"none"`` (EM's mixture), ``"least_squares"``, ``"end"`` (least-squares GMR means and
            slopes, the last sample retrieved exactly), ``"end_means"`` or ``"both_ends"``.
        theta_end : ``"preset"`` (``"end_point"`` for ``"default"``, ``"component_mean"`` for
            ``"paper"``): what Θ stores for the last component.
        time_windows : ``"preset"`` (``"shared"`` for ``"default"``, ``"per_demo"`` for
            ``"paper"``), ``"per_demo"`` or ``"shared"``: each demonstration's own EM time
            windows, or the library's mean windows with every demonstration re-estimated on them.
        task_frame : the task frame as a function of the task vector, as a manifest's
            ``task_frame`` table: a dict with ``position`` (indices of the origin's coordinates
            in the task), optionally ``yaw`` (``[cos_index, sin_index]``) or ``yaw_angle`` (an
            index; ``yaw_degrees=True`` for degrees) and ``position_scale`` (default 1), e.g.
            ``{"position": [0, 1], "yaw": [2, 3]}``. With it Θ is written in task frames (the
            default preset's best accuracy); without it, no task frames. A cos/sin ``yaw`` also
            gives exported RAPID targets their orientation. Unknown keys or wrong types are an
            :class:`InputError`. Demonstrations' explicit ``frames`` are used as a manifest's.
        path_residual : RBFs per output dimension for the path detail the K components cannot
            draw, learned and fused with Θ (None: the preset's, 30 for ``"default"``, 0 = none
            for ``"paper"``).
        task_blend : whether to blend the task frame's offset over the movement (None: the
            preset's, on for ``"default"`` where a ``task_frame`` is declared, off for
            ``"paper"``).
        """
        if isinstance(datasets, Dataset):
            datasets = [datasets]
        native = _native.NativeLibrary.train(
            [_as_dataset(d)._native() for d in datasets],
            int(n_components), str(preset), str(hyper), str(kernel), int(seed),
            int(n_threads), communication,
            None if columns is None else list(columns),
            None if task_names is None else list(task_names),
            name,
            **_model_kwargs(gmr_refit, theta_end, time_windows, task_frame, path_residual, task_blend),
        )
        return cls(native)

    @classmethod
    def from_manifest(
        cls,
        path: Any,
        n_components: int = 3,
        *,
        preset: str = "default",
        hyper: str = "preset",
        kernel: str = "se",
        seed: int = 0,
        n_threads: int = 0,
        communication: Union[None, str, int] = None,
        gmr_refit: str = "preset",
        theta_end: str = "preset",
        time_windows: str = "preset",
        task_frame: Optional[Mapping[str, Any]] = None,
        path_residual: Optional[int] = None,
        task_blend: Optional[bool] = None,
    ) -> "Library":
        """Trains on a library manifest (TOML or JSON), exactly as ``mpfuse train`` does with
        the same settings, and as :meth:`train` does on the same arrays with the manifest's
        ``task_frame``: the same defaults everywhere (``communication=None``, no GRBCM, is plain
        ``mpfuse train``; ``"auto"`` is ``mpfuse train --grbcm``). ``task_frame`` (as in
        :meth:`train`) overrides the manifest's."""
        return cls(
            _native.NativeLibrary.from_manifest(
                str(path), int(n_components), str(preset), str(hyper), str(kernel),
                int(seed), int(n_threads), communication,
                **_model_kwargs(gmr_refit, theta_end, time_windows, task_frame, path_residual, task_blend),
            )
        )

    @classmethod
    def load(cls, path: Any) -> "Library":
        """Reads a library model file (written by ``mpfuse train`` or :meth:`save`)."""
        return cls(_native.NativeLibrary.load(str(path)))

    def save(self, path: Any) -> None:
        """Writes the library model file (atomically; read by ``mpfuse predict``)."""
        self._lib.save(str(path))

    def into_shards(self, n: int) -> list["Library"]:
        """Splits the library into ``n`` shard libraries of contiguous datasets (issue 22).

        Each shard is a complete library (it saves, loads and predicts with its own experts)
        that keeps everything library-wide of this training; :class:`ShardedLibrary` fuses
        them as this library does.
        """
        return [Library(s) for s in self._lib.into_shards(int(n))]

    def add_dataset(self, dataset: Dataset) -> int:
        """Adds a dataset as a new expert without retraining the others; returns its index."""
        name, demos = _as_dataset(dataset)._native()
        return self._lib.add_dataset(name, demos)

    # -- properties ------------------------------------------------------------------------
    @property
    def n_components(self) -> int:
        """GMM components per demonstration."""
        return self._lib.n_components

    @property
    def n_demos(self) -> list[int]:
        """Demonstrations per dataset."""
        return self._lib.n_demos

    @property
    def task_dim(self) -> int:
        """Length of the task vector Q."""
        return self._lib.task_dim

    @property
    def task_names(self) -> list[str]:
        """Names of the task parameters (may be empty)."""
        return self._lib.task_names

    @property
    def columns(self) -> list[str]:
        """Sample columns ``t, x, y[, z]``."""
        return self._lib.columns

    @property
    def name(self) -> Optional[str]:
        """The library's name, if any."""
        return self._lib.name

    @property
    def time_range(self) -> tuple[float, float]:
        """Time range of the training demonstrations."""
        return self._lib.time_range

    @property
    def has_communication(self) -> bool:
        """Whether ``fusion="grbcm"`` is available."""
        return self._lib.has_communication

    @property
    def hyperparameters(self) -> list[dict[str, Any]]:
        """Per expert, a list with one dict per GP (one GP for all of Θ with ``preset="paper"``,
        one per Θ entry by default): ``signal_variance``, ``length_scales``, ``noise_variance``."""
        return [
            [
                {"signal_variance": s, "length_scales": np.array(ls), "noise_variance": n}
                for s, ls, n in gps
            ]
            for gps in self._lib.hyperparameters
        ]

    @property
    def report(self) -> dict[str, Any]:
        """The training report (EM iterations, non-converged EMs, LMLs, jitter)."""
        return json.loads(self._lib.report_json)

    def summary(self) -> dict[str, Any]:
        """The summary ``mpfuse inspect`` prints."""
        return json.loads(self._lib.summary_json)

    def __repr__(self) -> str:
        return (
            f"Library({self.n_experts} experts {self.dataset_names}, K={self.n_components}, "
            f"task_dim={self.task_dim})"
        )

    def __getstate__(self) -> dict[str, Any]:
        try:
            return {"bytes": bytes(self._lib.to_bytes())}
        except _native.ModelFileError as e:
            raise _native.ModelFileError(
                f"{e} (a library of {self.n_experts} experts does not fit one model file, "
                "~10,000 experts do: split it with into_shards, or train it in more shards)"
            ) from None

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._lib = _native.NativeLibrary.from_bytes(state["bytes"])


def _as_dataset(d: Any) -> Dataset:
    if not isinstance(d, Dataset):
        raise _native.InputError(f"datasets must be mpfuse.Dataset objects, got {type(d).__name__}")
    return d


class ShardedLibrary(_Committee):
    """Shards of one library (:meth:`Library.into_shards`, ``mpfuse train --shards``) that
    predict as the whole library: every shard's experts predict, each shard's fusion statistics
    are merged in shard order and finished (the committee's map-reduce; equal to the whole
    library's prediction up to the order of the additions). Shards of another training, or with
    other metadata, are an :class:`MpfuseError` naming the shard (and its file).
    """

    def __init__(self, shards: Sequence[Library]) -> None:
        self._lib = _native.NativeShardedLibrary([s._lib for s in shards])

    @classmethod
    def load(cls, paths: Sequence[Any]) -> "ShardedLibrary":
        """Reads shard files, in order (a corrupt file is a :class:`ModelFileError` naming it)."""
        obj = cls.__new__(cls)
        obj._lib = _native.NativeShardedLibrary.load([str(p) for p in paths])
        return obj

    @property
    def n_shards(self) -> int:
        """Number of shards."""
        return self._lib.n_shards

    def to_library(self) -> Library:
        """The shards joined into one library."""
        return Library(self._lib.to_library())

    def __repr__(self) -> str:
        return f"ShardedLibrary({self.n_shards} shards, {self.n_experts} experts {self.dataset_names})"


def _evaluate_args(
    n_components: int, preset: str, hyper: str, kernel: str, seed: int, n_threads: int,
    communication: Union[None, str, int], gmr_refit: str, theta_end: str, time_windows: str,
    task_frame: Optional[Mapping[str, Any]], path_residual: Optional[int],
    task_blend: Optional[bool], folds: str, fusion: Optional[Sequence[str]], experts: bool,
    tpgmm: str, baselines: bool, promp: bool, normalise_time: bool,
) -> tuple[tuple, dict]:
    """The native evaluation's positional and keyword arguments (one place for both doors)."""
    head = (int(n_components), str(preset), str(hyper), str(kernel), int(seed), int(n_threads), communication)
    kw = dict(
        **_model_kwargs(gmr_refit, theta_end, time_windows, task_frame, path_residual, task_blend),
        folds=str(folds), fusion=None if fusion is None else [str(f) for f in fusion],
        experts=bool(experts), tpgmm=str(tpgmm), baselines=bool(baselines), promp=bool(promp),
        normalise_time=bool(normalise_time),
    )
    return head, kw


def evaluate(
    manifest: Any,
    n_components: int = 3,
    *,
    folds: str = "demo",
    fusion: Optional[Sequence[str]] = None,
    experts: bool = True,
    tpgmm: str = "auto",
    baselines: bool = True,
    promp: bool = True,
    normalise_time: bool = False,
    preset: str = "default",
    hyper: str = "preset",
    kernel: str = "se",
    seed: int = 0,
    n_threads: int = 0,
    communication: Union[None, str, int] = None,
    gmr_refit: str = "preset",
    theta_end: str = "preset",
    time_windows: str = "preset",
    task_frame: Optional[Mapping[str, Any]] = None,
    path_residual: Optional[int] = None,
    task_blend: Optional[bool] = None,
) -> dict[str, Any]:
    """Cross-validates a manifest's library on its own demonstrations, as ``mpfuse evaluate
    --json`` does: every fold (``folds="demo"``: leave one demonstration out; ``"dataset"``:
    one dataset) retrains everything on what it keeps and predicts what it holds out on its own
    time stamps. Methods: the fusion rules (``fusion``, default BCM, rBCM, gPoE, PoE and GRBCM
    with a ``communication`` expert), each expert alone (``experts``), TP-GMM (``tpgmm``:
    ``"auto"`` when the demonstrations have frames, ``"on"``, ``"off"``), contextual ProMP
    (``promp``) and the two sanity baselines (``baselines``). ``normalise_time`` maps every
    demonstration to [0, 1] first. The training keywords are :meth:`Library.from_manifest`'s.
    Returns the evaluation as a dict (``summary`` per method, ``folds`` per fold)."""
    head, kw = _evaluate_args(
        n_components, preset, hyper, kernel, seed, n_threads, communication, gmr_refit,
        theta_end, time_windows, task_frame, path_residual, task_blend, folds, fusion, experts,
        tpgmm, baselines, promp, normalise_time,
    )
    return json.loads(_native.evaluate(str(manifest), *head, **kw, mode="all"))
