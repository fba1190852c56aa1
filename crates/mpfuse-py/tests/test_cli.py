"""The CLI and the Python package read each other's model files and predict the same numbers."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

import mpfuse

TASK = [0.38, -0.24, 1.0, 0.0]
TASK_ARG = ",".join(str(v) for v in TASK)


def run(cli: str, *args: str) -> str:
    r = subprocess.run([cli, *args], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"mpfuse {' '.join(args)} failed ({r.returncode}):\n{r.stderr}"
    return r.stdout


def cli_predict(cli: str, model: Path, steps: int, *extra: str) -> dict:
    # The CLI's default covariance is the band; Python's `predict` gives it with band=True.
    if "--band" not in extra:
        extra = (*extra, "--no-band")
    out = run(cli, "--json", "predict", str(model), "--task", TASK_ARG, "--steps", str(steps), *extra)
    return json.loads(out)


def assert_same(py: mpfuse.Prediction, doc: dict) -> None:
    traj = doc["trajectory"]
    # serde_json prints the shortest representation that round-trips: these are the same bits
    np.testing.assert_array_equal(np.array(traj["t"]), py.times)
    np.testing.assert_array_equal(np.array(traj["mean"]), py.mean)
    np.testing.assert_array_equal(np.array(traj["covariance"]), py.cov)
    got_w = [e["weight"] for e in doc["experts"]]
    np.testing.assert_array_equal(got_w, [e.weight for e in py.experts])


def test_cli_model_predicts_identically_in_python(cli, example_manifest, tmp_path) -> None:
    model = tmp_path / "cli.mpf"
    run(cli, "train", str(example_manifest), "-o", str(model), "--grbcm")
    lib = mpfuse.Library.load(model)
    assert lib.dataset_names == ["near", "far", "inner"] or lib.n_experts == 3
    for fusion in ("bcm", "rbcm", "grbcm"):
        doc = cli_predict(cli, model, 30, "--fusion", fusion)
        assert_same(lib.predict(TASK, fusion=fusion, steps=30), doc)
    # and Python, trained on the same manifest with the same settings, trains the same model
    mine = mpfuse.Library.from_manifest(example_manifest)
    np.testing.assert_array_equal(mine.predict(TASK, steps=30).mean, lib.predict(TASK, steps=30).mean)


def test_python_model_predicts_identically_in_the_cli(cli, example_manifest, tmp_path) -> None:
    lib = mpfuse.Library.from_manifest(example_manifest, seed=3)
    model = tmp_path / "py.mpf"
    lib.save(model)
    assert_same(lib.predict(TASK, steps=40), cli_predict(cli, model, 40))
    banded = cli_predict(cli, model, 20, "--band")
    p = lib.predict(TASK, steps=20, band=True)
    np.testing.assert_array_equal(np.array(banded["trajectory"]["mean"]), p.band.mean)
    np.testing.assert_array_equal(np.array(banded["trajectory"]["covariance"]), p.band.cov)
    # a library trained from arrays in Python is read by the CLI too
    from conftest import quadratic_demo

    arrays = mpfuse.Library.train(
        [mpfuse.Dataset("a", [(quadratic_demo(q), [q, 1.0, 0.0, 0.0]) for q in (0.0, 0.2, 0.4)])],
        n_components=2,
    )
    arrays.save(tmp_path / "arrays.mpf")
    doc = cli_predict(cli, tmp_path / "arrays.mpf", 10)
    np.testing.assert_array_equal(
        np.array(doc["trajectory"]["mean"]),
        arrays.predict([0.38, -0.24, 1.0, 0.0], steps=10).mean,
    )


def test_tpgmm_files_are_shared(cli, example_manifest, tmp_path) -> None:
    model = tmp_path / "cli.tpgmm"
    run(cli, "tpgmm", "fit", str(example_manifest), "-o", str(model))
    tp = mpfuse.TpGmm.load(model)
    mine = mpfuse.TpGmm.from_manifest(example_manifest)
    frames = [{"position": [0.25, -0.2, 0.12]}, {"position": [0.38, -0.24, -0.02], "yaw": 0.1}]
    a, b = tp.reproduce(frames, steps=20), mine.reproduce(frames, steps=20)
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.cov, b.cov)
    assert tp.n_frames == 2


def _example_as_arrays(manifest: Path):
    """The example manifest's numbers as Python arrays: datasets, columns, task frame, names."""
    import tomllib

    m = tomllib.loads(manifest.read_text())
    datasets, columns = [], None
    for ds in m["datasets"]:
        demos = []
        for d in ds["demos"]:
            path = manifest.parent / d["file"]
            header = path.read_text().splitlines()[0].split(",")
            samples = np.loadtxt(path, delimiter=",", skiprows=1)
            # The example's demonstrations carry the tool orientation (qw, qx, qy, qz): arrays
            # pass it as `orientation`, the other columns as samples.
            q = [header.index(c) for c in ("qw", "qx", "qy", "qz")]
            keep = [i for i in range(len(header)) if i not in q]
            columns = [header[i] for i in keep]
            demos.append(
                mpfuse.Demonstration(
                    samples[:, keep], d["task"], d.get("frames", []), orientation=samples[:, q]
                )
            )
        datasets.append(mpfuse.Dataset(ds["name"], demos))
    return datasets, columns, m["task_frame"], m["task_names"], m["name"]


def test_three_doors_train_the_same_model(cli, example_manifest, tmp_path) -> None:
    """`mpfuse train`, `Library.from_manifest` and `Library.train` on the same arrays with the
    manifest's task frame: one set of defaults, the same model."""
    model = tmp_path / "cli.mpf"
    run(cli, "train", str(example_manifest), "-o", str(model))
    from_cli = mpfuse.Library.load(model)
    from_manifest = mpfuse.Library.from_manifest(example_manifest)
    datasets, columns, task_frame, task_names, name = _example_as_arrays(example_manifest)
    from_arrays = mpfuse.Library.train(
        datasets, columns=columns, task_names=task_names, name=name, task_frame=task_frame
    )
    # the same defaults: no communication expert unless asked for
    assert not from_cli.has_communication
    assert not from_manifest.has_communication and not from_arrays.has_communication
    assert from_manifest.summary() == from_cli.summary() == from_arrays.summary()
    for task in (TASK, [0.3, -0.3, 1.0, 0.0], [0.44, -0.14, 0.98, -0.2]):
        want = from_cli.predict(task, steps=30, band=True)
        for lib in (from_manifest, from_arrays):
            got = lib.predict(task, steps=30, band=True)
            np.testing.assert_allclose(got.mean, want.mean, rtol=0, atol=1e-12)
            np.testing.assert_allclose(got.cov, want.cov, rtol=0, atol=1e-12)
            np.testing.assert_allclose(got.band.cov, want.band.cov, rtol=0, atol=1e-12)
    # without the declaration, arrays train the library without task frames: not the same
    plain = mpfuse.Library.train(datasets, columns=columns)
    assert np.abs(plain.predict(TASK, steps=30).mean - from_cli.predict(TASK, steps=30).mean).max() > 1e-6


def test_task_frame_is_validated() -> None:
    from conftest import quadratic_demo

    ds = mpfuse.Dataset("a", [(quadratic_demo(q), [q, 0.0, 1.0, 0.0]) for q in (0.0, 0.2, 0.4)])
    with pytest.raises(mpfuse.InputError, match="task_frame must be a dict"):
        mpfuse.Library.train([ds], n_components=2, task_frame=[0, 1])
    with pytest.raises(mpfuse.InputError, match="unknown field `yw`"):
        mpfuse.Library.train([ds], n_components=2, task_frame={"position": [0, 1], "yw": [2, 3]})
    with pytest.raises(mpfuse.InputError, match="not both"):
        mpfuse.Library.train(
            [ds], n_components=2, task_frame={"position": [0], "yaw": [2, 3], "yaw_angle": 1}
        )
    with pytest.raises(mpfuse.InputError, match="out of range"):
        mpfuse.Library.train([ds], n_components=2, task_frame={"position": [0, 9]})
    # numpy arrays and tuples are fine
    lib = mpfuse.Library.train(
        [ds], n_components=2, task_frame={"position": np.array([0, 1]), "yaw": (2, 3)}
    )
    assert lib.n_experts == 1
