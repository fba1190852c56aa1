"""Shared fixtures: the repository's example library and the CLI binary."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[3]
EXAMPLE = REPO / "assets" / "example" / "library.toml"


@pytest.fixture(scope="session")
def example_manifest() -> Path:
    assert EXAMPLE.is_file(), f"example library missing: {EXAMPLE}"
    return EXAMPLE


@pytest.fixture(scope="session")
def cli() -> str:
    """The `mpfuse` binary: $MPFUSE_CLI, else `mpfuse` on PATH, else target/debug/mpfuse.

    Missing in CI (CI=true) is a failure, not a skip: the cross-language tests must run there.
    """
    candidates = [os.environ.get("MPFUSE_CLI"), shutil.which("mpfuse"), str(REPO / "target" / "debug" / "mpfuse")]
    for c in candidates:
        if c and Path(c).is_file() and os.access(c, os.X_OK):
            return c
    msg = "the mpfuse CLI binary was not found (set MPFUSE_CLI=path/to/mpfuse)"
    if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
        pytest.fail(msg)
    pytest.skip(msg)


def quadratic_demo(q: float, n: int = 20, noise: float = 0.01) -> np.ndarray:
    """A demonstration [t, x, y] whose end point's y is q (the README's example)."""
    t = np.linspace(0.0, 1.0, n)
    return np.column_stack([t, t, q * t * t + noise * np.sin(7.0 * t)])
