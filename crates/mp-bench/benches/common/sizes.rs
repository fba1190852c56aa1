//! Benchmark sizes for every crate, kept in one place (one section per crate).
//! Include from a bench with `#[path = "common/sizes.rs"] mod sizes;`.
#![allow(dead_code)]

// --- mp-gmm ---
/// EM sample counts (issue 2: N = 2,000 / 20,000 / 200,000).
pub const GMM_EM_N: [usize; 3] = [2_000, 20_000, 200_000];
/// EM component counts.
pub const GMM_EM_K: [usize; 2] = [3, 7];
/// EM data dimension.
pub const GMM_EM_D: usize = 3;
/// Fixed EM iteration count (run with `tol = 0`).
pub const GMM_EM_ITERS: usize = 100;
/// E-step bench (issue 23): N × D = 200,000 × 3, K = 7, this many EM iterations per sample.
pub const GMM_ESTEP: (usize, usize, usize) = (200_000, 7, 10);
/// Thread counts: 1 = serial path, 2 = rayon's global pool on this 2-core machine.
pub const GMM_THREADS: [usize; 2] = [1, 2];
/// GMR query times and components.
pub const GMM_GMR_QUERIES: usize = 10_000;
/// Components of the GMR benchmark mixture.
pub const GMM_GMR_K: usize = 7;

// --- mp-gp ---
/// Training rows for the GP LML+gradient benchmarks (issue 3: n = 4 … 2048).
pub const GP_LML_N: &[usize] = &[4, 16, 64, 256, 1024, 2048];
/// Training rows for the GP fit benchmarks (fits at 1024/2048 take seconds each).
pub const GP_FIT_N: &[usize] = &[4, 16, 64, 256, 1024, 2048];
/// GP input dimension d.
pub const GP_D: usize = 3;
/// GP output columns p benchmarked (one factorisation shared by all outputs).
pub const GP_P: &[usize] = &[1, 30];
/// Query points per GP prediction-throughput sample.
pub const GP_N_QUERIES: usize = 1000;
/// Experts per "library" fit at the paper's size (n = 4 rows, p = 30 outputs).
pub const GP_N_EXPERTS: usize = 1000;
/// Experts of one shared-hyperparameter fit (Eq. (14)): the paper's library of 12, and 1,000.
pub const GP_SHARED_EXPERTS: &[usize] = &[12, 1000];
/// Rows (demonstrations) per expert of the shared fit.
pub const GP_SHARED_N: usize = 4;
/// Input dimension of the shared fit (a planar task frame `[x, y, cos yaw, sin yaw]`).
pub const GP_SHARED_D: usize = 4;

// --- mp-bcm / mp-framework ---
/// Experts fused by one single-query fusion (issue 4: the paper's M = 12, then 1,000 / 10,000).
pub const BCM_FUSE_M: [usize; 3] = [12, 1_000, 10_000];
/// Θ entries fused per query (K = 3 components of D = 3: 3 · (1 + 3 + 6)).
pub const BCM_P: usize = 30;
/// Query points of the batch fusion (issue 4's numpy reference: 1,000).
pub const BCM_BATCH_QUERIES: usize = 1_000;
/// Experts of the batch fusion (numpy reference: 80 ms for M = 1,000, 5 s for M = 10,000).
pub const BCM_BATCH_M: [usize; 2] = [1_000, 10_000];
/// Experts trained per library (issue 4: M = 12, 100, 1,000).
pub const FRAMEWORK_TRAIN_M: [usize; 3] = [12, 100, 1_000];
/// Demonstrations per dataset (issue 4: n = 4 and 50).
pub const FRAMEWORK_TRAIN_N: [usize; 2] = [4, 50];
/// Training thread counts.
pub const FRAMEWORK_THREADS: [usize; 2] = [1, 2];
/// Samples per synthetic demonstration.
pub const FRAMEWORK_SAMPLES: usize = 50;

// --- mp-tpgmm ---
/// Demonstrations of the TP-GMM benchmark (issue 5: pbdlib-python's 72 ms workload).
pub const TPGMM_DEMOS: usize = 4;
/// Samples per demonstration (and time steps per reproduction).
pub const TPGMM_POINTS: usize = 200;
/// Task frames per demonstration (start and task frame).
pub const TPGMM_FRAMES: usize = 2;
/// Components K.
pub const TPGMM_K: usize = 3;
/// New frame pairs reproduced after the fit.
pub const TPGMM_NEW_FRAMES: usize = 4;
/// Fixed EM iteration count of the per-iteration benchmark (pbdlib's cap).
pub const TPGMM_FIXED_ITERS: usize = 100;

// --- yumi-kin ---
/// Waypoints of the full-check trajectory (issue 6: 200).
pub const YUMI_TRAJ_WAYPOINTS: usize = 200;
/// Random reachable targets cycled through by the cold-IK benchmark.
pub const YUMI_IK_TARGETS: usize = 64;
