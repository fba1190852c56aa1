//! The doors agree: a manifest and the same numbers as arrays train the same model.

use std::path::PathBuf;

use super::*;
use crate::models::framework_datasets;

fn example() -> Manifest {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/example/library.toml");
    Manifest::load(path).unwrap()
}

/// The arrays door on the manifest's numbers, with the manifest's metadata.
fn from_arrays(m: &Manifest, opts: &TrainOptions) -> LibraryModel {
    let loaded = m.load_demos().unwrap();
    let meta = LibraryMeta {
        name: m.name.clone(),
        datasets: loaded.iter().map(|d| d.name.clone()).collect(),
        task_names: m.task_names.clone(),
        columns: loaded[0].demos[0].table.columns.clone(),
        ..LibraryMeta::default()
    };
    opts.train_datasets(meta, &framework_datasets(&loaded))
        .unwrap()
}

#[test]
fn arrays_with_the_manifests_task_frame_train_the_manifests_model() {
    let m = example();
    let from_manifest = TrainOptions::new(3).train_manifest(&m, &|_| {}).unwrap();
    let mut opts = TrainOptions::new(3);
    opts.task_frame = m.task_frame.clone();
    let arrays = from_arrays(&m, &opts);
    // the whole model, metadata included (task_yaw from the task frame's cos/sin pair)
    assert_eq!(
        crate::io::encode(&arrays).unwrap(),
        crate::io::encode(&from_manifest).unwrap()
    );
    assert_eq!(arrays, from_manifest);
    // without the declaration, arrays get the library without task frames: not the same model
    let plain = from_arrays(&m, &TrainOptions::new(3));
    assert!(plain.library.params().task_frame.is_none());
    assert_ne!(plain.library, from_manifest.library);
}

#[test]
fn defaults_train_no_communication_expert_and_auto_needs_demonstrations() {
    let m = example();
    let p = TrainOptions::new(3).library_params(12).unwrap();
    assert_eq!(p, LibraryParams::new(3));
    let mut opts = TrainOptions::new(3);
    opts.communication = Communication::Auto;
    opts.seed = 5;
    let p = opts.library_params(12).unwrap();
    assert_eq!(p.communication, Some(CommunicationParams::new(6, 5)));
    assert_eq!(
        opts.library_params(40).unwrap().communication,
        Some(CommunicationParams::new(MAX_AUTO_COMMUNICATION_DEMOS, 5))
    );
    let e = opts.library_params(3).unwrap_err();
    assert!(
        matches!(&e, MpfuseError::Invalid { message } if message.contains("at least 4")),
        "{e}"
    );
    assert!(
        !TrainOptions::new(3)
            .train_manifest(&m, &|_| {})
            .unwrap()
            .library
            .has_communication()
    );
}

#[test]
fn a_bad_task_frame_is_an_input_error() {
    let mut opts = TrainOptions::new(3);
    opts.task_frame = Some(TaskFrameSpec {
        position: vec![0, 1],
        yaw: Some([2, 3]),
        yaw_angle: Some(2),
        yaw_degrees: false,
        position_scale: 1.0,
    });
    assert!(matches!(
        opts.library_params(12),
        Err(MpfuseError::Invalid { .. })
    ));
    // an index outside the task vector is the framework's frame error
    let m = example();
    opts.task_frame = Some(TaskFrameSpec {
        position: vec![0, 7],
        yaw: None,
        yaw_angle: None,
        yaw_degrees: false,
        position_scale: 1.0,
    });
    let loaded = m.load_demos().unwrap();
    let e = opts
        .train_datasets(LibraryMeta::default(), &framework_datasets(&loaded))
        .unwrap_err();
    assert!(
        e.to_string().contains("task_frame") || e.to_string().contains("frame"),
        "{e}"
    );
}
