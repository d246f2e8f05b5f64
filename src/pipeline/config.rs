//! The pipeline file: TOML → validated stages in dependency order. Every problem in the file is
//! collected (with its line) before anything runs.
//!
//! ```toml
//! [pipeline]
//! name = "demo"
//!
//! [stage.recordings]
//! run = "synth"            # the command; the other keys are its long flags
//! out = "demo/recordings"
//! episodes = 3
//!
//! [stage.dataset]
//! run = "ingest"
//! inputs = ["@recordings"]               # @NAME: that stage's output (orders the stages)
//! annotations = "@recordings/annotations.csv"
//! out = "demo/dataset"
//! ```

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};

use clap::ArgAction;
use toml::Spanned;
use toml::de::{DeTable, DeValue};

use super::stage::{CommandLine, StageSpec};
use crate::error::Invalid;

/// Flags the pipeline sets itself.
const MANAGED: [&str; 4] = ["force", "json", "jobs", "help"];

/// One validated stage.
#[derive(Debug)]
pub struct Stage {
    pub name: String,
    /// Line of the `[stage.NAME]` header.
    pub line: usize,
    /// The command's facts (`spec.command`: `synth`, `ingest`, …).
    pub spec: StageSpec,
    /// The command line after the subcommand (without `--force`), with references resolved;
    /// positionals first, then options sorted by key, so it is also the stage's parameters.
    pub args: Vec<String>,
    /// Indices of the stages this one reads from.
    pub deps: Vec<usize>,
    /// The output directory (or the dataset a `features` / `pair-swaps` stage writes into).
    pub output: PathBuf,
    /// `(long flag, line)` of each option key, to point at the line of a rejected value.
    pub key_lines: Vec<(String, usize)>,
}

impl Stage {
    /// The parsed command line (with `--force` when asked).
    pub fn parse<C: CommandLine>(&self, force: bool) -> Result<C::Command, Invalid> {
        let mut argv = vec!["momo-data".to_string(), self.spec.command.to_string()];
        argv.extend(self.args.iter().cloned());
        if force {
            argv.push("--force".into());
        }
        C::parse(&argv).map_err(|e| {
            let text = e.render().to_string();
            text.lines()
                .find(|l| !l.trim().is_empty())
                .unwrap_or("invalid options")
                .trim_start_matches("error: ")
                .into()
        })
    }
}

/// A validated pipeline: stages in an order where every stage comes after those it reads.
#[derive(Debug)]
pub struct Pipeline {
    pub name: String,
    pub stages: Vec<Stage>,
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// A value as command-line text, with `@NAME` references collected.
enum Arg {
    Flag,
    Values(Vec<String>),
    Pairs(Vec<String>),
}

struct RawStage {
    name: String,
    spec: StageSpec,
    line: usize,
    /// (key, clap arg id, long flag or None for positionals, value, line)
    values: Vec<(String, Option<String>, Arg, usize)>,
}

fn scalar(v: &DeValue) -> Option<String> {
    match v {
        DeValue::String(s) => Some(s.to_string()),
        DeValue::Integer(i) => {
            let digits = i.as_str().replace('_', "");
            i64::from_str_radix(&digits, i.radix())
                .ok()
                .map(|n| n.to_string())
        }
        DeValue::Float(f) => Some(f.as_str().replace('_', "")),
        DeValue::Boolean(b) => Some(b.to_string()),
        DeValue::Datetime(d) => Some(d.to_string()),
        _ => None,
    }
}

/// Parse and validate pipeline text, its stages' command lines as `C` parses them; `Err` lists
/// every problem as `line N: …`.
pub fn parse<C: CommandLine>(text: &str) -> Result<Pipeline, Vec<String>> {
    let (doc, syntax) = DeTable::parse_recoverable(text);
    let mut errors: Vec<(usize, String)> = Vec::new();
    for e in &syntax {
        let line = e.span().map(|s| line_of(text, s.start)).unwrap_or(0);
        errors.push((line, e.message().to_string()));
    }
    if !errors.is_empty() {
        return Err(render(errors));
    }
    let doc = doc.into_inner();
    // Stages with a problem of their own: their command lines are not parsed (they are
    // incomplete), every other stage's is.
    let mut bad: HashSet<String> = HashSet::new();
    let commands = Commands {
        specs: C::stage_specs(),
        definition: C::definition(),
    };
    let (name, raw) = read_tables(text, &doc, &commands, &mut errors, &mut bad);
    if raw.is_empty() && errors.is_empty() {
        errors.push((1, "no stages: add [stage.NAME] tables".into()));
    }
    let index: HashMap<String, usize> = raw
        .iter()
        .enumerate()
        .map(|(i, s)| (s.name.clone(), i))
        .collect();

    let outputs = resolve_outputs(&raw, &index, &mut errors, &mut bad);
    let (deps, args) = command_lines(&raw, &index, &outputs, &mut errors, &mut bad);
    let order = dependency_order(&raw, &deps, &mut errors);
    check_writers(&raw, &outputs, &mut errors);

    let stages: Vec<Stage> = order
        .iter()
        .map(|&i| Stage {
            name: raw[i].name.clone(),
            spec: raw[i].spec,
            line: raw[i].line,
            args: args[i].clone(),
            deps: Vec::new(),
            output: PathBuf::from(outputs[i].clone().unwrap_or_default()),
            key_lines: raw[i]
                .values
                .iter()
                .filter_map(|(_, long, _, line)| long.clone().map(|l| (l, *line)))
                .collect(),
        })
        .collect();
    // Dependencies as positions in the new order.
    let pos: HashMap<usize, usize> = order.iter().enumerate().map(|(p, i)| (*i, p)).collect();
    let mut stages = stages;
    for (p, &i) in order.iter().enumerate() {
        let mut d: Vec<usize> = deps[i].iter().map(|j| pos[j]).collect();
        d.sort();
        stages[p].deps = d;
    }
    // Finally the command lines themselves, as the command would parse them.
    for s in stages.iter().filter(|s| !bad.contains(&s.name)) {
        if let Err(e) = s.parse::<C>(false).map_err(|e| e.to_string()) {
            let line = s
                .key_lines
                .iter()
                .find(|(l, _)| e.contains(&format!("'--{l} ")) || e.contains(&format!("'--{l}'")))
                .map(|(_, line)| *line)
                .unwrap_or(s.line);
            errors.push((
                line,
                format!("stage {:?} ({}): {e}", s.name, s.spec.command),
            ));
        }
    }
    if errors.is_empty() {
        Ok(Pipeline { name, stages })
    } else {
        Err(render(errors))
    }
}

/// The `[pipeline]` name and every `[stage.NAME]` table, as raw stages.
fn read_tables(
    text: &str,
    doc: &DeTable,
    commands: &Commands,
    errors: &mut Vec<(usize, String)>,
    bad: &mut HashSet<String>,
) -> (String, Vec<RawStage>) {
    let mut name = "pipeline".to_string();
    let mut raw: Vec<RawStage> = Vec::new();
    for (k, v) in doc.iter() {
        let kline = line_of(text, k.span().start);
        match k.get_ref().as_ref() {
            "pipeline" => match v.get_ref() {
                DeValue::Table(t) => {
                    for (pk, pv) in t.iter() {
                        let l = line_of(text, pk.span().start);
                        match (pk.get_ref().as_ref(), pv.get_ref()) {
                            ("name", DeValue::String(s)) => name = s.to_string(),
                            ("description", DeValue::String(_)) => {}
                            (other, _) => errors.push((
                                l,
                                format!("[pipeline] {other}: unknown key or not a string (name, description)"),
                            )),
                        }
                    }
                }
                _ => errors.push((kline, "`pipeline` must be a table".into())),
            },
            "stage" => match v.get_ref() {
                DeValue::Table(t) => {
                    for (sk, sv) in t.iter() {
                        let before = errors.len();
                        stage(text, commands, sk, sv, &mut raw, errors);
                        if errors.len() > before {
                            bad.insert(sk.get_ref().to_string());
                        }
                    }
                }
                _ => errors.push((kline, "`stage` must hold [stage.NAME] tables".into())),
            },
            other => errors.push((
                kline,
                format!(
                    "unknown top-level key {other:?} (expected [pipeline] and [stage.NAME] tables)"
                ),
            )),
        }
    }
    (name, raw)
}

/// The commands a stage may run, as the command line `C` of [`parse`] defines them.
struct Commands {
    specs: Vec<StageSpec>,
    definition: clap::Command,
}

impl Commands {
    fn spec(&self, name: &str) -> Option<StageSpec> {
        self.specs.iter().find(|s| s.command == name).copied()
    }

    /// The names of the commands a stage may run, for messages.
    fn names(&self) -> String {
        self.specs
            .iter()
            .map(|s| s.command)
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// The key of a stage's options that names its output.
fn out_key(s: &RawStage) -> &'static str {
    s.spec.out_key
}

/// Every stage's output (an output may itself be a reference: features' dataset = "@ingest").
fn resolve_outputs(
    raw: &[RawStage],
    index: &HashMap<String, usize>,
    errors: &mut Vec<(usize, String)>,
    bad: &mut HashSet<String>,
) -> Vec<Option<String>> {
    let mut outputs: Vec<Option<String>> = vec![None; raw.len()];
    let mut resolving = vec![false; raw.len()];
    for i in 0..raw.len() {
        if let Err(e) = resolve_output(i, raw, index, &mut outputs, &mut resolving) {
            errors.push((raw[i].line, e.to_string()));
            bad.insert(raw[i].name.clone());
        }
    }

    outputs
}

/// Stage `i`'s output, following `@` references through the stages they name.
fn resolve_output(
    i: usize,
    raw: &[RawStage],
    index: &HashMap<String, usize>,
    outputs: &mut Vec<Option<String>>,
    resolving: &mut Vec<bool>,
) -> Result<String, Invalid> {
    if let Some(o) = &outputs[i] {
        return Ok(o.clone());
    }
    if resolving[i] {
        return Err(format!("the output of stage {:?} refers to itself", raw[i].name).into());
    }
    resolving[i] = true;
    let key = out_key(&raw[i]);
    let v = raw[i]
        .values
        .iter()
        .find(|(k, _, _, _)| k == key)
        .and_then(|(_, _, a, _)| match a {
            Arg::Values(v) if v.len() == 1 => Some(v[0].clone()),
            _ => None,
        })
        .ok_or_else(|| format!("stage {:?} needs `{key}` (its output)", raw[i].name))?;
    let out = match v.strip_prefix('@') {
        Some(r) => {
            let (stage, sub) = r.split_once('/').unwrap_or((r, ""));
            let j = *index
                .get(stage)
                .ok_or_else(|| format!("unknown stage {stage:?} in {v:?}"))?;
            let base = resolve_output(j, raw, index, outputs, resolving)?;
            if sub.is_empty() {
                base
            } else {
                format!("{base}/{sub}")
            }
        }
        None => v,
    };
    resolving[i] = false;
    outputs[i] = Some(out.clone());
    Ok(out)
}

/// Each stage's command line with every reference resolved, and the stages it reads from.
type CommandLines = (Vec<Vec<usize>>, Vec<Vec<String>>);

/// Resolve every reference of every stage, collecting the dependencies; the command line is
/// positionals first, then options sorted by key.
fn command_lines(
    raw: &[RawStage],
    index: &HashMap<String, usize>,
    outputs: &[Option<String>],
    errors: &mut Vec<(usize, String)>,
    bad: &mut HashSet<String>,
) -> CommandLines {
    let mut deps: Vec<Vec<usize>> = vec![Vec::new(); raw.len()];
    let mut args: Vec<Vec<String>> = vec![Vec::new(); raw.len()];
    for (i, s) in raw.iter().enumerate() {
        let before = errors.len();
        let mut resolve = |v: &str, line: usize| -> String {
            let Some(r) = v.strip_prefix('@') else {
                return v.to_string();
            };
            let (stage, sub) = r.split_once('/').unwrap_or((r, ""));
            match index.get(stage) {
                Some(&j) if j == i => {
                    errors.push((line, format!("stage {:?} refers to itself ({v:?})", s.name)));
                    v.to_string()
                }
                Some(&j) => {
                    if !deps[i].contains(&j) {
                        deps[i].push(j);
                    }
                    let base = outputs[j].clone().unwrap_or_default();
                    if sub.is_empty() {
                        base
                    } else {
                        format!("{base}/{sub}")
                    }
                }
                None => {
                    let known: Vec<&str> = raw.iter().map(|r| r.name.as_str()).collect();
                    errors.push((
                        line,
                        format!(
                            "unknown stage {stage:?} in {v:?} (stages: {})",
                            known.join(", ")
                        ),
                    ));
                    v.to_string()
                }
            }
        };
        let mut sorted: Vec<&(String, Option<String>, Arg, usize)> = s.values.iter().collect();
        // positionals first (in file order), then options by key
        sorted.sort_by(|a, b| match (&a.1, &b.1) {
            (None, None) => std::cmp::Ordering::Equal,
            (None, Some(_)) => std::cmp::Ordering::Less,
            (Some(_), None) => std::cmp::Ordering::Greater,
            (Some(x), Some(y)) => x.cmp(y),
        });
        let mut a = Vec::new();
        for (_, long, arg, line) in sorted {
            match (long, arg) {
                (Some(l), Arg::Flag) => a.push(format!("--{l}")),
                (Some(l), Arg::Values(vs)) => {
                    for v in vs {
                        a.push(format!("--{l}"));
                        a.push(resolve(v, *line));
                    }
                }
                (Some(l), Arg::Pairs(ps)) => {
                    for p in ps {
                        a.push(format!("--{l}"));
                        a.push(p.clone());
                    }
                }
                (None, Arg::Values(vs)) => {
                    for v in vs {
                        a.push(resolve(v, *line));
                    }
                }
                (None, _) => {}
            }
        }
        args[i] = a;
        if errors.len() > before {
            bad.insert(s.name.clone());
        }
    }

    (deps, args)
}

/// Stage indices with dependencies first; a cycle is an error naming its stages.
fn dependency_order(
    raw: &[RawStage],
    deps: &[Vec<usize>],
    errors: &mut Vec<(usize, String)>,
) -> Vec<usize> {
    let mut order = Vec::with_capacity(raw.len());
    let mut indeg: Vec<usize> = deps.iter().map(Vec::len).collect();
    let mut ready: Vec<usize> = (0..raw.len()).filter(|i| indeg[*i] == 0).collect();
    while let Some(i) = ready.first().copied() {
        ready.remove(0);
        order.push(i);
        for (j, d) in deps.iter().enumerate() {
            if d.contains(&i) {
                indeg[j] -= 1;
                if indeg[j] == 0 {
                    ready.push(j);
                    ready.sort();
                }
            }
        }
    }
    if order.len() < raw.len() {
        let stuck: Vec<&str> = (0..raw.len())
            .filter(|i| !order.contains(i))
            .map(|i| raw[i].name.as_str())
            .collect();
        let line = (0..raw.len())
            .find(|i| !order.contains(i))
            .map(|i| raw[i].line)
            .unwrap_or(0);
        errors.push((
            line,
            format!(
                "the stages {} refer to each other in a cycle",
                stuck.join(", ")
            ),
        ));
    }

    order
}

/// Two stages must not write the same place.
fn check_writers(raw: &[RawStage], outputs: &[Option<String>], errors: &mut Vec<(usize, String)>) {
    let mut writers: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (i, s) in raw.iter().enumerate() {
        if let Some(o) = &outputs[i] {
            let slot = (s.spec.writes)(Path::new(o)).display().to_string();
            writers.entry(slot).or_default().push(i);
        }
    }
    for (slot, w) in writers {
        if w.len() > 1 {
            let names: Vec<&str> = w.iter().map(|i| raw[*i].name.as_str()).collect();
            errors.push((
                raw[w[1]].line,
                format!("stages {} all write {slot}", names.join(" and ")),
            ));
        }
    }
}

fn render(mut errors: Vec<(usize, String)>) -> Vec<String> {
    errors.sort_by_key(|(l, _)| *l);
    errors
        .into_iter()
        .map(|(l, m)| if l > 0 { format!("line {l}: {m}") } else { m })
        .collect()
}

/// Check one `[stage.NAME]` table and collect its values as command-line pieces.
fn stage(
    text: &str,
    commands: &Commands,
    key: &Spanned<std::borrow::Cow<str>>,
    value: &Spanned<DeValue>,
    raw: &mut Vec<RawStage>,
    errors: &mut Vec<(usize, String)>,
) {
    let name = key.get_ref().to_string();
    let line = line_of(text, key.span().start);
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        errors.push((
            line,
            format!("stage name {name:?}: use letters, digits, _ and -"),
        ));
    }
    let DeValue::Table(t) = value.get_ref() else {
        errors.push((
            line,
            format!("stage {name:?} must be a table ([stage.{name}])"),
        ));
        return;
    };
    let spec = match stage_command(&name, t, commands) {
        Ok(spec) => spec,
        Err(why) => {
            errors.push((line, why));
            return;
        }
    };
    let command = spec.command.to_string();
    let sub = commands
        .definition
        .find_subcommand(&command)
        .expect("stage commands are subcommands");
    let mut values = Vec::new();
    for (k, v) in t.iter() {
        let kname = k.get_ref().to_string();
        if kname == "run" {
            continue;
        }
        let kline = line_of(text, k.span().start);
        let flag = kname.replace('_', "-");
        if MANAGED.contains(&flag.as_str()) {
            errors.push((
                kline,
                format!("stage {name:?}: `{kname}` is set by `run` itself (use run --force STAGE)"),
            ));
            continue;
        }
        let arg = match option(sub, &kname) {
            Ok(arg) => arg,
            Err(known) => {
                errors.push((
                    kline,
                    format!(
                        "stage {name:?}: `{command}` has no option {kname:?} (options: {known})"
                    ),
                ));
                continue;
            }
        };
        let long = if arg.is_positional() {
            None
        } else {
            arg.get_long().map(str::to_string)
        };
        let is_flag = matches!(arg.get_action(), ArgAction::SetTrue);
        let delimited = arg.get_value_delimiter().is_some();
        let bad = |what: &str| (kline, format!("stage {name:?}: {kname}: {what}"));
        let mut problems = Vec::new();
        let piece = piece(v.get_ref(), is_flag, delimited, &mut problems);
        errors.extend(problems.into_iter().map(bad));
        if let Some(p) = piece {
            values.push((kname, long, p, kline));
        }
    }
    raw.push(RawStage {
        name,
        spec,
        line,
        values,
    });
}

/// The stage command a stage table's `run` names, or why it names none.
fn stage_command(name: &str, t: &DeTable, commands: &Commands) -> Result<StageSpec, String> {
    match t.get("run").map(|v| v.get_ref()) {
        Some(DeValue::String(c)) => commands.spec(c).ok_or_else(|| {
            format!(
                "stage {name:?}: run = {c:?} is not a stage command ({})",
                commands.names()
            )
        }),
        _ => Err(format!(
            "stage {name:?}: needs run = \"COMMAND\" ({})",
            commands.names()
        )),
    }
}

/// The argument of subcommand `sub` a stage key names (a positional by its id, an option by
/// its long flag with `_` for `-`), or the keys `sub` takes, for the message.
fn option<'a>(sub: &'a clap::Command, key: &str) -> Result<&'a clap::Arg, String> {
    let flag = key.replace('_', "-");
    let found = sub.get_arguments().find(|a| {
        if a.is_positional() {
            a.get_id().as_str() == key
        } else {
            a.get_long() == Some(flag.as_str())
        }
    });
    found.ok_or_else(|| {
        let mut known: Vec<String> = sub
            .get_arguments()
            .filter(|a| !a.is_hide_set())
            .filter_map(|a| {
                if a.is_positional() {
                    Some(a.get_id().to_string())
                } else {
                    a.get_long()
                        .filter(|l| !MANAGED.contains(l))
                        .map(|l| l.replace('-', "_"))
                }
            })
            .collect();
        known.sort();
        known.join(", ")
    })
}

/// A stage option's TOML value as command-line pieces (`None`: a switch set to false, or a
/// value that cannot be one, with the reason pushed to `problems`).
fn piece(
    v: &DeValue,
    is_flag: bool,
    delimited: bool,
    problems: &mut Vec<&'static str>,
) -> Option<Arg> {
    match v {
        DeValue::Boolean(b) if is_flag => {
            if *b {
                Some(Arg::Flag)
            } else {
                None
            }
        }
        _ if is_flag => {
            problems.push("is a switch: write true or false");
            None
        }
        DeValue::Array(items) => {
            let mut vs = Vec::new();
            let mut ok = true;
            for it in items.iter() {
                match scalar(it.get_ref()) {
                    Some(s) => vs.push(s),
                    None => ok = false,
                }
            }
            if !ok {
                problems.push("list items must be strings or numbers");
                return None;
            }
            if delimited {
                Some(Arg::Values(vec![vs.join(",")]))
            } else {
                Some(Arg::Values(vs))
            }
        }
        DeValue::Table(t) => {
            let mut ps = Vec::new();
            for (tk, tv) in t.iter() {
                match scalar(tv.get_ref()) {
                    Some(s) => ps.push(format!("{}={s}", tk.get_ref())),
                    None => problems.push("table values must be strings or numbers"),
                }
            }
            Some(Arg::Pairs(ps))
        }
        other => match scalar(other) {
            Some(s) => Some(Arg::Values(vec![s])),
            None => {
                problems.push("unsupported value");
                None
            }
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::Cli;

    /// The pipeline as the binary reads it: stages parsed by its command line.
    fn parse(text: &str) -> Result<Pipeline, Vec<String>> {
        super::parse::<Cli>(text)
    }

    const GOOD: &str = r#"
[pipeline]
name = "t"

[stage.report]
run = "report"
eval_dataset = "@rollouts_ds"
train = "@dataset"
latents = ["@model/latents.parquet"]
out = "out/report"

[stage.rec]
run = "synth"
out = "out/rec"
episodes = 2
no_images = true
mode_scaler = [0.1, 0.9]

[stage.dataset]
run = "ingest"
inputs = ["@rec"]
annotations = "@rec/annotations.csv"
out = "out/ds"

[stage.feat]
run = "features"
dataset = "@dataset"
stride = 20

[stage.model]
run = "train"
dataset = "@feat"
trainer = "rvq"
out = "out/run"
set = { iterations = 5 }

[stage.rollouts_ds]
run = "ingest"
inputs = ["@rec"]
out = "out/rds"
"#;

    #[test]
    fn stages_are_ordered_and_references_resolved() {
        let p = parse(GOOD).unwrap();
        let names: Vec<&str> = p.stages.iter().map(|s| s.name.as_str()).collect();
        let pos = |n: &str| names.iter().position(|x| *x == n).unwrap();
        assert!(pos("rec") < pos("dataset"));
        assert!(pos("dataset") < pos("feat"));
        assert!(pos("feat") < pos("model"));
        assert!(pos("model") < pos("report"));
        assert!(pos("rollouts_ds") < pos("report"));
        let feat = &p.stages[pos("feat")];
        assert_eq!(feat.output, PathBuf::from("out/ds"));
        assert_eq!(feat.args, vec!["out/ds", "--stride", "20"]);
        let model = &p.stages[pos("model")];
        assert!(
            model.args.contains(&"iterations=5".to_string()),
            "{:?}",
            model.args
        );
        let rep = &p.stages[pos("report")];
        assert!(rep.args.contains(&"out/run/latents.parquet".to_string()));
        let rec = &p.stages[pos("rec")];
        assert!(rec.args.contains(&"0.1,0.9".to_string()), "{:?}", rec.args);
        assert!(rec.args.contains(&"--no-images".to_string()));
        for s in &p.stages {
            s.parse::<Cli>(true).unwrap();
        }
    }

    #[test]
    fn every_error_is_reported_with_its_line() {
        let bad = r#"
[stage.a]
run = "synth"
out = "x"
episodez = 3

[stage.b]
run = "ingest"
inputs = ["@nowhere"]
out = "y"
force = true

[stage.c]
run = "validate"

[stage.d]
run = "features"
dataset = "@e"

[stage.e]
run = "pair-swaps"
dataset = "@d"
"#;
        let e = parse(bad).unwrap_err();
        let all = e.join("\n");
        assert!(all.contains("line 5:") && all.contains("episodez"), "{all}");
        assert!(
            all.contains("line 9:") && all.contains("unknown stage \"nowhere\""),
            "{all}"
        );
        assert!(all.contains("line 11:") && all.contains("force"), "{all}");
        assert!(
            all.contains("line 13:") && all.contains("not a stage command"),
            "{all}"
        );
        assert!(
            all.contains("refers to itself") || all.contains("cycle"),
            "{all}"
        );
        assert!(e.len() >= 5, "{all}");
    }

    #[test]
    fn syntax_errors_have_lines() {
        let e = parse("[stage.a]\nrun = \"synth\"\nout = \n").unwrap_err();
        assert!(e[0].starts_with("line 3:"), "{e:?}");
    }

    #[test]
    fn command_line_problems_are_reported() {
        let e =
            parse("[stage.a]\nrun = \"synth\"\nout = \"x\"\nepisodes = \"many\"\n").unwrap_err();
        assert!(
            e[0].contains("line 4:") && e[0].contains("episodes"),
            "{e:?}"
        );
    }
}
