"""Library: training from arrays and manifests, predictions and their diagnostics, round trips."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import mpfuse
from conftest import quadratic_demo


def small_library(**kw) -> mpfuse.Library:
    sets = [
        mpfuse.Dataset("low", [(quadratic_demo(q), [q]) for q in (-0.2, 0.0, 0.2, 0.4)]),
        mpfuse.Dataset("high", [(quadratic_demo(q), [q]) for q in (0.6, 0.8, 1.0, 1.2)]),
    ]
    return mpfuse.Library.train(sets, n_components=2, **kw)


def test_train_predict_reaches_the_task() -> None:
    lib = small_library()
    assert (lib.n_experts, lib.n_components, lib.task_dim) == (2, 2, 1)
    assert lib.dataset_names == ["low", "high"] and lib.columns == ["t", "x", "y"]
    p = lib.predict([0.1], steps=25)
    assert p.mean.shape == (25, 2) and p.cov.shape == (25, 2, 2) and p.times.shape == (25,)
    assert p.times[0] == lib.time_range[0] and p.times[-1] == lib.time_range[1]
    # the end point's y is the task q = 0.1: between the neighbouring demonstrations' 0 and 0.2
    assert 0.0 < p.mean[-1, 1] < 0.2, p.mean[-1]
    assert abs(p.mean[-1, 0] - 1.0) < 0.01
    np.testing.assert_allclose(p.cov, np.transpose(p.cov, (0, 2, 1)), atol=1e-15)
    assert np.all(np.linalg.eigvalsh(p.cov) > 0)
    assert p.rule == "bcm" and len(p.experts) == 2
    assert sum(e.weight for e in p.experts) == pytest.approx(1.0, abs=1e-12)
    # the expert trained around q = 0.1 carries the prediction
    assert p.experts[0].name == "low" and p.experts[0].weight > p.experts[1].weight
    assert p.n_fallback == sum(p.fallback)
    w, mu, cov = p.gmm
    assert w.shape == (2,) and mu.shape == (2, 3) and cov.shape == (2, 3, 3)


def test_diagnostics_and_competence() -> None:
    """The rule's real coefficients (BCM's exceed one in sum against a negative prior
    coefficient), information shares, and competence: informed at a demonstration, not far away."""
    lib = small_library()
    p = lib.predict([0.2], steps=10)
    coef = sum(e.coefficient for e in p.experts)
    assert coef + p.base_coefficient == pytest.approx(1.0, abs=1e-9)
    assert coef > 1.0 and p.base_coefficient < 0.0
    assert all(e.kind == "dataset" for e in p.experts)
    assert sum(e.information_share for e in p.experts) == pytest.approx(1.0, abs=1e-9)
    assert p.experts[0].information_share > p.experts[1].information_share
    assert p.competence.informed and p.competence.best_expert == "low"
    assert p.competence.nearest[0].dataset == "low"
    assert p.competence.nearest[0].distance_task_units == pytest.approx(0.0, abs=1e-12)
    far = lib.predict([40.0], steps=10)
    assert not far.competence.informed
    assert far.competence.best_local_reduction < far.competence.threshold
    assert far.competence.nearest[0].dataset == "high"
    assert far.competence.nearest[0].distance_task_units == pytest.approx(38.8)
    # PoE and gPoE apply coefficients that sum to one with no base
    g = lib.predict([0.2], steps=10, fusion="gpoe")
    assert sum(e.coefficient for e in g.experts) == pytest.approx(1.0, abs=1e-9)
    assert g.base_coefficient == pytest.approx(0.0, abs=1e-12)


def test_band_rules_times_and_batches() -> None:
    lib = small_library(communication=4)
    assert lib.has_communication
    banded = lib.predict([0.5], steps=10, band=True)
    assert banded.band is not None and banded.band.mean.shape == (10, 2)
    assert banded.band.n_points == 2 * len(banded.theta)
    for rule in mpfuse.FUSION_RULES:
        p = lib.predict([0.5], fusion=rule, steps=10)
        assert p.rule == rule
        assert (p.communication is not None) == (rule == "grbcm")
    t = [0.0, 0.25, 1.0]
    assert lib.predict([0.5], times=t).times.tolist() == t
    tasks = np.array([[0.0], [0.5], [1.1]])
    batch = lib.predict_batch(tasks, steps=12)
    for q, b in zip(tasks, batch):
        one = lib.predict(q, steps=12)
        np.testing.assert_array_equal(b.mean, one.mean)
        np.testing.assert_array_equal(b.cov, one.cov)


def test_add_dataset_keeps_the_others() -> None:
    lib = small_library()
    before = lib.predict([0.1], steps=10)
    k = lib.add_dataset(
        mpfuse.Dataset("far", [(quadratic_demo(q), [q]) for q in (3.0, 3.2, 3.4)])
    )
    assert k == 2 and lib.n_experts == 3 and lib.dataset_names[-1] == "far"
    assert lib.n_demos == [4, 4, 3]
    after = lib.predict([0.1], steps=10)
    # the new expert knows nothing about q = 0.1: it predicts its prior (no variance reduction;
    # with the library trend the prior is the experts' residual variance, not 1), which BCM's
    # prior correction cancels, so the fused trajectory stays where it was
    assert after.experts[2].variance_reduction < 1e-3
    np.testing.assert_allclose(after.mean, before.mean, atol=1e-3)


def test_file_and_pickle_round_trips(tmp_path) -> None:
    lib = small_library()
    lib.save(tmp_path / "lib.mpf")
    back = mpfuse.Library.load(tmp_path / "lib.mpf")
    p = pickle.loads(pickle.dumps(lib))
    want = lib.predict([0.3], steps=15, band=True)
    for other in (back, p):
        got = other.predict([0.3], steps=15, band=True)
        np.testing.assert_array_equal(got.mean, want.mean)
        np.testing.assert_array_equal(got.cov, want.cov)
        np.testing.assert_array_equal(got.band.cov, want.band.cov)
        assert other.dataset_names == lib.dataset_names
    assert back.summary()["n_experts"] == 2


def test_from_manifest_trains_the_example(example_manifest) -> None:
    lib = mpfuse.Library.from_manifest(example_manifest)
    assert lib.n_experts == 3 and lib.task_dim == 4 and lib.name == "example-picking"
    assert lib.task_names == ["x", "y", "cos_yaw", "sin_yaw"]
    # as plain `mpfuse train`: no communication expert unless asked for (`--grbcm`, "auto")
    assert not lib.has_communication
    assert mpfuse.Library.from_manifest(example_manifest, communication="auto").has_communication
    p = lib.predict([0.38, -0.24, 1.0, 0.0], steps=30)
    assert p.mean.shape == (30, 3) and np.all(np.isfinite(p.mean))
    r = lib.report
    assert len(r["log_marginal_likelihood"]) == 3
    # the same settings train the same library
    again = mpfuse.Library.from_manifest(example_manifest)
    np.testing.assert_array_equal(again.predict([0.38, -0.24, 1.0, 0.0], steps=30).mean, p.mean)


def test_gmr_refit_and_theta_end_are_keyword_choices() -> None:
    """The default preset refits each demonstration's mixture and stores the end point; the
    paper's choices are one keyword away, change the prediction, and bad values are input errors."""
    default = small_library().predict([0.1], steps=10).mean
    paper_end = small_library(gmr_refit="none", theta_end="component_mean").predict([0.1], steps=10).mean
    assert np.abs(default - paper_end).max() > 1e-6
    same = small_library(gmr_refit="end", theta_end="end_point").predict([0.1], steps=10).mean
    np.testing.assert_array_equal(default, same)
    with pytest.raises(mpfuse.InputError, match="gmr_refit must be"):
        small_library(gmr_refit="sometimes")
    with pytest.raises(mpfuse.InputError, match="theta_end must be"):
        small_library(theta_end="start")


def test_time_windows_are_a_keyword_choice() -> None:
    """The default's shared time windows and each demonstration's own give different
    predictions, are reported in the summary, and a bad value is an input error."""
    default_lib = small_library()
    default = default_lib.predict([0.1], steps=10).mean
    assert default_lib.summary()["time_partition"] == "Shared"
    np.testing.assert_array_equal(small_library(time_windows="shared").predict([0.1], steps=10).mean, default)
    own_lib = small_library(time_windows="per_demo")
    assert own_lib.summary()["time_partition"] == "PerDemo"
    assert np.abs(own_lib.predict([0.1], steps=10).mean - default).max() > 1e-9
    with pytest.raises(mpfuse.InputError, match="time_windows must be"):
        small_library(time_windows="sometimes")


def test_path_residual_and_task_blend_are_keyword_choices() -> None:
    """The default's path residual (30 RBFs per output) and task blend (with a declared task
    frame) are reported, can be switched off, change the prediction, and bad values are input
    errors."""
    lib = small_library()
    assert lib.summary()["path_residual"] == 30
    assert lib.summary()["task_blend"] is None  # no task frame declared
    plain = small_library(path_residual=0)
    assert plain.summary()["path_residual"] is None
    assert np.abs(plain.predict([0.1], steps=10).mean - lib.predict([0.1], steps=10).mean).max() > 1e-9
    assert small_library(preset="paper").summary()["path_residual"] is None
    # Demonstrations that start at x = q and end at x = 1: the offset fades from 1 to 0.
    t = np.linspace(0.0, 1.0, 20)

    def fading(q: float, i: int) -> np.ndarray:
        return np.column_stack([t, q * (1 - t) + t, 0.2 * np.sin(np.pi * t) + 0.01 * i * t * (1 - t)])

    sets = [
        mpfuse.Dataset(f"d{k}", [(fading(0.3 * k + 0.1 * i, i), [0.3 * k + 0.1 * i]) for i in range(4)])
        for k in range(2)
    ]
    framed = mpfuse.Library.train(sets, n_components=2, task_frame={"position": [0]})
    blend = framed.summary()["task_blend"]
    assert blend["start"] == pytest.approx(1.0, abs=1e-9) and blend["end"] == pytest.approx(0.0, abs=1e-9)
    assert abs(framed.predict([1.5], steps=10).mean[0, 0] - 1.5) < 0.01
    unblended = mpfuse.Library.train(sets, n_components=2, task_frame={"position": [0]}, task_blend=False)
    assert unblended.summary()["task_blend"] is None
    for bad in (-1, 2.5, "ten", True):
        with pytest.raises(mpfuse.InputError, match="path_residual must be"):
            small_library(path_residual=bad)


def test_shards_predict_as_the_whole_library(tmp_path) -> None:
    """A library split into shards (in memory or as files) predicts what the whole library
    predicts; shards of another training are refused naming the shard."""
    sets = [
        mpfuse.Dataset(f"d{k}", [(quadratic_demo(0.4 * k + 0.1 * i), [0.4 * k + 0.1 * i]) for i in range(4)])
        for k in range(3)
    ]
    lib = mpfuse.Library.train(sets, n_components=2)
    shards = lib.into_shards(2)
    assert [s.n_experts for s in shards] == [2, 1]
    sharded = mpfuse.ShardedLibrary(shards)
    assert (sharded.n_experts, sharded.n_shards) == (3, 2)
    assert sharded.dataset_names == ["d0", "d1", "d2"]
    for rule in ("bcm", "rbcm", "gpoe"):
        a, b = lib.predict([0.5], fusion=rule, steps=20), sharded.predict([0.5], fusion=rule, steps=20)
        np.testing.assert_allclose(b.mean, a.mean, rtol=1e-9, atol=1e-12)
        assert [e.name for e in b.experts] == [e.name for e in a.experts]
    batch = sharded.predict_batch(np.array([[0.1], [0.9]]), steps=5)
    np.testing.assert_allclose(batch[1].mean, lib.predict([0.9], steps=5).mean, rtol=1e-9, atol=1e-12)
    paths = [tmp_path / f"s{i}.mpf" for i in range(2)]
    for s, p in zip(shards, paths):
        s.save(p)
    loaded = mpfuse.ShardedLibrary.load(paths)
    np.testing.assert_allclose(loaded.predict([0.5]).mean, lib.predict([0.5]).mean, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(loaded.to_library().predict([0.5]).mean, lib.predict([0.5]).mean)
    other = mpfuse.Library.train(sets, n_components=2, seed=3).into_shards(2)[1]
    with pytest.raises(mpfuse.MpfuseError, match="shard 1"):
        mpfuse.ShardedLibrary([shards[0], other])
    with pytest.raises(mpfuse.MpfuseError):
        lib.into_shards(4)


def test_orientation_columns_are_learned_and_predicted(tmp_path) -> None:
    # Two datasets of demonstrations that turn the tool about z by 0.6 t rad (half angle
    # 0.3 t), written with random quaternion signs: the prediction carries unit quaternions
    # that follow the turn, with tangent covariances; a library without them has None.
    rng = np.random.default_rng(4)
    lines = ["format = 1", 'task_names = ["q"]']
    arrays = []
    for ds, qs in (("a", (0.1, 0.2, 0.3)), ("b", (0.6, 0.7, 0.8))):
        lines += ["[[datasets]]", f'name = "{ds}"']
        demos = []
        arrays.append(mpfuse.Dataset(ds, demos))
        for i, q in enumerate(qs):
            t = np.linspace(0.0, 1.0, 25)
            sign = np.where(rng.random(25) < 0.3, -1.0, 1.0)
            rows = np.column_stack(
                [t, t, q * t * t, sign * np.cos(0.3 * t), 0 * t, 0 * t, sign * np.sin(0.3 * t)]
            )
            name = f"{ds}{i}.csv"
            np.savetxt(tmp_path / name, rows, delimiter=",", header="t,x,y,qw,qx,qy,qz",
                       comments="")
            lines += ["[[datasets.demos]]", f'file = "{name}"', f"task = [{q}]"]
            arrays[-1].demos.append(
                mpfuse.Demonstration(rows[:, :3], [q], orientation=rows[:, 3:])
            )
    manifest = tmp_path / "library.toml"
    manifest.write_text("\n".join(lines) + "\n")
    lib = mpfuse.Library.from_manifest(manifest, n_components=2)
    p = lib.predict([0.45], band=True)
    assert p.orientation is not None and p.orientation.shape == (len(p.times), 4)
    assert np.allclose(np.linalg.norm(p.orientation, axis=1), 1.0, atol=1e-12)
    half = np.arctan2(p.orientation[:, 3], p.orientation[:, 0])
    assert np.max(np.abs(half - 0.3 * p.times)) < 0.01
    assert p.orientation_cov.shape == (len(p.times), 3, 3)
    assert p.band is not None and p.band.orientation_cov.shape == (len(p.times), 3, 3)
    # The same demonstrations as arrays train the same library (every door, one default).
    from_arrays = mpfuse.Library.train(arrays, n_components=2).predict([0.45], band=True)
    np.testing.assert_allclose(from_arrays.orientation, p.orientation, rtol=0, atol=1e-12)
    np.testing.assert_allclose(from_arrays.mean, p.mean, rtol=0, atol=1e-12)
    with pytest.raises(mpfuse.InputError, match="n × 4"):
        bad = mpfuse.Dataset("a", [mpfuse.Demonstration(d.samples, d.task, orientation=d.orientation[:, :3])
                                   for d in arrays[0].demos])
        mpfuse.Library.train([bad, arrays[1]], n_components=2)
    plain = mpfuse.Library.train(
        [mpfuse.Dataset("a", [(quadratic_demo(q), [q]) for q in (0.1, 0.2, 0.3)])]
    )
    assert plain.predict([0.2]).orientation is None
