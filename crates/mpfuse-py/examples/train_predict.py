"""Notebook-style walk through mpfuse from Python, on the example library in assets/example/.

Run from the repository root after `pip install ./crates/mpfuse-py`:

    python crates/mpfuse-py/examples/train_predict.py

It trains the library (3 datasets of right-arm picking demonstrations), predicts the fused
trajectory for a task frame nobody demonstrated, prints every expert's weight, checks the
trajectory on the YuMi, compares with the TP-GMM baseline and, if matplotlib is installed,
plots the trajectories to example-prediction.png.
"""

from pathlib import Path

import numpy as np

import mpfuse

ROOT = Path(__file__).resolve().parents[3]
MANIFEST = ROOT / "assets" / "example" / "library.toml"

# %% Train: per demonstration a GMM (EM), per dataset a GP expert (task -> GMM parameters).
library = mpfuse.Library.from_manifest(MANIFEST, n_components=3)
print(library)

# %% Predict for a new task frame: [x, y, cos yaw, sin yaw] of the pick frame.
task = [0.38, -0.24, 1.0, 0.0]
pred = library.predict(task, fusion="bcm", steps=50, band=True)
print(f"fused by {pred.rule}; fallbacks: {pred.n_fallback}")
for e in pred.experts:
    print(f"  expert {e.name:>6}: weight {e.weight:.3f}, 95% interval ±{e.interval_95:.3f}")
print("end point", np.round(pred.mean[-1], 4), "±", np.round(np.sqrt(np.diag(pred.cov[-1])), 4))

# %% Can the right arm follow it?
report = mpfuse.Yumi().check(pred, arm="right")
print(f"YuMi right arm: {'feasible' if report.feasible else 'NOT feasible'}, "
      f"{report.n_reached}/{report.n_waypoints} waypoints reached")

# %% The TP-GMM baseline for the same frames (pick frame last, as in the manifest).
tp = mpfuse.TpGmm.from_manifest(MANIFEST)
rep = tp.reproduce([{"position": [0.25, -0.2, 0.12]}, {"position": [0.38, -0.24, -0.02], "yaw": 0.0}], steps=50)
print("TP-GMM end point", np.round(rep.mean[-1], 4))

# %% Save in the CLI's format: `mpfuse predict example.mpf --task ...` reads it.
library.save("example.mpf")

# %% Plot, if matplotlib is there.
try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("matplotlib not installed: no plot")
else:
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(pred.mean[:, 0], pred.mean[:, 1], label="BCM fusion")
    sd = np.sqrt(pred.band.cov[:, 1, 1])
    ax.fill_between(pred.mean[:, 0], pred.mean[:, 1] - 2 * sd, pred.mean[:, 1] + 2 * sd, alpha=0.2,
                    label="±2σ (band)")
    ax.plot(rep.mean[:, 0], rep.mean[:, 1], "--", label="TP-GMM")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend()
    fig.savefig("example-prediction.png", dpi=120)
    print("plot written to example-prediction.png")
