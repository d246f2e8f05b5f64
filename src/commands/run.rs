//! `momo-data run PIPELINE.toml`: validate a staged pipeline and run the stages that are not
//! up to date (the machinery lives in [`crate::pipeline`]); this file renders its summary.

use crate::cli::Cli;
use crate::error::{Error, IoContext, Result};
use crate::outcome::Outcome;
use crate::pipeline::{RunOptions, RunSummary, Runner, run};

/// Run the pipeline, each stage through `dispatch` (the dispatcher hands itself in, so this file
/// does not import it back), and print its stages.
pub fn execute(o: &RunOptions, dispatch: Runner<Cli>) -> Result<Outcome> {
    let mut o = o.clone();
    if !o.check
        && let Some(w) = o.workdir.take()
    {
        // The stages' relative paths are recorded as written and mean "under the workdir", so
        // the commands must see it as the current directory: like `git -C`, the binary changes
        // into it here, at its edge; the library never changes the process's directory. The
        // file is checked first, so a bad one creates no workdir.
        crate::pipeline::load_for::<Cli>(&o)?;
        std::fs::create_dir_all(&w).at(&w)?;
        o.pipeline = std::path::absolute(&o.pipeline).at(&o.pipeline)?;
        std::env::set_current_dir(&w).map_err(|e| Error::io(&w, e))?;
    }
    let s = run::<Cli>(&o, dispatch)?;
    Ok(Outcome::of(to_text(&s), &s))
}

/// The human-readable summary.
fn to_text(s: &RunSummary) -> String {
    let ran = s.stages.iter().filter(|r| r.status == "ran").count();
    let checked = s.stages.iter().all(|r| r.status == "checked");
    let mut t = if checked {
        format!(
            "pipeline {}: valid, {} stage(s) in this order:\n",
            s.pipeline,
            s.stages.len()
        )
    } else {
        format!(
            "pipeline {}: {} stage(s), {ran} ran, {} up to date, in {:.1} s (workdir {})\n",
            s.pipeline,
            s.stages.len(),
            s.stages.iter().filter(|r| r.status == "skipped").count(),
            s.seconds,
            s.workdir.display()
        )
    };
    let w = s.stages.iter().map(|r| r.name.len()).max().unwrap_or(0);
    for r in &s.stages {
        let why = r
            .reason
            .as_deref()
            .map(|w| format!(" ({w})"))
            .unwrap_or_default();
        t.push_str(&format!(
            "  {:<w$}  {:<10} {:<10}{why}\n",
            r.name, r.command, r.status
        ));
    }
    if let Some(r) = &s.report
        && s.stages
            .iter()
            .all(|x| x.status == "ran" || x.status == "skipped")
    {
        t.push_str(&format!("report: {}\n", r.display()));
    }
    t
}
