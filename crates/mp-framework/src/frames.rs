//! Task frames: where a demonstration's GMM components are expressed (issue 12, "Θ in frames").
//!
//! A [`Frame`] is a rigid transform of the output coordinates, `x_global = R x_local + o`
//! (time untouched). Each GMM component of the library is written into Θ in the frame in which
//! its local mean varies least across the library's demonstrations ([`FrameAssignment`]): the
//! robot's base frame (identity), the task frame given by the task vector ([`TaskFrameMap`]), or
//! a frame that is the same for every demonstration (e.g. a fixed start frame). At a new `Q*`
//! the fused Θ is decoded in the frames of `Q*`, so a component attached to the task frame moves
//! with it exactly — the property TP-GMM has by construction and the paper's raw-Θ GP lacks.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{FrameworkError, Result};

/// A rigid frame of the `n` output coordinates: `x_global = rotation · x_local + origin`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Rotation (`n × n`, orthonormal).
    #[serde(with = "mp_gmm::serde_matrix::one")]
    pub rotation: DMatrix<f64>,
    /// Origin (length `n`), in the demonstrations' units.
    pub origin: Vec<f64>,
}

impl Frame {
    /// A frame from its parts (validated by [`Frame::validate`] where it is used).
    pub fn new(rotation: DMatrix<f64>, origin: Vec<f64>) -> Self {
        Self { rotation, origin }
    }

    /// The identity frame of `n` outputs.
    pub fn identity(n: usize) -> Self {
        Self {
            rotation: DMatrix::identity(n, n),
            origin: vec![0.0; n],
        }
    }

    /// A frame at `origin` rotated by `yaw_rad` about the vertical: a planar rotation for 2
    /// outputs, about `z` (the third output) for 3 or more, the identity for 1.
    pub fn from_yaw(origin: &[f64], yaw_rad: f64) -> Self {
        let n = origin.len();
        let mut rotation = DMatrix::identity(n, n);
        if n >= 2 {
            let (s, c) = yaw_rad.sin_cos();
            rotation[(0, 0)] = c;
            rotation[(0, 1)] = -s;
            rotation[(1, 0)] = s;
            rotation[(1, 1)] = c;
        }
        Self {
            rotation,
            origin: origin.to_vec(),
        }
    }

    /// Number of output coordinates.
    pub fn dim(&self) -> usize {
        self.origin.len()
    }

    /// Checks the shape (`n × n` rotation, `n` origin), finiteness and orthonormality
    /// (`‖RᵀR − I‖_max ≤ 1e-6`).
    ///
    /// # Errors
    /// [`FrameworkError::InvalidFrame`].
    pub fn validate(&self, n: usize) -> Result<()> {
        let bad = |reason: String| Err(FrameworkError::InvalidFrame { reason });
        if self.origin.len() != n || self.rotation.shape() != (n, n) {
            return bad(format!(
                "frame of {} outputs with a {}×{} rotation, expected {n}",
                self.origin.len(),
                self.rotation.nrows(),
                self.rotation.ncols()
            ));
        }
        if !(self.origin.iter().all(|v| v.is_finite())
            && self.rotation.iter().all(|v| v.is_finite()))
        {
            return bad("non-finite value".into());
        }
        let err = (self.rotation.transpose() * &self.rotation - DMatrix::identity(n, n)).amax();
        if err > 1e-6 {
            return bad(format!(
                "rotation is not orthonormal (‖RᵀR − I‖ = {err:.2e})"
            ));
        }
        Ok(())
    }

    /// `Rᵀ (x − o)` of the output part `x` (length `n`).
    pub(crate) fn to_local(&self, x: &[f64]) -> Vec<f64> {
        let d = DVector::from_iterator(x.len(), x.iter().zip(&self.origin).map(|(a, b)| a - b));
        (self.rotation.transpose() * d).iter().copied().collect()
    }

    /// Whether two frames agree to `tol` in every entry.
    pub(crate) fn approx_eq(&self, other: &Frame, tol: f64) -> bool {
        self.origin.len() == other.origin.len()
            && self.rotation.shape() == other.rotation.shape()
            && self
                .origin
                .iter()
                .zip(&other.origin)
                .all(|(a, b)| (a - b).abs() <= tol * (1.0 + a.abs()))
            && self
                .rotation
                .iter()
                .zip(other.rotation.iter())
                .all(|(a, b)| (a - b).abs() <= tol)
    }

    /// Maps a `[t, x…]` mean and covariance from this frame's local coordinates to global ones
    /// (`to_global = true`) or back.
    pub(crate) fn transform(
        &self,
        mean: &DVector<f64>,
        cov: &DMatrix<f64>,
        to_global: bool,
    ) -> (DVector<f64>, DMatrix<f64>) {
        let n = self.dim();
        let mut a = DMatrix::identity(n + 1, n + 1);
        let r = if to_global {
            self.rotation.clone()
        } else {
            self.rotation.transpose()
        };
        a.view_mut((1, 1), (n, n)).copy_from(&r);
        let mut m = mean.clone();
        if to_global {
            let x = &r * mean.rows(1, n) + DVector::from_column_slice(&self.origin);
            m.rows_mut(1, n).copy_from(&x);
        } else {
            let x = &r * (mean.rows(1, n) - DVector::from_column_slice(&self.origin));
            m.rows_mut(1, n).copy_from(&x);
        }
        let c = &a * cov * a.transpose();
        (m, (&c + c.transpose()) * 0.5)
    }
}

/// How an orientation is read from the task vector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub enum Orientation {
    /// No orientation: the task frame only translates.
    #[default]
    None,
    /// A yaw given as `cos`, `sin` at these indices (normalised; a pair far from the unit circle
    /// is an input error, see [`TaskFrameMap::frame`]).
    CosSin {
        /// Index of `cos yaw`.
        cos: usize,
        /// Index of `sin yaw`.
        sin: usize,
    },
    /// A yaw given as one angle at `index`, in degrees if `degrees`, else radians.
    Angle {
        /// Index of the angle.
        index: usize,
        /// Whether the angle is in degrees.
        degrees: bool,
    },
}

/// Tolerance on `|cos² + sin² − 1|` for a declared cos/sin pair.
pub const UNIT_TOLERANCE: f64 = 0.05;

/// The declared mapping from a task vector `Q` to its task frame, so that a prediction needs
/// nothing but `Q*`: `position[i]` is the index in `Q` of output coordinate `i` of the frame's
/// origin (coordinates beyond `position.len()` are 0), multiplied by `position_scale` (task
/// units → the demonstrations' units, e.g. `0.001` for a task in mm and trajectories in m).
///
/// ```
/// use mp_framework::{Orientation, TaskFrameMap};
/// let map = TaskFrameMap::new(vec![0, 1], Orientation::CosSin { cos: 2, sin: 3 });
/// let f = map.frame(&[0.4, -0.2, 0.0, 1.0], 3).unwrap();
/// assert_eq!(f.origin, vec![0.4, -0.2, 0.0]);
/// assert!((f.rotation[(1, 0)] - 1.0).abs() < 1e-12); // yaw = 90°
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskFrameMap {
    /// Index in `Q` of each origin coordinate.
    pub position: Vec<usize>,
    /// Factor from task units to the demonstrations' units (default 1).
    pub position_scale: f64,
    /// The frame's orientation.
    pub orientation: Orientation,
}

impl TaskFrameMap {
    /// A map with `position_scale = 1`.
    pub fn new(position: Vec<usize>, orientation: Orientation) -> Self {
        Self {
            position,
            position_scale: 1.0,
            orientation,
        }
    }

    /// With `position_scale` (task units → demonstration units).
    pub fn with_position_scale(mut self, scale: f64) -> Self {
        self.position_scale = scale;
        self
    }

    /// Checks indices against the task dimension and the outputs.
    ///
    /// # Errors
    /// [`FrameworkError::InvalidFrame`].
    pub fn validate(&self, task_dim: usize, n_outputs: usize) -> Result<()> {
        let bad = |reason: String| Err(FrameworkError::InvalidFrame { reason });
        if self.position.len() > n_outputs {
            return bad(format!(
                "task_frame.position has {} indices for {n_outputs} outputs",
                self.position.len()
            ));
        }
        let mut idx = self.position.clone();
        match self.orientation {
            Orientation::None => {}
            Orientation::CosSin { cos, sin } => idx.extend([cos, sin]),
            Orientation::Angle { index, .. } => idx.push(index),
        }
        if let Some(i) = idx.iter().find(|&&i| i >= task_dim) {
            return bad(format!(
                "task_frame index {i} is out of range for {task_dim} task parameters"
            ));
        }
        if !(self.position_scale.is_finite() && self.position_scale > 0.0) {
            return bad(format!(
                "task_frame.position_scale = {} must be finite and > 0",
                self.position_scale
            ));
        }
        Ok(())
    }

    /// The yaw (rad) of `q`.
    ///
    /// # Errors
    /// [`FrameworkError::NotUnitOrientation`] for a cos/sin pair with
    /// `|cos² + sin² − 1| > UNIT_TOLERANCE`.
    pub fn yaw(&self, q: &[f64]) -> Result<f64> {
        Ok(match self.orientation {
            Orientation::None => 0.0,
            Orientation::CosSin { cos, sin } => {
                let (c, s) = (q[cos], q[sin]);
                let norm2 = c * c + s * s;
                if (norm2 - 1.0).abs() > UNIT_TOLERANCE {
                    return Err(FrameworkError::NotUnitOrientation {
                        cos: c,
                        sin: s,
                        tolerance: UNIT_TOLERANCE,
                    });
                }
                s.atan2(c)
            }
            Orientation::Angle { index, degrees } => {
                if degrees {
                    q[index].to_radians()
                } else {
                    q[index]
                }
            }
        })
    }

    /// The task frame of `q` for `n_outputs` output coordinates.
    ///
    /// # Errors
    /// As [`TaskFrameMap::validate`] and [`TaskFrameMap::yaw`].
    pub fn frame(&self, q: &[f64], n_outputs: usize) -> Result<Frame> {
        self.validate(q.len(), n_outputs)?;
        let mut origin = vec![0.0; n_outputs];
        for (o, &i) in origin.iter_mut().zip(&self.position) {
            *o = q[i] * self.position_scale;
        }
        Ok(Frame::from_yaw(&origin, self.yaw(q)?))
    }
}

/// Where each component of the library's GMMs is expressed in Θ, chosen at the first training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameAssignment {
    /// Frames that are the same for every demonstration of the library (candidates besides the
    /// base and the task frame), e.g. a fixed start frame.
    pub constant_frames: Vec<Frame>,
    /// Per component: the frame it is written in.
    pub per_component: Vec<FrameChoice>,
    /// Per component and candidate (same order as [`FrameAssignment::candidates`]): the
    /// across-library variance of the component's local mean, summed over the outputs. The
    /// chosen frame has the smallest.
    pub spread: Vec<Vec<f64>>,
    /// With [`FramePolicy::Product`](crate::FramePolicy::Product): the frames of Θ's blocks
    /// (every component is written in each); empty otherwise.
    #[serde(default)]
    pub product: Vec<FrameChoice>,
}

/// One component's frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FrameChoice {
    /// The base (global) frame: raw Θ, as in the paper.
    Base,
    /// The task frame of the demonstration's (or the query's) task vector.
    Task,
    /// The `i`-th constant frame.
    Constant(usize),
}

impl FrameAssignment {
    /// All components in the base frame (the paper's Θ).
    pub fn base(n_components: usize) -> Self {
        Self {
            constant_frames: Vec::new(),
            per_component: vec![FrameChoice::Base; n_components],
            spread: Vec::new(),
            product: Vec::new(),
        }
    }

    /// Whether any component is written in a non-base frame.
    pub fn is_relative(&self) -> bool {
        self.per_component.iter().any(|c| *c != FrameChoice::Base)
    }

    /// Number of GMM blocks in Θ (the product's frames, else 1).
    pub fn n_blocks(&self) -> usize {
        self.product.len().max(1)
    }

    /// Whether the task frame of a query is needed to decode Θ.
    pub fn uses_task(&self) -> bool {
        self.per_component
            .iter()
            .chain(&self.product)
            .any(|c| *c == FrameChoice::Task)
    }

    /// The candidate frames in [`FrameAssignment::spread`]'s order, given a task frame.
    pub fn candidates(&self, has_task: bool) -> Vec<FrameChoice> {
        let mut c = vec![FrameChoice::Base];
        if has_task {
            c.push(FrameChoice::Task);
        }
        c.extend((0..self.constant_frames.len()).map(FrameChoice::Constant));
        c
    }

    /// The concrete frame of `choice` given the task frame (`None` for the base frame).
    pub(crate) fn resolve<'a>(
        &'a self,
        choice: FrameChoice,
        task: Option<&'a Frame>,
    ) -> Option<&'a Frame> {
        match choice {
            FrameChoice::Base => None,
            FrameChoice::Task => task,
            FrameChoice::Constant(i) => self.constant_frames.get(i),
        }
    }
}
