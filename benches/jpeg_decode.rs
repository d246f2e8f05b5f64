//! JPEG shrink timing harness for `benches/jpeg_decode.py`: per frame, one thread, the three
//! ways to a `DST` frame — entropy decoding only (the floor under any decode), the default full
//! decode + RGB area resampler (`FrameResampler::jpeg_full`, what `MOMO_JPEG_FULL=1` forces)
//! and the default planes path (`FrameResampler::jpeg_planes`) — and prints the fastest passes
//! as JSON.
//!
//! `cargo bench --bench jpeg_decode -- HxW REPEATS FRAME.jpg...`

use std::time::Instant;

use momo_data::imaging::{self, FrameResampler};

/// Seconds per frame of `f` over all frames: the fastest of `repeats` passes (the machine's
/// noise only ever adds time, and a pass is a few milliseconds).
fn per_frame(frames: &[Vec<u8>], repeats: usize, mut f: impl FnMut(&[u8])) -> f64 {
    let passes: Vec<f64> = (0..repeats)
        .map(|_| {
            let t = Instant::now();
            for fr in frames {
                f(fr);
            }
            t.elapsed().as_secs_f64() / frames.len() as f64
        })
        .collect();
    passes.into_iter().fold(f64::INFINITY, f64::min)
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
    let floor = per_frame(&frames, reps("floor"), |fr| {
        imaging::jpeg_entropy_only(fr).expect("decode");
    });
    let full = per_frame(&frames, reps("full"), |fr| {
        out.clear();
        rs.jpeg_full(fr, &mut out).expect("decode");
    });
    let planes = per_frame(&frames, reps("planes"), |fr| {
        out.clear();
        rs.jpeg_planes(fr, &mut out).expect("decode");
    });
    println!(
        "{{\"frames\": {}, \"planes_frames\": {planes_frames}, \"entropy_ms\": {:.4}, \"full_ms\": {:.4}, \"planes_ms\": {:.4}}}",
        frames.len(),
        floor * 1e3,
        full * 1e3,
        planes * 1e3
    );
}
