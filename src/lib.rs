//! momo-data: robot teleoperation recordings → training-ready datasets for
//! motion-mode-conditioned imitation learning.
//!
//! The data flows forward: a *source* (`sources::aloha_hdf5`, `sources::mcap` for ROS 2 MCAP
//! bags, resampled onto the frame grid) reads one recording into the
//! canonical [`episode::Episode`]; *sinks* (`sinks::robomimic`, `sinks::lerobot`, cameras as PNG
//! or H.264 video) write episodes one at a time, and check what they wrote (`validate`); `commands::*`
//! are the thin command files (options in, printed summary out) over the library calls.
//!
//! ```no_run
//! use momo_data::{ingest, synth};
//! # fn main() -> Result<(), momo_data::error::Error> {
//! // Every options struct is also the command's clap `Args`; `new` gives its defaults.
//! let rec = synth::run(&synth::SynthOptions {
//!     episodes: 2,
//!     camera: synth::CameraArgs {
//!         image_size: (48, 64),
//!         ..Default::default()
//!     },
//!     force: true,
//!     ..synth::SynthOptions::new("recordings")
//! })?;
//! let mut opts = ingest::IngestOptions::new(vec![rec.out.clone()], "dataset");
//! opts.settings.annotations = Some(rec.annotations);
//! opts.force = true;
//! let ds = ingest::run(&opts)?;
//! println!("{} episodes, {} frames", ds.episodes, ds.frames);
//! # Ok(()) }
//! ```
//!
//! Every file of the dataset directory is reached through [`dataset::Dataset`] (its paths,
//! the Robomimic demo reader, the provenance of later stages). Every output is committed one
//! way (`fsutil`: a locked hidden sibling renamed into place with `renameat2`, stale siblings
//! of dead runs removed), and a signal only sets the flag in [`interrupt`] that work checks
//! between episodes, batches and stages, so an interrupted run exits 130 with the old output or
//! the new one, never a mix.
//!
//! Later stages: `features::stage` (chunks, DCT, motion metrics), `pairing::stage` (swap
//! donors), `report::write` (the evaluation report: `report` holds its model, sections and
//! renderers, `analysis` the numerics — Spearman, PCA, mean ± SEM — checked against scipy and
//! sklearn); the files each writes are owned by `dataset`. `trainer` holds the trainer
//! protocol, the external-process runner and the built-in `rvq` tokenizer; `pipeline` the
//! staged TOML pipelines with content-hash stamps, each stage command declaring its I/O
//! (`pipeline::stage`).

//! # The library's calls
//!
//! Each command is one call with one options struct (the same struct the command line parses
//! into, so a library caller and the command line cannot drift):
//! [`synth::run`], [`ingest::run`] (+ [`ingest::plan_file::run`], [`ingest::shard::run`],
//! [`ingest::merge::run`]), [`features::stage::run`], [`pairing::stage::run`],
//! [`trainer::run`], [`sim::run`] (closed-loop rollouts), [`report::write::run`],
//! [`pipeline::run`]; [`dataset::Dataset`] reads what
//! they wrote, and [`error::Error`] is every failure. The modules the binary alone needs
//! (`cli`, `commands`) are hidden from the docs, and the plumbing (commit protocol, progress
//! bars, shard parts, annotations, schemas) is private to the crate.

// Numeric kernels index several arrays in lockstep; iterator rewrites read worse there.
#![allow(clippy::needless_range_loop)]

pub mod analysis;
pub(crate) mod annotations;
pub(crate) mod child;
#[doc(hidden)]
pub mod cli;
#[doc(hidden)]
pub mod commands;
pub mod dataset;
pub mod episode;
pub mod error;
pub mod features;
pub(crate) mod fsutil;
#[doc(hidden)]
pub mod fuzzing;
pub mod imaging;
pub mod ingest;
pub(crate) mod inspect;
pub mod interrupt;
pub mod manifest;
pub mod outcome;
pub mod pairing;
pub mod pipeline;
pub(crate) mod progress;
pub mod report;
pub(crate) mod rng;
pub(crate) mod schemas;
pub(crate) mod shards;
pub mod sim;
pub mod sinks;
pub mod sources;
pub mod synth;
pub mod trainer;
pub mod validate;
