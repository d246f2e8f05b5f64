//! One thin file per subcommand: it runs the library call with the command's options and
//! renders the printed summary (`execute`); [`dispatch`] picks the file for a parsed command.

pub mod dispatch;
pub mod features;
pub mod ingest;
pub mod inspect;
pub mod merge;
pub mod pair_swaps;
pub mod plan;
pub mod report;
pub mod rollout;
pub mod run;
pub mod schemas;
pub mod stats;
pub mod synth;
pub mod train;
pub mod validate;

/// What a shard of `features` or `pair-swaps` did.
pub(crate) fn part_text(s: &crate::shards::PartSummary) -> String {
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
