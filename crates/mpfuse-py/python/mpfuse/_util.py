"""Array conversion shared by the classes (not part of the public API)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._native import InputError


def as_2d(x: Any, name: str = "X") -> np.ndarray:
    """`x` as a C-contiguous float64 array of 2 dimensions.

    A C-contiguous float64 array is passed through unchanged (the Rust side then reads it in
    place, without a copy); anything else is converted (copied) once here. A 1-D input is an
    error, as in scikit-learn (reshape it with ``x.reshape(-1, 1)`` or ``x.reshape(1, -1)``).
    """
    try:
        a = np.ascontiguousarray(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"{name} must be a 2-D array of numbers: {e}") from None
    if a.ndim != 2:
        raise InputError(
            f"{name} must be a 2-D array (n_samples, n_features), got shape {a.shape}"
        )
    return a


def as_1d(x: Any, name: str) -> list[float]:
    """`x` as a list of floats (1-D)."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"{name} must be a 1-D array of numbers: {e}") from None
    if a.ndim != 1:
        raise InputError(f"{name} must be 1-D, got shape {a.shape}")
    return a.tolist()
