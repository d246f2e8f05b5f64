//! The report's PCA section: every latent stream fitted on the training rows and the rollouts
//! projected into it, from the latents files the trainer wrote.

use std::collections::BTreeSet;
use std::path::PathBuf;

use super::PcaStream;
use super::latents::{self, Rows};
use crate::analysis::pca;
use crate::error::{Error, Result};

/// The PCA stream of every latent column in `files` (fitted on the train rows, rollouts
/// projected), with a note for each surprise (unknown tasks, no rollout rows).
pub fn streams(
    files: &[PathBuf],
    solver: pca::Solver,
    seed: u64,
    known_tasks: &BTreeSet<String>,
    notes: &mut Vec<String>,
) -> Result<Vec<PcaStream>> {
    if files.is_empty() {
        return Ok(Vec::new());
    }
    for f in files {
        crate::trainer::check_finished(f)?;
    }
    let lat = latents::read(files)?;
    let names = files
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ");
    if lat.train.len() < 2 {
        return Err(Error::input(
            &files[0],
            "column source",
            format!(
                "{} row(s) with source = \"train\" in {names}; the PCA is fitted on the train rows and needs at least 2",
                lat.train.len()
            ),
        ));
    }
    let mut unknown: BTreeSet<&str> = BTreeSet::new();
    for l in lat.train.iter().chain(&lat.rollout) {
        if !known_tasks.contains(&l.task) {
            unknown.insert(&l.task);
        }
    }
    if !unknown.is_empty() {
        notes.push(format!(
            "latents name task(s) {:?} that are in neither the rollouts nor the training data; their points are plotted but have no overlay panel",
            unknown
        ));
    }
    if lat.rollout.is_empty() {
        notes.push("latents have no rollout rows: only the training distribution is shown".into());
    }
    let mut out = Vec::new();
    for st in &lat.streams {
        let opt = pca::Options {
            solver,
            seed,
            ..pca::Options::default()
        };
        let labels = (&lat.train[..], &lat.rollout[..]);
        let r = match (&st.train, &st.rollout) {
            (Rows::F32(t), Rows::F32(r)) => {
                super::pca_stream(&st.name, st.dim, (t, labels.0), (r, labels.1), opt)
            }
            (Rows::F64(t), Rows::F64(r)) => {
                super::pca_stream(&st.name, st.dim, (t, labels.0), (r, labels.1), opt)
            }
            _ => unreachable!("a stream has one precision"),
        };
        let (stream, _) = r.map_err(|why| {
            Error::input(
                &files[0],
                format!("column {}", st.name),
                format!("PCA: {why}"),
            )
        })?;
        out.push(stream);
    }
    Ok(out)
}
