//! The JSON Schemas under `schemas/`, generated from the Rust types so code and schema cannot
//! drift (a test checks the committed files are current).

use std::path::Path;

use crate::error::{Error, IoContext, Result};

/// `(file name, schema)` of every generated schema.
pub fn all() -> Vec<(&'static str, serde_json::Value)> {
    let mut all = vec![
        ("momo.schema.json", crate::manifest::schema()),
        ("plan.schema.json", crate::ingest::plan_file::schema()),
        (
            "chunks.table.json",
            table(
                "features/chunks.parquet",
                "One row per chunk; `dct` holds C × J values, coefficient-major.",
                &crate::dataset::features::chunks_schema(1),
            ),
        ),
        (
            "swap_pairs.table.json",
            table(
                "features/swap_pairs.parquet",
                "One row per (base chunk, donor chunk) pair; rank orders a base's donors.",
                &crate::dataset::swap_pairs::schema(),
            ),
        ),
        (
            "latents.table.json",
            table(
                "latents Parquet (report --latents)",
                "One row per encoded chunk or rollout, written by the trainer. id, source (train | rollout), task and mode_scaler are required, and at least one of z_sp / z_te; every vector of a stream has the same width. Lists may also be large_list or fixed_size_list, floats float32 or float64, strings large_string or string_view; episode_index, chunk_id, codes_sp, codes_te are optional.",
                &crate::report::latents::schema(),
            ),
        ),
    ];
    all.push((
        "rollouts.table.json",
        table(
            "ROLLOUTS/rollouts.parquet (momo-data rollout; report --rollouts)",
            "One row per rollout episode: completion = key poses reached in order / key poses of the task, success = the task done (every key pose in order, and for a task that grasps the object taken and held or set down within 0.10 m of its place; the episode ends there), success_frame = the frame it was done at, clamps = joint commands clamped to the position or velocity limits, policy_latency_ms null unless --record-latency; query_frames and, when the policy returned them, its codes per query.",
            &crate::sim::rollouts::schema(),
        ),
    ));
    all.extend(crate::trainer::schemas());
    all.extend(crate::sim::policy::schemas());
    all
}

/// A Parquet table layout as JSON: the Arrow schema the writer uses, column by column.
fn table(path: &str, description: &str, schema: &arrow_schema::Schema) -> serde_json::Value {
    let columns = crate::dataset::tables::columns(schema);
    serde_json::json!({"table": path, "description": description, "columns": columns})
}

/// Write the schemas into `dir`, or with `check` report which ones differ.
pub fn write_all(dir: &Path, check: bool) -> Result<Vec<String>> {
    let mut stale = Vec::new();
    std::fs::create_dir_all(dir).at(dir)?;
    for (name, schema) in all() {
        let path = dir.join(name);
        let text = serde_json::to_string_pretty(&schema).expect("json") + "\n";
        if check {
            if std::fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
                stale.push(path.display().to_string());
            }
        } else {
            crate::fsutil::write_atomic(&path, text.as_bytes())?;
        }
    }
    if check && !stale.is_empty() {
        return Err(Error::Many {
            summary: "schemas are out of date (run `cargo run -- schemas --out schemas`)".into(),
            list: stale,
        });
    }
    Ok(stale)
}
