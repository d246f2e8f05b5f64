//! External trainer specs (`--trainer SPEC.toml`) and parameters (`--set key=value`).
//!
//! ```toml
//! name = "example"                          # default: the file's stem
//! command = ["python3", "example_trainer.py"] # run in the spec file's directory
//! timeout_s = 600                           # optional
//! [env]                                     # optional, added to the environment
//! OMP_NUM_THREADS = "1"
//! [params]                                  # defaults, overridable with --set key=value
//! codebook = 64
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use schemars::JsonSchema;
use serde::Deserialize;

use crate::error::{Error, IoContext, Result};

/// The spec file as written.
#[derive(Debug, Clone, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SpecFile {
    /// Trainer name shown in progress and status (default: the file's stem).
    pub name: Option<String>,
    /// Program and arguments; run with the spec file's directory as working directory.
    pub command: Vec<String>,
    /// Environment variables added for the trainer.
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    /// Parameter defaults (any TOML values), overridable with `--set key=value`.
    #[serde(default)]
    #[schemars(with = "BTreeMap<String, serde_json::Value>")]
    pub params: toml::Table,
    /// Stop the trainer after this many seconds and mark the run failed (for a policy: the
    /// longest wait for one answer).
    pub timeout_s: Option<f64>,
    /// Files and directories (relative to the spec) the program's behaviour depends on beyond
    /// the files its command names, e.g. its Python package: a pipeline re-runs the stage
    /// when they change.
    #[serde(default)]
    pub sources: Vec<String>,
}

/// What a pipeline stage running a spec depends on: the spec, the files its command names
/// (its scripts) and its `sources`.
pub fn spec_inputs(spec: &Path) -> Vec<crate::pipeline::cache::Input> {
    use crate::pipeline::cache::Input;
    let mut inputs = vec![Input::File(spec.to_path_buf())];
    if let Ok(s) = Spec::load(spec) {
        for part in &s.command {
            let p = s.dir.join(part);
            if p.is_file() {
                inputs.push(Input::File(p));
            }
        }
        for src in &s.sources {
            inputs.push(Input::Tree(s.dir.join(src)));
        }
    }
    inputs
}

/// A spec command for `spec`: its program and arguments, run in the spec's directory with the
/// spec's environment, in a process group of its own that dies with momo-data (SIGKILL
/// included, `PR_SET_PDEATHSIG`), so neither a trainer nor a policy outlives us.
pub fn supervised_command(spec: &Spec) -> std::process::Command {
    let mut cmd = std::process::Command::new(&spec.command[0]);
    cmd.args(&spec.command[1..])
        .current_dir(&spec.dir)
        .envs(&spec.env);
    #[cfg(unix)]
    {
        use std::os::unix::process::CommandExt;
        cmd.process_group(0);
        let parent = std::process::id();
        // SAFETY: die_with_parent makes only async-signal-safe calls (prctl, getppid).
        unsafe {
            cmd.pre_exec(move || crate::interrupt::die_with_parent(parent));
        }
    }
    cmd
}

/// The spec file of a bundled trainer or policy (`what` is "trainer" or "policy"), checked to
/// exist under [`super::trainers_dir`].
pub fn bundled(what: &str, name: &str, rel: &str) -> Result<PathBuf> {
    let spec = super::trainers_dir().join(rel);
    if !spec.is_file() {
        return Err(Error::Usage(format!(
            "the bundled {what} `{name}` is not at {} (set MOMO_TRAINERS to the directory that holds {rel})",
            spec.display()
        )));
    }
    Ok(spec)
}

/// The spec file a `--trainer` / `--policy` value names when it is not the caller's built-in:
/// a bundled name (`bundled`: name → path under the trainers directory) or a `*.toml` path.
/// `what` (trainer, policy) and `builtin` word the error for anything else.
pub fn choose(what: &str, builtin: &str, s: &str, bundled: &[(&str, &str)]) -> Result<PathBuf> {
    if let Some((_, rel)) = bundled.iter().find(|(name, _)| *name == s) {
        return self::bundled(what, s, rel);
    }
    let p = PathBuf::from(s);
    if p.extension().is_some_and(|e| e == "toml") {
        return Ok(p);
    }
    let names: Vec<String> = bundled.iter().map(|(n, _)| format!("`{n}`")).collect();
    Err(Error::Usage(format!(
        "{s:?}: expected the built-in `{builtin}`, a bundled {what} ({}) or a {what} spec file (*.toml)",
        names.join(", ")
    )))
}

/// A loaded spec.
#[derive(Debug, Clone)]
pub struct Spec {
    pub path: PathBuf,
    pub name: String,
    pub command: Vec<String>,
    pub env: BTreeMap<String, String>,
    pub params: BTreeMap<String, serde_json::Value>,
    pub timeout_s: Option<f64>,
    /// `sources`, as written (relative to `dir`).
    pub sources: Vec<String>,
    /// The directory the command runs in.
    pub dir: PathBuf,
}

fn toml_to_json(v: &toml::Value) -> serde_json::Value {
    match v {
        toml::Value::String(s) => serde_json::Value::String(s.clone()),
        toml::Value::Integer(i) => serde_json::Value::from(*i),
        toml::Value::Float(f) => serde_json::Number::from_f64(*f)
            .map(serde_json::Value::Number)
            .unwrap_or(serde_json::Value::Null),
        toml::Value::Boolean(b) => serde_json::Value::Bool(*b),
        toml::Value::Datetime(d) => serde_json::Value::String(d.to_string()),
        toml::Value::Array(a) => serde_json::Value::Array(a.iter().map(toml_to_json).collect()),
        toml::Value::Table(t) => serde_json::Value::Object(
            t.iter()
                .map(|(k, v)| (k.clone(), toml_to_json(v)))
                .collect(),
        ),
    }
}

impl Spec {
    /// Read and check a spec file.
    pub fn load(path: &Path) -> Result<Spec> {
        let text = std::fs::read_to_string(path).at(path)?;
        let f: SpecFile = toml::from_str(&text)
            .map_err(|e| Error::input(path, "toml", e.to_string().trim_end().to_string()))?;
        if f.command.is_empty() || f.command[0].trim().is_empty() {
            return Err(Error::input(
                path,
                "command",
                "empty: name the program to run",
            ));
        }
        if let Some(t) = f.timeout_s
            && !(t > 0.0 && t.is_finite())
        {
            return Err(Error::input(
                path,
                "timeout_s",
                format!("{t} is not a positive number of seconds"),
            ));
        }
        if f.env.contains_key("MOMO_MANIFEST") {
            return Err(Error::input(
                path,
                "env.MOMO_MANIFEST",
                "set by momo-data; remove it",
            ));
        }
        let abs = std::path::absolute(path).at(path)?;
        let dir = abs.parent().map(Path::to_path_buf).unwrap_or_default();
        let name = f.name.clone().unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "trainer".into())
        });
        Ok(Spec {
            path: abs,
            name,
            command: f.command,
            env: f.env,
            params: f
                .params
                .iter()
                .map(|(k, v)| (k.clone(), toml_to_json(v)))
                .collect(),
            timeout_s: f.timeout_s,
            sources: f.sources,
            dir,
        })
    }
}

/// Parse a `--set` value: a TOML value (`64`, `0.5`, `true`, `[64, 512]`, `"text"`), else the
/// text itself; `a,b,c` for an array default is split at the commas.
fn parse_value(raw: &str, default: &serde_json::Value) -> serde_json::Value {
    let parsed = format!("v = {raw}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|t| t.get("v").map(toml_to_json));
    match parsed {
        Some(v) => v,
        None if default.is_array() => serde_json::Value::Array(
            raw.split(',')
                .map(|p| parse_value(p.trim(), &serde_json::Value::Null))
                .collect(),
        ),
        None => serde_json::Value::String(raw.to_string()),
    }
}

fn kind(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "boolean",
        serde_json::Value::Number(n) if n.is_f64() => "float",
        serde_json::Value::Number(_) => "integer",
        serde_json::Value::String(_) => "string",
        serde_json::Value::Array(_) => "array",
        serde_json::Value::Object(_) => "table",
    }
}

fn a(kind: &str) -> String {
    if kind.starts_with(['a', 'e', 'i', 'o', 'u']) {
        format!("an {kind}")
    } else {
        format!("a {kind}")
    }
}

/// Apply `--set key=value` overrides to `defaults`; every key must be a known parameter and
/// keep its type (an integer may stand for a float).
pub fn apply_sets(
    mut params: BTreeMap<String, serde_json::Value>,
    sets: &[(String, String)],
    trainer: &str,
) -> Result<BTreeMap<String, serde_json::Value>> {
    let mut errors = Vec::new();
    for (k, raw) in sets {
        let Some(default) = params.get(k) else {
            let known: Vec<&str> = params.keys().map(String::as_str).collect();
            errors.push(format!(
                "--set {k}: {trainer} has no parameter {k:?} (parameters: {})",
                if known.is_empty() {
                    "none".to_string()
                } else {
                    known.join(", ")
                }
            ));
            continue;
        };
        let mut v = parse_value(raw, default);
        if kind(default) == "float" && kind(&v) == "integer" {
            v = serde_json::Value::from(v.as_f64().unwrap_or_default());
        }
        if kind(&v) != kind(default) && !default.is_null() {
            errors.push(format!(
                "--set {k}={raw}: expected {} like the default {default}, found {}",
                a(kind(default)),
                a(kind(&v))
            ));
            continue;
        }
        params.insert(k.clone(), v);
    }
    match errors.len() {
        0 => Ok(params),
        1 => Err(Error::Usage(errors.remove(0))),
        _ => Err(Error::Many {
            summary: "bad --set values".into(),
            list: errors,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn defaults() -> BTreeMap<String, serde_json::Value> {
        [
            ("levels".to_string(), json!([64, 512])),
            ("lr".to_string(), json!(0.5)),
            ("name".to_string(), json!("x")),
        ]
        .into_iter()
        .collect()
    }

    #[test]
    fn sets_keep_types() {
        let p = apply_sets(
            defaults(),
            &[
                ("levels".into(), "32,64,128".into()),
                ("lr".into(), "1".into()),
                ("name".into(), "plain text".into()),
            ],
            "t",
        )
        .unwrap();
        assert_eq!(p["levels"], json!([32, 64, 128]));
        assert_eq!(p["lr"], json!(1.0));
        assert_eq!(p["name"], json!("plain text"));
        let p = apply_sets(defaults(), &[("levels".into(), "[8, 16]".into())], "t").unwrap();
        assert_eq!(p["levels"], json!([8, 16]));
    }

    #[test]
    fn unknown_keys_and_wrong_types_are_errors() {
        let e = apply_sets(defaults(), &[("nope".into(), "1".into())], "t").unwrap_err();
        assert!(e.to_string().contains("no parameter \"nope\""), "{e}");
        let e = apply_sets(
            defaults(),
            &[("lr".into(), "fast".into()), ("nope".into(), "1".into())],
            "t",
        )
        .unwrap_err();
        let s = e.to_string();
        assert!(s.contains("expected a float") && s.contains("nope"), "{s}");
    }
}
