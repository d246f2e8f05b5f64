//! One module per subcommand; each takes typed options and returns a typed summary.

pub mod dispatch;
pub mod features;
pub mod inspect;
pub mod pair_swaps;
pub mod report;
pub mod run;
pub mod schemas;
pub mod stats;
pub mod train;
pub mod validate;
