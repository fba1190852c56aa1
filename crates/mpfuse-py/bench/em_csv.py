"""Whole-process EM comparison data and the scikit-learn side (issue 23), outside CI.

    python3 crates/mpfuse-py/bench/em_csv.py gen /tmp/em200k.csv          # 200,000 x 3 samples, header x0,x1,x2
    RAYON_NUM_THREADS=1 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 \
      /tmp/skem/bin/python crates/mpfuse-py/bench/em_csv.py sklearn /tmp/em200k.csv 7

`gen` needs only numpy, `compare` only the standard library; `sklearn` reads the CSV with
numpy.loadtxt and fits scikit-learn's GaussianMixture (K components, full covariances, its defaults: k-means init, reg_covar 1e-6,
tol 1e-3, max_iter 100, random_state 0), printing iterations and the mean log-likelihood.
The mpfuse side is `mpfuse gmm fit FILE -k 7 --json`.

    python3 crates/mpfuse-py/bench/em_csv.py compare /tmp/em200k.csv 7 9 /tmp/skem/bin/python \
      OLD/mpfuse NEW/mpfuse

`compare` alternates whole processes, one thread each (the thread variables above are set for
every child): each mpfuse binary `runs` times and scikit-learn (run with the given Python)
`runs − 2` times, then prints the medians and the same-run ratios.
"""

import os
import statistics
import subprocess
import sys
import time


def gen(path: str, n: int = 200_000, k: int = 7) -> None:
    import numpy as np

    rng = np.random.default_rng(0)
    centres = rng.normal(0, 4, (k, 3))
    labels = rng.integers(0, k, n)
    x = centres[labels] + rng.normal(0, 1, (n, 3)) @ np.diag([1.0, 0.7, 1.3])
    np.savetxt(path, x, delimiter=",", header="x0,x1,x2", comments="", fmt="%.17g")


def sklearn(path: str, k: int) -> None:
    import numpy as np
    from sklearn.mixture import GaussianMixture

    x = np.loadtxt(path, delimiter=",", skiprows=1)
    g = GaussianMixture(k, covariance_type="full", random_state=0).fit(x)
    print(f"n_iter {g.n_iter_} converged {g.converged_} mean_ll {g.score(x):.12f}")


def compare(path: str, k: int, runs: int, python: str, binaries: list[str]) -> None:
    env = dict(os.environ)
    for var in ("RAYON_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[var] = "1"
    cmds = {b: [b, "gmm", "fit", path, "-k", str(k), "--json"] for b in binaries}
    cmds["scikit-learn"] = [python, os.path.abspath(__file__), "sklearn", path, str(k)]
    times: dict[str, list[float]] = {name: [] for name in cmds}
    for r in range(runs):
        for name, cmd in cmds.items():
            if name == "scikit-learn" and r >= max(runs - 2, 1):
                continue
            t = time.perf_counter()
            subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, check=True)
            times[name].append(time.perf_counter() - t)
    sk = statistics.median(times["scikit-learn"])
    for name, v in times.items():
        med = statistics.median(v)
        print(f"{name}: median {med:.3f} s over {len(v)} runs, ratio {sk / med:.1f}x")


if __name__ == "__main__":
    if sys.argv[1] == "gen":
        gen(sys.argv[2])
    elif sys.argv[1] == "compare":
        compare(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5], sys.argv[6:])
    else:
        sklearn(sys.argv[2], int(sys.argv[3]))
