//! A library split into shards of experts, fused by merging the shards' sufficient statistics
//! (issue 22: experts that live on different machines).
//!
//! A shard is a [`Library`] with everything library-wide of the training it came from — the
//! parameters, the Θ standardisation, the task scaling, the frames, the time windows, the
//! trend, the duration model, the task blend, the residual basis, the length-scale bounds and
//! the shared hyperparameters, GRBCM's communication expert — and a contiguous part of its
//! experts (with their augmented experts). It is a complete model file of its own. A
//! [`ShardedLibrary`] checks that its shards agree on all of that (a shard of another training
//! is a typed error naming it) and predicts through [`mp_bcm::FusionStats`]: every shard's
//! experts predict (in parallel over the shards), each shard's statistics are merged in shard
//! order and finished, and each shard adds its experts' weights — what a map-reduce over
//! machines does. The result equals [`Library::predict`] on the whole library up to the order
//! of the additions (relative differences of order `M · ε`; bit-identical for one shard).
//!
//! Not here: moving shards between machines (the Python layer's `mpfuse.distributed`), and
//! [`Library::suggest`], `predict_expert` or the batch Θ fusion over shards (merge the shards
//! with [`ShardedLibrary::into_library`] for those).

use rayon::prelude::*;

use crate::data::Dataset;
use crate::error::{FrameworkError, Result};
use crate::library::{Communication, Library};
use crate::predict::{PredictOptions, Prediction};

/// Shards of one library ([`Library::into_shards`]), predicting as the whole library does.
#[derive(Debug, Clone, PartialEq)]
pub struct ShardedLibrary {
    shards: Vec<Library>,
}

impl Library {
    /// Splits the library into `n` shards of contiguous experts, as even as possible (the first
    /// `M mod n` shards one expert larger); every shard keeps everything library-wide.
    /// [`ShardedLibrary::into_library`] is the inverse.
    ///
    /// # Errors
    /// [`FrameworkError::InvalidParam`] unless `1 ≤ n ≤ M`.
    pub fn into_shards(mut self, n: usize) -> Result<Vec<Library>> {
        let m = self.experts.len();
        if n == 0 || n > m {
            return Err(FrameworkError::InvalidParam {
                name: "n_shards",
                value: n as f64,
                reason: "between 1 and the number of experts",
            });
        }
        // The experts are moved, not copied: only what is library-wide is cloned per shard.
        let mut experts = std::mem::take(&mut self.experts).into_iter();
        let mut augmented = self
            .communication
            .as_mut()
            .map(|c| std::mem::take(&mut c.augmented).into_iter());
        let mut shards = Vec::with_capacity(n);
        let mut start = 0;
        for i in 0..n {
            let len = m / n + usize::from(i < m % n);
            let mut s = self.shard(start, start + len);
            s.experts = experts.by_ref().take(len).collect();
            if let (Some(c), Some(a)) = (s.communication.as_mut(), augmented.as_mut()) {
                c.augmented = a.by_ref().take(len).collect();
            }
            shards.push(s);
            start += len;
        }
        Ok(shards)
    }

    /// The library with its first expert only (and its augmented expert): everything
    /// library-wide, for a machine that fuses other shards' outputs
    /// ([`Library::predict_from`]) without holding their experts.
    pub fn head(&self) -> Library {
        let mut s = self.shard(0, 1.min(self.experts.len()));
        s.experts = self.experts.first().cloned().into_iter().collect();
        if let (Some(c), Some(d)) = (s.communication.as_mut(), self.communication.as_ref()) {
            c.augmented = d.augmented.first().cloned().into_iter().collect();
        }
        s
    }

    /// Everything but the experts of the shard of experts `lo..hi` (dataset indices in its
    /// report made local).
    fn shard(&self, lo: usize, hi: usize) -> Library {
        let mut s = self.clone_without_experts();
        let r = &mut s.report;
        r.gmm_iters = self.report.gmm_iters[lo..hi].to_vec();
        r.log_marginal_likelihood = self.report.log_marginal_likelihood[lo..hi].to_vec();
        r.gp_jitter = self.report.gp_jitter[lo..hi].to_vec();
        r.gmm_not_converged = self
            .report
            .gmm_not_converged
            .iter()
            .filter(|(d, _)| (lo..hi).contains(d))
            .map(|&(d, j)| (d - lo, j))
            .collect();
        s
    }
}

impl Library {
    /// A copy of everything library-wide, without experts (nor augmented experts).
    fn clone_without_experts(&self) -> Library {
        Library {
            params: self.params.clone(),
            dims: self.dims,
            codec: self.codec,
            standardisation: self.standardisation.clone(),
            task_scaler: self.task_scaler.clone(),
            frames: self.frames.clone(),
            time_range: self.time_range,
            partition: self.partition.clone(),
            experts: Vec::new(),
            length_scale_bounds: self.length_scale_bounds.clone(),
            prior_variance: self.prior_variance,
            shared: self.shared.clone(),
            communication: self.communication.as_ref().map(|c| Communication {
                gp: c.gp.clone(),
                augmented: Vec::new(),
                members: c.members.clone(),
                x: c.x.clone(),
                y: c.y.clone(),
            }),
            report: self.report.clone(),
            trend: self.trend.clone(),
            timing: self.timing.clone(),
            residual: self.residual.clone(),
            blend: self.blend.clone(),
            orientation: self.orientation.clone(),
        }
    }
}

impl ShardedLibrary {
    /// Shards that predict together, in this order.
    ///
    /// # Errors
    /// [`FrameworkError::EmptyLibrary`] for no shards; [`FrameworkError::ShardMismatch`] naming
    /// the first shard whose library-wide state differs from shard 0's.
    pub fn new(shards: Vec<Library>) -> Result<Self> {
        let first = shards.first().ok_or(FrameworkError::EmptyLibrary)?;
        for (i, s) in shards.iter().enumerate().skip(1) {
            if let Some(what) = first_difference(first, s) {
                return Err(FrameworkError::ShardMismatch { shard: i, what });
            }
        }
        Ok(Self { shards })
    }

    /// The shards, in order.
    pub fn shards(&self) -> &[Library] {
        &self.shards
    }

    /// Number of experts over all shards.
    pub fn n_experts(&self) -> usize {
        self.shards.iter().map(Library::n_experts).sum()
    }

    /// The fused prediction at `q_star`, as [`Library::predict`] on the whole library (experts
    /// and their diagnostics listed in shard order).
    ///
    /// # Errors
    /// As [`Library::predict`] (an expert's index counts over the shards in order).
    pub fn predict(&self, q_star: &[f64], opts: &PredictOptions) -> Result<Prediction> {
        self.shards[0].predict_over(&self.shards, q_star, opts)
    }

    /// [`ShardedLibrary::predict`] at every row of `queries` (in parallel over the queries).
    ///
    /// # Errors
    /// The first query's error, as [`ShardedLibrary::predict`].
    pub fn predict_batch(
        &self,
        queries: &[Vec<f64>],
        opts: &PredictOptions,
    ) -> Result<Vec<Prediction>> {
        queries.par_iter().map(|q| self.predict(q, opts)).collect()
    }

    /// Adds a dataset as a new expert of shard `shard` ([`Library::add_dataset`]: everything
    /// library-wide frozen), seeded as the whole library's next expert would be, so that it is
    /// the expert a single library would get. Returns its index within the shard.
    ///
    /// # Errors
    /// [`FrameworkError::InvalidParam`] for a shard index out of range; the dataset's errors as
    /// [`FrameworkError::InShard`].
    pub fn add_dataset(&mut self, shard: usize, dataset: &Dataset) -> Result<usize> {
        let n = self.n_experts();
        let s = self
            .shards
            .get_mut(shard)
            .ok_or(FrameworkError::InvalidParam {
                name: "shard",
                value: shard as f64,
                reason: "an index below the number of shards",
            })?;
        s.add_dataset_seeded(dataset, n)
            .map_err(|e| FrameworkError::InShard {
                shard,
                source: Box::new(e),
            })
    }

    /// The shards joined back into one library (experts in shard order; the inverse of
    /// [`Library::into_shards`]).
    pub fn into_library(self) -> Library {
        let mut shards = self.shards.into_iter();
        // `new` refuses an empty list, so there is a first shard.
        let Some(mut lib) = shards.next() else {
            unreachable!("ShardedLibrary::new refuses no shards")
        };
        for s in shards {
            let off = lib.experts.len();
            lib.experts.extend(s.experts);
            if let (Some(c), Some(d)) = (lib.communication.as_mut(), s.communication) {
                c.augmented.extend(d.augmented);
            }
            let r = &mut lib.report;
            r.gmm_iters.extend(s.report.gmm_iters);
            r.log_marginal_likelihood
                .extend(s.report.log_marginal_likelihood);
            r.gp_jitter.extend(s.report.gp_jitter);
            r.gmm_not_converged.extend(
                s.report
                    .gmm_not_converged
                    .into_iter()
                    .map(|(d, j)| (d + off, j)),
            );
        }
        lib.report.at_bound = lib.bound_counts();
        lib
    }
}

/// The first library-wide part in which `b` differs from `a`, if any.
fn first_difference(a: &Library, b: &Library) -> Option<&'static str> {
    let comm = |c: &Option<Communication>| {
        c.as_ref()
            .map(|c| (c.gp.clone(), c.members.clone(), c.x.clone(), c.y.clone()))
    };
    let checks: [(&'static str, bool); 16] = [
        ("parameters", a.params == b.params),
        ("dimensions", a.dims == b.dims),
        ("Θ codec", a.codec == b.codec),
        ("Θ standardisation", a.standardisation == b.standardisation),
        ("task scaling", a.task_scaler == b.task_scaler),
        ("frame assignment", a.frames == b.frames),
        ("time range", a.time_range == b.time_range),
        ("time windows", a.partition == b.partition),
        (
            "length-scale bounds",
            a.length_scale_bounds == b.length_scale_bounds,
        ),
        ("prior variance", a.prior_variance == b.prior_variance),
        ("shared hyperparameters", a.shared == b.shared),
        ("library trend", a.trend == b.trend),
        ("duration model", a.timing == b.timing),
        ("path residual basis", a.residual == b.residual),
        ("task blend", a.blend == b.blend),
        (
            "communication expert",
            comm(&a.communication) == comm(&b.communication),
        ),
    ];
    checks.iter().find(|(_, same)| !same).map(|(what, _)| *what)
}
