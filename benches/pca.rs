//! PCA timing harness for `benches/pca_vs_sklearn.py`: fits momo-data's PCA (exact or
//! randomized) to a raw little-endian float32 matrix and prints the time and the result as
//! JSON. Run through the Python script, which makes the matrix and times sklearn on it.
//!
//! `cargo bench --bench pca -- MATRIX.f32 ROWS COLS SOLVER OUT.json`

use std::time::Instant;

use momo_data::analysis::pca::{self, Options, Solver};

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    if args.len() != 5 {
        eprintln!("usage: pca MATRIX.f32 ROWS COLS auto|exact|randomized OUT.json");
        std::process::exit(2);
    }
    let (rows, cols): (usize, usize) = (args[1].parse().unwrap(), args[2].parse().unwrap());
    let solver = match args[3].as_str() {
        "exact" => Solver::Exact,
        "randomized" => Solver::Randomized,
        _ => Solver::Auto,
    };
    let t0 = Instant::now();
    let bytes = std::fs::read(&args[0]).expect("read matrix");
    let x: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    assert_eq!(x.len(), rows * cols, "matrix size");
    let load = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let fit = pca::fit(
        &x,
        rows,
        cols,
        Options {
            solver,
            ..Options::default()
        },
    )
    .expect("fit");
    let proj = fit.transform(&x);
    let secs = t1.elapsed().as_secs_f64();
    let out = serde_json::json!({
        "load_seconds": load,
        "seconds": secs,
        "solver": fit.solver,
        "iterations": fit.iterations,
        "explained_variance_ratio": fit.explained_variance_ratio,
        "components": fit.components,
        "projection_head": &proj[..proj.len().min(2000)],
    });
    std::fs::write(&args[4], serde_json::to_vec(&out).unwrap()).expect("write result");
    eprintln!(
        "momo-data PCA: {secs:.2} s ({:?}, {} iterations)",
        fit.solver, fit.iterations
    );
}
