"""A library trained and predicted on a Dask cluster (``pip install 'mpfuse[distributed]'``).

:func:`train` splits the datasets into shards of contiguous datasets, builds each shard where
its data is read (a manifest's files are read by the worker that trains them; arrays travel
once, inside the task that builds the shard) and runs the staged training of the Rust core:
per stage every worker works on its own shard and returns a small summary (start and end
points, mixtures, Θ rows, never samples), the client decides what is library-wide (the task
blend, K, the shared time windows, the frames, the Θ standardisation, the trend, the shared
hyperparameters, the communication expert) and sends the next directive; at the end each
worker fits its shard's experts. The shards stay in the workers' memory
(:class:`DistributedLibrary`); :meth:`DistributedLibrary.save` writes them to a shared path as
model files that :class:`mpfuse.ShardedLibrary` and ``mpfuse predict --shard`` read.

A prediction fans out to the shards (each returns its experts' outputs at the query) and the
client merges the committee's statistics and decodes, as :class:`mpfuse.Library` does in one
process. The numbers are the one-machine numbers for the same seed and any number of workers or
shards: the trained library to the bit, the fused prediction to the bit of
:class:`mpfuse.ShardedLibrary` with the same shards (and to the order of the additions,
relative 1e-12, of one :class:`mpfuse.Library`).

Every task is a pure function of its inputs, so a worker lost mid-training or mid-prediction
costs time, not results: Dask recomputes what it held from the task graph. Errors are the
package's own exceptions, raised on the client with the shard and the dataset named (a dataset
that fails on a worker, a message that is not what a stage expects), never a hang.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence, Union

import numpy as np

from . import _native
from .library import (
    Dataset,
    Library,
    ShardedLibrary,
    _as_dataset,
    _Committee,
    _evaluate_args,
    _model_kwargs,
)

__all__ = ["DistributedLibrary", "evaluate", "train"]


def _require_distributed() -> Any:
    try:
        import distributed
    except ImportError as e:  # pragma: no cover - the extra is installed where this runs
        raise ImportError(
            "mpfuse.distributed needs dask.distributed: pip install 'mpfuse[distributed]'"
        ) from e
    return distributed


class _Trainer:
    """A shard's training state on a worker (pickled as the core's checked bytes)."""

    def __init__(self, native: _native.NativeShardTrainer) -> None:
        self._t = native

    def __getstate__(self) -> dict[str, Any]:
        return {"bytes": bytes(self._t.to_bytes())}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._t = _native.NativeShardTrainer.from_bytes(state["bytes"])


# -- the tasks (module level: workers import them by name) -------------------------------------
def _from_manifest(params: bytes, path: str, lo: int, hi: int, shard: int) -> _Trainer:
    return _Trainer(_native.NativeShardTrainer.from_manifest(params, path, lo, hi, shard))


def _from_arrays(params: bytes, datasets: list, rigid: list, first: int, shard: int) -> _Trainer:
    return _Trainer(_native.NativeShardTrainer.from_arrays(params, datasets, rigid, first, shard))


def _summary(t: _Trainer) -> bytes:
    return bytes(t._t.summary())


def _apply(t: _Trainer, directive: bytes) -> _Trainer:
    return _Trainer(t._t.apply(directive))


def _finish(t: _Trainer, template: bytes, meta: bytes) -> Library:
    return Library(t._t.finish(template, meta))


def _outputs(
    shard: Library, offset: int, tasks: np.ndarray, fusion: str, steps: int, band: bool,
    times: Optional[np.ndarray],
) -> bytes:
    return bytes(_native.outputs(shard._lib, offset, tasks, fusion, steps, band, times))


def _folds(path: str, head: tuple, kw: dict, indices: list) -> list:
    return _native.evaluate(path, *head, **kw, mode="folds", indices=indices)


def _head(shard: Library) -> Library:
    return Library(shard._lib.head())


def _save(shard: Library, path: str) -> str:
    shard.save(path)
    return path


def _sizes(n_datasets: int, n_shards: int) -> list[int]:
    """Contiguous shard sizes as :meth:`Library.into_shards` cuts them."""
    return [n_datasets // n_shards + (1 if i < n_datasets % n_shards else 0) for i in range(n_shards)]


#: Datasets per shard at most when :func:`train` chooses the number of shards: a shard must
#: pickle (Dask moves and spills it) and a model file holds at most 256 MiB, ~10,000 experts.
MAX_SHARD_DATASETS = 5000


def _n_shards(client: Any, n_shards: Optional[int], n_datasets: int) -> int:
    if n_shards is None:
        workers = len(client.scheduler_info().get("workers", {}))
        n_shards = max(1, workers, -(-n_datasets // MAX_SHARD_DATASETS))
        n_shards = min(n_shards, n_datasets)
    if isinstance(n_shards, bool) or not isinstance(n_shards, (int, np.integer)):
        raise _native.InputError(f"n_shards must be None or an integer, got {n_shards!r}")
    if not 1 <= n_shards <= n_datasets:
        raise _native.InputError(
            f"n_shards must be between 1 and the number of datasets ({n_datasets}), got {n_shards}"
        )
    return int(n_shards)


def train(
    client: Any,
    manifest_or_datasets: Union[str, Path, Sequence[Dataset]],
    n_shards: Optional[int] = None,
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
    _after_stage: Optional[Callable[[int, list], None]] = None,
) -> "DistributedLibrary":
    """Trains a library on the Dask ``client``'s workers.

    ``manifest_or_datasets`` is a manifest path (its files must be readable by every worker,
    e.g. on a shared file system) or a list of :class:`mpfuse.Dataset`. ``n_shards`` defaults to
    the number of workers, or more so that no shard holds more than :data:`MAX_SHARD_DATASETS`
    datasets (a shard must fit a model file to be pickled), and at most one per dataset. The keyword arguments are those of
    :meth:`mpfuse.Library.from_manifest` (a manifest) and :meth:`mpfuse.Library.train` (arrays;
    ``columns``, ``task_names`` and ``name`` are for arrays only), with the same defaults: the
    library is the one they train, to the bit, whatever the number of workers and shards.
    """
    _require_distributed()
    common = _model_kwargs(gmr_refit, theta_end, time_windows, task_frame, path_residual, task_blend)
    head = (int(n_components), str(preset), str(hyper), str(kernel), int(seed), int(n_threads), communication)
    if isinstance(manifest_or_datasets, (str, Path)):
        if columns is not None or task_names is not None or name is not None:
            raise _native.InputError(
                "columns, task_names and name come from the manifest; give them for arrays only"
            )
        path = str(Path(manifest_or_datasets).resolve())
        params, meta, names, n_demos = _native.plan_manifest(path, *head, **common)
        sizes = _sizes(len(names), _n_shards(client, n_shards, len(names)))
        starts = np.cumsum([0] + sizes[:-1]).tolist()
        states = [
            client.submit(_from_manifest, params, path, lo, lo + n, i)
            for i, (lo, n) in enumerate(zip(starts, sizes))
        ]
    else:
        datasets = [manifest_or_datasets] if isinstance(manifest_or_datasets, Dataset) else list(manifest_or_datasets)
        if not datasets:
            raise _native.InputError("no datasets to train on")
        native = [_as_dataset(d)._native() for d in datasets]
        names = [n for n, _ in native]
        n_demos = [len(d) for _, d in native]
        first = native[0][1][0] if native[0][1] else None
        if first is None:
            raise _native.InputError(f"dataset {names[0]!r} has no demonstrations")
        params, meta = _native.plan_arrays(
            sum(n_demos), int(first[0].shape[1]), len(first[1]), *head,
            None if columns is None else list(columns),
            None if task_names is None else list(task_names),
            name, **common,
        )
        rigid = _native.rigid_mask([[d[2] for d in demos] for _, demos in native])
        sizes = _sizes(len(names), _n_shards(client, n_shards, len(names)))
        starts = np.cumsum([0] + sizes[:-1]).tolist()
        states = [
            client.submit(_from_arrays, params, native[lo:lo + n], rigid, lo, i)
            for i, (lo, n) in enumerate(zip(starts, sizes))
        ]
    plan = _native.NativeTrainPlan(params)
    stage = 0
    while True:
        summaries = client.gather([client.submit(_summary, s) for s in states])
        stage += 1
        if _after_stage is not None:
            _after_stage(stage, states)
        done, message = plan.step(summaries)
        if done:
            break
        states = [client.submit(_apply, s, message) for s in states]
    shards = [client.submit(_finish, s, message, meta) for s in states]
    # Wait for the experts where they are (no transfer), raising a shard's error here.
    dist = _require_distributed()
    dist.wait(shards)
    for f in shards:
        if f.status == "error":
            f.result()
    return DistributedLibrary(client, shards, names, n_demos, sizes)


class _FanOut:
    """The ``_lib`` of a :class:`DistributedLibrary`: predictions by fan-out and merge."""

    def __init__(self, owner: "DistributedLibrary") -> None:
        self._owner = owner

    def _parts(self, tasks: np.ndarray, fusion: str, steps: int, band: bool, times: Any) -> list[bytes]:
        o = self._owner
        futures = [
            o._client.submit(_outputs, s, off, tasks, fusion, steps, band, times, pure=False)
            for s, off in zip(o._shards, o._offsets)
        ]
        return o._client.gather(futures)

    def predict(self, task: np.ndarray, fusion: str, steps: int, band: bool, times: Any) -> dict:
        parts = self._parts(np.asarray(task, dtype=np.float64)[None, :], fusion, steps, band, times)
        return self._owner._native_head().predict(parts, task, fusion, steps, band, times)

    def predict_batch(self, tasks: np.ndarray, fusion: str, steps: int, band: bool, times: Any) -> list:
        parts = self._parts(tasks, fusion, steps, band, times)
        return self._owner._native_head().predict_batch(parts, tasks, fusion, steps, band, times)

    @property
    def n_experts(self) -> int:
        return sum(self._owner._sizes)

    @property
    def dataset_names(self) -> list[str]:
        return list(self._owner._names)


class DistributedLibrary(_Committee):
    """A library whose shards live in the memory of a Dask cluster's workers (:func:`train`).

    :meth:`predict` and :meth:`predict_batch` take and return exactly what
    :class:`mpfuse.Library`'s do; each call fans out one task per shard.
    """

    def __init__(
        self, client: Any, shards: list, names: Sequence[str], n_demos: Sequence[int],
        sizes: Sequence[int],
    ) -> None:
        self._client = client
        self._shards = list(shards)
        self._names = list(names)
        self._n_demos = list(n_demos)
        self._sizes = list(sizes)
        self._offsets = np.cumsum([0] + self._sizes[:-1]).tolist()
        self._head: Optional[_native.NativeShardedHead] = None
        self._lib = _FanOut(self)

    def _native_head(self) -> _native.NativeShardedHead:
        if self._head is None:
            head = self._client.gather(self._client.submit(_head, self._shards[0]))
            self._head = _native.NativeShardedHead(head._lib, self._names, self._n_demos)
        return self._head

    @property
    def n_shards(self) -> int:
        """Number of shards."""
        return len(self._shards)

    @property
    def shard_sizes(self) -> list[int]:
        """Datasets per shard, in order."""
        return list(self._sizes)

    @property
    def futures(self) -> list:
        """The shards' Dask futures (each resolves to a :class:`mpfuse.Library`)."""
        return list(self._shards)

    def gather(self) -> ShardedLibrary:
        """The shards brought to this process, as a :class:`mpfuse.ShardedLibrary`."""
        return ShardedLibrary(self._client.gather(self._shards))

    def to_library(self) -> Library:
        """The shards joined into one :class:`mpfuse.Library` in this process."""
        return self.gather().to_library()

    def save(self, stem: Union[str, Path]) -> list[str]:
        """Writes every shard from its worker to ``<stem>-<i>.mpf`` (``stem`` a path every
        worker can write, e.g. on a shared file system; the names ``mpfuse train --shards``
        writes); returns the paths, in shard order (``ShardedLibrary.load`` reads them)."""
        stem = Path(stem)
        suffix = stem.suffix or ".mpf"
        base = stem.with_suffix("") if stem.suffix else stem
        paths = [str(base.parent / f"{base.name}-{i}{suffix}") for i in range(self.n_shards)]
        return self._client.gather(
            [self._client.submit(_save, s, p, pure=False) for s, p in zip(self._shards, paths)]
        )

    def __repr__(self) -> str:
        return (
            f"DistributedLibrary({self.n_shards} shards {self._sizes}, {self.n_experts} experts)"
        )


def evaluate(client: Any, manifest: Union[str, Path], n_components: int = 3, **kwargs: Any) -> dict:
    """:func:`mpfuse.evaluate` with its folds as Dask tasks (one training per fold, each worker
    reading the manifest's files from a shared path); the same keyword arguments and the same
    result, to the bit, for any number of workers."""
    _require_distributed()
    import inspect

    from .library import evaluate as local

    sig = inspect.signature(local)
    bound = sig.bind(manifest, n_components, **kwargs)
    bound.apply_defaults()
    a = dict(bound.arguments)
    path = str(Path(a.pop("manifest")).resolve())
    head, kw = _evaluate_args(*(a[k] for k in (
        "n_components", "preset", "hyper", "kernel", "seed", "n_threads", "communication",
        "gmr_refit", "theta_end", "time_windows", "task_frame", "path_residual", "task_blend",
        "folds", "fusion", "experts", "tpgmm", "baselines", "promp", "normalise_time",
    )))
    n = _native.evaluate(path, *head, **kw, mode="count")
    futures = [client.submit(_folds, path, head, kw, [i]) for i in range(n)]
    parts = [f for part in client.gather(futures) for f in part]
    return json.loads(_native.evaluate(path, *head, **kw, mode="assemble", folds_json=parts))
