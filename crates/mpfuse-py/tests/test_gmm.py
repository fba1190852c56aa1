"""GaussianMixture: EM, scores against closed forms, GMR, sampling, files and pickling."""

from __future__ import annotations

import pickle
import warnings

import numpy as np
import pytest

import mpfuse


def two_clusters(n: int = 400, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.normal([-3.0, 0.0], [0.5, 0.3], size=(n // 2, 2))
    b = rng.normal([3.0, 1.0], [0.4, 0.6], size=(n // 2, 2))
    return np.vstack([a, b])


def log_density(x: np.ndarray, w: np.ndarray, mu: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """ln p(x) of a full-covariance mixture, in numpy (log-sum-exp)."""
    d = x.shape[1]
    comps = []
    for wk, mk, ck in zip(w, mu, cov):
        diff = x - mk
        sol = np.linalg.solve(ck, diff.T).T
        maha = np.sum(diff * sol, axis=1)
        _, logdet = np.linalg.slogdet(ck)
        comps.append(np.log(wk) - 0.5 * (maha + logdet + d * np.log(2 * np.pi)))
    c = np.array(comps)
    m = c.max(axis=0)
    return m + np.log(np.exp(c - m).sum(axis=0))


def test_recovers_two_clusters() -> None:
    g = mpfuse.GaussianMixture(2, seed=1).fit(two_clusters())
    order = np.argsort(g.means_[:, 0])
    np.testing.assert_allclose(g.means_[order], [[-3.0, 0.0], [3.0, 1.0]], atol=0.15)
    np.testing.assert_allclose(g.weights_, [0.5, 0.5], atol=1e-9)
    assert g.converged_ and g.n_iter_ >= 1
    assert g.covariances_.shape == (2, 2, 2)


def test_scores_match_closed_forms() -> None:
    x = two_clusters()
    g = mpfuse.GaussianMixture(2, seed=0).fit(x)
    ref = log_density(x, g.weights_, g.means_, g.covariances_)
    np.testing.assert_allclose(g.score_samples(x), ref, rtol=0, atol=1e-10)
    assert g.score(x) == pytest.approx(ref.mean(), abs=1e-10)
    assert g.lower_bound_ == pytest.approx(ref.mean(), abs=1e-10)
    n, (k, d) = len(x), g.means_.shape
    p = (k - 1) + k * d + k * d * (d + 1) // 2
    assert g.bic(x) == pytest.approx(-2 * ref.sum() + p * np.log(n), rel=1e-12)
    assert g.aic(x) == pytest.approx(-2 * ref.sum() + 2 * p, rel=1e-12)
    r = g.predict_proba(x)
    np.testing.assert_allclose(r.sum(axis=1), 1.0, atol=1e-12)
    assert set(np.unique(g.predict(x))) == {0, 1}


def test_layouts_give_identical_fits() -> None:
    x = two_clusters()
    c = mpfuse.GaussianMixture(2, seed=3).fit(x)
    f = mpfuse.GaussianMixture(2, seed=3).fit(np.asfortranarray(x))
    s = mpfuse.GaussianMixture(2, seed=3).fit(np.repeat(x, 2, axis=0)[::2])  # a strided view
    i = mpfuse.GaussianMixture(2, seed=3).fit(x.astype(np.float32).astype(np.float64).tolist())
    for other in (f, s):
        np.testing.assert_array_equal(other.means_, c.means_)
        np.testing.assert_array_equal(other.covariances_, c.covariances_)
    assert i.means_.shape == (2, 2)


def test_gmr_equals_the_gaussian_conditional() -> None:
    rng = np.random.default_rng(5)
    t = rng.uniform(0, 1, 500)
    x = np.column_stack([t, 2.0 * t + rng.normal(0, 0.1, 500), -t + rng.normal(0, 0.2, 500)])
    g = mpfuse.GaussianMixture(1).fit(x)
    mu, s = g.means_[0], g.covariances_[0]
    q = np.array([0.1, 0.5, 0.9])
    means, covs = g.regress(q, in_dims=[0])
    want_m = mu[1:] + np.outer(q - mu[0], s[1:, 0] / s[0, 0])
    want_c = s[1:, 1:] - np.outer(s[1:, 0], s[0, 1:]) / s[0, 0]
    np.testing.assert_allclose(means, want_m, atol=1e-12)
    for c in covs:
        np.testing.assert_allclose(c, want_c, atol=1e-12)
    assert means.shape == (3, 2) and covs.shape == (3, 2, 2)
    # Eq. (3) with one component (h = 1) is the same covariance.
    _, covs_paper = g.regress(q, [0], covariance="paper")
    np.testing.assert_allclose(covs_paper, covs, atol=1e-12)


def test_time_init_and_sampling_are_seeded() -> None:
    t = np.linspace(0, 1, 300)
    x = np.column_stack([t, np.sin(3 * t)])
    a = mpfuse.GaussianMixture(3, init="time").fit(x)
    b = mpfuse.GaussianMixture(3, init="time", seed=99).fit(x)
    np.testing.assert_array_equal(a.means_, b.means_)  # time bins do not use the seed
    s1, s2, s3 = a.sample(2000, seed=7), a.sample(2000, seed=7), a.sample(2000, seed=8)
    np.testing.assert_array_equal(s1, s2)
    assert not np.array_equal(s1, s3)
    np.testing.assert_allclose(s1.mean(axis=0), a.weights_ @ a.means_, atol=0.05)


def test_not_converged_warns() -> None:
    with pytest.warns(mpfuse.ConvergenceWarning):
        g = mpfuse.GaussianMixture(2, max_iter=1, tol=0.0).fit(two_clusters())
    assert g.converged_ is False and g.n_iter_ == 1


def test_file_and_pickle_round_trips(tmp_path) -> None:
    x = two_clusters()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        g = mpfuse.GaussianMixture(2, seed=2).fit(x)
    g.save(tmp_path / "g.mpf")
    back = mpfuse.GaussianMixture.load(tmp_path / "g.mpf")
    np.testing.assert_array_equal(back.means_, g.means_)
    np.testing.assert_array_equal(back.covariances_, g.covariances_)
    np.testing.assert_array_equal(back.weights_, g.weights_)
    assert back.score(x) == g.score(x)
    p = pickle.loads(pickle.dumps(g))
    np.testing.assert_array_equal(p.means_, g.means_)
    assert (p.n_iter_, p.converged_, p.lower_bound_) == (g.n_iter_, g.converged_, g.lower_bound_)
    assert p.get_params() == g.get_params()


def test_given_start_is_a_fixed_point_of_em() -> None:
    x = two_clusters()
    g = mpfuse.GaussianMixture(2, seed=0, tol=1e-12, max_iter=500).fit(x)
    again = mpfuse.GaussianMixture(
        2, weights_init=g.weights_, means_init=g.means_, covariances_init=g.covariances_,
        max_iter=5, tol=0.0,
    )
    with pytest.warns(mpfuse.ConvergenceWarning):
        again.fit(x)
    np.testing.assert_allclose(again.means_, g.means_, atol=1e-8)
    np.testing.assert_allclose(again.covariances_, g.covariances_, atol=1e-8)
    via_precisions = mpfuse.GaussianMixture(
        2, weights_init=g.weights_, means_init=g.means_,
        precisions_init=np.linalg.inv(g.covariances_), max_iter=5, tol=0.0,
    )
    with pytest.warns(mpfuse.ConvergenceWarning):
        via_precisions.fit(x)
    np.testing.assert_allclose(via_precisions.means_, again.means_, atol=1e-10)
    with pytest.raises(mpfuse.InputError, match="initial mixture components vs n_components"):
        mpfuse.GaussianMixture(3, weights_init=[0.5, 0.5], means_init=g.means_,
                               covariances_init=g.covariances_).fit(x)
