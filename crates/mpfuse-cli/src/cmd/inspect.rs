//! `mpfuse inspect`.

use std::process::ExitCode;

use mpfuse::io::{PayloadKind, load_model, read_header};
use mpfuse::models::{GmmModel, GpModel, LibraryModel, TpGmmModel};
use serde_json::{Value, json};

use crate::cli::InspectArgs;
use crate::out::{CliResult, print_json};

pub fn inspect(a: &InspectArgs, json: bool) -> CliResult<ExitCode> {
    let path = &a.model;
    let (header, file_kind) = if crate::out::is_json_path(path) {
        (None, kind_of_json(path)?)
    } else {
        let h = read_header(path)?;
        (Some(h), h.kind)
    };
    let summary: Value = match file_kind {
        PayloadKind::Gmm => load_model::<GmmModel>(path)?.summary(),
        PayloadKind::Gp => load_model::<GpModel>(path)?.summary(),
        PayloadKind::Library => load_model::<LibraryModel>(path)?.summary(),
        PayloadKind::TpGmm => load_model::<TpGmmModel>(path)?.summary(),
        other => json!({ "kind": other.name() }),
    };
    let doc = json!({
        "file": path.display().to_string(),
        "kind": file_kind.name(),
        "format_version": header.map(|h| h.version),
        "payload_bytes": header.map(|h| h.payload_len),
        "crc32": header.map(|h| format!("{:08x}", h.crc32)),
        "json_export": header.is_none(),
        "summary": summary,
    });
    if json {
        print_json(&doc);
    } else {
        match header {
            Some(h) => outln!(
                "{}: mpfuse model file, format version {}, {} payload of {} bytes, CRC32 {:08x} (ok)",
                path.display(),
                h.version,
                h.kind,
                h.payload_len,
                h.crc32
            ),
            None => outln!(
                "{}: mpfuse JSON model export, {}",
                path.display(),
                file_kind
            ),
        }
        if let Value::Object(map) = &doc["summary"] {
            for (k, v) in map {
                match v {
                    Value::Array(items)
                        if items.iter().all(Value::is_object) && !items.is_empty() =>
                    {
                        outln!("  {k}:");
                        for item in items {
                            outln!("    {item}");
                        }
                    }
                    _ => outln!("  {k}: {v}"),
                }
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn kind_of_json(path: &std::path::Path) -> CliResult<PayloadKind> {
    #[derive(serde::Deserialize)]
    struct Probe {
        kind: PayloadKind,
    }
    let text = std::fs::read_to_string(path).map_err(|e| mpfuse::MpfuseError::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    let probe: Probe = serde_json::from_str(&text).map_err(|e| mpfuse::MpfuseError::ModelFile {
        path: path.to_path_buf(),
        source: mpfuse::io::ModelFileError::Json {
            message: e.to_string(),
        },
    })?;
    Ok(probe.kind)
}
