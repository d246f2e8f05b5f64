//! `momo-data stats` (hidden): runs the report's statistics on numbers given as JSON, so tests
//! can hold them against scipy on arbitrary inputs (ties, constant columns, small n).

use std::path::Path;

use crate::analysis::spearman::{Spearman, spearman};
use crate::error::{Error, Result};

/// `cases` is a JSON array of `{"x": [...], "y": [...]}`; returns one result per case.
pub fn spearman_cases(path: &Path) -> Result<Vec<Spearman>> {
    let text =
        std::fs::read_to_string(path).map_err(|e| Error::input(path, "file", e.to_string()))?;
    #[derive(serde::Deserialize)]
    struct Case {
        x: Vec<f64>,
        y: Vec<f64>,
    }
    let cases: Vec<Case> = serde_json::from_str(&text).map_err(|e| {
        Error::input(
            path,
            "json",
            format!("expected [{{\"x\": [..], \"y\": [..]}}, ..]: {e}"),
        )
    })?;
    cases
        .iter()
        .enumerate()
        .map(|(i, c)| {
            if c.x.len() != c.y.len() {
                return Err(Error::input(
                    path,
                    format!("case {i}"),
                    format!("x has {} values, y {}", c.x.len(), c.y.len()),
                ));
            }
            Ok(spearman(&c.x, &c.y))
        })
        .collect()
}
