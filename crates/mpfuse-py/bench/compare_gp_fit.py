"""Issue 23: one GP evidence maximisation, mpfuse vs scikit-learn, as whole processes.

The problem (n = 1,024, d = 3, one output) is written by the Rust example (or, with `--numpy`,
by numpy as `compare_sklearn.py` draws its GP data, with d = 3), so both sides fit the same
numbers: ARD squared exponential (RBF) x constant + white noise, normalised outputs,
bounds 1e-5 .. 1e5, no restarts, each library from its own initial guess with its own
optimiser (mpfuse: L-BFGS in log space; scikit-learn: scipy's L-BFGS-B).

    cargo build --release -p mp-gp --example gp_fit_problem
    python3 -m venv /tmp/skgp && /tmp/skgp/bin/pip install scikit-learn numpy threadpoolctl
    /tmp/skgp/bin/python crates/mpfuse-py/bench/compare_gp_fit.py \
        --bin target/release/examples/gp_fit_problem --runs 5 --threads 1 2

Each run is a fresh process with RAYON_NUM_THREADS = OMP_NUM_THREADS = OPENBLAS_NUM_THREADS =
MKL_NUM_THREADS = the thread count. Reported: the median over runs of the fit's own wall time
(measured inside the process around `fit`) and of the whole process (including Python's and
scikit-learn's import, about 1 s, and the CSV read), the evaluations and the LML of both sides.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

SKLEARN_CHILD = r"""
import json, sys, time
import numpy as np
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
data = np.loadtxt(sys.argv[1], delimiter=",", skiprows=1)
x, y = data[:, :-1], data[:, -1]
kern = ConstantKernel(1.0, (1e-5, 1e5)) * RBF([1.0] * x.shape[1], (1e-5, 1e5)) \
    + WhiteKernel(0.1, (1e-5, 1e5))
gpr = GaussianProcessRegressor(kern, alpha=0.0, normalize_y=True, n_restarts_optimizer=0,
                               random_state=0)
t0 = time.perf_counter()
gpr.fit(x, y)
t = time.perf_counter() - t0
k = gpr.kernel_
print(json.dumps({
    "fit_s": t,
    "lml": float(gpr.log_marginal_likelihood_value_),
    "n_evaluations": int(gpr._optimizer_nfev) if hasattr(gpr, "_optimizer_nfev") else None,
    "kernel": str(k),
}))
"""

# Count scikit-learn's objective evaluations by wrapping the optimiser's callable.
SKLEARN_COUNTING = SKLEARN_CHILD.replace(
    "t0 = time.perf_counter()",
    """
_orig = gpr._constrained_optimization
def _counting(obj_func, initial_theta, bounds):
    calls = [0]
    def f(theta, eval_gradient=True):
        calls[0] += 1
        return obj_func(theta, eval_gradient)
    out = _orig(f, initial_theta, bounds)
    gpr._optimizer_nfev = calls[0]
    return out
gpr._constrained_optimization = _counting
t0 = time.perf_counter()""",
)


def run(cmd: list[str], threads: int) -> tuple[dict, float]:
    env = dict(os.environ)
    for var in ("RAYON_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[var] = str(threads)
    t0 = time.perf_counter()
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    wall = time.perf_counter() - t0
    return json.loads(out.strip().splitlines()[-1]), wall


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True, help="target/release/examples/gp_fit_problem")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--n", type=int, default=1024)
    ap.add_argument("--numpy", action="store_true",
                    help="x ~ U(-3, 3)^3, y = sin(x0) cos(x1) + N(0, 0.1^2), default_rng(1)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        csv = os.path.join(tmp, "gp_problem.csv")
        if args.numpy:
            import numpy as np
            rng = np.random.default_rng(1)
            x = rng.uniform(-3, 3, (args.n, 3))
            y = np.sin(x[:, 0]) * np.cos(x[:, 1]) + rng.normal(0, 0.1, args.n)
            np.savetxt(csv, np.column_stack([x, y]), delimiter=",", fmt="%.17e",
                       header="x0,x1,x2,y", comments="")
            rust_cmd = [args.bin, "--input", csv]
        else:
            subprocess.run([args.bin, str(args.n), "--csv", csv], check=True,
                           capture_output=True)
            rust_cmd = [args.bin, str(args.n)]
        child = os.path.join(tmp, "sk_child.py")
        with open(child, "w") as f:
            f.write(SKLEARN_COUNTING)
        for threads in args.threads:
            rows = {"mpfuse": [], "sklearn": []}
            for _ in range(args.runs):
                rows["mpfuse"].append(run(rust_cmd, threads))
                rows["sklearn"].append(run([sys.executable, child, csv], threads))
            summary = {"threads": threads, "runs": args.runs, "n": args.n,
                       "problem": "numpy" if args.numpy else "rust-seed-7"}
            for side, rs in rows.items():
                summary[side] = {
                    "fit_s_median": statistics.median(r["fit_s"] for r, _ in rs),
                    "process_s_median": statistics.median(w for _, w in rs),
                    "fit_s_all": [round(r["fit_s"], 4) for r, _ in rs],
                    "n_evaluations": rs[0][0].get("n_evaluations"),
                    "lml": rs[0][0]["lml"],
                }
            summary["kernel_sklearn"] = rows["sklearn"][0][0]["kernel"]
            summary["speedup_fit"] = (
                summary["sklearn"]["fit_s_median"] / summary["mpfuse"]["fit_s_median"]
            )
            summary["speedup_process"] = (
                summary["sklearn"]["process_s_median"] / summary["mpfuse"]["process_s_median"]
            )
            summary["lml_abs_diff"] = abs(summary["sklearn"]["lml"] - summary["mpfuse"]["lml"])
            print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    main()
