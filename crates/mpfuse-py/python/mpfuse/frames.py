"""Task frames for the TP-GMM baseline: affine maps ``x -> A x + b`` of positions."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence, Union

import numpy as np

from ._native import InputError


@dataclass
class Frame:
    """A task frame: rotation (or any invertible matrix) ``A`` and origin ``b`` of the position
    dimensions (2-D or 3-D); time passes through unchanged.

    Build with ``Frame(A, b)``, :meth:`planar` (origin and yaw) or from a manifest-style dict
    ``{"position": [...], "yaw": ...}`` / ``{"position": ..., "quaternion": [w, x, y, z]}`` /
    ``{"position": ..., "matrix": [[...]]}``.
    """

    A: np.ndarray
    b: np.ndarray

    def __post_init__(self) -> None:
        self.A = np.array(self.A, dtype=np.float64)
        self.b = np.array(self.b, dtype=np.float64).ravel()
        n = len(self.b)
        if n not in (2, 3) or self.A.shape != (n, n):
            raise InputError(
                f"a frame needs b of 2 or 3 values and A of that square size, got A {self.A.shape}, b {self.b.shape}"
            )

    @classmethod
    def planar(cls, position: Sequence[float], yaw: float = 0.0) -> "Frame":
        """A frame at ``position`` (2 or 3 values) rotated by ``yaw`` radians about z."""
        p = np.asarray(position, dtype=np.float64)
        c, s = math.cos(yaw), math.sin(yaw)
        a = np.eye(len(p))
        a[:2, :2] = [[c, -s], [s, c]]
        return cls(a, p)

    def _native(self) -> tuple[list[list[float]], list[float]]:
        return (self.A.tolist(), self.b.tolist())


FrameLike = Union[Frame, Mapping[str, Any], Sequence[Any]]


def _quat_matrix(q: Sequence[float]) -> np.ndarray:
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 1e-12:
        raise InputError("frame quaternion has zero norm")
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def as_frame(f: FrameLike) -> Frame:
    """A :class:`Frame` from a Frame, an ``(A, b)`` pair or a manifest-style dict."""
    if isinstance(f, Frame):
        return f
    if isinstance(f, Mapping):
        p = f.get("position")
        if p is None:
            raise InputError(f"a frame dict needs `position`, got keys {sorted(f)}")
        given = [k for k in ("yaw", "quaternion", "matrix") if k in f]
        if len(given) > 1:
            raise InputError("give at most one of `yaw`, `quaternion`, `matrix`")
        if "matrix" in f:
            return Frame(f["matrix"], p)
        if "quaternion" in f:
            return Frame(_quat_matrix(f["quaternion"]), p)
        return Frame.planar(p, float(f.get("yaw", 0.0)))
    if isinstance(f, (tuple, list)) and len(f) == 2:
        return Frame(f[0], f[1])
    raise InputError(f"a frame is a Frame, (A, b) or a dict with `position`, got {f!r}")
