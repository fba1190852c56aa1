"""The GIL is released while Rust works: the main thread keeps running during a fit."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import mpfuse
from conftest import quadratic_demo


def longest_stall(work) -> tuple[float, float]:
    """Runs `work` in a thread while the main thread keeps stamping the clock; returns the longest
    gap between two of the main thread's stamps while the work ran, and the work's duration.

    With the GIL held by Rust for the whole call the main thread stalls for about that long;
    with the GIL released it only waits for the worker's short Python parts (the interpreter
    switches threads every 5 ms)."""
    span: dict[str, float] = {}
    ready = threading.Event()

    def worker() -> None:
        ready.set()
        span["start"] = time.perf_counter()
        work()
        span["end"] = time.perf_counter()

    t = threading.Thread(target=worker)
    stamps = []
    t.start()
    ready.wait()
    while t.is_alive():
        stamps.append(time.perf_counter())
    t.join()
    s = np.array([v for v in stamps if span["start"] <= v <= span["end"]] + [span["end"]])
    gaps = np.diff(np.concatenate([[span["start"]], s]))
    return float(gaps.max()), span["end"] - span["start"]


@pytest.mark.filterwarnings("ignore::mpfuse.ConvergenceWarning")
def test_em_releases_the_gil() -> None:
    x = np.random.default_rng(0).normal(size=(200_000, 3))
    stall, dt = longest_stall(lambda: mpfuse.GaussianMixture(4, max_iter=60, tol=0.0).fit(x))
    assert dt > 0.2, f"the fit took only {dt:.3f} s: too short to tell"
    assert stall < 0.5 * dt, f"main thread stalled {stall:.3f} s of a {dt:.3f} s fit"


def test_library_training_releases_the_gil() -> None:
    sets = [
        mpfuse.Dataset(
            f"s{k}", [(quadratic_demo(q + k, n=3000), [q + k]) for q in (0.0, 0.2, 0.4, 0.6, 0.8)]
        )
        for k in range(40)
    ]
    stall, dt = longest_stall(lambda: mpfuse.Library.train(sets, n_components=5))
    assert dt > 0.2, f"training took only {dt:.3f} s: too short to tell"
    assert stall < 0.5 * dt, f"main thread stalled {stall:.3f} s of {dt:.3f} s of training"
