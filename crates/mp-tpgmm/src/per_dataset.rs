//! One TP-GMM per dataset (the paper's Sec. 5.1: "every dataset could be seen as a
//! task-parametrised GMM model", Figs. 4 and 7).

use crate::{Frame, Reproduction, TpDemonstration, TpGmm, TpGmmError, TpGmmParams};

impl TpGmmParams {
    /// Fits one TP-GMM per dataset with these parameters (the paper's Figs. 4/7: each dataset's
    /// own TP-GMM, next to the fused framework), in dataset order.
    ///
    /// Cost: the sum of the per-dataset [`TpGmmParams::fit`]s; sequential, so deterministic.
    ///
    /// ```
    /// use mp_tpgmm::synthetic::planar_demos;
    /// use mp_tpgmm::{reproduce_per_dataset, TpGmmParams};
    /// let datasets = [planar_demos(4, 50, 0.005, 1), planar_demos(4, 50, 0.005, 2)];
    /// let models = TpGmmParams::default().fit_per_dataset(&datasets).unwrap();
    /// let frames = mp_tpgmm::synthetic::random_tasks(1, 1.0, 9)[0].frames();
    /// let repros = reproduce_per_dataset(&models, &frames, &[0.0, 0.5, 1.0]).unwrap();
    /// assert_eq!((models.len(), repros.len()), (2, 2));
    /// ```
    ///
    /// # Errors
    /// [`TpGmmError::NoDatasets`] for an empty list; any error of [`TpGmmParams::fit`] wrapped
    /// in [`TpGmmError::InDataset`] with the dataset's index.
    pub fn fit_per_dataset<D: AsRef<[TpDemonstration]>>(
        &self,
        datasets: &[D],
    ) -> Result<Vec<TpGmm>, TpGmmError> {
        if datasets.is_empty() {
            return Err(TpGmmError::NoDatasets);
        }
        datasets
            .iter()
            .enumerate()
            .map(|(i, d)| {
                self.fit(d.as_ref()).map_err(|e| TpGmmError::InDataset {
                    dataset: i,
                    source: Box::new(e),
                })
            })
            .collect()
    }
}

/// Reproduces the query (new frames, time grid) with every dataset's TP-GMM
/// ([`TpGmm::reproduce`], product then GMR), one [`Reproduction`] per model in order.
///
/// # Errors
/// [`TpGmmError::NoDatasets`] for no models; any error of [`TpGmm::reproduce`] wrapped in
/// [`TpGmmError::InDataset`] with the model's index.
pub fn reproduce_per_dataset(
    models: &[TpGmm],
    frames: &[Frame],
    times: &[f64],
) -> Result<Vec<Reproduction>, TpGmmError> {
    if models.is_empty() {
        return Err(TpGmmError::NoDatasets);
    }
    models
        .iter()
        .enumerate()
        .map(|(i, m)| {
            m.reproduce(frames, times)
                .map_err(|e| TpGmmError::InDataset {
                    dataset: i,
                    source: Box::new(e),
                })
        })
        .collect()
}
