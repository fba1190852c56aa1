"""mpfuse: learn assembly movements from a few demonstrations and generalise them to new task
frames — Gaussian mixtures (EM + GMR) per demonstration, one Gaussian-process expert per
dataset mapping task parameters to GMM parameters, fused by a Bayesian committee machine;
the TP-GMM baseline; ABB YuMi kinematics and feasibility checks. The numerics run in Rust (the
``mpfuse`` crate) with the GIL released; arrays go in and out as numpy arrays.

Classes: :class:`GaussianMixture`, :class:`GaussianProcess`, :class:`Library` (with
:class:`Dataset`, :class:`Demonstration`, :class:`Prediction`, :class:`ShardedLibrary`), :class:`TpGmm` (with
:class:`Frame`), :class:`Yumi`. Errors: :class:`MpfuseError` (a ``ValueError``) and its
subclasses :class:`InputError`, :class:`ModelFileError`, :class:`NotConvergedError`,
:class:`NumericalError`, :class:`InternalError`.
"""

from ._native import (
    InputError,
    InternalError,
    ModelFileError,
    MpfuseError,
    NotConvergedError,
    NumericalError,
    __version__,
)
from .frames import Frame
from .gaussian_process import GaussianProcess
from .library import (
    FUSION_RULES,
    Band,
    Competence,
    Dataset,
    Demonstration,
    ExpertPrediction,
    Library,
    NearestDataset,
    Prediction,
    ShardedLibrary,
    evaluate,
)
from .mixture import ConvergenceWarning, GaussianMixture, NotFittedError
from .tpgmm import Reproduction, TpGmm
from .yumi import FeasibilityReport, IkResult, Yumi

__all__ = [
    "Band",
    "Competence",
    "ConvergenceWarning",
    "Dataset",
    "Demonstration",
    "ExpertPrediction",
    "FUSION_RULES",
    "FeasibilityReport",
    "Frame",
    "GaussianMixture",
    "GaussianProcess",
    "IkResult",
    "InputError",
    "InternalError",
    "Library",
    "ModelFileError",
    "NearestDataset",
    "MpfuseError",
    "NotConvergedError",
    "NotFittedError",
    "NumericalError",
    "Prediction",
    "Reproduction",
    "ShardedLibrary",
    "TpGmm",
    "Yumi",
    "__version__",
    "evaluate",
]
