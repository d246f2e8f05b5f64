//! `momo-data inspect`: what a path is and its summary (the reading lives in
//! `crate::inspect`); this file renders it as indented text or `--json`.

use serde_json::Value;

use crate::error::Result;
use crate::outcome::Outcome;

/// Inspect `path` and print the summary.
pub fn execute(path: &std::path::Path) -> Result<Outcome> {
    let v = crate::inspect::run(path)?;
    Ok(Outcome::Ok(to_text(&v), v))
}

/// Render an inspect summary as indented text.
fn to_text(v: &Value) -> String {
    fn walk(v: &Value, indent: usize, out: &mut String) {
        let pad = "  ".repeat(indent);
        match v {
            Value::Object(m) => {
                for (k, x) in m {
                    match x {
                        Value::Object(_) => {
                            out.push_str(&format!("{pad}{k}:\n"));
                            walk(x, indent + 1, out);
                        }
                        Value::Array(a) if a.iter().any(|e| e.is_object()) => {
                            out.push_str(&format!("{pad}{k}:\n"));
                            for e in a {
                                out.push_str(&format!("{pad}  - {}\n", compact(e)));
                            }
                        }
                        _ => out.push_str(&format!("{pad}{k}: {}\n", compact(x))),
                    }
                }
            }
            other => out.push_str(&format!("{pad}{}\n", compact(other))),
        }
    }
    fn compact(v: &Value) -> String {
        match v {
            Value::String(s) => s.clone(),
            Value::Number(n) => match n.as_f64() {
                Some(f) if n.is_f64() => format!("{f:.3}"),
                _ => n.to_string(),
            },
            Value::Object(m) => m
                .iter()
                .map(|(k, x)| format!("{k}={}", compact(x)))
                .collect::<Vec<_>>()
                .join(" "),
            other => other.to_string(),
        }
    }
    let mut out = String::new();
    walk(v, 0, &mut out);
    out
}
