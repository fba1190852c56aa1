"""GaussianProcess: against the closed-form posterior and evidence, shapes, round trips."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import mpfuse


def se(a: np.ndarray, b: np.ndarray, sf2: float, ls: np.ndarray) -> np.ndarray:
    d = (a[:, None, :] - b[None, :, :]) / ls
    return sf2 * np.exp(-0.5 * np.sum(d * d, axis=2))


def data(n: int = 12, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.uniform(-2, 2, (n, 2))
    y = np.sin(x[:, 0]) + 0.5 * x[:, 1] ** 2 + rng.normal(0, 0.05, n)
    return x, y


def test_fixed_hyperparameters_match_the_closed_form() -> None:
    x, y = data()
    sf2, ls, sn2 = 1.3, 0.8, 0.01
    gp = mpfuse.GaussianProcess(
        normalize=False, signal_variance=sf2, length_scale=ls, noise_variance=sn2
    ).fit(x, y)
    xs = np.array([[0.1, -0.3], [1.5, 1.0], [5.0, 5.0]])
    k = se(x, x, sf2, np.array([ls, ls])) + sn2 * np.eye(len(x))
    ks = se(x, xs, sf2, np.array([ls, ls]))
    l = np.linalg.cholesky(k)
    alpha = np.linalg.solve(l.T, np.linalg.solve(l, y))
    mean, std = gp.predict(xs, return_std=True)
    np.testing.assert_allclose(mean, ks.T @ alpha, atol=1e-10)
    v = np.linalg.solve(l, ks)
    np.testing.assert_allclose(std**2, sf2 - np.sum(v * v, axis=0), atol=1e-10)
    lml = -0.5 * y @ alpha - np.log(np.diag(l)).sum() - 0.5 * len(x) * np.log(2 * np.pi)
    assert gp.log_marginal_likelihood_ == pytest.approx(lml, abs=1e-9)
    h = gp.hyperparameters_
    assert (h["signal_variance"], h["noise_variance"]) == (sf2, sn2)
    np.testing.assert_array_equal(h["length_scales"], [ls, ls])
    _, cov = gp.predict(xs, return_cov=True)
    np.testing.assert_allclose(np.diag(cov), std**2, atol=1e-10)
    _, noisy = gp.predict(xs, return_std=True, noisy=True)
    np.testing.assert_allclose(noisy**2, std**2 + sn2, atol=1e-10)


def test_evidence_maximisation_beats_a_fixed_guess() -> None:
    x, y = data(30)
    fitted = mpfuse.GaussianProcess("matern52", restarts=3, seed=1).fit(x, y)
    fixed = mpfuse.GaussianProcess(
        "matern52", signal_variance=1.0, length_scale=10.0, noise_variance=0.5
    ).fit(x, y)
    assert fitted.log_marginal_likelihood_ > fixed.log_marginal_likelihood_
    assert fitted.report_["n_evaluations"] > 0
    mean = fitted.predict(x)
    assert np.sqrt(np.mean((mean - y) ** 2)) < 0.1


def test_multi_output_shapes_and_round_trips(tmp_path) -> None:
    x, y = data(15)
    y2 = np.column_stack([y, -2.0 * y + 1.0])
    gp = mpfuse.GaussianProcess("matern32").fit(x, y2)
    xs = x[:4] + 0.05
    mean, std = gp.predict(xs, return_std=True)
    _, cov = gp.predict(xs, return_cov=True)
    assert mean.shape == (4, 2) and std.shape == (4, 2) and cov.shape == (4, 4, 2)
    # one shared kernel: the outputs' stds differ exactly by their scales (|-2|)
    np.testing.assert_allclose(std[:, 1], 2.0 * std[:, 0], rtol=1e-9)
    gp.save(tmp_path / "gp.mpf")
    back = mpfuse.GaussianProcess.load(tmp_path / "gp.mpf")
    np.testing.assert_array_equal(back.predict(xs), mean)
    p = pickle.loads(pickle.dumps(gp))
    np.testing.assert_array_equal(p.predict(xs), mean)
    assert p.log_marginal_likelihood_ == gp.log_marginal_likelihood_
