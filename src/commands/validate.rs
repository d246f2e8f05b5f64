//! `momo-data validate`: every violation of a dataset directory's contracts, not just the
//! first (the checks live in [`crate::validate`] and beside each writer); exit 1 when
//! there is one.

use std::path::Path;

use crate::error::Result;
use crate::outcome::Outcome;

/// Check the dataset and print the violations and warnings.
pub fn execute(dataset: &Path) -> Result<Outcome> {
    let r = crate::validate::run(dataset)?;
    let json = serde_json::to_value(&r).expect("summaries serialize");
    let warnings: String = r
        .warnings
        .iter()
        .map(|w| format!("warning: {w}\n"))
        .collect();
    if r.ok() {
        let text = format!(
            "{}: ok ({})\n{warnings}",
            dataset.display(),
            r.checked.join(", ")
        );
        return Ok(Outcome::Ok(text, json));
    }
    let mut text = format!(
        "{}: {} violation(s)\n",
        dataset.display(),
        r.violations.len()
    );
    for v in &r.violations {
        text.push_str(&format!("  - {v}\n"));
    }
    text.push_str(&warnings);
    Ok(Outcome::Failed(text, json))
}
