//! Retrieved trajectories: a mean position and covariance per time step, written as CSV, JSON or
//! an ABB RAPID module for the YuMi, and read back from CSV or JSON for `mpfuse check`.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{MpfuseError, Result};

/// A trajectory over time: for each step `t[i]`, a mean position and (optionally) its covariance.
/// Positions are in the demonstrations' units (metres in the YuMi's base frame for `check` and RAPID).
///
/// Build one with [`Trajectory::new`] or [`Trajectory::from_row_major`] (both check shapes,
/// names and finiteness); the fields stay public for reading, and every writer
/// ([`Trajectory::to_csv`], [`rapid_module`]) re-checks them, so an inconsistent value is an
/// error, never a panic or a corrupt file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct Trajectory {
    /// Names of the position coordinates (`["x", "y"]` or `["x", "y", "z"]`).
    pub columns: Vec<String>,
    /// Time of each step.
    pub t: Vec<f64>,
    /// Mean position of each step (`t.len()` rows of `columns.len()` values).
    pub mean: Vec<Vec<f64>>,
    /// Covariance of each step (`d × d`, row-major rows), or empty if unknown.
    #[serde(default)]
    pub covariance: Vec<Vec<Vec<f64>>>,
    /// Tool orientation `[w, x, y, z]` in the base frame taken from the task frame, if known
    /// (JSON only; used by `check` and the RAPID export).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation: Option<[f64; 4]>,
    /// The learned tool orientation per step, unit quaternions `[w, x, y, z]` in the base
    /// frame (empty if the library learned none; then `orientation` applies to every step).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub orientations: Vec<[f64; 4]>,
    /// The learned orientation's angular standard deviation per step, radians (empty if
    /// unknown).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub orientation_std: Vec<f64>,
}

/// CSV columns of a learned orientation: the quaternion, then its angular standard deviation.
pub const ORIENTATION_CSV_COLUMNS: [&str; 5] = ["qw", "qx", "qy", "qz", "angle_std"];

impl Trajectory {
    /// A checked trajectory (see [`Trajectory::validate`]); `covariance` may be empty.
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] naming the first problem.
    pub fn new(
        columns: Vec<String>,
        t: Vec<f64>,
        mean: Vec<Vec<f64>>,
        covariance: Vec<Vec<Vec<f64>>>,
    ) -> Result<Self> {
        let traj = Trajectory {
            columns,
            t,
            mean,
            covariance,
            orientation: None,
            orientations: Vec::new(),
            orientation_std: Vec::new(),
        };
        traj.validate().map_err(|e| MpfuseError::Invalid {
            message: format!("trajectory: {e}"),
        })?;
        Ok(traj)
    }

    /// A checked trajectory from flat row-major buffers: `means` holds `columns.len()` values
    /// per step, `covs` (empty, or) `columns.len()²` values per step, row-major.
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] if a buffer's length does not fit `t.len()` steps of
    /// `columns.len()` positions, or as [`Trajectory::new`].
    pub fn from_row_major(
        columns: Vec<String>,
        t: Vec<f64>,
        means: &[f64],
        covs: &[f64],
    ) -> Result<Self> {
        let (d, n) = (columns.len(), t.len());
        let invalid = |message: String| MpfuseError::Invalid {
            message: format!("trajectory: {message}"),
        };
        if d == 0 {
            return Err(invalid("no position columns".into()));
        }
        if means.len() != n * d {
            return Err(invalid(format!(
                "{} mean values for {n} steps of {d} positions",
                means.len()
            )));
        }
        if !covs.is_empty() && covs.len() != n * d * d {
            return Err(invalid(format!(
                "{} covariance values for {n} steps of {d}×{d}",
                covs.len()
            )));
        }
        let mean = means.chunks(d).map(<[f64]>::to_vec).collect();
        let covariance = covs
            .chunks(d * d)
            .map(|c| c.chunks(d).map(<[f64]>::to_vec).collect())
            .collect();
        Self::new(columns, t, mean, covariance)
    }

    /// Checks shapes, column names (non-empty, distinct, no `,` `"` or line breaks, which
    /// would corrupt the CSV header) and finiteness.
    ///
    /// # Errors
    /// A message describing the first problem.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let d = self.columns.len();
        if d == 0 {
            return Err("no position columns".into());
        }
        check_column_names(&self.columns)?;
        if self.columns.iter().any(|c| c == "t") {
            return Err("a position column is named `t`, the time column's name".into());
        }
        if self.t.is_empty() {
            return Err("no steps".into());
        }
        if self.mean.len() != self.t.len() {
            return Err(format!(
                "{} means for {} time steps",
                self.mean.len(),
                self.t.len()
            ));
        }
        if let Some(i) = self.mean.iter().position(|m| m.len() != d) {
            return Err(format!(
                "step {}: mean has {} values, expected {d}",
                i + 1,
                self.mean[i].len()
            ));
        }
        if !self.covariance.is_empty() {
            if self.covariance.len() != self.t.len() {
                return Err(format!(
                    "{} covariances for {} steps",
                    self.covariance.len(),
                    self.t.len()
                ));
            }
            if let Some(i) = self
                .covariance
                .iter()
                .position(|c| c.len() != d || c.iter().any(|r| r.len() != d))
            {
                return Err(format!("step {}: covariance is not {d}×{d}", i + 1));
            }
        }
        let all = self
            .t
            .iter()
            .chain(self.mean.iter().flatten())
            .chain(self.covariance.iter().flatten().flatten());
        if all
            .chain(self.orientation.iter().flatten())
            .chain(self.orientations.iter().flatten())
            .chain(&self.orientation_std)
            .any(|v| !v.is_finite())
        {
            return Err("non-finite value".into());
        }
        if !self.orientations.is_empty() && self.orientations.len() != self.t.len() {
            return Err(format!(
                "{} orientations for {} steps",
                self.orientations.len(),
                self.t.len()
            ));
        }
        if !self.orientation_std.is_empty() && self.orientation_std.len() != self.orientations.len()
        {
            return Err(format!(
                "{} orientation deviations for {} orientations",
                self.orientation_std.len(),
                self.orientations.len()
            ));
        }
        if let Some(i) = self.orientations.iter().position(|q| {
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            (n - 1.0).abs() > 1e-6
        }) {
            return Err(format!(
                "step {}: orientation is not a unit quaternion",
                i + 1
            ));
        }
        Ok(())
    }

    /// CSV text: header `t,x,y[,z],cov_x_x,cov_x_y,…` (upper triangle of each covariance), one row
    /// per step, full `f64` precision.
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] if the trajectory does not pass [`Trajectory::validate`] (e.g.
    /// column names that do not match the means' width), instead of writing a corrupt file.
    pub fn to_csv(&self) -> Result<String> {
        self.validate().map_err(|e| MpfuseError::Invalid {
            message: format!("trajectory: {e}"),
        })?;
        let mut out = self.table_columns().join(",");
        out.push('\n');
        for row in self.table_rows() {
            out.push_str(&row.iter().map(f64::to_string).collect::<Vec<_>>().join(","));
            out.push('\n');
        }
        Ok(out)
    }

    /// The columns of [`Trajectory::to_csv`] and [`Trajectory::to_npy`], in order.
    pub fn table_columns(&self) -> Vec<String> {
        let d = self.columns.len();
        let mut header = vec!["t".to_string()];
        header.extend(self.columns.iter().cloned());
        if !self.covariance.is_empty() {
            header.extend(
                upper(d).map(|(i, j)| format!("cov_{}_{}", self.columns[i], self.columns[j])),
            );
        }
        let n_orient = if self.orientations.is_empty() {
            0
        } else if self.orientation_std.is_empty() {
            4
        } else {
            5
        };
        header.extend(
            ORIENTATION_CSV_COLUMNS[..n_orient]
                .iter()
                .map(|c| c.to_string()),
        );
        header
    }

    /// The rows of [`Trajectory::to_csv`] as numbers.
    fn table_rows(&self) -> Vec<Vec<f64>> {
        let d = self.columns.len();
        self.t
            .iter()
            .enumerate()
            .map(|(s, t)| {
                let mut row = vec![*t];
                row.extend(self.mean[s].iter().copied());
                if let Some(c) = self.covariance.get(s) {
                    row.extend(upper(d).map(|(i, j)| c[i][j]));
                }
                if let Some(q) = self.orientations.get(s) {
                    row.extend(q.iter().copied());
                }
                if let Some(a) = self.orientation_std.get(s) {
                    row.push(*a);
                }
                row
            })
            .collect()
    }

    /// NumPy `.npy` bytes (version 1.0, little-endian `float64`, C order): one row per step
    /// with the columns of [`Trajectory::table_columns`] (the CSV's header, which the format
    /// cannot carry).
    ///
    /// # Errors
    /// As [`Trajectory::to_csv`].
    pub fn to_npy(&self) -> Result<Vec<u8>> {
        self.validate().map_err(|e| MpfuseError::Invalid {
            message: format!("trajectory: {e}"),
        })?;
        let rows = self.table_rows();
        let d = self.table_columns().len();
        let mut out = Vec::new();
        let io = |e: std::io::Error| MpfuseError::Invalid {
            message: format!("npy: {e}"),
        };
        use npyz::WriterBuilder as _;
        let mut w = npyz::WriteOptions::<f64>::new()
            .default_dtype()
            .shape(&[rows.len() as u64, d as u64])
            .writer(&mut out)
            .begin_nd()
            .map_err(io)?;
        w.extend(rows.into_iter().flatten()).map_err(io)?;
        w.finish().map_err(io)?;
        Ok(out)
    }

    /// Pretty JSON text of the whole trajectory (`columns`, `t`, `mean`, `covariance`).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// The trajectory's positions in metres as 3-D points; a 2-D trajectory is put in the plane
    /// `z = plane_z_m`.
    pub fn points_3d(&self, plane_z_m: f64) -> Vec<[f64; 3]> {
        self.mean
            .iter()
            .map(|m| {
                [
                    m[0],
                    m.get(1).copied().unwrap_or(0.0),
                    m.get(2).copied().unwrap_or(plane_z_m),
                ]
            })
            .collect()
    }
}

/// Checks column names as a CSV header needs them: non-empty, distinct, and free of `,`, `"`,
/// `\r` and `\n` (which would split or quote a header field).
pub(crate) fn check_column_names(names: &[String]) -> std::result::Result<(), String> {
    for (i, n) in names.iter().enumerate() {
        if n.is_empty() {
            return Err(format!("column {i} has an empty name"));
        }
        if n.contains([',', '"', '\r', '\n']) {
            return Err(format!(
                "column name {n:?} contains a comma, a quote or a line break"
            ));
        }
        if names[..i].contains(n) {
            return Err(format!("column name `{n}` appears twice"));
        }
    }
    Ok(())
}

/// Index pairs `(i, j)` of the upper triangle of a `d × d` matrix, row by row.
fn upper(d: usize) -> impl Iterator<Item = (usize, usize)> {
    (0..d).flat_map(move |i| (i..d).map(move |j| (i, j)))
}

/// Reads a trajectory written by mpfuse (`.json` → JSON, else CSV with `t` and `x, y[, z]`; other
/// columns such as `cov_*` are read back as covariances when complete).
///
/// # Errors
/// [`MpfuseError::Io`], CSV errors as in [`super::read_csv`], [`MpfuseError::Json`] or
/// [`MpfuseError::Trajectory`].
pub fn read_trajectory(path: impl AsRef<Path>) -> Result<Trajectory> {
    let path = path.as_ref();
    let bad = |message: String| MpfuseError::Trajectory {
        path: path.to_path_buf(),
        message,
    };
    let traj = if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"))
    {
        let text = super::read_text(path)?;
        serde_json::from_str::<Trajectory>(&text).map_err(|e| MpfuseError::Json {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?
    } else {
        let table = super::read_csv(path)?.demonstration()?;
        let full = super::read_csv(path)?;
        let columns: Vec<String> = table.columns[1..].to_vec();
        let d = columns.len();
        let cov_idx: Option<Vec<usize>> = upper(d)
            .map(|(i, j)| full.column_index(&format!("cov_{}_{}", columns[i], columns[j])))
            .collect();
        let covariance = if let Some(cov_idx) = cov_idx {
            (0..full.n_rows())
                .map(|r| {
                    let row = full.row(r);
                    let mut c = vec![vec![0.0; d]; d];
                    for ((i, j), &ix) in upper(d).zip(&cov_idx) {
                        c[i][j] = row[ix];
                        c[j][i] = row[ix];
                    }
                    c
                })
                .collect()
        } else {
            Vec::new()
        };
        let q_idx: Option<Vec<usize>> = ORIENTATION_CSV_COLUMNS[..4]
            .iter()
            .map(|c| full.column_index(c))
            .collect();
        let orientations = match q_idx {
            Some(ix) => (0..full.n_rows())
                .map(|r| {
                    let row = full.row(r);
                    [row[ix[0]], row[ix[1]], row[ix[2]], row[ix[3]]]
                })
                .collect(),
            None => Vec::new(),
        };
        let orientation_std = match full.column_index(ORIENTATION_CSV_COLUMNS[4]) {
            Some(ix) if !orientations.is_empty() => {
                (0..full.n_rows()).map(|r| full.row(r)[ix]).collect()
            }
            _ => Vec::new(),
        };
        Trajectory {
            columns,
            t: (0..table.n_rows()).map(|r| table.row(r)[0]).collect(),
            mean: (0..table.n_rows())
                .map(|r| table.row(r)[1..].to_vec())
                .collect(),
            covariance,
            orientation: None,
            orientations,
            orientation_std,
        }
    };
    traj.validate().map_err(bad)?;
    Ok(traj)
}

/// Options of the RAPID export ([`rapid_module`]); start from `RapidOptions::default()` and set
/// fields (the struct is `#[non_exhaustive]`).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct RapidOptions {
    /// Module name (a RAPID identifier).
    pub module_name: String,
    /// Name of the procedure holding the moves.
    pub proc_name: String,
    /// Tool orientation `[q1, q2, q3, q4]` = `[w, x, y, z]` in the base frame (normalised on use)
    /// for waypoints without a learned one ([`Trajectory::orientations`], which take precedence).
    pub orientation: [f64; 4],
    /// Height of a 2-D trajectory's plane in metres (ignored for 3-D).
    pub plane_z_m: f64,
    /// Joints per waypoint (ABB axis order 1–7, degrees), e.g. from IK: they give each target's
    /// arm angle (axis 7, `eax_a`) and configuration `[cf1, cf4, cf6, 0]` (quadrants of axes 1,
    /// 4 and 6). `None` writes arm angle 0 and configuration `[0,0,0,0]`.
    pub joints_deg: Option<Vec<[f64; 7]>>,
    /// Height (mm) of `yumi_body`, the frame of the trajectory, above ABB's base frame (the
    /// robot's foot): the work object's z offset. Default 100 mm (the model's body reaches
    /// 0.1 m below `yumi_body`; confirm on your cell).
    pub base_offset_z_mm: f64,
    /// RAPID speeddata name, e.g. `v100`.
    pub speed: String,
    /// RAPID zonedata for intermediate points, e.g. `z1`.
    pub zone: String,
    /// A comment line written at the top (e.g. how the trajectory was made).
    pub comment: String,
}

impl Default for RapidOptions {
    fn default() -> Self {
        RapidOptions {
            module_name: "MpfuseTrajectory".into(),
            proc_name: "mpfuse_path".into(),
            orientation: DOWN,
            plane_z_m: 0.0,
            joints_deg: None,
            base_offset_z_mm: 100.0,
            speed: "v100".into(),
            zone: "z1".into(),
            comment: String::new(),
        }
    }
}

/// The tool pointing straight down in the YuMi base frame (180° about x), `[w, x, y, z]`.
pub(crate) const DOWN: [f64; 4] = [0.0, 1.0, 0.0, 0.0];

/// RAPID configuration quadrant of a joint angle in degrees (`floor(q / 90°)`).
fn quadrant(q_deg: f64) -> i32 {
    (q_deg / 90.0).floor() as i32
}

/// The RAPID tooldata of the YuMi SmartGripper's default finger TCP: 114.2 mm along the flange's z
/// (ABB `SG_FRAME_FINGERS`), load 0.230 kg with its centre of gravity at (8.2, 11.7, 52.0) mm
/// (ABB `SG_LOAD_SERVO`).
pub const RAPID_FINGER_TOOL: &str = "PERS tooldata tMpfuseFingers := [TRUE,[[0,0,114.2],[1,0,0,0]],[0.23,[8.2,11.7,52],[1,0,0,0],0,0,0]];";

/// Quaternion `[w, x, y, z]` of a rotation by `yaw` radians about z composed with the tool pointing
/// down: the orientation of a tool aligned with a planar task frame of angle `yaw`.
pub fn quat_from_yaw(yaw: f64) -> [f64; 4] {
    let (s, c) = (yaw / 2.0).sin_cos();
    quat_mul([c, 0.0, 0.0, s], DOWN)
}

fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// Normalises a quaternion; `None` if its norm is zero or not finite.
pub(crate) fn normalize_quat(q: [f64; 4]) -> Option<[f64; 4]> {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    (n.is_finite() && n > 1e-12).then(|| q.map(|v| v / n))
}

/// Rotation matrix (row-major) of a quaternion `[w, x, y, z]` (normalised first).
pub(crate) fn quat_to_matrix(q: [f64; 4]) -> Option<Vec<Vec<f64>>> {
    let [w, x, y, z] = normalize_quat(q)?;
    Some(vec![
        vec![
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        vec![
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        vec![
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ])
}

/// An ABB RAPID module for the YuMi: the finger tooldata, one `robtarget` per waypoint (positions
/// in mm in the base frame / `wobj0`, orientation from `opts`, normalised) and a procedure that
/// moves through them (`MoveJ` to the first, `MoveL` through the rest, `fine` at the last).
///
/// # Errors
/// [`MpfuseError::Invalid`] for an invalid trajectory, a zero quaternion, a bad identifier or an
/// `arm_angles_deg` of the wrong length.
pub fn rapid_module(traj: &Trajectory, opts: &RapidOptions) -> Result<String> {
    let invalid = |message: String| MpfuseError::Invalid { message };
    traj.validate()
        .map_err(|e| invalid(format!("trajectory: {e}")))?;
    if traj.columns.len() > 3 {
        return Err(invalid(format!(
            "RAPID export needs 2-D or 3-D positions, got {}",
            traj.columns.len()
        )));
    }
    for name in [&opts.module_name, &opts.proc_name] {
        let ok = name.len() <= 32
            && name.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
            && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !ok {
            return Err(invalid(format!("`{name}` is not a RAPID identifier")));
        }
    }
    let q = normalize_quat(opts.orientation)
        .ok_or_else(|| invalid("orientation quaternion has zero norm".into()))?;
    let n = traj.t.len();
    if let Some(a) = &opts.joints_deg
        && a.len() != n
    {
        return Err(invalid(format!(
            "{} joint vectors for {n} waypoints",
            a.len()
        )));
    }
    if !opts.base_offset_z_mm.is_finite() {
        return Err(invalid("base offset is not finite".into()));
    }
    let mut out = String::new();
    let _ = writeln!(out, "MODULE {}", opts.module_name);
    let _ = writeln!(
        out,
        "    ! Generated by mpfuse {}: {n} waypoints.",
        env!("CARGO_PKG_VERSION")
    );
    for line in opts.comment.lines() {
        let _ = writeln!(out, "    ! {line}");
    }
    let _ = writeln!(
        out,
        "    ! Targets in mm in yumi_body (work object wobjMpfuse); tool: ABB finger TCP."
    );
    let _ = writeln!(out, "    {RAPID_FINGER_TOOL}");
    let _ = writeln!(
        out,
        "    PERS wobjdata wobjMpfuse := [FALSE,TRUE,\"\",[[0,0,{:.1}],[1,0,0,0]],[[0,0,0],[1,0,0,0]]];",
        opts.base_offset_z_mm
    );
    for (i, p) in traj.points_3d(opts.plane_z_m).iter().enumerate() {
        // The learned orientation of this waypoint, else the options' one.
        let q = match traj.orientations.get(i) {
            Some(l) => normalize_quat(*l)
                .ok_or_else(|| invalid(format!("waypoint {}: zero orientation", i + 1)))?,
            None => q,
        };
        let (eax, conf) = opts.joints_deg.as_ref().map_or((0.0, [0; 3]), |j| {
            (
                j[i][6],
                [quadrant(j[i][0]), quadrant(j[i][3]), quadrant(j[i][5])],
            )
        });
        let _ = writeln!(
            out,
            "    CONST robtarget p{}:=[[{:.3},{:.3},{:.3}],[{:.6},{:.6},{:.6},{:.6}],[{},{},{},0],[{:.3},9E+09,9E+09,9E+09,9E+09,9E+09]];",
            i + 1,
            p[0] * 1000.0,
            p[1] * 1000.0,
            p[2] * 1000.0,
            q[0],
            q[1],
            q[2],
            q[3],
            conf[0],
            conf[1],
            conf[2],
            eax
        );
    }
    let _ = writeln!(out);
    let _ = writeln!(out, "    PROC {}()", opts.proc_name);
    let _ = writeln!(out, "        ConfL\\Off;");
    for i in 0..n {
        let (instr, zone) = match i {
            0 => ("MoveJ", "fine"),
            _ if i + 1 == n => ("MoveL", "fine"),
            _ => ("MoveL", opts.zone.as_str()),
        };
        let _ = writeln!(
            out,
            "        {instr} p{}, {}, {zone}, tMpfuseFingers\\WObj:=wobjMpfuse;",
            i + 1,
            opts.speed
        );
    }
    let _ = writeln!(out, "        ConfL\\On;");
    let _ = writeln!(out, "    ENDPROC");
    let _ = writeln!(out, "ENDMODULE");
    Ok(out)
}

#[cfg(test)]
mod tests;
