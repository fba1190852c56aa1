"""mpfuse vs scikit-learn from Python, outside CI (numbers go into the closing note).

Needs a virtual environment with mpfuse (a release build: `pip install ./crates/mpfuse-py`),
numpy, scikit-learn and threadpoolctl. Both sides single-threaded: run as

    RAYON_NUM_THREADS=1 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python compare_sklearn.py

GMM: the same 200,000 x 3 array, the same settings (K components, full covariances,
reg_covar 1e-6, tol 1e-3, max_iter 100) and the SAME start (the weights/means/precisions of a
k-means++ run), so that both run the same EM iterations and their log-likelihoods can be
compared. GP: fit at n = 256 and 1,024 (d = 2, one output), SE/RBF kernel + noise, normalised
outputs, no restarts; each side starts from its own initial guess with its own optimiser.
"""

from __future__ import annotations

import json
import statistics
import sys
import time

import numpy as np
import threadpoolctl
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
from sklearn.mixture import GaussianMixture as SkGmm

import mpfuse


def median_of(f, repeat: int) -> tuple[float, object]:
    """The median wall time of ``repeat`` calls (RESULTS.md reports medians of >= 5 runs)."""
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def gmm(k: int, repeat: int) -> dict:
    rng = np.random.default_rng(0)
    centres = rng.normal(0, 4, (k, 3))
    labels = rng.integers(0, k, 200_000)
    x = centres[labels] + rng.normal(0, 1, (200_000, 3)) @ np.diag([1.0, 0.7, 1.3])
    start = mpfuse.GaussianMixture(k, seed=0, max_iter=1, tol=0.0)
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        start.fit(x)
    w0, m0, c0 = start.weights_, start.means_, start.covariances_
    p0 = np.linalg.inv(c0)
    common = dict(reg_covar=1e-6, tol=1e-3, max_iter=100)
    t_mp, mp = median_of(
        lambda: mpfuse.GaussianMixture(
            k, weights_init=w0, means_init=m0, covariances_init=c0, **common
        ).fit(x),
        repeat,
    )
    t_sk, sk = median_of(
        lambda: SkGmm(
            k, covariance_type="full", weights_init=w0, means_init=m0, precisions_init=p0,
            **common,
        ).fit(x),
        repeat,
    )
    ll_mp, ll_sk = mp.score(x), sk.score(x)
    return {
        "k": k, "n": len(x), "mpfuse_s": t_mp, "sklearn_s": t_sk, "speedup": t_sk / t_mp,
        "mpfuse_iter": mp.n_iter_, "sklearn_iter": int(sk.n_iter_),
        "mpfuse_ll": ll_mp, "sklearn_ll": ll_sk, "ll_abs_diff": abs(ll_mp - ll_sk),
        "cross_ll_diff": abs(mp.score(x) - float(np.mean(sk.score_samples(x)))),
        "means_max_diff": float(np.max(np.abs(np.sort(mp.means_, 0) - np.sort(sk.means_, 0)))),
    }


def gp(n: int, repeat: int) -> dict:
    rng = np.random.default_rng(1)
    x = rng.uniform(-3, 3, (n, 2))
    y = np.sin(x[:, 0]) * np.cos(x[:, 1]) + rng.normal(0, 0.1, n)
    t_mp, mp = median_of(
        lambda: mpfuse.GaussianProcess("se", normalize=True, restarts=0).fit(x, y), repeat
    )
    h = mp.hyperparameters_
    kern = ConstantKernel(1.0, (1e-5, 1e5)) * RBF([1.0, 1.0], (1e-5, 1e5)) + WhiteKernel(0.1, (1e-5, 1e5))
    t_sk, sk = median_of(
        lambda: GaussianProcessRegressor(kern, alpha=0.0, normalize_y=True, n_restarts_optimizer=0,
                                         random_state=0).fit(x, y),
        repeat,
    )
    return {
        "n": n, "mpfuse_s": t_mp, "sklearn_s": t_sk, "speedup": t_sk / t_mp,
        "mpfuse_lml": mp.log_marginal_likelihood_, "sklearn_lml": float(sk.log_marginal_likelihood_value_),
        "mpfuse_hyp": [h["signal_variance"], *h["length_scales"].tolist(), h["noise_variance"]],
        "sklearn_kernel": str(sk.kernel_),
    }


if __name__ == "__main__":
    # compare_sklearn.py [REPEAT] [--gmm K ...] [--no-gp]: medians of REPEAT (default 5) runs.
    args = sys.argv[1:]
    repeat = int(args.pop(0)) if args and args[0].isdigit() else 5
    ks = [4, 8]
    if "--gmm" in args:
        i = args.index("--gmm")
        ks = [int(a) for a in args[i + 1:] if a.isdigit()]
    with threadpoolctl.threadpool_limits(1):
        print("threadpools:", json.dumps(threadpoolctl.threadpool_info()))
        for k in ks:
            print(json.dumps(gmm(k, repeat)))
        if "--no-gp" not in args:
            for n in (256, 1024):
                print(json.dumps(gp(n, repeat)))
