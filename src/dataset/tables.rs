//! Whole small Parquet tables read for `validate`'s checks, their columns held against the
//! schema their writer uses, and typed column access; a table that cannot be read is a
//! violation line, not an error.

use std::fs::File;
use std::path::Path;

use crate::error::Invalid;
use arrow_array::{Int64Array, RecordBatch};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

/// Every batch of the Parquet file at `path`, or `None` after pushing why it cannot be read.
pub fn read_batches(path: &Path, v: &mut Vec<String>) -> Option<Vec<RecordBatch>> {
    let open = || -> std::result::Result<Vec<RecordBatch>, Invalid> {
        let f = File::open(path).map_err(|e| e.to_string())?;
        let reader = ParquetRecordBatchReaderBuilder::try_new(f)
            .map_err(|e| e.to_string())?
            .build()
            .map_err(|e| e.to_string())?;
        reader
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(Invalid::from_error)
    };
    match open() {
        Ok(b) => Some(b),
        Err(e) => {
            v.push(format!(
                "{}: cannot be read as Parquet: {e}",
                path.display()
            ));
            None
        }
    }
}

/// Column `name` of `b` as int64, if it is one.
pub fn int_col<'a>(b: &'a RecordBatch, name: &str) -> Option<&'a Int64Array> {
    b.column_by_name(name)?
        .as_any()
        .downcast_ref::<Int64Array>()
}

/// Column `name` of `b` as strings, if it is one.
pub fn str_col(b: &RecordBatch, name: &str) -> Option<arrow_array::StringArray> {
    b.column_by_name(name)?
        .as_any()
        .downcast_ref::<arrow_array::StringArray>()
        .cloned()
}

/// A table's columns as `schemas/*.table.json` lists them: name, type (a fixed-size list as
/// `[C*J]`, whatever its width) and nullability.
pub fn columns(schema: &arrow_schema::Schema) -> Vec<serde_json::Value> {
    let ty = |t: &arrow_schema::DataType| match t {
        arrow_schema::DataType::FixedSizeList(f, _) => {
            format!("fixed_size_list<{}>[C*J]", f.data_type()).to_lowercase()
        }
        other => other.to_string().to_lowercase(),
    };
    schema
        .fields()
        .iter()
        .map(|f| serde_json::json!({"name": f.name(), "type": ty(f.data_type()), "nullable": f.is_nullable()}))
        .collect()
}

/// Check that a Parquet file's columns (`actual`) are those of the schema its writer uses
/// (`want`, published as `schemas/<name>`): by name, order and type.
pub fn check_columns(
    name: &str,
    want: &arrow_schema::Schema,
    actual: &arrow_schema::Schema,
) -> Vec<String> {
    let (w, g) = (columns(want), columns(actual));
    if w == g {
        return vec![];
    }
    let names = |v: &[serde_json::Value]| -> Vec<String> {
        v.iter()
            .map(|c| {
                format!(
                    "{} {}",
                    c["name"].as_str().unwrap_or(""),
                    c["type"].as_str().unwrap_or("")
                )
            })
            .collect()
    };
    vec![format!(
        "columns {:?} differ from schemas/{name} {:?}",
        names(&g),
        names(&w)
    )]
}
