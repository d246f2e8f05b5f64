//! One module per subcommand; each takes typed options and returns a typed summary.

pub mod features;
pub mod ingest;
pub mod inspect;
pub mod pair_swaps;
pub mod report;
pub mod schemas;
pub mod stats;
pub mod validate;
