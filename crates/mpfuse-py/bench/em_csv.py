"""Whole-process EM comparison data and the scikit-learn side (issue 23), outside CI.

    python3 crates/mpfuse-py/bench/em_csv.py gen /tmp/em200k.csv          # 200,000 x 3 samples, header x0,x1,x2
    RAYON_NUM_THREADS=1 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 \
      /tmp/skem/bin/python crates/mpfuse-py/bench/em_csv.py sklearn /tmp/em200k.csv 7

`gen` needs only numpy; `sklearn` reads the CSV with numpy.loadtxt and fits scikit-learn's
GaussianMixture (K components, full covariances, its defaults: k-means init, reg_covar 1e-6,
tol 1e-3, max_iter 100, random_state 0), printing iterations and the mean log-likelihood.
The mpfuse side is `mpfuse gmm fit FILE -k 7 --json`.
"""

import sys

import numpy as np


def gen(path: str, n: int = 200_000, k: int = 7) -> None:
    rng = np.random.default_rng(0)
    centres = rng.normal(0, 4, (k, 3))
    labels = rng.integers(0, k, n)
    x = centres[labels] + rng.normal(0, 1, (n, 3)) @ np.diag([1.0, 0.7, 1.3])
    np.savetxt(path, x, delimiter=",", header="x0,x1,x2", comments="", fmt="%.17g")


def sklearn(path: str, k: int) -> None:
    from sklearn.mixture import GaussianMixture

    x = np.loadtxt(path, delimiter=",", skiprows=1)
    g = GaussianMixture(k, covariance_type="full", random_state=0).fit(x)
    print(f"n_iter {g.n_iter_} converged {g.converged_} mean_ll {g.score(x):.12f}")


if __name__ == "__main__":
    if sys.argv[1] == "gen":
        gen(sys.argv[2])
    else:
        sklearn(sys.argv[2], int(sys.argv[3]))
