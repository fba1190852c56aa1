"""Reference numbers for `crates/mp-promp/tests/xcheck.rs`.

Runs outside CI, with movement-primitives 0.9.1, gmr 2.0.3 and numpy:

    python3 -m venv /tmp/promp-venv
    /tmp/promp-venv/bin/pip install movement-primitives==0.9.1 gmr==2.0.3 numpy scipy
    /tmp/promp-venv/bin/python crates/mp-promp/xcheck/contextual_promp.py > /tmp/xcheck_consts.rs

and paste the printed constants into `tests/xcheck.rs`. The data are closed-form (no RNG); the
Rust test regenerates them with the same formulas (`demo` there).

Recipe (movement_primitives' `test/test_contextual_promps.py`, with one mixture component):
per-demonstration weights by `ProMP.weights` (ridge, lmbda = 1e-12), one joint Gaussian over
[context, weights] by `gmr.GMM(n_components=1).from_samples`, conditioned on the context with
`GMM.condition(...).to_mvn()`, then `ProMP.from_weight_distribution`.
"""
import numpy as np
from gmr import GMM
import movement_primitives
from movement_primitives.promp import ProMP

assert movement_primitives.__version__ == "0.9.1"

N_DEMOS = 5
N_STEPS = 30
N_DIMS = 2
N_WEIGHTS_PER_DIM = 8
PHASES = np.array([0.0, 0.1, 0.37, 0.5, 0.81, 1.0])  # max must be 1: ProMP divides T by max(T)
VIA_PHASE = 0.4
VIA_Y = np.array([1.0, -0.5])  # about half a standard deviation from the mean at VIA_PHASE
VIA_COV = 1e-4 * np.eye(2)
NEW_CONTEXT = 0.6
TRAIN_CONTEXT_IDX = 3


def demo(i):
    """Demonstration i: (context, times, positions), rows [t, x1, x2]."""
    c = i / (N_DEMOS - 1)
    t0 = 0.1 * i
    duration = 1.0 + 0.5 * c + 0.05 * np.sin(3.0 * i)
    s = np.arange(N_STEPS) / (N_STEPS - 1)
    t = t0 + duration * s
    x1 = np.sin((0.5 + c) * np.pi * s) + 0.1 * c + 0.02 * np.cos(5.0 * i * s)
    x2 = 0.5 + (1.0 + 0.3 * c) * np.cos(2.0 * np.pi * s) + 0.05 * np.sin(7.0 * s + i)
    return c, t, np.column_stack((x1, x2))


def blocks(promp, T):
    """Per-phase n_dims x n_dims blocks of ProMP.cov_trajectory (index = dim * n_steps + step)."""
    C = promp.cov_trajectory(T.copy())
    n = len(T)
    return [C[np.ix_([k, n + k], [k, n + k])] for k in range(n)]


def emit(name, a):
    a = np.asarray(a, dtype=float).ravel()
    body = ", ".join("%.17e" % v for v in a)
    print("pub const %s: [f64; %d] = [%s];" % (name, a.size, body))


contexts, weights, durations = [], [], []
promp = ProMP(n_dims=N_DIMS, n_weights_per_dim=N_WEIGHTS_PER_DIM)
for i in range(N_DEMOS):
    c, t, Y = demo(i)
    T = t - t[0]  # ProMP assumes T[0] == 0 and divides by max(T) (in place!)
    w = promp.weights(T.copy(), Y)
    contexts.append(c)
    weights.append(w)
    durations.append(t[-1] - t[0])
contexts = np.array(contexts)
weights = np.array(weights)
durations = np.array(durations)

# Plain ProMP: mean and ML covariance of the weights, i.e. the one-component GMM's marginal.
gmm_w = GMM(n_components=1, random_state=np.random.RandomState(0)).from_samples(weights)
w_mean, w_cov = gmm_w.means[0], gmm_w.covariances[0]
assert np.allclose(w_mean, weights.mean(axis=0), rtol=1e-14, atol=1e-14)
assert np.allclose(w_cov, np.cov(weights, rowvar=False, bias=True), rtol=1e-12, atol=1e-14)
promp.from_weight_distribution(w_mean, w_cov)

emit("DEMO0_WEIGHTS", weights[0])
emit("WEIGHT_MEAN", w_mean)
emit("WEIGHT_COV", w_cov)  # row-major, 16 x 16
emit("MEAN_TRAJ", promp.mean_trajectory(PHASES.copy()))  # row-major (phase, dim)
emit("COV_TRAJ", blocks(promp, PHASES))  # per phase a row-major 2 x 2 block
emit("VAR_TRAJ", promp.var_trajectory(PHASES.copy()))

cond = promp.condition_position(VIA_Y, y_cov=VIA_COV, t=VIA_PHASE, t_max=1.0)
emit("VIA_WEIGHT_MEAN", cond.weight_mean)
emit("VIA_MEAN_TRAJ", cond.mean_trajectory(PHASES.copy()))
emit("VIA_COV_TRAJ", blocks(cond, PHASES))

# Contextual ProMP: one joint Gaussian over [context, weights].
X = np.hstack((contexts[:, np.newaxis], weights))
gmm = GMM(n_components=1, random_state=np.random.RandomState(0)).from_samples(X)
# One EM step of one component is the sample mean and the ML covariance (divide by n, up to
# gmr's "+ 10 eps" in the denominator); the second E-step gives R == 1 again and stops.
assert np.allclose(gmm.means[0], X.mean(axis=0), rtol=1e-14, atol=1e-14)
assert np.allclose(gmm.covariances[0], np.cov(X, rowvar=False, bias=True), rtol=1e-12, atol=1e-14)
for name, ctx in (("NEW", NEW_CONTEXT), ("TRAIN", contexts[TRAIN_CONTEXT_IDX])):
    cmvn = gmm.condition([0], [ctx]).to_mvn()
    cpromp = ProMP(n_dims=N_DIMS, n_weights_per_dim=N_WEIGHTS_PER_DIM)
    cpromp.from_weight_distribution(cmvn.mean, cmvn.covariance)
    emit("CTX_%s_WEIGHT_MEAN" % name, cmvn.mean)
    emit("CTX_%s_WEIGHT_COV_DIAG" % name, np.diag(cmvn.covariance))
    emit("CTX_%s_MEAN_TRAJ" % name, cpromp.mean_trajectory(PHASES.copy()))
    emit("CTX_%s_COV_TRAJ" % name, blocks(cpromp, PHASES))

# Our extension (learn_duration): the duration appended after the weights in the same Gaussian.
Xd = np.hstack((X, durations[:, np.newaxis]))
gmm_d = GMM(n_components=1, random_state=np.random.RandomState(0)).from_samples(Xd)
cd = gmm_d.condition([0], [NEW_CONTEXT]).to_mvn()
emit("CTX_NEW_DURATION", [cd.mean[-1], cd.covariance[-1, -1]])
