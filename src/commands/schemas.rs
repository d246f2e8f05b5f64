//! `momo-data schemas`: write the JSON Schemas generated from the Rust types (or `--check`
//! that the committed ones are current). The schemas themselves are `crate::schemas`.

use crate::cli::SchemasArgs;
use crate::error::Result;
use crate::outcome::Outcome;

/// Write (or check) the schemas; prints nothing on success.
pub fn execute(a: &SchemasArgs) -> Result<Outcome> {
    crate::schemas::write_all(&a.out, a.check)?;
    Ok(Outcome::Ok(String::new(), serde_json::json!({"ok": true})))
}
