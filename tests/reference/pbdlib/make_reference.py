#!/usr/bin/env python3
"""Reference numbers for mp-tpgmm's cross-check against pbdlib-python's TP-GMM.

pbdlib-python: https://github.com/nag92/pbdlib-python at commit
4124b950d4a329471a59045923afb8ae3bba2713 (4124b95, 2019-12-13). Nothing of pbdlib is
committed here; this script imports an unmodified checkout of it.

How to run (outside the repository, from its root):

    python3 -m venv /tmp/pbd-venv
    /tmp/pbd-venv/bin/pip install numpy scipy matplotlib termcolor
    # a checkout of pbdlib-python at 4124b95, e.g.
    #   git clone https://github.com/nag92/pbdlib-python /tmp/pbdlib-python
    #   git -C /tmp/pbdlib-python checkout 4124b95
    PBDLIB=/tmp/pbdlib-python MPLBACKEND=Agg /tmp/pbd-venv/bin/python \
        tests/reference/pbdlib/make_reference.py > crates/mp-tpgmm/tests/data/pbdlib_reference.rs

`--time` instead prints (to stderr) how long pbdlib takes on issue 5's workload: 4 demonstrations
of 200 samples of this case, P = 2, K = 3, exactly 100 EM iterations, 4 reproductions of 200
steps (medians of 11 runs, wall-clock and CPU time of the process; run it with
OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 to compare with one Rust thread).

Run with Python 3.11.7, numpy 2.4.6, scipy 1.17.1, matplotlib 3.11.2, termcolor 3.4.0.

What pbdlib calls a TP-GMM (notebook "pbdlib - Multiple coordinate systems.ipynb"): every
sample projected into each frame, the frames' coordinates concatenated, and one GMM fitted to
the concatenation with block-diagonal covariances (one block per frame), so the E-step
multiplies the per-frame densities. Reproduction: per frame the marginal GMM moved by the new
frame (`lintrans`), the component-wise product of the frames (`*`), then GMR on time
(`condition`, Model.condition in pbdlib/model.py:266-317: the exact mixture covariance
via gaussian_moment_matching, pbdlib/utils/gaussian_utils.py:3-37).

The case (rebuilt exactly in crates/mp-tpgmm/src/tests_pbdlib.rs, no shared RNG): five
planar demonstrations [t, x, y] of different lengths (40, 46, 52, 58, 64 samples,
t = i / (n - 1)), each a cubic Hermite path from a start frame to an end frame (tangents along
each frame's x-axis, of length |end - start|; mp_tpgmm::synthetic::PlanarTask::path) plus a
deterministic wobble (0.01 sin(7t + m), 0.01 cos(5t + 2m)); frames given in closed form per
demonstration m. K = 3.

Settings (the `pbdlib` preset of mp-tpgmm, TpGmmParams::pbdlib()):
  - init: GMM.init_hmm_kbins (pbdlib/gmm.py:374-424): each demonstration split into K runs of
    samples at round(linspace(0, n, K + 1)) (gmm.py:393), per bin mean and np.cov (unbiased)
    + reg * I (gmm.py:409, 415), priors = bin counts (gmm.py:408, 424); reg = 1e-5.
    Python 3 note: gmm.py:393 builds `map(...)`, an iterator in Python 3 that gmm.py:403
    indexes; the script shadows `map` in pbdlib.gmm's namespace with a list-returning one
    (behaviour of Python 2, for which the code was written). The cross-frame blocks are then
    zeroed with pbdlib's own Model.dep_mask (model.py:187-202).
  - EM: GMM.em (gmm.py:275-371) with no_init=True, dep_mask = the frame blocks (applied after
    the regularisation, gmm.py:344-350), reg = 1e-5 * I given as an ndarray (a float `reg` is
    read as a standard deviation and squared, model.py:82-83), maxiter = 500,
    minstepsize = 1e-5 (its default, gmm.py:275), nb_min_steps = 5 (hard-coded, gmm.py:300):
    stop after the M-step of 0-based iteration `it > 5` when LL[it] - LL[it - 1] < 1e-5
    (gmm.py:358-361), LL = mean log-likelihood per sample before that iteration's M-step.
"""

import builtins
import contextlib
import io
import os
import re
import sys
import types

import numpy as np
from scipy.special import logsumexp


def import_pbdlib():
    """Imports pbdlib with its optional imports stubbed (none is used by GMM/EM/GMR here)."""
    stubs = {
        "dtw": {"dtw": None},  # pbdlib/utils/utils.py (dynamic time warping)
        "gui": {},  # pbdlib/__init__.py (Tk demo recorder)
        "IPython": {},
        "IPython.display": {"display": None, "Markdown": None, "Latex": None},  # jupyter_utils
        "sklearn": {},  # pbdlib/gmr.py (the scikit-learn based GMR class, unused)
        "sklearn.mixture": {},
    }
    for name, attrs in stubs.items():
        m = types.ModuleType(name)
        for k, v in attrs.items():
            setattr(m, k, v)
        sys.modules[name] = m
    sys.modules["sklearn"].mixture = sys.modules["sklearn.mixture"]
    sys.path.insert(0, os.environ.get("PBDLIB", "/tmp/pbdlib-python"))
    import pbdlib
    import pbdlib.gmm

    # gmm.py:393 indexes the result of map(): Python 2 semantics
    pbdlib.gmm.map = lambda f, xs: list(builtins.map(f, xs))
    return pbdlib


K = 3
REG = 1e-5
MAX_ITER = 500
TOL = 1e-5
LENGTHS = [40, 46, 52, 58, 64]
# the two new frame pairs for reproduction: (start x, y, angle), (end x, y, angle)
NEW_TASKS = [
    ((0.1, -0.1, 0.3), (1.2, 0.3, -0.2)),
    ((-0.2, 0.2, -0.5), (0.8, 0.8, 0.6)),
]
N_STEPS = 21


def task(m):
    """Start and end frames of demonstration m: ((x, y, angle), (x, y, angle))."""
    start = (0.2 * np.cos(1.3 * m), 0.2 * np.sin(1.3 * m), 0.5 * np.sin(0.9 * m + 0.3))
    end = (1.0 + 0.15 * np.cos(2.1 * m + 0.5), 0.5 + 0.15 * np.sin(2.1 * m + 0.5),
           0.4 * np.cos(1.7 * m))
    return start, end


def path(start, end, t):
    """mp_tpgmm::synthetic::PlanarTask::path: the cubic Hermite curve."""
    p0, p1 = np.array(start[:2]), np.array(end[:2])
    length = np.sqrt((p1[0] - p0[0]) ** 2 + (p1[1] - p0[1]) ** 2)
    t0 = length * np.array([np.cos(start[2]), np.sin(start[2])])
    t1 = length * np.array([np.cos(end[2]), np.sin(end[2])])
    t2, t3 = t * t, t * t * t
    h00 = 2.0 * t3 - 3.0 * t2 + 1.0
    h10 = t3 - 2.0 * t2 + t
    h01 = -2.0 * t3 + 3.0 * t2
    h11 = t3 - t2
    return h00 * p0 + h10 * t0 + h01 * p1 + h11 * t1


def frame(x, y, angle):
    """mp_tpgmm::Frame::planar: A = blockdiag(1, R(angle)), b = [0, x, y]."""
    c, s = np.cos(angle), np.sin(angle)
    a = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return a, np.array([0.0, x, y])


def demo(m):
    n = LENGTHS[m]
    start, end = task(m)
    rows = []
    for i in range(n):
        t = i / (n - 1)
        p = path(start, end, t)
        rows.append([t, p[0] + 0.01 * np.sin(7.0 * t + m), p[1] + 0.01 * np.cos(5.0 * t + 2.0 * m)])
    return np.array(rows), [frame(*start), frame(*end)]


def rust_array(name, values, per_line=4):
    flat = [float(v) for v in np.ravel(values)]
    body = ",\n".join(
        "    " + ", ".join(repr(v) for v in flat[i:i + per_line])
        for i in range(0, len(flat), per_line))
    return f"pub const {name}: [f64; {len(flat)}] = [\n{body},\n];\n"


def fit(pbd, demos_aug, max_iter, tol):
    """pbdlib's TP-GMM fit (k-bins init, block-diagonal EM); returns (gmm, EM stdout)."""
    data = np.concatenate(demos_aug, axis=0)
    d = demos_aug[0].shape[1] // 2
    blocks = [slice(0, d), slice(d, 2 * d)]
    gmm = pbd.GMM(nb_states=K, nb_dim=2 * d)
    gmm.init_hmm_kbins(demos_aug, reg=REG)
    gmm.dep_mask(blocks)
    init_mu = gmm.mu.copy()
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        gmm.em(data, reg=REG * np.eye(2 * d), maxiter=max_iter, minstepsize=tol,
               dep_mask=gmm.get_dep_mask(blocks), no_init=True, verbose=True)
    return gmm, init_mu, out.getvalue()


def reproduce(gmm, start, end, times):
    """pbdlib's TP-GMM reproduction: lintrans per frame, product, GMR on time."""
    (a1, b1), (a2, b2) = frame(*start), frame(*end)
    mod1 = gmm.marginal_model(slice(0, 3)).lintrans(a1, b1)
    mod2 = gmm.marginal_model(slice(3, 6)).lintrans(a2, b2)
    return (mod1 * mod2).condition(times[:, None], slice(0, 1), slice(1, 3))


def project(x, frames):
    """Local coordinates A^-1 (x - b) per frame, concatenated: [t, x1, y1, t, x2, y2]."""
    return np.concatenate([np.linalg.solve(a, (x - b).T).T for a, b in frames], axis=1)


def time_issue5(pbd):
    import time
    global LENGTHS
    LENGTHS = [200] * 4
    demos_aug = [project(*demo(m)) for m in range(4)]
    times = np.linspace(0.0, 1.0, 200)
    tasks = NEW_TASKS + [((0.0, 0.0, 0.0), (1.0, 0.5, 0.0)), ((0.1, 0.1, 0.2), (0.9, 0.6, 0.1))]
    runs = []
    for _ in range(11):
        t0, c0 = time.perf_counter(), time.process_time()
        gmm, _, log = fit(pbd, demos_aug, 100, -np.inf)  # never converges: 100 iterations
        t1, c1 = time.perf_counter(), time.process_time()
        for start, end in tasks:
            reproduce(gmm, start, end, times)
        t2, c2 = time.perf_counter(), time.process_time()
        assert "Converged" not in log
        runs.append((t1 - t0, t2 - t1, c1 - c0, c2 - c1))
    med = [1e3 * float(np.median([r[i] for r in runs])) for i in range(4)]
    print(f"pbdlib-python 4124b95, numpy {np.__version__} (medians of 11, ms): fit with 100 EM "
          f"iterations {med[0]:.1f} wall / {med[2]:.1f} cpu, 4 reproductions {med[1]:.1f} wall / "
          f"{med[3]:.1f} cpu", file=sys.stderr)


def main():
    pbd = import_pbdlib()
    if "--time" in sys.argv[1:]:
        time_issue5(pbd)
        return
    demos_aug = [project(*demo(m)) for m in range(len(LENGTHS))]
    data = np.concatenate(demos_aug, axis=0)
    gmm, init_mu, log = fit(pbd, demos_aug, MAX_ITER, TOL)
    found = re.search(r"Converged after (\d+) iterations", log)
    n_iter = int(found.group(1)) + 1 if found else MAX_ITER  # pbdlib prints the 0-based index

    # mean log-likelihood per sample of the fitted model (pbdlib's own density)
    log_p = np.array([np.log(gmm.priors[k]) + pbd.multi_variate_normal(
        data, gmm.mu[k], gmm.sigma[k], log=True) for k in range(K)])
    mean_ll = float(np.mean(logsumexp(log_p, axis=0)))

    times = np.linspace(0.0, 1.0, N_STEPS)
    repro = [reproduce(gmm, start, end, times) for start, end in NEW_TASKS]

    print("// Generated by tests/reference/pbdlib/make_reference.py with pbdlib-python 4124b95")
    print(f"// (numpy {np.__version__}); do not edit. EM converged: {bool(found)}.")
    print()
    print("/// EM iterations pbdlib ran.")
    print(f"pub const N_ITER: usize = {n_iter};")
    print("/// Mean log-likelihood per sample of the fitted model.")
    print(f"pub const MEAN_LOG_LIKELIHOOD: f64 = {mean_ll!r};")
    print("/// Initial (k-bins) means, component-major, then frame, then [t, x, y].")
    print(rust_array("INIT_MEANS", init_mu))
    print("/// Fitted priors.")
    print(rust_array("PRIORS", gmm.priors))
    print("/// Fitted means, component-major, then frame, then [t, x, y].")
    print(rust_array("MEANS", gmm.mu))
    print(f"/// Reproduced means [x, y] at {N_STEPS} steps of t in [0, 1], first frame pair.")
    print(rust_array("REPRO_0", repro[0][0]))
    print("/// Reproduced covariances (2 x 2, row-major) at the same steps, first frame pair.")
    print(rust_array("REPRO_COV_0", repro[0][1]))
    print(f"/// Reproduced means [x, y] at {N_STEPS} steps of t in [0, 1], second frame pair.")
    print(rust_array("REPRO_1", repro[1][0]))
    print("/// Reproduced covariances (2 x 2, row-major) at the same steps, second frame pair.")
    print(rust_array("REPRO_COV_1", repro[1][1]), end="")


if __name__ == "__main__":
    main()
