//! What a command returns to the binary: the text it prints, its `--json` value, and whether it
//! found problems. Below the commands and the pipeline, which both hand outcomes on.

/// What a command wants printed: the text, and the `--json` value.
pub enum Outcome {
    Ok(String, serde_json::Value),
    /// Ran, but found problems (validate): exit 1 after printing.
    Failed(String, serde_json::Value),
}

impl Outcome {
    /// A successful outcome printing `text`, or `summary` with `--json`.
    pub fn of<T: serde::Serialize>(text: String, summary: &T) -> Outcome {
        Outcome::Ok(
            text,
            serde_json::to_value(summary).expect("summaries serialize"),
        )
    }

    /// The `--json` value.
    pub fn json(&self) -> &serde_json::Value {
        match self {
            Outcome::Ok(_, j) | Outcome::Failed(_, j) => j,
        }
    }
}
