"""Yumi: FK/IK round trips and trajectory checks."""

from __future__ import annotations

import numpy as np
import pytest

import mpfuse


def test_fk_ik_round_trip() -> None:
    y = mpfuse.Yumi()
    q0 = y.preferred_posture("right") + 0.1
    pose = y.fk(q0, "right")
    assert pose.shape == (4, 4)
    np.testing.assert_allclose(pose[3], [0, 0, 0, 1])
    np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-12)
    sol = y.ik(pose, arm="right")
    assert sol.converged and sol.position_error < 1e-4
    back = y.fk(sol.joints, "right")
    np.testing.assert_allclose(back[:3, 3], pose[:3, 3], atol=1e-4)
    np.testing.assert_allclose(back[:3, :3], pose[:3, :3], atol=1e-3)
    lo, hi = y.limits("right")
    assert np.all(sol.joints >= lo) and np.all(sol.joints <= hi)
    # each arm's preferred posture puts its TCP on its own side (right: y < 0)
    assert y.fk(y.preferred_posture("right"), "right")[1, 3] < 0
    assert y.fk(y.preferred_posture("left"), "left")[1, 3] > 0


def test_check_reports_reachable_and_unreachable(example_manifest) -> None:
    y = mpfuse.Yumi()
    lib = mpfuse.Library.from_manifest(example_manifest)
    p = lib.predict([0.38, -0.24, 1.0, 0.0], steps=15)
    r = y.check(p, arm="right")
    assert r.n_waypoints == 15 and len(r.waypoints) == 15
    assert r.n_reached == 15, r
    far = np.array([[0.4, -0.2, 0.1], [3.0, 0.0, 0.1]])
    rf = y.check(far, arm="right", check_collisions=False)
    assert not rf.feasible and rf.n_reached == 1 and not rf.waypoints[1]["reached"]
    with pytest.raises(mpfuse.InputError, match="2 or 3"):
        y.check(np.zeros((3, 4)))


def test_check_solves_every_waypoints_own_orientation(example_manifest) -> None:
    # One orientation per waypoint: the tool pointing down, turning about the vertical by
    # up to 40° along the path; IK solves the full pose at every waypoint. A wrong count or
    # a zero quaternion is an input error.
    y = mpfuse.Yumi()
    lib = mpfuse.Library.from_manifest(example_manifest)
    p = lib.predict([0.38, -0.24, 1.0, 0.0], steps=15)
    turns = np.linspace(0.0, np.radians(40.0), 15)
    # A turn about z after pointing down (180° about x): [0, cos a/2, sin a/2, 0].
    down_turned = np.array([[0.0, np.cos(a / 2), np.sin(a / 2), 0.0] for a in turns])
    r = y.check(p, arm="right", orientation=down_turned)
    assert r.n_reached == 15, r
    assert all(w["rotation_error_rad"] < 1e-3 for w in r.waypoints), r.waypoints[0]
    with pytest.raises(mpfuse.InputError, match="15 × 4"):
        y.check(p, arm="right", orientation=down_turned[:3])
    bad = down_turned.copy()
    bad[4] = 0.0
    with pytest.raises(mpfuse.InputError, match="waypoint 4"):
        y.check(p, arm="right", orientation=bad)
