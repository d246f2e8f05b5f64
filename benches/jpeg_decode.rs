//! JPEG shrink timing harness for `benches/jpeg_decode.py`: per frame, one thread, the three
//! ways to a `DST` frame — entropy decoding only (the floor under any decode), the default full
//! decode + RGB area resampler (`FrameResampler::jpeg_full`, what `MOMO_JPEG_FULL=1` forces)
//! and the default planes path (`FrameResampler::jpeg_planes`) — and prints the fastest passes
//! as JSON.
//!
//! `cargo bench --bench jpeg_decode -- HxW REPEATS FRAME.jpg...`

use std::time::Instant;

use momo_data::imaging::{self, FrameResampler};

/// One way to a frame, called on each JPEG in turn.
type Path<'a> = &'a mut dyn FnMut(&[u8]);

/// Seconds per frame of one pass of `f` over all frames.
fn pass(frames: &[Vec<u8>], f: &mut dyn FnMut(&[u8])) -> f64 {
    let t = Instant::now();
    for fr in frames {
        f(fr);
    }
    t.elapsed().as_secs_f64() / frames.len() as f64
}

/// Seconds per frame of each of `paths`: the fastest of `repeats` passes (the machine's noise
/// only ever adds time, and a pass is a few milliseconds). The paths take turns pass by pass,
/// so that a slow spell of a shared machine, which can last minutes, falls on all of them and
/// not on whichever ran then.
fn per_frame(frames: &[Vec<u8>], repeats: [usize; 3], mut paths: [Path<'_>; 3]) -> [f64; 3] {
    let mut best = [f64::INFINITY; 3];
    for r in 0..repeats.into_iter().max().unwrap_or(0) {
        for ((b, f), &n) in best.iter_mut().zip(paths.iter_mut()).zip(&repeats) {
            if r < n {
                *b = b.min(pass(frames, *f));
            }
        }
    }
    best
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    if args.len() < 3 {
        eprintln!("usage: jpeg_decode HxW REPEATS FRAME.jpg...");
        std::process::exit(2);
    }
    let dst = imaging::parse_size(&args[0]).expect("HxW");
    let repeats: usize = args[1].parse().expect("REPEATS");
    let frames: Vec<Vec<u8>> = args[2..]
        .iter()
        .map(|p| std::fs::read(p).expect("read frame"))
        .collect();
    let mut rs = FrameResampler::new(dst, false);
    let mut out = Vec::new();
    let mut planes_frames = 0;
    for fr in &frames {
        out.clear();
        planes_frames += usize::from(rs.jpeg_planes(fr, &mut out).expect("decode").is_some());
    }
    // `JPEG_BENCH_ONLY=floor|full|planes` times one path alone (for profiling it).
    let only = std::env::var("JPEG_BENCH_ONLY").ok();
    let run = |name: &str| only.as_deref().is_none_or(|o| o == name);
    let reps = |name: &str| if run(name) { repeats } else { 1 };
    let mut out_full = Vec::new();
    let mut rs_full = FrameResampler::new(dst, false);
    let [floor, full, planes] = per_frame(
        &frames,
        [reps("floor"), reps("full"), reps("planes")],
        [
            &mut |fr| {
                imaging::jpeg_entropy_only(fr).expect("decode");
            },
            &mut |fr| {
                out_full.clear();
                rs_full.jpeg_full(fr, &mut out_full).expect("decode");
            },
            &mut |fr| {
                out.clear();
                rs.jpeg_planes(fr, &mut out).expect("decode");
            },
        ],
    );
    println!(
        "{{\"frames\": {}, \"planes_frames\": {planes_frames}, \"entropy_ms\": {:.4}, \"full_ms\": {:.4}, \"planes_ms\": {:.4}}}",
        frames.len(),
        floor * 1e3,
        full * 1e3,
        planes * 1e3
    );
}
