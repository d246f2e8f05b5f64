//! momo-data: robot teleoperation recordings → training-ready datasets for
//! motion-mode-conditioned imitation learning.
//!
//! The data flows forward: a *source* (`sources::aloha_hdf5`, `sources::mcap` for ROS 2 MCAP
//! bags, resampled onto the frame grid) reads one recording into the
//! canonical [`episode::Episode`]; *sinks* (`sinks::robomimic`, `sinks::lerobot`, cameras as PNG
//! or H.264 video) write episodes one at a time, and check what they wrote (`validate`); `commands::*` wire them together for each subcommand.
//!
//! ```no_run
//! use momo_data::{ingest, synth};
//! # fn main() -> Result<(), momo_data::error::Error> {
//! let rec = synth::run(&synth::SynthOptions {
//!     out: "recordings".into(), tasks: None, episodes: 2, dof: 7,
//!     cameras: vec!["cam_high".into()], image_size: Some((48, 64)),
//!     compress: synth::Compress::Jpeg, mode_scaler: vec![], duration_s: None, seed: 0,
//!     format: synth::RecordingFormat::Aloha, force: true,
//! })?;
//! let settings = ingest::Settings {
//!     annotations: Some(rec.annotations),
//!     ..ingest::Settings::defaults()
//! };
//! let ds = ingest::run(&ingest::IngestOptions {
//!     inputs: vec![rec.out.clone()], out: "dataset".into(), settings, force: true,
//! })?;
//! println!("{} episodes, {} frames", ds.episodes, ds.frames);
//! # Ok(()) }
//! ```
//!
//! Every file of the dataset directory is reached through [`dataset::Dataset`] (its paths,
//! the Robomimic demo reader, the provenance of later stages). Every output is committed one
//! way ([`fsutil`]: a locked hidden sibling renamed into place with `renameat2`, stale siblings
//! of dead runs removed), and a signal only sets the flag in [`interrupt`] that work checks
//! between episodes, batches and stages, so an interrupted run exits 130 with the old output or
//! the new one, never a mix.
//!
//! Later stages: `commands::features` (chunks, DCT, motion metrics: `features`), `commands::
//! pair_swaps` (swap donors: `pairing`), `commands::report` (the evaluation report: `report`
//! holds its model, sections and renderers, `analysis` the numerics — Spearman, PCA, mean ± SEM
//! — checked against scipy and sklearn); the files each writes are owned by `dataset`; `trainer` (the trainer protocol, the external-process runner and the built-in
//! `rvq` tokenizer) and `pipeline` (staged TOML pipelines with content-hash stamps).

// Numeric kernels index several arrays in lockstep; iterator rewrites read worse there.
#![allow(clippy::needless_range_loop)]

pub mod analysis;
pub mod annotations;
pub mod cli;
pub mod commands;
pub mod dataset;
pub mod episode;
pub mod error;
pub mod features;
pub mod fsutil;
#[doc(hidden)]
pub mod fuzzing;
pub mod imaging;
pub mod ingest;
pub mod interrupt;
pub mod manifest;
pub mod pairing;
pub mod pipeline;
pub mod progress;
pub mod report;
pub mod rng;
pub mod shards;
pub mod sinks;
pub mod sources;
pub mod synth;
pub mod trainer;
