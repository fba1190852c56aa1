//! Bodies of the fuzz targets, shared by the cargo-fuzz binaries (`tests/fuzz/fuzz_targets/*.rs`)
//! and the corpus replay test (`crates/mpfuse/tests/fuzz_corpus.rs`), both through `#[path]`.
//!
//! Every body asserts the same invariant: whatever the bytes, the function under test never
//! panics, returns `Ok` or a typed error, and an `Ok` result holds no NaN (and no infinity where
//! the type promises finite values). Anything that is `Ok` is also *used* once (GMR, GP and
//! library predictions, forward kinematics) so that a value which decodes but breaks a later
//! invariant is caught here and not in a user's program.
//!
//! Only the public API of `mpfuse` is used. File-based loaders (CSV, NPY) get the bytes through a
//! temporary file in the system's temporary folder, one file name per call.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use mpfuse::bcm::{Bcm, BcmParams, ExpertPredictions, FusionRule, Prior};
use mpfuse::framework::{PredictOptions, TimeGrid};
use mpfuse::io::{self, HEADER_LEN, MAGIC, Manifest};
use mpfuse::models::{GmmModel, GpModel, LibraryModel, TpGmmModel};
use mpfuse::tpgmm::Frame;
use mpfuse::yumi::KinTree;

/// Panics with `what` unless every value is finite.
fn assert_finite<'a>(what: &str, values: impl IntoIterator<Item = &'a f64>) {
    for (i, v) in values.into_iter().enumerate() {
        assert!(v.is_finite(), "{what}: value {i} is {v} in an Ok result");
    }
}

/// CRC32 (IEEE), bitwise: the same checksum as the container's `crc32fast::hash`.
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in bytes {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 != 0 {
                (c >> 1) ^ 0xEDB8_8320
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// `data` with a valid header around its payload part (magic, version 1, its kind code, the real
/// length and checksum), so that mutations reach the bincode payload instead of stopping at the
/// checksum. `None` if `data` is shorter than a header.
pub fn reseal(data: &[u8]) -> Option<Vec<u8>> {
    if data.len() < HEADER_LEN {
        return None;
    }
    let payload = &data[HEADER_LEN..];
    let mut out = Vec::with_capacity(data.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&io::FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&data[10..12]);
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32(payload).to_le_bytes());
    out.extend_from_slice(payload);
    Some(out)
}

// ----------------------------------------------------------------------------------------------
// model_decode

/// Model files: the raw bytes, then the same bytes resealed (valid header and checksum), decoded
/// as every payload kind; JSON exports when the bytes are UTF-8. `Ok` models are used once.
pub fn model_decode(data: &[u8]) {
    decode_all(data);
    if let Some(sealed) = reseal(data) {
        decode_all(&sealed);
    }
}

fn decode_all(bytes: &[u8]) {
    if let Ok(h) = io::parse_header(bytes, bytes.len() as u64) {
        assert_eq!(
            h.payload_len as usize + HEADER_LEN,
            bytes.len(),
            "header vouched for a wrong length"
        );
    }
    let _ = io::open(bytes);
    let text = std::str::from_utf8(bytes).ok();
    decode_as::<GmmModel>(bytes, text, use_gmm);
    decode_as::<GpModel>(bytes, text, use_gp);
    decode_as::<LibraryModel>(bytes, text, use_library);
    decode_as::<TpGmmModel>(bytes, text, use_tpgmm);
}

/// Decodes `bytes` (and `text` as a JSON export) as a `T`; whatever decodes is `check`ed.
fn decode_as<T: io::ModelPayload>(bytes: &[u8], text: Option<&str>, check: fn(&T)) {
    if let Ok(m) = io::decode::<T>(bytes) {
        check(&m);
    }
    if let Some(text) = text
        && let Ok(m) = io::import_json::<T>(text)
    {
        check(&m);
    }
}

/// Query points to try for a model whose time range is `range`.
fn probe_times(range: [f64; 2]) -> Vec<f64> {
    let mut t = vec![0.0, 1.0];
    if range.iter().all(|v| v.is_finite()) {
        t.extend([range[0], range[1], 0.5 * range[0] + 0.5 * range[1]]);
    }
    t
}

/// A decoded GMM: every parameter finite, and GMR on dimension 0 gives finite results or errors.
fn use_gmm(m: &GmmModel) {
    let gmm = &m.gmm;
    assert_finite("gmm weights", gmm.weights());
    for c in gmm.components() {
        assert_finite("gmm mean", c.mean().iter());
        assert_finite("gmm covariance", c.cov().iter());
    }
    if gmm.dim() < 2 {
        return;
    }
    if let Ok(gmr) = gmm.gmr(&[0]) {
        for t in probe_times(m.input_range) {
            if let Ok(p) = gmr.predict(&[t]) {
                assert_finite("gmr mean", p.mean.iter());
                assert_finite("gmr covariance", p.cov.iter());
            }
        }
    }
}

/// A decoded GP: predictions at a few points are finite, variances non-negative.
fn use_gp(m: &GpModel) {
    let gp = &m.gp;
    let d = gp.n_inputs();
    if d > 64 {
        return;
    }
    for x in [0.0, 1.0, -3.0] {
        if let Ok(p) = gp.predict(&vec![x; d]) {
            assert_finite("gp mean", p.mean.iter());
            assert_finite("gp variance", p.variance.iter());
            assert!(
                p.latent_variance >= 0.0,
                "negative GP variance {}",
                p.latent_variance
            );
        }
    }
}

/// A decoded library: a prediction at Q = 0 (and at a training-like point) with every rule.
fn use_library(m: &LibraryModel) {
    let lib = &m.library;
    let dims = lib.dims();
    if dims.task_dim > 64 || lib.n_experts() > 64 {
        return;
    }
    for rule in FusionRule::ALL {
        let mut opts = PredictOptions::new(rule);
        opts.times = TimeGrid::Uniform { n_steps: 4 };
        if let Ok(p) = lib.predict(&vec![0.0; dims.task_dim], &opts) {
            assert_finite("library theta", p.theta.iter());
            assert_finite("library trajectory mean", p.trajectory.mean.iter());
            for c in &p.trajectory.cov {
                assert_finite("library trajectory covariance", c.iter());
            }
        }
    }
}

/// A decoded TP-GMM: reproduction with identity frames over a few times.
fn use_tpgmm(m: &TpGmmModel) {
    let model = &m.model;
    let (dim, p) = (model.dim(), model.n_frames());
    if dim == 0 || dim > 16 || p > 16 {
        return;
    }
    let frames: Vec<Frame> = (0..p).map(|_| Frame::identity(dim)).collect();
    if let Ok(r) = model.reproduce(&frames, &probe_times(m.input_range)) {
        for s in 0..r.n_steps() {
            assert_finite("tpgmm mean", r.mean(s).iter());
            assert_finite("tpgmm covariance", r.cov(s).iter());
        }
    }
}

// ----------------------------------------------------------------------------------------------
// manifest_parse

/// Library manifests: TOML, or JSON when the first byte is `{` (after blanks), and both for
/// valid UTF-8. An `Ok` manifest has consistent, finite task vectors and valid frames.
pub fn manifest_parse(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz/library.toml");
    let base = Path::new("fuzz");
    for json in [false, true] {
        if let Ok(m) = Manifest::parse(text, json, path, base) {
            let n = m.task_len();
            let n_frames = m.n_frames();
            assert!(n > 0, "empty task vectors accepted");
            for ds in &m.datasets {
                assert!(
                    !ds.demos.is_empty(),
                    "dataset without demonstrations accepted"
                );
                for demo in &ds.demos {
                    assert_eq!(demo.task.len(), n, "task lengths differ");
                    assert_finite("manifest task", &demo.task);
                    assert_eq!(demo.frames.len(), n_frames, "frame counts differ");
                    for f in &demo.frames {
                        let (a, b) = f.affine().expect("a frame that passed validation");
                        assert_finite("frame matrix", a.iter().flatten());
                        assert_finite("frame origin", &b);
                    }
                }
            }
            if let Some(yaw) = m.task_yaw {
                assert!(yaw.iter().all(|&i| i < n), "task_yaw out of range accepted");
            }
        }
    }
}

// ----------------------------------------------------------------------------------------------
// csv_load, npy_load

static FILE_COUNTER: AtomicUsize = AtomicUsize::new(0);

/// A fresh temporary file holding `data`, removed when dropped.
struct TempFile(PathBuf);

impl TempFile {
    fn new(data: &[u8], ext: &str) -> TempFile {
        let n = FILE_COUNTER.fetch_add(1, Ordering::Relaxed);
        let path =
            std::env::temp_dir().join(format!("mpfuse-fuzz-{}-{n}.{ext}", std::process::id()));
        std::fs::write(&path, data).expect("write a temporary file");
        TempFile(path)
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// An `Ok` table is rectangular, finite and named; the demonstration view of it too.
fn check_table(t: &io::Table) {
    assert!(t.n_cols() > 0, "table without columns");
    assert!(t.n_rows() > 0, "table without rows");
    assert_eq!(t.data.len(), t.n_rows() * t.n_cols(), "ragged table");
    assert_finite("table", &t.data);
    if let Ok(demo) = t.demonstration() {
        assert!(demo.n_cols() == 3 || demo.n_cols() == 4);
        assert_eq!(demo.n_rows(), t.n_rows());
        let _ = demo.check_time_increasing();
    }
}

/// CSV demonstrations from arbitrary bytes.
pub fn csv_load(data: &[u8]) {
    let file = TempFile::new(data, "csv");
    if let Ok(t) = io::read_csv(&file.0) {
        check_table(&t);
    }
}

/// NumPy `.npy` arrays from arbitrary bytes, with default column names and with the manifest's.
pub fn npy_load(data: &[u8]) {
    let file = TempFile::new(data, "npy");
    if let Ok(t) = io::read_npy(&file.0, None) {
        check_table(&t);
    }
    let names: Vec<String> = ["t", "x", "y"].iter().map(|s| s.to_string()).collect();
    if let Ok(t) = io::read_npy(&file.0, Some(&names)) {
        assert_eq!(t.n_cols(), 3);
        check_table(&t);
    }
}

// ----------------------------------------------------------------------------------------------
// urdf_load

/// URDF text through yumi-kin's loader; an `Ok` tree gives finite forward kinematics for every
/// link at q = 0, and serial chains from the root to every link. Then the YuMi wrapper.
pub fn urdf_load(data: &[u8]) {
    let Ok(xml) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(tree) = KinTree::from_urdf_str(xml, Path::new("/pkg/root")) else {
        return;
    };
    let q = vec![0.0; tree.n_dof()];
    let mut all = Vec::new();
    tree.fk_all(&q, &mut all)
        .expect("FK of q = 0 on a loaded tree");
    let root = tree.links()[tree.root()].name.clone();
    for link in tree.links().iter().take(256) {
        let pose = tree.fk(&q, &link.name).expect("FK of a known link");
        assert_finite("fk translation", pose.translation.vector.iter());
        assert_finite("fk rotation", pose.rotation.coords.iter());
        if let Ok(chain) = tree.chain(&root, &link.name) {
            let _ = chain;
        }
    }
    let _ = mpfuse::yumi::Yumi::from_tree(tree);
}

// ----------------------------------------------------------------------------------------------
// bcm_fuse

/// Reads little-endian values off the fuzz input.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn u8(&mut self) -> u8 {
        let (b, rest) = self.0.split_first().map_or((0, &[][..]), |(b, r)| (*b, r));
        self.0 = rest;
        b
    }

    /// A value: mostly a "reasonable" number from one byte pair, sometimes a raw `f64` (any bit
    /// pattern: NaN, inf, subnormals, 1e±300).
    fn f64(&mut self) -> f64 {
        let tag = self.u8();
        if tag >= 0xF0 && self.0.len() >= 8 {
            let mut b = [0u8; 8];
            b.copy_from_slice(&self.0[..8]);
            self.0 = &self.0[8..];
            return f64::from_le_bytes(b);
        }
        let v = f64::from(self.u8()) / 16.0;
        // tag picks a sign and a decade in 1e-12 … 1e12
        let decade = i32::from(tag % 25) - 12;
        let s = if tag & 0x80 != 0 { -1.0 } else { 1.0 };
        s * v * 10f64.powi(decade)
    }
}

/// Fusion of random expert predictions: shape, rule, fallback, precision ratio and every value
/// from the bytes. `Ok` results have finite means, finite positive variances and finite weights.
pub fn bcm_fuse(data: &[u8]) {
    let mut b = Bytes(data);
    let n_experts = usize::from(b.u8() % 17);
    let n_queries = usize::from(b.u8() % 4) + 1;
    let n_outputs = usize::from(b.u8() % 4) + 1;
    let rule = FusionRule::ALL[usize::from(b.u8()) % FusionRule::ALL.len()];
    let flags = b.u8();
    let mut params = BcmParams::new(rule);
    params.fallback = FusionRule::ALL[usize::from(flags) % FusionRule::ALL.len()];
    params.parallel = flags & 0x80 != 0;
    if flags & 0x40 != 0 {
        params.min_precision_ratio = b.f64();
    }
    let Ok(bcm) = Bcm::new(params) else {
        return;
    };
    let n = n_experts * n_queries * n_outputs;
    let mut mean = Vec::with_capacity(n);
    let mut var = Vec::with_capacity(n);
    for _ in 0..n {
        mean.push(b.f64());
        var.push(b.f64().abs());
    }
    let prior_var: Vec<f64> = (0..n_outputs).map(|_| b.f64().abs()).collect();
    let prior_mean: Vec<f64> = (0..n_outputs).map(|_| b.f64()).collect();
    let prior = if flags & 0x20 != 0 {
        Prior::new(&prior_mean, &prior_var)
    } else {
        Prior::zero_mean(&prior_var)
    };
    let cells = n_queries * n_outputs;
    let comm_mean: Vec<f64> = (0..cells).map(|_| b.f64()).collect();
    let comm_var: Vec<f64> = (0..cells).map(|_| b.f64().abs()).collect();
    let comm = (flags & 0x10 == 0).then_some((&comm_mean[..], &comm_var[..]));

    // One query through `fuse` (the first query's predictions of every expert).
    let mut m1 = Vec::with_capacity(n_experts * n_outputs);
    let mut v1 = Vec::with_capacity(n_experts * n_outputs);
    for k in 0..n_experts {
        let off = k * cells;
        m1.extend_from_slice(&mean[off..off + n_outputs]);
        v1.extend_from_slice(&var[off..off + n_outputs]);
    }
    let comm1 = comm.map(|(m, v)| (&m[..n_outputs], &v[..n_outputs]));
    if let Ok(f) = bcm.fuse(&m1, &v1, &prior, comm1) {
        assert_finite("fused mean", &f.mean);
        assert_finite("fused variance", &f.var);
        assert!(
            f.var.iter().all(|&v| v > 0.0),
            "non-positive fused variance {:?}",
            f.var
        );
        assert_finite("fusion weights", &f.weights);
        assert_finite("base weights", &f.base_weight);
        assert_finite("expert weights", &f.expert_weight);
    }
    let Ok(experts) = ExpertPredictions::new(&mean, &var, n_experts, n_queries, n_outputs) else {
        return;
    };
    if let Ok(f) = bcm.fuse_batch(&experts, &prior, comm, true) {
        assert_finite("batch fused mean", &f.mean);
        assert_finite("batch fused variance", &f.var);
        assert!(
            f.var.iter().all(|&v| v > 0.0),
            "non-positive fused variance"
        );
        if let Some(w) = &f.weights {
            assert_finite("batch weights", w);
        }
    }
}

// ----------------------------------------------------------------------------------------------
// model_use

/// What the command line does with a model file: the bytes are decoded as every kind (raw, then
/// resealed, then as a JSON export when UTF-8), and every model that decodes goes through the
/// logic of `mpfuse inspect` (its summary), `gmm regress`, `predict` (every rule, with and
/// without the band, and a task of the wrong length), `tpgmm reproduce` (frames from command-line
/// values) and `check` (waypoints and a short feasibility check), and every trajectory through
/// the CSV, JSON and RAPID writers and back through the trajectory reader. Invariants: no panic;
/// a trajectory the facade returned is valid, writes a rectangular CSV whose header names every
/// field, reads back with the same columns and steps, and gives waypoints.
pub fn model_use(data: &[u8]) {
    use_all(data);
    if let Some(sealed) = reseal(data) {
        use_all(&sealed);
    }
}

fn use_all(bytes: &[u8]) {
    let text = std::str::from_utf8(bytes).ok();
    decode_as::<GmmModel>(bytes, text, cli_gmm);
    decode_as::<GpModel>(bytes, text, cli_gp);
    decode_as::<LibraryModel>(bytes, text, cli_library);
    decode_as::<TpGmmModel>(bytes, text, cli_tpgmm);
}

/// `mpfuse inspect`: the summary of any decoded model serialises.
fn inspect(summary: &impl std::fmt::Display) {
    assert!(!summary.to_string().is_empty(), "empty inspect summary");
}

/// `mpfuse gmm regress` over the model's own range and over a given one.
fn cli_gmm(m: &GmmModel) {
    inspect(&m.summary());
    if m.gmm.dim() > 16 {
        return;
    }
    for (from, to, steps) in [(None, None, 3), (Some(0.0), Some(1.0), 1)] {
        if let Ok(traj) = m.regress(from, to, steps) {
            assert_eq!(traj.t.len(), steps, "gmr trajectory length");
            assert_eq!(traj.columns, m.columns[1..], "gmr trajectory columns");
            use_trajectory(&traj);
        }
    }
    assert!(m.regress(None, None, 0).is_err(), "0 steps accepted");
}

/// `mpfuse inspect` on a GP model (no other command reads one).
fn cli_gp(m: &GpModel) {
    inspect(&m.summary());
}

/// `mpfuse predict` with every rule, the band once, and a task of the wrong length.
fn cli_library(m: &LibraryModel) {
    inspect(&m.summary());
    let dims = m.library.dims();
    if dims.task_dim > 64 || m.library.n_experts() > 64 || dims.dim > 16 {
        return;
    }
    let task = vec![0.0; dims.task_dim];
    for (i, rule) in FusionRule::ALL.into_iter().enumerate() {
        let mut opts = PredictOptions::new(rule);
        opts.times = TimeGrid::Uniform { n_steps: 3 };
        if i == 0 {
            opts.band = Some(mpfuse::framework::BandMethod::SigmaPoints);
        }
        if let Ok((pred, traj)) = m.predict_trajectory(&task, &opts) {
            assert_finite("library theta", pred.theta.iter());
            assert_eq!(traj.columns, m.meta.columns[1..], "predicted columns");
            use_trajectory(&traj);
        }
    }
    let long = vec![0.0; dims.task_dim + 1];
    assert!(
        m.predict_trajectory(&long, &PredictOptions::default())
            .is_err(),
        "a task of the wrong length accepted"
    );
}

/// `mpfuse tpgmm reproduce` with frames from command-line values.
fn cli_tpgmm(m: &TpGmmModel) {
    inspect(&m.summary());
    let (dim, p) = (m.model.dim(), m.model.n_frames());
    if dim > 16 || p > 16 {
        return;
    }
    let values: &[f64] = match dim {
        3 => &[0.1, -0.2, 0.3],
        _ => &[0.1, -0.2, 0.05, 1.0, 0.0, 0.0, 0.0],
    };
    let Ok(frame) = m.frame(values) else {
        assert!(dim != 3 && dim != 4, "a valid frame rejected");
        return;
    };
    assert!(
        m.frame(&[f64::NAN, 0.0, 0.0]).is_err(),
        "NaN frame accepted"
    );
    let frames = vec![frame; p];
    if let Ok(traj) = m.reproduce_trajectory(&frames, 3) {
        assert_eq!(traj.columns, m.columns[1..], "reproduced columns");
        use_trajectory(&traj);
    }
}

/// One YuMi model for every call (loading the URDF is slow).
fn yumi() -> Option<&'static mpfuse::yumi::Yumi> {
    static YUMI: std::sync::OnceLock<Option<mpfuse::yumi::Yumi>> = std::sync::OnceLock::new();
    YUMI.get_or_init(|| mpfuse::yumi::Yumi::new().ok()).as_ref()
}

/// A trajectory returned by the facade: the writers and readers of `predict`/`regress`/
/// `reproduce` output and `check`.
fn use_trajectory(traj: &io::Trajectory) {
    if let Err(e) = traj.validate() {
        panic!("the facade returned an invalid trajectory: {e}");
    }
    let csv = traj.to_csv().expect("a valid trajectory writes CSV");
    let mut lines = csv.lines();
    let n_fields = lines.next().expect("CSV header").split(',').count();
    for (i, line) in lines.enumerate() {
        assert_eq!(
            line.split(',').count(),
            n_fields,
            "CSV row {i} does not match its header"
        );
    }
    let file = TempFile::new(csv.as_bytes(), "csv");
    let back = io::read_trajectory(&file.0);
    // `check` reads CSV positions by name (`x`, `y`[, `z`]); other names are a typed error.
    if traj.columns == ["x", "y"] || traj.columns == ["x", "y", "z"] {
        let back = back.expect("a written CSV trajectory reads back");
        assert_eq!(back.columns, traj.columns, "CSV round trip columns");
        assert_eq!(back.t, traj.t, "CSV round trip times");
        assert_eq!(back.mean, traj.mean, "CSV round trip means");
    }
    let file = TempFile::new(traj.to_json().as_bytes(), "json");
    let back = io::read_trajectory(&file.0).expect("a written JSON trajectory reads back");
    assert_eq!(&back, traj, "JSON round trip");
    if traj.columns.len() > 3 {
        assert!(io::rapid_module(traj, &io::RapidOptions::default()).is_err());
        return;
    }
    io::rapid_module(traj, &io::RapidOptions::default())
        .expect("a valid 2-D/3-D trajectory writes RAPID");
    let q = traj.orientation.unwrap_or(io::quat_from_yaw(0.0));
    let waypoints = mpfuse::models::waypoints(traj, 0.0, Some(q))
        .expect("a valid 2-D/3-D trajectory gives waypoints");
    assert_eq!(waypoints.len(), traj.t.len());
    let Some(yumi) = yumi() else { return };
    // `check` itself, kept short: two waypoints, few IK iterations and restarts.
    let mut opts = mpfuse::yumi::CheckOptions::default();
    opts.ik.max_iter = 20;
    opts.ik.n_restarts = 1;
    let n = waypoints.len().min(2);
    if let Ok(r) = yumi.check_trajectory(
        mpfuse::yumi::Arm::Right,
        &waypoints[..n],
        &mpfuse::yumi::Scene::default_cell(),
        &opts,
    ) {
        assert_eq!(r.n_waypoints, n);
        assert!(r.n_reached <= n);
    }
}
