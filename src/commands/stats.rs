//! `momo-data stats` (hidden): runs the report's statistics on numbers given as JSON, so tests
//! can hold them against scipy on arbitrary inputs (ties, constant columns, small n).

use std::path::Path;

use crate::analysis::spearman::{Spearman, spearman};
use crate::cli::StatsArgs;
use crate::error::{Error, Result};
use crate::outcome::Outcome;

/// Run the statistic `a.what` on the cases in `a.input` and print the results as JSON.
pub fn execute(a: &StatsArgs) -> Result<Outcome> {
    let v = match a.what.as_str() {
        "spearman" => serde_json::to_value(spearman_cases(&a.input)?),
        "kmeans" => serde_json::to_value(kmeans_cases(&a.input)?),
        other => {
            return Err(Error::Usage(format!(
                "stats: unknown statistic {other:?} (expected spearman or kmeans)"
            )));
        }
    }
    .expect("results serialize");
    Ok(Outcome::Ok(
        serde_json::to_string(&v).expect("json") + "\n",
        v,
    ))
}

/// `cases` is a JSON array of `{"x": [...], "y": [...]}`; returns one result per case.
pub fn spearman_cases(path: &Path) -> Result<Vec<Spearman>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::input(path, "file", crate::error::Invalid::from_error(e)))?;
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

/// One k-means case: rows `x`, starting centroids `init`, Lloyd iterations.
#[derive(serde::Deserialize)]
struct KmeansCase {
    x: Vec<Vec<f64>>,
    init: Vec<Vec<f64>>,
    iterations: u64,
}

/// The Lloyd result of one case: centroids and the rows' labels.
#[derive(serde::Serialize)]
pub struct KmeansResult {
    pub centroids: Vec<Vec<f64>>,
    pub labels: Vec<usize>,
}

/// `cases` is a JSON array of `{"x": [[..], ..], "init": [[..], ..], "iterations": N}`: the
/// built-in trainer's Lloyd iterations (tolerance 0) from the given centroids.
pub fn kmeans_cases(path: &Path) -> Result<Vec<KmeansResult>> {
    use crate::trainer::quantize::{FitParams, assign, lloyd};
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::input(path, "file", crate::error::Invalid::from_error(e)))?;
    let cases: Vec<KmeansCase> = serde_json::from_str(&text).map_err(|e| {
        Error::input(
            path,
            "json",
            format!("expected [{{\"x\": [[..]], \"init\": [[..]], \"iterations\": N}}, ..]: {e}"),
        )
    })?;
    cases
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let dim = c.init.first().map(Vec::len).unwrap_or(0);
            if dim == 0 || c.x.iter().chain(&c.init).any(|r| r.len() != dim) {
                return Err(Error::input(
                    path,
                    format!("case {i}"),
                    "rows of x and init must all have the same non-zero width",
                ));
            }
            let x: Vec<f64> = c.x.concat();
            let k = c.init.len();
            let p = FitParams {
                iterations: c.iterations,
                tolerance: 0.0,
            };
            let cents = lloyd(&x, dim, c.init.concat(), k, p);
            let mut labels = vec![0; c.x.len()];
            assign(&x, dim, &cents, k, &mut labels);
            Ok(KmeansResult {
                centroids: cents.chunks(dim).map(<[f64]>::to_vec).collect(),
                labels,
            })
        })
        .collect()
}
