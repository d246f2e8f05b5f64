//! The one place that turns a parsed command line into a call of its command and a printable
//! outcome (text and `--json`), shared by the binary and `run`'s pipeline stages.

use serde::Serialize;

use crate::cli::Command;
use crate::commands::{
    features, inspect, pair_swaps, report, run as pipeline_run, schemas, stats, train, validate,
};
use crate::error::Result;
use crate::ingest;
use crate::synth;

/// What a command wants printed.
pub enum Outcome {
    Ok(String, serde_json::Value),
    /// Ran, but found problems (validate): exit 1 after printing.
    Failed(String, serde_json::Value),
}

impl Outcome {
    /// The `--json` value.
    pub fn json(&self) -> &serde_json::Value {
        match self {
            Outcome::Ok(_, j) | Outcome::Failed(_, j) => j,
        }
    }
}

fn json<T: Serialize>(v: &T) -> serde_json::Value {
    serde_json::to_value(v).expect("summaries serialize")
}

/// What a shard of `features` or `pair-swaps` did.
fn part_text(s: &crate::shards::PartSummary) -> String {
    if s.already_done {
        format!(
            "{} shard {}/{}: {} already holds it; nothing to do\n",
            s.stage,
            s.shard,
            s.shards,
            s.out.display()
        )
    } else {
        format!(
            "{} shard {}/{}: units {}..{}, {} rows → {}\n",
            s.stage,
            s.shard,
            s.shards,
            s.from,
            s.to,
            s.rows,
            s.out.display()
        )
    }
}

/// The coverage lines and notes under an ingest or merge summary.
fn coverage_text(s: &ingest::IngestSummary) -> String {
    let mut text = String::new();
    for (task, cells) in &s.coverage.matrix {
        let cells: Vec<String> = cells.iter().map(|(m, n)| format!("{m}: {n}")).collect();
        text.push_str(&format!("  {task:<10} {}\n", cells.join(", ")));
    }
    for n in &s.notes {
        text.push_str(&format!("note: {n}\n"));
    }
    text
}

/// Run one command.
pub fn dispatch(command: Command) -> Result<Outcome> {
    Ok(match command {
        Command::Synth(a) => {
            let opts = synth::SynthOptions {
                out: a.out,
                tasks: a.tasks,
                episodes: a.episodes,
                dof: a.dof,
                cameras: a.cameras,
                image_size: (!a.no_images).then_some(a.image_size),
                compress: a.compress,
                mode_scaler: a.mode_scaler,
                duration_s: a.duration,
                seed: a.seed,
                format: a.format,
                force: a.force,
            };
            let s = synth::run(&opts)?;
            let text = format!(
                "wrote {} episodes ({} frames) to {}\nannotations: {}\n",
                s.episodes.len(),
                s.episodes.iter().map(|e| e.frames).sum::<usize>(),
                s.out.display(),
                s.annotations.display()
            );
            Outcome::Ok(text, json(&s))
        }
        Command::Ingest(a) => {
            let started = std::time::Instant::now();
            if let Some(plan) = a.plan {
                let (shard, shards) = a.shard.expect("clap: --plan requires --shard");
                if !a.inputs.is_empty() || a.settings != ingest::Settings::defaults() {
                    return Err(crate::error::Error::Usage(
                        "--plan takes the inputs and every ingest option from the plan: pass only --plan, --shard, --out (and --force)".into(),
                    ));
                }
                let s = ingest::shard::run(&ingest::shard::ShardOptions {
                    plan,
                    shard,
                    shards,
                    out: a.out,
                    force: a.force,
                })?;
                let text = if s.already_done {
                    format!(
                        "shard {}/{}: {} already holds it (finished for this plan); nothing to do\n",
                        s.shard,
                        s.shards,
                        s.out.display()
                    )
                } else {
                    format!(
                        "shard {}/{}: ingested {} episodes ({} frames) into {} in {:.1} s\n",
                        s.shard,
                        s.shards,
                        s.episodes,
                        s.frames,
                        s.out.display(),
                        started.elapsed().as_secs_f64()
                    )
                };
                return Ok(Outcome::Ok(text, json(&s)));
            }
            let s = ingest::run(&ingest::IngestOptions {
                inputs: a.inputs,
                out: a.out,
                settings: a.settings,
                force: a.force,
            })?;
            let text = format!(
                "ingested {} episodes ({} frames, {} tasks) into {} in {:.1} s\n",
                s.episodes,
                s.frames,
                s.tasks.len(),
                s.out.display(),
                started.elapsed().as_secs_f64()
            ) + &coverage_text(&s);
            Outcome::Ok(text, json(&s))
        }
        Command::Plan(a) => {
            let s = ingest::plan_file::run(&ingest::plan_file::PlanOptions {
                inputs: a.inputs,
                settings: a.settings,
                shards: a.shards,
                out: a.out,
                emit: a.emit,
                parts: a.parts,
                dataset: a.dataset,
                force: a.force,
            })?;
            let mut text = format!(
                "planned {} episodes ({} frames) in {} shards into {} (plan {})\n",
                s.episodes,
                s.frames,
                s.shards.len(),
                s.out.display(),
                &s.plan_hash[..12]
            );
            for sh in &s.shards {
                text.push_str(&format!(
                    "  shard {:<4} episodes {}..{} ({} frames, {:.1} MB in, ~{:.0} MB memory)\n",
                    sh.shard,
                    sh.from,
                    sh.to,
                    sh.frames,
                    sh.bytes as f64 / 1e6,
                    sh.memory_bytes as f64 / 1e6
                ));
            }
            if let Some(p) = &s.slurm {
                text.push_str(&format!("slurm: bash {}\n", p.display()));
            }
            for n in &s.notes {
                text.push_str(&format!("note: {n}\n"));
            }
            Outcome::Ok(text, json(&s))
        }
        Command::Merge(a) => {
            let started = std::time::Instant::now();
            let s = ingest::merge::run(&ingest::merge::MergeOptions {
                plan: a.plan,
                parts: a.parts,
                out: a.out,
                force: a.force,
            })?;
            let d = &s.dataset;
            let text = format!(
                "merged {} parts: {} episodes ({} frames, {} tasks) into {} in {:.1} s\n",
                s.parts,
                d.episodes,
                d.frames,
                d.tasks.len(),
                d.out.display(),
                started.elapsed().as_secs_f64()
            ) + &coverage_text(d);
            Outcome::Ok(text, json(&s))
        }
        Command::Features(a) => {
            let p = &a.options;
            if let (Some((shard, shards)), Some(out)) = (a.sharding.shard, a.sharding.out) {
                let target = crate::shards::ShardTarget { shard, shards, out };
                let s = features::run_shard(&a.dataset, p, &target, a.force)?;
                return Ok(Outcome::Ok(part_text(&s), json(&s)));
            }
            let s = match &a.sharding.merge {
                Some(parts) => features::run_merge(&a.dataset, p, parts, a.force)?,
                None => features::run(&a.dataset, p, a.force)?,
            };
            let text = format!(
                "{} chunks from {} episodes → {}\n",
                s.chunks,
                s.episodes,
                crate::dataset::Dataset::at(&a.dataset)
                    .features_dir()
                    .display()
            );
            Outcome::Ok(text, json(&s))
        }
        Command::PairSwaps(a) => {
            let p = a.params;
            if let (Some((shard, shards)), Some(out)) = (a.sharding.shard, a.sharding.out) {
                let target = crate::shards::ShardTarget { shard, shards, out };
                let s = pair_swaps::run_shard(&a.dataset, p, &target, a.force)?;
                return Ok(Outcome::Ok(part_text(&s), json(&s)));
            }
            let s = match &a.sharding.merge {
                Some(parts) => pair_swaps::run_merge(&a.dataset, p, parts, a.force)?,
                None => pair_swaps::run(&a.dataset, p, a.force)?,
            };
            let mut text = format!("{} swap pairs ({})\n", s.pairs, p.strategy.as_str());
            for (t, tp) in &s.per_task {
                text.push_str(&format!(
                    "  {t:<10} {} pairs, mean cost {:.4}\n",
                    tp.pairs, tp.mean_cost
                ));
            }
            for (t, m) in &s.transfer_targets {
                text.push_str(&format!(
                    "  {t:<10} single-mode: transfer target Mode {}\n",
                    m.as_str()
                ));
            }
            Outcome::Ok(text, json(&s))
        }
        Command::Report(a) => {
            let opts = report::ReportOptions {
                eval: a.eval_dataset,
                out: a.out,
                train: a.train,
                latents: a.latents,
                ratings: a.ratings,
                segments: a.segments,
                formats: a.formats,
                pca_solver: a.pca_solver,
                seed: a.seed,
                pause_threshold: a.pause_threshold,
                force: a.force,
            };
            let s = report::run(&opts)?;
            let mut text = format!(
                "{} segments in {} cells ({} transfer) → {}\n",
                s.segments,
                s.cells,
                s.transfer_cells.len(),
                s.out.display()
            );
            for r in &s.spearman {
                text.push_str(&format!(
                    "  {:<10} {:<11} rho {:>7.3}  p {:.2e}  n {}\n",
                    r.task, r.metric, r.stat.rho, r.stat.p, r.stat.n
                ));
            }
            for n in &s.notes {
                text.push_str(&format!("note: {n}\n"));
            }
            Outcome::Ok(text, json(&s))
        }
        Command::Stats(a) => {
            let v = match a.what.as_str() {
                "spearman" => json(&stats::spearman_cases(&a.input)?),
                "kmeans" => json(&stats::kmeans_cases(&a.input)?),
                other => {
                    return Err(crate::error::Error::Usage(format!(
                        "stats: unknown statistic {other:?} (expected spearman or kmeans)"
                    )));
                }
            };
            Outcome::Ok(serde_json::to_string(&v).expect("json") + "\n", v)
        }
        Command::Inspect(a) => {
            let v = inspect::run(&a.path)?;
            Outcome::Ok(inspect::to_text(&v), v)
        }
        Command::Validate(a) => {
            let r = validate::run(&a.dataset)?;
            let json = json(&r);
            let warnings: String = r
                .warnings
                .iter()
                .map(|w| format!("warning: {w}\n"))
                .collect();
            if r.ok() {
                Outcome::Ok(
                    format!(
                        "{}: ok ({})\n{warnings}",
                        a.dataset.display(),
                        r.checked.join(", ")
                    ),
                    json,
                )
            } else {
                let mut text = format!(
                    "{}: {} violation(s)\n",
                    a.dataset.display(),
                    r.violations.len()
                );
                for v in &r.violations {
                    text.push_str(&format!("  - {v}\n"));
                }
                text.push_str(&warnings);
                Outcome::Failed(text, json)
            }
        }
        Command::Train(a) => {
            let opts = crate::trainer::TrainOptions {
                dataset: a.dataset,
                trainer: crate::trainer::TrainerChoice::parse(&a.trainer)?,
                out: a.out,
                encode: a.encode,
                set: a.set,
                seed: a.seed,
                timeout_s: a.timeout,
                force: a.force,
            };
            let s = train::run(&opts)?;
            Outcome::Ok(train::to_text(&s), json(&s))
        }
        Command::Run(a) => {
            let opts = pipeline_run::RunOptions {
                pipeline: a.pipeline,
                workdir: a.workdir,
                force: a.force,
                check: a.check,
                dry_run: a.dry_run,
            };
            let s = pipeline_run::run(&opts)?;
            Outcome::Ok(pipeline_run::to_text(&s), json(&s))
        }
        Command::Schemas(a) => {
            schemas::run(&a.out, a.check)?;
            Outcome::Ok(String::new(), serde_json::json!({"ok": true}))
        }
    })
}
