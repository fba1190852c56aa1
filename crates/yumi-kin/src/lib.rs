//! ABB YuMi (IRB 14000) kinematics, reachability and collision checks from its URDF.
//!
//! A retrieved trajectory (paper Sect. 5.2: rivet and nutplate picking) is only useful if the
//! arm can follow it. This crate answers: can the right (or left) arm reach every waypoint,
//! within joint limits, without hitting itself, the other arm or the work cell?
//!
//! - [`KinTree`] loads any URDF (urdf-rs) into a kinematic tree: FK of every link, serial
//!   chains ([`SerialChain`], FK + geometric Jacobian), limits, typed errors.
//! - [`Yumi`] wraps our model `assets/yumi/yumi.urdf` (numbers from the OrebroUniversity/yumi
//!   description, BSD-2; see that folder's README): joints in ABB axis order 1–7 at the
//!   interface (axis 7 sits between 2 and 3 in the chain), poses of the `tcp_x` (114.2 mm
//!   beyond the flange, ABB tool0) in the base frame `yumi_body` (table top at z = −0.1 m).
//! - IK ([`IkParams`], [`IkSolution`]): Levenberg–Marquardt damped least squares with joint
//!   limits and a nullspace bias toward a preferred posture; warm start ([`IkTracker`]) or
//!   cold with seeded random restarts; never a half-updated state on failure.
//! - Collisions ([`CollisionChecker`]) with parry3d-f64 on primitives (capsules and boxes):
//!   self-collision with an allowed list (adjacency + SRDF pairs), work-cell boxes
//!   ([`Scene`], JSON), signed distances and the closest pair.
//! - [`Yumi::check_trajectory`] → [`FeasibilityReport`] (serde, `Display`).
//!
//! Left out: meshes (collision geometry must be primitives), dynamics, gripper motion (the
//! fingers are their swept envelope), the paper's wrist camera, path planning.
//!
//! Cross-checks: FK against an independent hand-written script and the reference model's q = 0
//! flange positions; IK∘FK round trips (proptest); the q = 0 self-collision of FACTS.md §10;
//! the capsule fast path against parry. Costs (release, loaded 2-core machine,
//! `cargo bench -p mp-bench --bench yumi`): FK of one arm ≈ 0.16 µs (7 quaternion products);
//! one IK iteration ≈ FK + Jacobian + a 6×6 Cholesky, warm IK ≈ 2 µs per waypoint, cold IK
//! ≈ 14 µs median (100 % success on random reachable poses); `check_trajectory` of 200
//! waypoints ≈ 3.5–7.6 ms.

mod chain;
mod check;
mod collision;
mod error;
mod geom;
mod ik;
mod scene;
mod tree;
mod yumi;

pub use chain::{ChainJoint, SerialChain};
pub use check::{
    CheckOptions, FeasibilityReport, JointMargin, LIMIT_WARNING_FRACTION, LIMIT_WARNING_RAD,
    LimitSide, Waypoint, WaypointReport,
};
pub use collision::{AllowedCollisions, Clearance, CollisionChecker};
pub use error::{Result, YumiError};
pub use ik::{IkParams, IkSolution, IkTarget, IkWorkspace};
pub use scene::{DEFAULT_CELL_JSON, SCENE_FRAME, Scene, SceneBox};
pub use tree::{CollisionGeometry, Geometry, Joint, JointKind, KinTree, Link, MAX_MAGNITUDE};
pub use yumi::{
    Arm, ArmJoints, BASE_LINK, CHAIN_INDEX_OF_ABB_AXIS, IkTracker, N_ARM_JOINTS, PARK_RIGHT_DEG,
    PREFERRED_RIGHT_DEG, TCP_OFFSET_M, YUMI_URDF, Yumi, abb_from_chain, chain_from_abb,
    mirror_joints, tcp_pointing_down,
};
