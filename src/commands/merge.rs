//! `momo-data merge`: the parts of a sharded ingest → one dataset, byte-identical to a
//! one-machine ingest. The merge lives in [`crate::ingest::merge`]; this file prints it.

use std::time::Instant;

use crate::error::Result;
use crate::ingest::merge::{MergeOptions, run};
use crate::outcome::Outcome;

/// Merge the parts and print the dataset's summary.
pub fn execute(o: &MergeOptions) -> Result<Outcome> {
    let started = Instant::now();
    let s = run(o)?;
    let d = &s.dataset;
    let text = format!(
        "merged {} parts{}: {} episodes ({} frames, {} tasks) into {} in {:.1} s\n",
        s.parts,
        if s.adopted { " (files moved)" } else { "" },
        d.episodes,
        d.frames,
        d.tasks.len(),
        d.out.display(),
        started.elapsed().as_secs_f64()
    ) + &super::ingest::coverage_text(d);
    Ok(Outcome::of(text, &s))
}
