"""mpfuse.distributed on a real Dask LocalCluster of 2 worker processes (issue 22): the
one-machine numbers for any split, a worker killed mid-training and before a prediction
changes nothing, and bad input is a typed error naming the shard and the dataset."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

import mpfuse

CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")
try:
    import distributed
    from distributed import Client, LocalCluster
except ImportError:  # pragma: no cover - CI installs it (.ci/run); a skip there is a failure
    if CI:
        raise
    pytest.skip("dask.distributed is not installed", allow_module_level=True)

from mpfuse import distributed as mpd


@pytest.fixture(scope="module")
def client():
    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
        silence_logs=40,
    )
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def wave(q: np.ndarray, dur: float, n: int = 25) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    x = q[0] * (1 - s) + 0.1 * np.sin(5 * s)
    y = q[1] * (1 - s) ** 2 + 0.3 * s
    return np.column_stack([dur * s, x, y])


def datasets(n_sets: int, n_demos: int = 3, seed: int = 3) -> list[mpfuse.Dataset]:
    rng = np.random.default_rng(seed)
    out = []
    for m in range(n_sets):
        demos = []
        for _ in range(n_demos):
            q = np.array([0.4 * m + rng.uniform(-0.2, 0.2), rng.uniform(-0.5, 0.5)])
            demos.append((wave(q, rng.uniform(0.8, 1.2)), q))
        out.append(mpfuse.Dataset(f"set{m}", demos))
    return out


FRAME = {"position": [0, 1]}


def same_prediction(a: mpfuse.Prediction, b: mpfuse.Prediction) -> None:
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.cov, b.cov)
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.weights, b.weights)
    assert [e.name for e in a.experts] == [e.name for e in b.experts]
    ca, cb = a.competence, b.competence
    assert (ca.informed, ca.best_local_reduction, ca.best_expert) == (
        cb.informed, cb.best_local_reduction, cb.best_expert
    )
    assert [(n.dataset, n.distance) for n in ca.nearest] == [(n.dataset, n.distance) for n in cb.nearest]


def test_a_manifest_trained_on_the_cluster_is_the_one_machine_library(client, example_manifest):
    one = mpfuse.Library.from_manifest(example_manifest, 3, communication="auto")
    for n_shards in (None, 1, 3):
        lib = mpd.train(client, example_manifest, n_shards, 3, communication="auto")
        assert lib.n_experts == one.n_experts and lib.dataset_names == one.dataset_names
        joined = lib.to_library()
        assert bytes(joined._lib.to_bytes()) == bytes(one._lib.to_bytes()), n_shards
        local = lib.gather()
        task = [0.33, -0.28, 0.99, 0.1]
        for fusion in mpfuse.FUSION_RULES:
            p = lib.predict(task, fusion, steps=30, band=True)
            same_prediction(p, local.predict(task, fusion, steps=30, band=True))
            np.testing.assert_allclose(p.mean, one.predict(task, fusion, 30).mean, rtol=1e-9, atol=1e-12)


def test_arrays_on_the_cluster_train_the_arrays_library(client):
    sets = datasets(5)
    kw = dict(task_frame=FRAME, seed=7, name="waves", task_names=["a", "b"])
    one = mpfuse.Library.train(sets, 3, **kw)
    lib = mpd.train(client, sets, 2, 3, **kw)
    assert lib.shard_sizes == [3, 2]
    assert bytes(lib.to_library()._lib.to_bytes()) == bytes(one._lib.to_bytes())
    tasks = np.array([[0.1, 0.2], [1.3, -0.4], [0.7, 0.0]])
    batch = lib.predict_batch(tasks, "rbcm", steps=20)
    local = lib.gather()
    for p, q in zip(batch, local.predict_batch(tasks, "rbcm", steps=20)):
        same_prediction(p, q)
    # The paper preset (per-expert evidence) too.
    paper = mpfuse.Library.train(sets, 2, preset="paper")
    assert bytes(mpd.train(client, sets, 3, 2, preset="paper").to_library()._lib.to_bytes()) == bytes(
        paper._lib.to_bytes()
    )


def test_arrays_with_orientations_on_the_cluster_train_the_arrays_library(client):
    """Issue 21: demonstrations with the tool orientation (n × 4 quaternions, some written with
    the opposite sign) train on the cluster the library they train on one machine."""
    rng = np.random.default_rng(5)
    sets = []
    for m in range(4):
        demos = []
        for j in range(3):
            q = np.array([0.4 * m + rng.uniform(-0.2, 0.2), rng.uniform(-0.5, 0.5)])
            samples = wave(q, 1.0)
            half = 0.5 * (0.3 + q[0]) * np.linspace(0.0, 1.0, len(samples))
            quats = np.column_stack([np.cos(half), 0 * half, 0 * half, np.sin(half)])
            if j == 1:
                quats = -quats
            demos.append(mpfuse.Demonstration(samples, q, orientation=quats))
        sets.append(mpfuse.Dataset(f"set{m}", demos))
    kw = dict(task_frame=FRAME, seed=7)
    one = mpfuse.Library.train(sets, 3, **kw)
    lib = mpd.train(client, sets, 2, 3, **kw)
    assert bytes(lib.to_library()._lib.to_bytes()) == bytes(one._lib.to_bytes())
    p = lib.predict([0.5, 0.1], steps=15)
    assert p.orientation is not None and p.orientation.shape == (15, 4)
    np.testing.assert_array_equal(p.orientation, one.predict([0.5, 0.1], steps=15).orientation)


def kill_holder(client, futures) -> int:
    """SIGKILLs the worker process holding the first of ``futures`` (its nanny starts a new
    one); returns its pid."""
    client.wait(futures) if hasattr(client, "wait") else distributed.wait(futures)
    holder = sorted(client.who_has(futures[:1])[futures[0].key])[0]
    victim = client.run(os.getpid)[holder]
    os.kill(victim, signal.SIGKILL)
    return victim


def test_a_worker_killed_mid_training_or_before_a_prediction_changes_nothing(client):
    sets = datasets(6, seed=11)
    one = mpfuse.Library.train(sets, 3, task_frame=FRAME)
    killed = []

    def after(stage: int, states: list) -> None:
        # After the mixtures are fitted: the shard state on the victim is lost.
        if stage == 2:
            killed.append(kill_holder(client, states))

    lib = mpd.train(client, sets, 2, 3, task_frame=FRAME, _after_stage=after)
    assert killed, "the hook ran"
    assert bytes(lib.to_library()._lib.to_bytes()) == bytes(one._lib.to_bytes())
    client.wait_for_workers(2, timeout=60)
    assert killed[0] not in client.run(os.getpid).values(), "the victim was replaced"
    task = [0.5, 0.1]
    want = lib.gather().predict(task, "bcm", steps=25)
    # Kill the holder of shard 0: the shard in its memory is lost and rebuilt for the
    # prediction from the task graph.
    kill_holder(client, lib.futures)
    same_prediction(lib.predict(task, "bcm", steps=25), want)
    client.wait_for_workers(2, timeout=60)
    assert len(client.scheduler_info()["workers"]) == 2


def test_a_dataset_that_fails_on_a_worker_is_an_error_naming_shard_and_dataset(client):
    sets = datasets(4)
    sets[3] = mpfuse.Dataset("lonely", sets[3].demos[:1])
    start = time.monotonic()
    with pytest.raises(mpfuse.MpfuseError) as e:
        mpd.train(client, sets, 2, 3, task_frame=FRAME)
    msg = str(e.value)
    assert "shard 1" in msg and "dataset 3" in msg, msg
    assert time.monotonic() - start < 60
    bad = datasets(3)
    bad[1].demos[0].samples[4, 1] = np.nan
    with pytest.raises(mpfuse.InputError, match="dataset 1"):
        mpd.train(client, bad, 2, 3)
    with pytest.raises(mpfuse.InputError, match="n_shards"):
        mpd.train(client, datasets(2), 3, 3)


def test_shards_saved_by_workers_load_as_a_sharded_library_and_corrupt_ones_are_named(client, tmp_path):
    sets = datasets(4)
    lib = mpd.train(client, sets, 2, 3, task_frame=FRAME)
    paths = lib.save(tmp_path / "waves.mpf")
    assert [os.path.basename(p) for p in paths] == ["waves-0.mpf", "waves-1.mpf"]
    loaded = mpfuse.ShardedLibrary.load(paths)
    same_prediction(loaded.predict([0.2, 0.0]), lib.predict([0.2, 0.0]))
    raw = bytearray(open(paths[1], "rb").read())
    raw[len(raw) // 2] ^= 0xFF
    open(paths[1], "wb").write(bytes(raw))
    with pytest.raises(mpfuse.ModelFileError, match="waves-1.mpf"):
        mpfuse.ShardedLibrary.load(paths)
    # Shards of two trainings (other seeds) do not predict together.
    other = mpd.train(client, sets, 2, 3, task_frame=FRAME, seed=5).gather()
    mine = lib.gather()
    with pytest.raises(mpfuse.MpfuseError, match="shard 1"):
        mpfuse.ShardedLibrary([mine.to_library().into_shards(2)[0], other.to_library().into_shards(2)[1]])


def test_messages_of_the_wrong_kind_are_typed_errors():
    params, meta = mpfuse._native.plan_arrays(6, 3, 2, 3, "default", "preset", "se", 0, 0)
    plan = mpfuse._native.NativeTrainPlan(params)
    with pytest.raises(mpfuse.InputError, match="shard summary"):
        plan.step([meta])
    with pytest.raises(mpfuse.InputError, match="training parameters"):
        mpfuse._native.NativeTrainPlan(b"junk")
    with pytest.raises(mpfuse.InputError, match="CRC"):
        mpfuse._native.NativeTrainPlan(params[:-1] + bytes([params[-1] ^ 1]))


def test_evaluation_folds_as_dask_tasks_are_the_local_evaluation(client, example_manifest):
    local = mpfuse.evaluate(example_manifest, 3, seed=2, fusion=["bcm", "rbcm"])
    dist = mpd.evaluate(client, example_manifest, 3, seed=2, fusion=["bcm", "rbcm"])
    assert dist == local
    assert len(local["folds"]) == sum(mpfuse.Library.from_manifest(example_manifest).n_demos)
    assert [s["method"] for s in local["summary"]][:2] == ["bcm", "rbcm"]
    with pytest.raises(mpfuse.InputError, match="folds"):
        mpd.evaluate(client, example_manifest, 3, folds="everything")
