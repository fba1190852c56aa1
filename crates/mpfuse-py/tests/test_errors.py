"""Errors arrive as the right exception types, with the Rust message; panics too."""

from __future__ import annotations

import numpy as np
import pytest

import mpfuse
from mpfuse import _native
from conftest import quadratic_demo


def test_hierarchy() -> None:
    for cls in (
        mpfuse.InputError, mpfuse.ModelFileError, mpfuse.NotConvergedError,
        mpfuse.NumericalError, mpfuse.InternalError,
    ):
        assert issubclass(cls, mpfuse.MpfuseError)
    assert issubclass(mpfuse.MpfuseError, ValueError)
    assert issubclass(mpfuse.NotFittedError, mpfuse.InputError)


def test_bad_data_is_an_input_error() -> None:
    x = np.ones((10, 2))
    x[3, 1] = np.nan
    with pytest.raises(mpfuse.InputError, match=r"non-finite value NaN in data at row 3, column 1"):
        mpfuse.GaussianMixture(2).fit(x)
    with pytest.raises(mpfuse.InputError, match="2 samples for 3 components"):
        mpfuse.GaussianMixture(3).fit(np.eye(2))
    with pytest.raises(mpfuse.InputError, match="init must be"):
        mpfuse.GaussianMixture(2, init="random").fit(np.eye(3))
    with pytest.raises(mpfuse.InputError, match="2-D"):
        mpfuse.GaussianMixture(1).fit(np.arange(5.0))
    with pytest.raises(mpfuse.NotFittedError):
        mpfuse.GaussianMixture(1).score(np.eye(2))
    with pytest.raises(mpfuse.InputError, match="rows"):
        mpfuse.GaussianProcess().fit(np.eye(3), np.ones(4))
    with pytest.raises(mpfuse.InputError, match="kernel must be"):
        mpfuse.GaussianProcess("linear").fit(np.eye(3), np.ones(3))


def test_library_errors() -> None:
    ds = mpfuse.Dataset("one", [(quadratic_demo(0.0), [0.0])])
    with pytest.raises(mpfuse.InputError, match="empty library"):
        mpfuse.Library.train([])
    with pytest.raises(mpfuse.InputError, match="at least 2 are needed"):
        mpfuse.Library.train([ds])
    lib = mpfuse.Library.train(
        [mpfuse.Dataset("a", [(quadratic_demo(q), [q]) for q in (0.0, 0.5, 1.0)])], n_components=2
    )
    with pytest.raises(mpfuse.InputError, match="task vectors of 1"):
        lib.predict([0.1, 0.2])
    with pytest.raises(mpfuse.InputError, match="fusion must be one of"):
        lib.predict([0.1], fusion="median")
    with pytest.raises(mpfuse.InputError, match="communication expert"):
        lib.predict([0.1], fusion="grbcm")
    with pytest.raises(mpfuse.InputError, match="preset must be"):
        mpfuse.Library.train([ds], preset="fast")


def test_model_file_errors(tmp_path) -> None:
    with pytest.raises(mpfuse.ModelFileError, match="missing.mpf"):
        mpfuse.Library.load(tmp_path / "missing.mpf")
    g = mpfuse.GaussianMixture(1).fit(np.random.default_rng(0).normal(size=(50, 2)))
    g.save(tmp_path / "g.mpf")
    with pytest.raises(mpfuse.ModelFileError, match="holds a gmm, expected a library"):
        mpfuse.Library.load(tmp_path / "g.mpf")
    data = (tmp_path / "g.mpf").read_bytes()
    (tmp_path / "cut.mpf").write_bytes(data[: len(data) // 2])
    with pytest.raises(mpfuse.ModelFileError, match="cut.mpf"):
        mpfuse.GaussianMixture.load(tmp_path / "cut.mpf")
    flipped = bytearray(data)
    flipped[-3] ^= 0xFF
    (tmp_path / "flip.mpf").write_bytes(bytes(flipped))
    with pytest.raises(mpfuse.ModelFileError, match="(?i)checksum|crc"):
        mpfuse.GaussianMixture.load(tmp_path / "flip.mpf")
    (tmp_path / "junk.mpf").write_bytes(b"not a model file at all, really not" * 4)
    with pytest.raises(mpfuse.ModelFileError):
        mpfuse.GaussianMixture.load(tmp_path / "junk.mpf")


def test_not_converged_and_numerical() -> None:
    with pytest.raises(mpfuse.NotConvergedError, match="(?i)converge"):
        mpfuse.Yumi().ik([3.0, 0.0, 0.5])  # three metres away
    with pytest.raises(mpfuse.NumericalError, match="singular"):
        mpfuse.GaussianMixture(1, reg_covar=0.0).fit(np.ones((20, 2)))


def test_a_panic_becomes_internal_error() -> None:
    with pytest.raises(mpfuse.InternalError, match="deliberate panic"):
        _native._panic_for_tests()
