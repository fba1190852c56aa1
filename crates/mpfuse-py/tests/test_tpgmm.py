"""TpGmm: the baseline adapts to new frames; frame forms, files and pickling."""

from __future__ import annotations

import math
import pickle

import numpy as np

import mpfuse


def planar_demo(start, end, n: int = 60, seed: int = 0) -> tuple[np.ndarray, list]:
    """A noisy straight move [t, x, y] from frame `start` to frame `end` (each (x, y, yaw))."""
    t = np.linspace(0, 1, n)
    s, e = np.array(start[:2]), np.array(end[:2])
    pts = s + np.outer(t, e - s) + np.random.default_rng(seed).normal(0, 0.005, (n, 2))
    frames = [mpfuse.Frame.planar(start[:2], start[2]), {"position": list(end[:2]), "yaw": end[2]}]
    return np.column_stack([t, pts]), frames


def move(x: float, y: float, a: float) -> tuple:
    """A unit-length move along the start frame's heading `a`, ending in the end frame (the
    mp-tpgmm doc example's task)."""
    return (x, y, a), (x + math.cos(a), y + math.sin(a), a)


def demos() -> list:
    tasks = [move(0, 0, 0.0), move(1, 2, 1.0), move(-1, 0.5, 2.0), move(0.5, -1, -1.0)]
    return [planar_demo(a, b, n=100, seed=i) for i, (a, b) in enumerate(tasks)]


def test_reproduction_follows_the_new_frames(tmp_path) -> None:
    tp = mpfuse.TpGmm(3).fit(demos())
    assert tp.n_frames == 2 and tp.weights_.shape == (3,) and tp.converged_
    (sx, sy, a), (ex, ey, _) = move(3.0, 3.0, 2.5)
    rot = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    frames = [mpfuse.Frame.planar([sx, sy], a), (rot, [ex, ey])]
    r = tp.reproduce(frames, times=[0.0, 0.5, 1.0])
    assert r.mean.shape == (3, 2) and r.cov.shape == (3, 2, 2)
    for t, m in zip(r.times, r.mean):
        np.testing.assert_allclose(m, [sx + t * math.cos(a), sy + t * math.sin(a)], atol=0.02)
    full = tp.reproduce(frames, steps=50)
    tp.save(tmp_path / "m.tpgmm")
    back = mpfuse.TpGmm.load(tmp_path / "m.tpgmm")
    np.testing.assert_array_equal(back.reproduce(frames, steps=50).mean, full.mean)
    p = pickle.loads(pickle.dumps(tp))
    np.testing.assert_array_equal(p.reproduce(frames, steps=50).cov, full.cov)


def test_frame_forms_agree() -> None:
    tp = mpfuse.TpGmm(3).fit(mpfuse.Dataset("d", [(s, [0.0], f) for s, f in demos()]))
    yaw = 0.3
    rot = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
    a = tp.reproduce([{"position": [0, 0]}, {"position": [1, 1], "yaw": yaw}], steps=5)
    b = tp.reproduce([([[1, 0], [0, 1]], [0, 0]), mpfuse.Frame(rot, [1, 1])], steps=5)
    np.testing.assert_array_equal(a.mean, b.mean)
