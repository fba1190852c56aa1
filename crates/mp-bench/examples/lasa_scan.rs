//! Scans framework configurations on the 12 LASA shapes under both time protocols and prints
//! the mean RMS / path / end error of each, beside TP-GMM, contextual ProMP and the sanity
//! baselines (a development aid for issue 20: every lead is measured on all shapes, never one).
//!
//! `cargo run --release -p mp-bench --example lasa_scan [FILTER…]`: only the variants whose name
//! contains one of the filters (all without one).
use mp_bench::real::{self, Protocol};
use mpfuse::framework::{
    CovarianceEncoding, FramePolicy, HyperMode, LibraryParams, MeanFunction, ThetaEnd, TimeAxis,
    TimePartition, Trend,
};

fn main() {
    let dir = real::lasa_dir();
    let k = 8;
    let mut configs: Vec<(String, LibraryParams)> = real::configurations(k);
    let which: Vec<String> = std::env::args().skip(1).collect();
    let mut add = |name: &str, f: &dyn Fn(&mut LibraryParams)| {
        if which.is_empty() || which.iter().any(|w| name.contains(w.as_str())) {
            let mut p = LibraryParams::new(k);
            f(&mut p);
            configs.push((name.to_string(), p));
        }
    };
    add("no-trend", &|p| p.trend = Trend::None);
    add("given-time", &|p| p.time_axis = TimeAxis::Given);
    add("linear-basis", &|p| p.mean = MeanFunction::Linear);
    add("per-demo-windows", &|p| {
        p.time_partition = TimePartition::PerDemo;
        p.encoding = CovarianceEncoding::MatrixLog;
    });
    add("per-expert", &|p| p.hyper_mode = HyperMode::PerExpert);
    add("product", &|p| {
        p.frames = FramePolicy::Product;
        p.theta_end = ThetaEnd::ComponentMean;
    });
    add("no-residual", &|p| p.path_residual = 0);
    add("no-blend", &|p| p.task_blend = false);
    add("residual-20", &|p| p.path_residual = 20);
    add("global-frames", &|p| p.frames = FramePolicy::Global);
    add("k5", &|p| p.n_components = 5);
    add("k12", &|p| p.n_components = 12);
    for protocol in Protocol::ALL {
        let mut reports = Vec::new();
        for shape in real::LASA_SHAPES {
            let r = real::eval_shape(&dir, shape, protocol, &configs, 0).expect("eval");
            reports.push(r);
        }
        println!("{}", protocol.id());
        for (name, m) in real::overall(&reports, protocol) {
            println!(
                "  {name:32} RMS {:.3} path {:.3} end {:.3}",
                m.rms, m.path, m.end
            );
        }
    }
}
