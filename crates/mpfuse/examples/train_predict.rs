//! Train the example library from its manifest and predict a trajectory for a new task frame.
//!
//! `cargo run -p mpfuse --example train_predict` (from the repository root).

use mpfuse::prelude::*;

fn main() -> Result<()> {
    let manifest = Manifest::load("assets/example/library.toml")?;
    let model = LibraryModel::train(&manifest, &LibraryParams::new(3))?;
    let q = [0.38, -0.24, 1.0, 0.0];
    for rule in [FusionRule::Bcm, FusionRule::Rbcm, FusionRule::Gpoe] {
        let (pred, traj) = model.predict_trajectory(&q, &PredictOptions::new(rule))?;
        let end = traj.mean.last().expect("non-empty trajectory");
        let weights: Vec<String> = model
            .meta
            .datasets
            .iter()
            .zip(&pred.experts)
            .map(|(name, e)| format!("{name} {:.2}", e.weight))
            .collect();
        println!(
            "{rule:?}: end point ({:.3}, {:.3}, {:.3}); expert weights: {}",
            end[0],
            end[1],
            end[2],
            weights.join(", ")
        );
    }
    Ok(())
}
