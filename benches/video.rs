//! Encoder timing harness for `benches/video_vs_lerobot.py`: encodes raw RGB frames (one
//! episode, one camera) as momo-data's H.264 (`sinks::video::encode`, one thread) and as the
//! PNG cells of `--lerobot-images png` (`imaging::encode_png`, one thread), and prints the time
//! per frame and the bytes as JSON; writes the H.264 as an MP4 for the script to decode.
//!
//! `cargo bench --bench video -- FRAMES.rgb N H W OUT.mp4`

use std::time::Instant;

use momo_data::episode::Camera;
use momo_data::sinks::{mp4::Mp4Writer, video};

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    if args.len() != 5 {
        eprintln!("usage: video FRAMES.rgb N H W OUT.mp4");
        std::process::exit(2);
    }
    let n: usize = args[1].parse().expect("N");
    let (h, w): (usize, usize) = (args[2].parse().expect("H"), args[3].parse().expect("W"));
    let frames = std::fs::read(&args[0]).expect("read frames");
    assert_eq!(frames.len(), n * h * w * 3, "FRAMES.rgb is N×H×W×3 bytes");
    let cam = Camera {
        name: "cam".into(),
        height: h,
        width: w,
        frames,
    };
    let t0 = Instant::now();
    let v = video::encode(&cam, n, 50.0).expect("encode");
    let h264_s = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let png_bytes: usize = (0..n)
        .map(|t| momo_data::imaging::encode_png(cam.frame(t), h, w).len())
        .sum();
    let png_s = t0.elapsed().as_secs_f64();
    let out = std::path::Path::new(&args[4]);
    let mut mp4 = Mp4Writer::create(out, h, w, 50).expect("mp4");
    mp4.append(&v).expect("append");
    mp4.finish().expect("finish");
    println!(
        "{}",
        serde_json::json!({
            "frames": n,
            "h264_ms_per_frame": h264_s * 1e3 / n as f64,
            "h264_bytes": std::fs::metadata(out).expect("mp4").len(),
            "png_ms_per_frame": png_s * 1e3 / n as f64,
            "png_bytes": png_bytes,
        })
    );
}
