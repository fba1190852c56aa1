//! Writes the small example library shipped in `assets/example/` (deterministic, no RNG):
//! three datasets of four right-arm picking demonstrations each, in the YuMi base frame.
//!
//! Run from the repository root: `cargo run -p mpfuse --example make_example_library`.
//!
//! Every demonstration moves the TCP from a fixed start above the table, (0.25, −0.20, 0.12) m,
//! to a pick point on a plane 8 cm above the table (z = −0.02 m in `yumi_body`), along a
//! minimum-jerk profile with a dataset-specific sideways bow and a lift in the middle, plus a
//! small deterministic wobble (±1 mm) standing in for demonstration noise. The TCP orientation
//! (`qw, qx, qy, qz`, as a lead-through recording writes it) starts pointing down, tilts on the
//! way about the tool's −y axis by up to `TILT_PER_M` × the move's length (≈ 6–12°) and arrives
//! turned to the pick frame's yaw, with a ±0.2° deterministic wobble; every other demonstration
//! is written with the opposite quaternion sign (the same rotations), as recorders do. The task
//! parameters are the pick frame `[x, y, cos yaw, sin yaw]`; the two TP-GMM frames are the start
//! frame and the pick frame. Each dataset covers its own region of task space.

use std::fmt::Write as _;
use std::path::Path;

const START: [f64; 3] = [0.25, -0.20, 0.12];
const PICK_Z: f64 = -0.02;
const N_SAMPLES: usize = 30;
/// Largest tilt on the way per metre of move (rad/m).
const TILT_PER_M: f64 = 1.0;

struct DatasetDef {
    name: &'static str,
    /// Pick points (x, y) and yaw (rad) of the four demonstrations.
    goals: [(f64, f64, f64); 4],
    /// Sideways bow of the path (m), perpendicular to start → goal.
    bow: f64,
    /// Extra lift in the middle of the path (m).
    lift: f64,
}

const DATASETS: [DatasetDef; 3] = [
    DatasetDef {
        name: "near",
        goals: [
            (0.30, -0.30, 0.0),
            (0.34, -0.30, 0.2),
            (0.30, -0.26, -0.2),
            (0.34, -0.26, 0.1),
        ],
        bow: 0.02,
        lift: 0.03,
    },
    DatasetDef {
        name: "far",
        goals: [
            (0.42, -0.30, 0.1),
            (0.46, -0.30, -0.1),
            (0.42, -0.26, 0.3),
            (0.46, -0.26, 0.0),
        ],
        bow: -0.02,
        lift: 0.05,
    },
    DatasetDef {
        name: "inner",
        goals: [
            (0.36, -0.16, -0.1),
            (0.40, -0.16, 0.2),
            (0.36, -0.12, 0.0),
            (0.40, -0.12, -0.3),
        ],
        bow: 0.03,
        lift: 0.04,
    },
];

fn min_jerk(s: f64) -> f64 {
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// Hamilton product `a b` of `[w, x, y, z]` quaternions.
fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// The rotation by `angle` about the unit `axis`.
fn axis_angle(axis: [f64; 3], angle: f64) -> [f64; 4] {
    let (s, c) = (0.5 * angle).sin_cos();
    [c, s * axis[0], s * axis[1], s * axis[2]]
}

fn demo_csv(goal: (f64, f64, f64), def: &DatasetDef, seed: f64) -> String {
    let (gx, gy, yaw) = goal;
    let (dx, dy) = (gx - START[0], gy - START[1]);
    let len = (dx * dx + dy * dy).sqrt();
    let (nx, ny) = (-dy / len, dx / len);
    // Every other demonstration with the opposite sign.
    let sign = if seed as usize % 2 == 1 { -1.0 } else { 1.0 };
    let mut out = String::from("t,x,y,z,qw,qx,qy,qz\n");
    for i in 0..N_SAMPLES {
        let t = i as f64 / (N_SAMPLES - 1) as f64;
        let s = min_jerk(t);
        let bump = (std::f64::consts::PI * t).sin();
        let wobble = |k: f64| 0.001 * (37.0 * t * k + seed * 1.7 + k).sin() * bump;
        let x = START[0] + dx * s + def.bow * bump * nx + wobble(1.0);
        let y = START[1] + dy * s + def.bow * bump * ny + wobble(2.0);
        let z = START[2] + (PICK_Z - START[2]) * s + def.lift * bump + wobble(3.0);
        // Gripper down (180° about x), turned by the yaw so far, tilted about the tool's −y
        // (the other sense brings the right arm's links 2 and 4 within a millimetre of each
        // other on the inner picks: `mpfuse check` calls that a collision).
        let tilt = TILT_PER_M * len * bump;
        let down = [0.0, 1.0, 0.0, 0.0];
        let q = qmul(
            qmul(axis_angle([0.0, 0.0, 1.0], yaw * s), down),
            axis_angle([0.0, -1.0, 0.0], tilt),
        );
        let w = 0.2f64.to_radians() * (23.0 * t + seed).sin() * bump;
        let q = qmul(q, axis_angle([1.0, 0.0, 0.0], w));
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        let q = q.map(|v| sign * v / n + 0.0);
        let _ = writeln!(
            out,
            "{t:.6},{x:.6},{y:.6},{z:.6},{:.9},{:.9},{:.9},{:.9}",
            q[0], q[1], q[2], q[3]
        );
    }
    out
}

fn main() -> std::io::Result<()> {
    let root = Path::new("assets/example");
    let mut toml = String::from(
        "# mpfuse example library: generated by `cargo run -p mpfuse --example make_example_library`.\n\
         # Right-arm picking in the YuMi base frame (yumi_body, metres); see README.md.\n\
         format = 1\n\
         name = \"example-picking\"\n\
         task_names = [\"x\", \"y\", \"cos_yaw\", \"sin_yaw\"]\n\
         task_yaw = [2, 3]\n\
         task_frame = { position = [0, 1], yaw = [2, 3] }\n",
    );
    for (d, def) in DATASETS.iter().enumerate() {
        std::fs::create_dir_all(root.join(def.name))?;
        let _ = write!(toml, "\n[[datasets]]\nname = \"{}\"\n", def.name);
        for (j, &goal) in def.goals.iter().enumerate() {
            let file = format!("{}/demo-{}.csv", def.name, j + 1);
            std::fs::write(root.join(&file), demo_csv(goal, def, (d * 4 + j) as f64))?;
            let (gx, gy, yaw) = goal;
            let _ = write!(
                toml,
                "\n[[datasets.demos]]\nfile = \"{file}\"\ntask = [{gx}, {gy}, {:.6}, {:.6}]\nframes = [\n  \
                 {{ position = [{}, {}, {}] }},\n  {{ position = [{gx}, {gy}, {PICK_Z}], yaw = {yaw} }},\n]\n",
                yaw.cos(),
                yaw.sin(),
                START[0],
                START[1],
                START[2],
            );
        }
    }
    std::fs::write(root.join("library.toml"), toml)?;
    println!("wrote {}", root.display());
    Ok(())
}
