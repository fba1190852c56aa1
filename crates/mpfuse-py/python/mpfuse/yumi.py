"""ABB YuMi (IRB 14000) kinematics and trajectory feasibility checks."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence, Union

import numpy as np

from . import _native
from ._util import as_1d, as_2d


@dataclass
class IkResult:
    """An IK solution: joints (radians, ABB axis order 1-7) and residuals."""

    joints: np.ndarray
    converged: bool
    position_error: float
    rotation_error: float
    n_iter: int
    restarts: int


@dataclass
class FeasibilityReport:
    """Whether an arm can follow a trajectory: IK per waypoint within joint limits, joint
    steps, collisions (self, the other arm parked, the work cell). ``waypoints`` holds the
    per-waypoint details as dicts (``reached``, ``joints``, ``clearance``, ...)."""

    arm: str
    feasible: bool
    n_waypoints: int
    n_reached: int
    n_in_collision: int
    n_cold_restarts: int
    max_position_error_m: float
    max_rotation_error_rad: float
    min_joint_limit_margin_rad: float
    min_manipulability: float
    max_joint_step_rad: float
    max_joint_step_index: int
    joint_step_threshold_rad: float
    scene: str
    other_arm_joints: list[float]
    min_clearance: Optional[Any] = None
    waypoints: list[dict[str, Any]] = field(default_factory=list)

    def __bool__(self) -> bool:
        return self.feasible


class Yumi:
    """The ABB YuMi model (embedded URDF): FK, IK and trajectory checks, joints in radians in
    ABB axis order 1-7, poses of the finger TCP in the base frame ``yumi_body`` (metres)."""

    def __init__(self) -> None:
        self._y = _native.NativeYumi()

    def fk(self, q: Any, arm: str = "right", link: str = "tcp") -> np.ndarray:
        """The 4 × 4 pose of ``link`` (``"tcp"``, ``"flange"`` or a URDF link name)."""
        return self._y.fk(as_1d(q, "q"), arm, link)

    def ik(
        self,
        position: Any,
        quaternion: Optional[Sequence[float]] = None,
        *,
        arm: str = "right",
        seed: Optional[Any] = None,
        must_converge: bool = True,
    ) -> IkResult:
        """IK of the TCP to ``position`` (3 values) or to a 4 × 4 pose, with the orientation
        ``quaternion`` ``[w, x, y, z]`` if given. From ``seed`` (warm) or cold (preferred
        posture, then seeded restarts). Raises :class:`mpfuse.NotConvergedError` if the pose is
        unreachable, unless ``must_converge=False`` (then the best attempt is returned)."""
        p = np.asarray(position, dtype=np.float64)
        if p.shape == (4, 4):
            from_matrix = _quat_of(p[:3, :3])
            p, quaternion = p[:3, 3], (quaternion if quaternion is not None else from_matrix)
        pos = as_1d(p, "position")
        if len(pos) != 3:
            raise _native.InputError(f"position needs 3 values, got {len(pos)}")
        q = None if quaternion is None else as_1d(quaternion, "quaternion")
        if q is not None and len(q) != 4:
            raise _native.InputError(f"quaternion needs 4 values [w, x, y, z], got {len(q)}")
        s = None if seed is None else as_1d(seed, "seed")
        d = self._y.ik(pos, q, arm, s, must_converge)
        return IkResult(**d)

    def check(
        self,
        trajectory: Any,
        arm: str = "right",
        *,
        yaw: float = 0.0,
        orientation: Optional[Sequence[float]] = None,
        position_only: bool = False,
        z: float = 0.0,
        scene: Union[None, str, Path] = None,
        check_collisions: bool = True,
    ) -> FeasibilityReport:
        """Checks that ``arm`` can follow ``trajectory``: an (n, 2|3) array of TCP positions in
        metres, or a prediction/reproduction (its ``mean``). 2-D points lie in the plane ``z``.
        The tool has the prediction's learned orientation per waypoint (its ``orientation``, if
        any), or ``orientation``: one ``[w, x, y, z]`` or an (n, 4) array, one per waypoint; else
        it points down rotated by ``yaw`` (as ``mpfuse check``); or it is free
        (``position_only``). ``scene``: a work-cell JSON file or string (default: the built-in
        cell)."""
        learned = None
        if orientation is None and not isinstance(trajectory, (np.ndarray, list, tuple)):
            learned = getattr(trajectory, "orientation", None)
        if orientation is not None and np.ndim(orientation) == 2:
            learned, orientation = orientation, None
        pts = trajectory if isinstance(trajectory, (np.ndarray, list, tuple)) else trajectory.mean
        pts = as_2d(pts, "trajectory")
        if pts.shape[1] == 2:
            pts = np.column_stack([pts, np.full(len(pts), float(z))])
        elif pts.shape[1] != 3:
            raise _native.InputError(
                f"trajectory needs 2 or 3 position columns, got {pts.shape[1]}"
            )
        if position_only:
            quat = None
        elif orientation is not None:
            quat = as_1d(orientation, "orientation")
        else:
            quat = list(_native.NativeYumi.quat_from_yaw(float(yaw)))
        scene_json = None
        if scene is not None:
            s = str(scene)
            scene_json = s if s.lstrip().startswith("{") else Path(s).read_text()
        per_waypoint = None
        if learned is not None and not position_only:
            per_waypoint = np.ascontiguousarray(as_2d(learned, "orientation"))
        raw = json.loads(
            self._y.check(
                np.ascontiguousarray(pts), arm, quat, scene_json, check_collisions, per_waypoint
            )
        )
        raw["arm"] = str(raw.get("arm", arm)).lower()
        known = set(FeasibilityReport.__dataclass_fields__)
        return FeasibilityReport(**{k: v for k, v in raw.items() if k in known})

    def limits(self, arm: str = "right") -> tuple[np.ndarray, np.ndarray]:
        """Joint limits ``(lower, upper)``, radians, ABB order."""
        lo, hi = self._y.limits(arm)
        return np.array(lo), np.array(hi)

    def preferred_posture(self, arm: str = "right") -> np.ndarray:
        """The posture IK is biased toward, radians."""
        return np.array(self._y.preferred_posture(arm))


def _quat_of(r: np.ndarray) -> list[float]:
    """Quaternion [w, x, y, z] of a rotation matrix (Shepperd's method)."""
    t = np.trace(r)
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        return [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    i = int(np.argmax(np.diag(r)))
    if i == 0:
        s = 2.0 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        return [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    if i == 1:
        s = 2.0 * np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        return [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
    s = 2.0 * np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
    return [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
