//! Every data and policy error is a typed `Err`, never a panic.

use nalgebra::DMatrix;

use super::{hyp, toy};
use crate::{
    DataKind, Gp, GpError, GpParams, Hyperparameter, Hyperparameters, Kernel, OutputScaling,
    Tuning, log_marginal_likelihood_and_gradient,
};

#[test]
fn empty_data_is_rejected() {
    let x = DMatrix::<f64>::zeros(0, 2);
    let y = DMatrix::<f64>::zeros(0, 1);
    assert!(matches!(
        GpParams::default().fit(&x, &y),
        Err(GpError::EmptyData { n_rows: 0, .. })
    ));
    let (x, _) = toy(3, 2, 1);
    let y = DMatrix::<f64>::zeros(3, 0);
    assert!(matches!(
        GpParams::default().fit(&x, &y),
        Err(GpError::EmptyData { n_outputs: 0, .. })
    ));
    assert!(matches!(
        GpParams::default().fit_shared(&[]),
        Err(GpError::EmptyData { .. })
    ));
}

#[test]
fn non_finite_values_are_located() {
    let (mut x, mut y) = toy(4, 2, 2);
    x[(2, 1)] = f64::NAN;
    assert!(matches!(
        GpParams::default().fit(&x, &y),
        Err(GpError::NonFinite {
            kind: DataKind::Inputs,
            row: 2,
            col: 1,
            ..
        })
    ));
    x[(2, 1)] = 0.5;
    y[(3, 0)] = f64::INFINITY;
    assert!(matches!(
        GpParams::default().fit(&x, &y),
        Err(GpError::NonFinite {
            kind: DataKind::Outputs,
            row: 3,
            col: 0,
            ..
        })
    ));
    y[(3, 0)] = 0.5;
    let gp = GpParams::default().fit(&x, &y).unwrap();
    assert!(matches!(
        gp.predict(&[0.0, f64::NAN]),
        Err(GpError::NonFinite {
            kind: DataKind::Query,
            col: 1,
            ..
        })
    ));
}

#[test]
fn mismatched_rows_and_dimensions() {
    let (x, _) = toy(4, 2, 1);
    let (_, y) = toy(5, 2, 1);
    assert!(matches!(
        GpParams::default().fit(&x, &y),
        Err(GpError::RowMismatch {
            x_rows: 4,
            y_rows: 5
        })
    ));
    let (x, y) = toy(4, 2, 1);
    let gp = GpParams::default().fit(&x, &y).unwrap();
    assert!(matches!(
        gp.predict(&[0.0]),
        Err(GpError::DimensionMismatch {
            expected: 2,
            found: 1,
            ..
        })
    ));
    let wrong = Hyperparameters {
        length_scales: vec![1.0; 3],
        ..hyp(2)
    };
    assert!(matches!(
        Gp::with_hyperparameters(Kernel::Matern52, wrong, &x, &y, &OutputScaling::None),
        Err(GpError::DimensionMismatch {
            expected: 2,
            found: 3,
            ..
        })
    ));
    let (x3, y3) = toy(4, 3, 1);
    assert!(matches!(
        GpParams::default().fit_shared(&[(&x, &y), (&x3, &y3)]),
        Err(GpError::DimensionMismatch {
            expected: 2,
            found: 3,
            ..
        })
    ));
    let params = GpParams::default().length_scales(vec![Tuning::default(); 3]);
    assert!(matches!(
        params.fit(&x, &y),
        Err(GpError::DimensionMismatch {
            expected: 2,
            found: 3,
            ..
        })
    ));
}

#[test]
fn duplicate_inputs_without_noise_are_singular() {
    let x = DMatrix::from_row_slice(3, 1, &[0.0, 1.0, 0.0]);
    let y = DMatrix::from_row_slice(3, 1, &[0.0, 1.0, 0.5]);
    let h = Hyperparameters {
        signal_variance: 1.0,
        length_scales: vec![1.0],
        noise_variance: 0.0,
        bias_variance: 0.0,
        slope_variance: 0.0,
    };
    let dup = Err(GpError::DuplicateInputs {
        first: 0,
        second: 2,
    });
    assert_eq!(
        Gp::with_hyperparameters(
            Kernel::SquaredExponential,
            h.clone(),
            &x,
            &y,
            &OutputScaling::None
        )
        .map(|_| ()),
        dup
    );
    assert_eq!(
        log_marginal_likelihood_and_gradient(Kernel::Matern32, &h, &x, &y).map(|_| ()),
        dup
    );
    let params = GpParams::default().noise_variance(Tuning::Fixed(0.0));
    assert_eq!(params.fit(&x, &y).map(|_| ()), dup);
    // With noise the same data is fine.
    assert!(GpParams::default().fit(&x, &y).is_ok());
}

#[test]
fn invalid_bounds_and_values() {
    let (x, y) = toy(4, 1, 1);
    let inverted = GpParams::default().signal_variance(Tuning::Optimised {
        lower: 2.0,
        upper: 1.0,
    });
    assert!(matches!(
        inverted.fit(&x, &y),
        Err(GpError::InvalidBounds {
            hyperparameter: Hyperparameter::SignalVariance,
            lower: 2.0,
            upper: 1.0
        })
    ));
    let non_positive = GpParams::default().length_scale(Tuning::Optimised {
        lower: 0.0,
        upper: 1.0,
    });
    assert!(matches!(
        non_positive.fit(&x, &y),
        Err(GpError::InvalidBounds {
            hyperparameter: Hyperparameter::LengthScale { dim: 0 },
            ..
        })
    ));
    let infinite = GpParams::default().noise_variance(Tuning::Optimised {
        lower: 1e-3,
        upper: f64::INFINITY,
    });
    assert!(matches!(
        infinite.fit(&x, &y),
        Err(GpError::InvalidBounds {
            hyperparameter: Hyperparameter::NoiseVariance,
            ..
        })
    ));
    let fixed_neg = GpParams::default().signal_variance(Tuning::Fixed(-1.0));
    assert!(matches!(
        fixed_neg.fit(&x, &y),
        Err(GpError::InvalidHyperparameter { value: -1.0, .. })
    ));
    let bad = Hyperparameters {
        noise_variance: f64::NAN,
        ..hyp(1)
    };
    assert!(matches!(
        log_marginal_likelihood_and_gradient(Kernel::SquaredExponential, &bad, &x, &y),
        Err(GpError::InvalidHyperparameter {
            hyperparameter: Hyperparameter::NoiseVariance,
            ..
        })
    ));
    assert!(matches!(
        GpParams::default().max_iters(0).fit(&x, &y),
        Err(GpError::InvalidSetting {
            name: "max_iters",
            ..
        })
    ));
}

#[test]
fn invalid_given_scaling() {
    let (x, y) = toy(4, 1, 2);
    let short = OutputScaling::Given {
        mean: vec![0.0],
        scale: vec![1.0],
    };
    assert!(matches!(
        GpParams::default().output_scaling(short).fit(&x, &y),
        Err(GpError::DimensionMismatch {
            expected: 2,
            found: 1,
            ..
        })
    ));
    let zero = OutputScaling::Given {
        mean: vec![0.0, 0.0],
        scale: vec![1.0, 0.0],
    };
    assert!(matches!(
        GpParams::default().output_scaling(zero).fit(&x, &y),
        Err(GpError::InvalidScaling { column: 1, .. })
    ));
}
