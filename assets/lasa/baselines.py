"""Issue 20's leads on timing and the start offset, tested on the sanity baseline itself
(outside CI; numpy only). Reads the converted shapes under assets/lasa/ (the 12 the issue
names, nothing else) and scores leave-one-demonstration-out, as the harness does:

    python3 assets/lasa/baselines.py

Rows (mean RMS / path error over the 12 shapes, mm; path error here on a 200-point grid of
the prediction, so it differs from the harness's in the second decimal):
- `average + offset`: the harness's sanity row (average on phase, start offset fading linearly,
  the mean duration on own time): must print the harness's 3.033 and 4.187.
- `DTW structural mean`: each training demo aligned to the mean by dynamic time warping
  (two rounds, DBA-style), the aligned mean replayed on the mean warp (issue 20's "align
  demonstrations in time" lead).
- `learned offset gain`: the fade (1 - s) replaced by a per-phase gain fitted by least squares
  to how the training demos deviate from their mean with their start offsets, shrunk to the
  fade (weight `lam`).
- `durations marginalised`: on own time, the mean over the training durations instead of the
  trajectory at the mean duration (the posterior-mean trajectory under timing uncertainty).
- `own-time average`: the demos averaged on their own time stamps.
"""

import glob
import os

import numpy as np

SHAPES = ["BendedLine", "DoubleBendedLine", "heee", "JShape_2", "Leaf_1", "Leaf_2", "Line",
          "Saeghe", "Sharpc", "Sine", "Snake", "Spoon"]
M = 200
GRID = np.linspace(0.0, 1.0, M)
HERE = os.path.dirname(os.path.abspath(__file__))


def load(shape):
    return [np.loadtxt(f, delimiter=",", skiprows=1)
            for f in sorted(glob.glob(os.path.join(HERE, shape, "demo-*.csv")))]


def on_phase(a, s):
    ph = (a[:, 0] - a[0, 0]) / (a[-1, 0] - a[0, 0])
    return np.stack([np.interp(s, ph, a[:, j]) for j in (1, 2)], 1)


def interp2(s, xs, ys):
    return np.stack([np.interp(s, xs, ys[:, j]) for j in (0, 1)], 1)


def dtw_warp(ref, b):
    """Demo phase matched to each reference sample (monotone), by DTW on Euclidean costs."""
    n = len(ref)
    c = np.sqrt(((ref[:, None, :] - b[None, :, :]) ** 2).sum(-1))
    d = np.full((n + 1, n + 1), np.inf)
    d[0, 0] = 0.0
    for i in range(1, n + 1):
        di, dp, ci = d[i], d[i - 1], c[i - 1]
        for j in range(1, n + 1):
            di[j] = ci[j - 1] + min(dp[j], di[j - 1], dp[j - 1])
    i, j, path = n, n, [(n - 1, n - 1)]
    while i > 1 or j > 1:
        _, i, j = min([(d[i - 1, j - 1], i - 1, j - 1), (d[i - 1, j], i - 1, j),
                       (d[i, j - 1], i, j - 1)], key=lambda t: t[0])
        path.append((i - 1, j - 1))
    w, cnt = np.zeros(n), np.zeros(n)
    for i, j in path:
        w[i] += GRID[j]
        cnt[i] += 1
    return np.maximum.accumulate(w / cnt)


def path_error(p, q):
    d = np.sqrt(((p[:, None, :] - q[None, :, :]) ** 2).sum(-1))
    return 0.5 * (d.min(1).mean() + d.min(0).mean())


def predictor(train, start, method, lam=100.0):
    """The prediction on phase s for a held-out start."""
    r = np.stack([on_phase(a, GRID) for a in train])
    starts = np.stack([a[0, 1:] for a in train])
    off = start - starts.mean(0)
    offs = starts - starts.mean(0)
    fade = 1.0 - GRID
    mean = r.mean(0)
    if method == "avg":
        p = mean + fade[:, None] * off
        return lambda s: interp2(s, GRID, p)
    if method == "gain":
        den = (offs ** 2).sum()
        g_raw = np.einsum("nmd,nd->m", r - mean[None], offs) / den
        g = (den * g_raw + lam * fade) / (den + lam)
        p = mean + g[:, None] * off
        return lambda s: interp2(s, GRID, p)
    # DTW: align the start-corrected demos to their mean, twice.
    rs = r - fade[None, :, None] * offs[:, None, :]
    ref = rs.mean(0)
    for _ in range(2):
        ws = [dtw_warp(ref, x) for x in rs]
        ref = np.stack([interp2(w, GRID, x) for w, x in zip(ws, rs)]).mean(0)
    wbar = np.mean(ws, 0) + np.linspace(0.0, 1e-9, M)

    def f(s):
        return interp2(np.interp(s, wbar, GRID), GRID, ref) + (1.0 - s)[:, None] * off
    return f


def score(method, own, timing="mean", lam=100.0):
    rms, paths = [], []
    for shape in SHAPES:
        demos = load(shape)
        rr, pp = [], []
        for h, test in enumerate(demos):
            train = [d for i, d in enumerate(demos) if i != h]
            f = predictor(train, test[0, 1:], method, lam)
            t = test[:, 0] - test[0, 0]
            durations = np.array([d[-1, 0] - d[0, 0] for d in train])
            if not own:
                def at(tt, f=f, dur=t[-1]):
                    return f(tt / dur)
                grid_t = GRID * t[-1]
            elif timing == "mean":
                def at(tt, f=f, dur=durations.mean()):
                    return f(np.clip(tt / dur, 0.0, 1.0))
                grid_t = np.linspace(0.0, 1.3 * durations.mean(), 260)
            elif timing == "marginal":
                def at(tt, f=f, ds=durations):
                    return np.mean([f(np.clip(tt / dur, 0.0, 1.0)) for dur in ds], 0)
                grid_t = np.linspace(0.0, 1.3 * durations.mean(), 260)
            else:  # the demos averaged on their own time
                starts = np.stack([a[0, 1:] for a in train])
                off = test[0, 1:] - starts.mean(0)

                def at(tt, tr=train, off=off, dm=durations.mean()):
                    avg = np.mean([interp2(tt, d[:, 0] - d[0, 0], d[:, 1:]) for d in tr], 0)
                    return avg + np.clip(1.0 - tt / dm, 0.0, 1.0)[:, None] * off
                grid_t = np.linspace(0.0, 1.3 * durations.mean(), 260)
            rr.append(np.sqrt(((at(t) - test[:, 1:]) ** 2).sum(1).mean()))
            pp.append(path_error(at(grid_t), test[:, 1:]))
        rms.append(np.mean(rr))
        paths.append(np.mean(pp))
    return np.mean(rms), np.mean(paths), rms


def main():
    rows = [("average + offset", "avg", False, "mean", 0), ("average + offset", "avg", True, "mean", 0),
            ("DTW structural mean", "dtw", False, "mean", 0), ("DTW structural mean", "dtw", True, "mean", 0)]
    rows += [(f"learned offset gain, lam {lam:g}", "gain", own, "mean", lam)
             for lam in (0.0, 100.0, 1000.0) for own in (False, True)]
    rows += [("durations marginalised", "avg", True, "marginal", 0),
             ("own-time average", "avg", True, "own", 0)]
    for name, method, own, timing, lam in rows:
        m, p, per = score(method, own, timing, lam)
        print(f"{name:32s} {'own time' if own else 'normalised':10s} {m:.3f} / {p:.3f}   "
              + " ".join(f"{v:.2f}" for v in per), flush=True)


if __name__ == "__main__":
    main()
