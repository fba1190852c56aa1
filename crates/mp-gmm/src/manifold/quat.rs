//! Unit quaternions and the Riemannian maps of S³ (log, exp, parallel transport).
//!
//! Convention: components in `w, x, y, z` order (scalar first), Hamilton product
//! (`i² = j² = k² = ijk = −1`), the rotation of a vector `v` is `q ⊗ (0, v) ⊗ q*` (active,
//! as scipy's `Rotation` and pbdlib). Tangent vectors are **3-D, in the base's own basis**: the
//! tangent vector `u` at base `μ` is the point `μ ⊗ (0, u)` of `T_μ S³ ⊂ R⁴`, as pbdlib-matlab's
//! `expmap(u, μ) = QuatMatrix(μ) · expfct(u)`. Its norm is the geodesic distance on S³, which is
//! **half** the rotation angle: `exp_μ(u)` is `μ` followed by a rotation of `2|u|` rad about `u`
//! in the base's (body) frame, i.e. `μ ⊗ Rotation.from_rotvec(2u)` in scipy's terms.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{GmmError, Result};

/// Accepted deviation of an input quaternion's norm from one, `|‖q‖ − 1| ≤ 1e-3`, before it is
/// normalised: wide enough for quaternions written with 4–6 decimals by a robot controller, narrow
/// enough to catch a scaled or garbled row (a wrong column, a missing sign is still unit).
pub const UNIT_NORM_TOL: f64 = 1e-3;

/// A unit quaternion `w + x i + y j + z k`, stored as `[w, x, y, z]` and kept unit (to round-off).
///
/// `q` and `−q` are the same rotation; the maps on the mixtures ([`log_map`]) identify them.
///
/// ```
/// use mp_gmm::manifold::{Quat, exp_map, log_map};
/// use nalgebra::Vector3;
/// let base = Quat::try_new([0.0, 1.0, 0.0, 0.0])?;
/// let v = Vector3::new(0.1, -0.2, 0.3);
/// let q = exp_map(&base, &v);
/// assert!((log_map(&base, &q) - v).norm() < 1e-15);
/// // 180° about x, then 90° about z (body frame): the Hamilton product.
/// let z90 = Quat::try_new([0.5f64.sqrt(), 0.0, 0.0, 0.5f64.sqrt()])?;
/// let p = base * z90;
/// assert!((p.as_array()[1] - 0.5f64.sqrt()).abs() < 1e-15);
/// # Ok::<(), mp_gmm::GmmError>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "[f64; 4]", into = "[f64; 4]")]
pub struct Quat([f64; 4]);

impl TryFrom<[f64; 4]> for Quat {
    type Error = GmmError;
    fn try_from(q: [f64; 4]) -> Result<Self> {
        Quat::try_new(q)
    }
}

impl From<Quat> for [f64; 4] {
    fn from(q: Quat) -> Self {
        q.0
    }
}

impl Quat {
    /// The identity rotation `[1, 0, 0, 0]`.
    pub const IDENTITY: Quat = Quat([1.0, 0.0, 0.0, 0.0]);

    /// Checks `[w, x, y, z]` and normalises it, with the tolerance [`UNIT_NORM_TOL`].
    ///
    /// # Errors
    /// [`GmmError::NonFinite`] (`what = "quaternion"`, `row = 0`) for NaN/inf components,
    /// [`GmmError::NotUnitQuaternion`] if `|‖q‖ − 1| > UNIT_NORM_TOL`.
    pub fn try_new(q: [f64; 4]) -> Result<Quat> {
        Self::try_new_with_tol(q, UNIT_NORM_TOL, 0)
    }

    /// As [`Quat::try_new`] with a given tolerance `tol` on `|‖q‖ − 1|`, reporting `index` (the
    /// sample or row) in the error.
    ///
    /// # Errors
    /// As [`Quat::try_new`]; [`GmmError::BadParam`] for a negative or non-finite `tol`.
    pub fn try_new_with_tol(q: [f64; 4], tol: f64, index: usize) -> Result<Quat> {
        if !(tol >= 0.0 && tol.is_finite()) {
            return Err(GmmError::BadParam {
                name: "unit_norm_tol",
                value: tol,
                reason: "must be finite and non-negative",
            });
        }
        if let Some(col) = q.iter().position(|v| !v.is_finite()) {
            return Err(GmmError::NonFinite {
                what: "quaternion",
                row: index,
                col,
                value: q[col],
            });
        }
        let norm = norm4(&q);
        if (norm - 1.0).abs() > tol || norm == 0.0 {
            return Err(GmmError::NotUnitQuaternion { index, norm, tol });
        }
        Ok(Quat(q.map(|v| v / norm)))
    }

    /// Normalises a 4-vector that is known to be non-zero and finite (internal).
    pub(crate) fn from_raw_normalised(q: [f64; 4]) -> Quat {
        let n = norm4(&q);
        Quat(q.map(|v| v / n))
    }

    /// `[w, x, y, z]`.
    pub fn as_array(&self) -> [f64; 4] {
        self.0
    }

    /// The scalar part `w`.
    pub fn w(&self) -> f64 {
        self.0[0]
    }

    /// The vector part `(x, y, z)`.
    pub fn vector(&self) -> Vector3<f64> {
        Vector3::new(self.0[1], self.0[2], self.0[3])
    }

    /// The conjugate `q* = (w, −x, −y, −z)`, the inverse rotation.
    pub fn conj(&self) -> Quat {
        let [w, x, y, z] = self.0;
        Quat([w, -x, -y, -z])
    }

    /// `−q` (the same rotation).
    pub fn neg(&self) -> Quat {
        Quat(self.0.map(|v| -v))
    }

    /// Euclidean inner product in R⁴; its sign tells whether `q` and `other` lie in the same
    /// hemisphere.
    pub fn dot(&self, other: &Quat) -> f64 {
        (0..4).map(|i| self.0[i] * other.0[i]).sum()
    }

    /// The rotation angle in `[0, π]` rad from `self` to `other` (`2 |log_self(other)|`,
    /// independent of both signs).
    pub fn angle_to(&self, other: &Quat) -> f64 {
        2.0 * log_map(self, other).norm()
    }

    /// The rotation matrix `R` with `R v = q ⊗ (0, v) ⊗ q*`.
    pub fn to_rotation_matrix(&self) -> Matrix3<f64> {
        let [w, x, y, z] = self.0;
        Matrix3::new(
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        )
    }
}

impl std::ops::Mul for Quat {
    type Output = Quat;
    /// The Hamilton product `self ⊗ rhs` (apply `rhs` first, then `self`, as rotations).
    fn mul(self, rhs: Quat) -> Quat {
        Quat(hamilton(&self.0, &rhs.0))
    }
}

fn norm4(q: &[f64; 4]) -> f64 {
    q.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// Hamilton product of two 4-vectors (pbdlib's `QuatMatrix(a) · b`).
fn hamilton(a: &[f64; 4], b: &[f64; 4]) -> [f64; 4] {
    let [aw, ax, ay, az] = *a;
    let [bw, bx, by, bz] = *b;
    [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]
}

/// The exponential map at `base`: `exp_μ(u) = μ ⊗ (cos|u|, sin|u| · u/|u|)` (pbdlib's `expmap`;
/// Calinon 2020, Table 1). The result is renormalised.
pub fn exp_map(base: &Quat, u: &Vector3<f64>) -> Quat {
    let n = u.norm();
    if n == 0.0 {
        return *base;
    }
    let s = n.sin() / n;
    let e = [n.cos(), u[0] * s, u[1] * s, u[2] * s];
    Quat::from_raw_normalised(hamilton(&base.0, &e))
}

/// The logarithmic map at `base` for **rotations**: the tangent vector (in the base's basis) of
/// the shorter of the geodesics from `base` to `q` and to `−q`, so `log_μ(q) = log_μ(−q)` and
/// `|log_μ(q)| ≤ π/2`.
///
/// This is pbdlib-matlab's `logmap` with `acoslog` (Dubbelman's antipodal arccosine, used in the
/// demos this module is checked against); computed as `atan2(|v|, w) · v/|v|` of `μ* ⊗ q = (w, v)`
/// (after flipping to `w ≥ 0`), which stays accurate for small angles where `acos` loses digits.
/// `exp_map(μ, log_map(μ, q))` is `q` or `−q`; `log_map(μ, exp_map(μ, u)) = u` for `|u| < π/2`.
pub fn log_map(base: &Quat, q: &Quat) -> Vector3<f64> {
    let mut p = hamilton(&base.conj().0, &q.0);
    if p[0] < 0.0 {
        p = p.map(|v| -v);
    }
    log_of(&p)
}

/// The logarithmic map of the **sphere** S³ at `base` (no identification of `q` and `−q`):
/// `|log| ∈ [0, π)`, `exp_map(μ, ·)` inverts it exactly, and `log_map_sphere(μ, exp_map(μ, u)) = u`
/// for `|u| < π`. `None` at the cut point `q = −μ`, where no direction is defined.
pub fn log_map_sphere(base: &Quat, q: &Quat) -> Option<Vector3<f64>> {
    let p = hamilton(&base.conj().0, &q.0);
    let n = (p[1] * p[1] + p[2] * p[2] + p[3] * p[3]).sqrt();
    if n == 0.0 && p[0] < 0.0 {
        return None;
    }
    Some(log_of(&p))
}

/// `atan2(|v|, w) · v/|v|` for `p = (w, v)`, zero when `v = 0`.
fn log_of(p: &[f64; 4]) -> Vector3<f64> {
    let v = Vector3::new(p[1], p[2], p[3]);
    let n = v.norm();
    if n == 0.0 {
        return Vector3::zeros();
    }
    v * (n.atan2(p[0]) / n)
}

/// The point at fraction `t` of the shortest rotation from `a` to `b`: `exp_a(t · log_a(b))`
/// (spherical linear interpolation, scipy's `Slerp`). `t = 0` gives `a`, `t = 1` gives `±b`.
pub fn geodesic(a: &Quat, b: &Quat, t: f64) -> Quat {
    exp_map(a, &(log_map(a, b) * t))
}

/// The parallel-transport operator from the tangent space at `from` to the one at `to`, as a
/// 3×3 matrix acting on tangent coordinates: `u_to = A u_from` (a rotation matrix, so norms and
/// inner products are kept; `A Σ Aᵀ` transports a covariance).
///
/// pbdlib-matlab's `transp(g, h)` (Calinon 2020, Table 1, after Absil et al.): embed `u` as
/// `V = g ⊗ (0, u)`, move it along the geodesic with
/// `R∥ = I − sin(m) g dᵀ − (1 − cos m) d dᵀ` (`d` the unit direction `g ⊗ (0, log_g(h))` and `m`
/// its length), and read its coordinates at `h` as the vector part of `h* ⊗ R∥ V`. If `to` lies in
/// the other hemisphere (`from · to < 0`) the transport goes to `−to`, whose tangent coordinates
/// are the same as those of `to` under [`log_map`] — so the operator does not depend on the
/// signs of the inputs (pbdlib's would flip sign there).
pub fn transport(from: &Quat, to: &Quat) -> Matrix3<f64> {
    let h = if from.dot(to) < 0.0 { to.neg() } else { *to };
    let g = &from.0;
    let l = log_map(from, &h);
    let m = l.norm();
    let dir = if m > 0.0 {
        let lu = l / m;
        hamilton(g, &[0.0, lu[0], lu[1], lu[2]])
    } else {
        [0.0; 4]
    };
    let (sm, cm1) = (m.sin(), 1.0 - m.cos());
    let hc = h.conj().0;
    let mut a = Matrix3::zeros();
    for j in 0..3 {
        let mut e = [0.0; 4];
        e[j + 1] = 1.0;
        let mut v = hamilton(g, &e);
        let dv: f64 = (0..4).map(|i| dir[i] * v[i]).sum();
        for i in 0..4 {
            v[i] -= sm * dv * g[i] + cm1 * dv * dir[i];
        }
        let w = hamilton(&hc, &v);
        for i in 0..3 {
            a[(i, j)] = w[i + 1];
        }
    }
    a
}

/// Makes a sequence sign-continuous in place: `q_i` is replaced by `−q_i` whenever
/// `q_{i−1} · q_i < 0` (after the earlier replacements), so a recorded trajectory has no jump
/// between the two representations of one rotation. Returns the number of flipped entries.
pub fn make_continuous(qs: &mut [Quat]) -> usize {
    let mut flipped = 0;
    for i in 1..qs.len() {
        if qs[i - 1].dot(&qs[i]) < 0.0 {
            qs[i] = qs[i].neg();
            flipped += 1;
        }
    }
    flipped
}

/// Checks and normalises rows `[w, x, y, z]` with the tolerance `tol` on `|‖q‖ − 1|`
/// ([`UNIT_NORM_TOL`] is the documented default).
///
/// # Errors
/// [`GmmError::NonFinite`] (`what = "quaternion"`, `row` = the row) or
/// [`GmmError::NotUnitQuaternion`] (`index` = the row) for the first bad row;
/// [`GmmError::BadParam`] for a negative or non-finite `tol`.
pub fn normalize_quats(rows: &[[f64; 4]], tol: f64) -> Result<Vec<Quat>> {
    rows.iter()
        .enumerate()
        .map(|(i, q)| Quat::try_new_with_tol(*q, tol, i))
        .collect()
}
