//! The `momo-data` binary: parse arguments, run the command, map the outcome to an exit code
//! (0 ok, 1 error, 2 usage). This is the only place that decides exit codes.

use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use momo_data::cli::{Cli, Command, Common};
use momo_data::commands::{
    features, ingest, inspect, pair_swaps, report, schemas, stats, validate,
};
use momo_data::synth;

/// What a command wants printed.
enum Outcome {
    Ok(String, serde_json::Value),
    /// Ran, but found problems (validate): exit 1 after printing.
    Failed(String, serde_json::Value),
}

fn main() -> ExitCode {
    // An interrupt removes what was being built: nothing half-written is left behind.
    let _ = ctrlc::set_handler(|| {
        momo_data::fsutil::remove_uncommitted();
        eprintln!("momo-data: interrupted; partial outputs removed");
        std::process::exit(130);
    });
    let cli = Cli::parse();
    let common = match &cli.command {
        Command::Synth(a) => a.common.clone(),
        Command::Ingest(a) => a.common.clone(),
        Command::Features(a) => a.common.clone(),
        Command::PairSwaps(a) => a.common.clone(),
        Command::Inspect(a) => a.common.clone(),
        Command::Report(a) => a.common.clone(),
        Command::Stats(a) => a.common.clone(),
        Command::Validate(a) => a.common.clone(),
        Command::Schemas(a) => a.common.clone(),
    };
    match run(cli.command, &common) {
        Ok(Outcome::Ok(text, json)) => {
            print_outcome(&common, &text, &json);
            ExitCode::SUCCESS
        }
        Ok(Outcome::Failed(text, json)) => {
            print_outcome(&common, &text, &json);
            ExitCode::from(1)
        }
        Err(e) => {
            let usage = e.chain().any(|c| {
                c.downcast_ref::<momo_data::error::Error>()
                    .is_some_and(|e| e.is_usage())
            });
            eprintln!("momo-data: error: {e:#}");
            ExitCode::from(if usage { 2 } else { 1 })
        }
    }
}

fn print_outcome(common: &Common, text: &str, json: &serde_json::Value) {
    if common.json {
        println!("{}", serde_json::to_string_pretty(json).expect("json"));
    } else if !text.is_empty() {
        print!("{text}");
    }
}

fn run(command: Command, common: &Common) -> anyhow::Result<Outcome> {
    if let Some(n) = common.jobs {
        if n == 0 {
            return Err(momo_data::error::Error::Usage("--jobs must be at least 1".into()).into());
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("starting the worker threads")?;
    }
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
            let s = synth::run(&opts).context("synth")?;
            let text = format!(
                "wrote {} episodes ({} frames) to {}\nannotations: {}\n",
                s.episodes.len(),
                s.episodes.iter().map(|e| e.frames).sum::<usize>(),
                s.out.display(),
                s.annotations.display()
            );
            Outcome::Ok(text, serde_json::to_value(&s)?)
        }
        Command::Ingest(a) => {
            let opts = ingest::IngestOptions {
                inputs: a.inputs,
                out: a.out,
                annotations: a.annotations,
                fps: a.fps,
                arm: a.arm,
                cameras: a.cameras,
                image_size: a.image_size,
                formats: a.formats,
                valid_fraction: a.valid_fraction,
                seed: a.seed,
                next_obs: a.next_obs,
                max_gap: a.max_gap,
                topics: a.topics.into_iter().collect(),
                force: a.force,
            };
            let started = std::time::Instant::now();
            let s = ingest::run(&opts).context("ingest")?;
            let mut text = format!(
                "ingested {} episodes ({} frames, {} tasks) into {} in {:.1} s\n",
                s.episodes,
                s.frames,
                s.tasks.len(),
                s.out.display(),
                started.elapsed().as_secs_f64()
            );
            for (task, cells) in &s.coverage.matrix {
                let cells: Vec<String> = cells.iter().map(|(m, n)| format!("{m}: {n}")).collect();
                text.push_str(&format!("  {task:<10} {}\n", cells.join(", ")));
            }
            Outcome::Ok(text, serde_json::to_value(&s)?)
        }
        Command::Features(a) => {
            let p = momo_data::features::ChunkParams {
                chunk: a.chunk,
                stride: a.stride,
                dct_coeffs: a.dct_coeffs,
                dct_norm: a.dct_norm,
                pad: !a.no_pad,
                fps: 50.0, // replaced by the dataset's fps
                pause_threshold: a.pause_threshold,
            };
            let s = features::run(&a.dataset, p, a.force).context("features")?;
            let text = format!(
                "{} chunks from {} episodes → {}\n",
                s.chunks,
                s.episodes,
                a.dataset.join("features").display()
            );
            Outcome::Ok(text, serde_json::to_value(&s)?)
        }
        Command::PairSwaps(a) => {
            let p = pair_swaps::PairParams {
                strategy: a.strategy,
                donors: a.donors,
                band: a.band,
                seed: a.seed,
            };
            let s = pair_swaps::run(&a.dataset, p, a.force).context("pair-swaps")?;
            let mut text = format!("{} swap pairs ({})\n", s.pairs, a.strategy.as_str());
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
            Outcome::Ok(text, serde_json::to_value(&s)?)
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
            let s = report::run(&opts).context("report")?;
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
            Outcome::Ok(text, serde_json::to_value(&s)?)
        }
        Command::Stats(a) => {
            if a.what != "spearman" {
                return Err(momo_data::error::Error::Usage(format!(
                    "stats: unknown statistic {:?} (expected spearman)",
                    a.what
                ))
                .into());
            }
            let r = stats::spearman_cases(&a.input).context("stats")?;
            let v = serde_json::to_value(&r)?;
            Outcome::Ok(serde_json::to_string(&v)? + "\n", v)
        }
        Command::Inspect(a) => {
            let v = inspect::run(&a.path).context("inspect")?;
            Outcome::Ok(inspect::to_text(&v), v)
        }
        Command::Validate(a) => {
            let r = validate::run(&a.dataset).context("validate")?;
            let json = serde_json::to_value(&r)?;
            if r.ok() {
                Outcome::Ok(
                    format!("{}: ok ({})\n", a.dataset.display(), r.checked.join(", ")),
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
                Outcome::Failed(text, json)
            }
        }
        Command::Schemas(a) => {
            schemas::run(&a.out, a.check).context("schemas")?;
            Outcome::Ok(String::new(), serde_json::json!({"ok": true}))
        }
    })
}
