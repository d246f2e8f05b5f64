//! Cheap, deterministic camera images for synthetic episodes: a table scene seen from above
//! (or the front) and from the wrist, with the object and the gripper where FK puts them.

use crate::features::kinematics::{Pose, vx300s_fk};

/// What a camera looks at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum View {
    /// Overhead (e.g. `cam_high`).
    Top,
    /// Low, facing the robot (e.g. `cam_low`).
    Front,
    /// Mounted on the wrist of the task arm (`cam_left_wrist`) or the resting arm.
    Wrist { task_arm: bool },
}

impl View {
    /// The view an ALOHA camera name implies.
    pub fn for_camera(name: &str, bimanual: bool) -> View {
        if name.contains("wrist") {
            View::Wrist {
                task_arm: !(bimanual && name.contains("right")),
            }
        } else if name.contains("low") {
            View::Front
        } else {
            View::Top
        }
    }
}

/// Per-frame world state a renderer needs.
pub struct FrameState {
    pub ee: Pose,
    pub object: [f64; 3],
    pub held: bool,
}

/// The colour of a task's object (so images carry the task).
pub fn object_colour(task: &str) -> [u8; 3] {
    match task {
        "pick" => [200, 40, 40],
        "pour" => [40, 80, 210],
        "look" => [40, 170, 60],
        "avoid" => [235, 140, 20],
        "highfive" => [230, 210, 40],
        "push" => [150, 50, 170],
        _ => [120, 120, 120],
    }
}

/// Renders frames of one camera into an HWC buffer.
pub struct Renderer {
    pub view: View,
    pub height: usize,
    pub width: usize,
    background: Vec<u8>,
    colour: [u8; 3],
    noise: u64,
    /// The noise generator advanced by a quarter frame's bytes (see [`add_noise`]).
    quarter: Gf2Map,
}

/// The sensor noise's generator, one xorshift64 (13, 7, 17) step per byte.
fn xorshift(mut x: u64) -> u64 {
    x ^= x << 13;
    x ^= x >> 7;
    x ^= x << 17;
    x
}

/// A linear map on 64-bit words over GF(2), as its images of the 64 unit words: xorshift is
/// one, and so is any number of its steps (a jump ahead).
#[derive(Clone)]
struct Gf2Map([u64; 64]);

impl Gf2Map {
    fn of(f: impl Fn(u64) -> u64) -> Gf2Map {
        Gf2Map(std::array::from_fn(|i| f(1 << i)))
    }

    fn apply(&self, x: u64) -> u64 {
        let mut y = 0;
        for (i, col) in self.0.iter().enumerate() {
            y ^= col & ((x >> i) & 1).wrapping_neg();
        }
        y
    }

    /// This map applied `n` times (by squaring).
    fn pow(&self, mut n: usize) -> Gf2Map {
        let mut out = Gf2Map::of(|x| x);
        let mut sq = self.clone();
        while n > 0 {
            if n & 1 == 1 {
                out = Gf2Map(out.0.map(|c| sq.apply(c)));
            }
            sq = Gf2Map(sq.0.map(|c| sq.apply(c)));
            n >>= 1;
        }
        out
    }
}

/// Add the sensor noise to a frame: byte j gets ±2 levels from the generator's (j + 1)-th
/// step after `x`; returns the state after the last. The frame is cut in four quarters, each
/// started from `x` advanced by `quarter` (xorshift stepped a quarter's bytes) and stepped in
/// turn with the others, so the four chains of dependent shifts overlap; the bytes are those
/// of one chain through the frame.
fn add_noise(img: &mut [u8], x: u64, quarter: &Gf2Map) -> u64 {
    fn noisy(px: &mut u8, x: u64) {
        let n = (x >> 61) as i32 - 3; // -3..=4
        *px = (*px as i32 + n / 2).clamp(0, 255) as u8;
    }
    let l = img.len() / 4;
    let (a, rest) = img.split_at_mut(l);
    let (b, rest) = rest.split_at_mut(l);
    let (c, d) = rest.split_at_mut(l);
    let mut s = [x; 4];
    for k in 1..4 {
        s[k] = quarter.apply(s[k - 1]);
    }
    for i in 0..l {
        s = s.map(xorshift);
        noisy(&mut a[i], s[0]);
        noisy(&mut b[i], s[1]);
        noisy(&mut c[i], s[2]);
        noisy(&mut d[i], s[3]);
    }
    for px in &mut d[l..] {
        s[3] = xorshift(s[3]);
        noisy(px, s[3]);
    }
    s[3]
}

fn fill_disk(img: &mut [u8], h: usize, w: usize, cx: f64, cy: f64, r: f64, c: [u8; 3]) {
    if r <= 0.0 || !cx.is_finite() || !cy.is_finite() {
        return;
    }
    let y0 = (cy - r).floor().max(0.0) as usize;
    let y1 = ((cy + r).ceil().max(0.0) as usize).min(h);
    let x0 = (cx - r).floor().max(0.0) as usize;
    let x1 = ((cx + r).ceil().max(0.0) as usize).min(w);
    let r2 = r * r;
    for y in y0..y1 {
        let dy = y as f64 + 0.5 - cy;
        for x in x0..x1 {
            let dx = x as f64 + 0.5 - cx;
            if dx * dx + dy * dy <= r2 {
                img[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&c);
            }
        }
    }
}

impl Renderer {
    pub fn new(view: View, height: usize, width: usize, task: &str, seed: u64) -> Self {
        let mut background = vec![0u8; height * width * 3];
        for y in 0..height {
            for x in 0..width {
                let fy = y as f64 / height as f64;
                let fx = x as f64 / width as f64;
                // Table wood, with a soft grain; a wall above the table in the front view.
                let c = if view == View::Front && fy < 0.45 {
                    [190, 195, 200]
                } else {
                    let g = ((fx * 37.0 + fy * 5.0).sin() * 6.0) as i32;
                    [(150 + g) as u8, (115 + g) as u8, (80 + g / 2) as u8]
                };
                background[(y * width + x) * 3..(y * width + x) * 3 + 3].copy_from_slice(&c);
            }
        }
        Renderer {
            view,
            height,
            width,
            background,
            colour: object_colour(task),
            noise: seed | 1,
            quarter: Gf2Map::of(xorshift).pow(height * width * 3 / 4),
        }
    }

    /// Draw one frame and append it to `out`.
    pub fn render(&mut self, s: &FrameState, out: &mut Vec<u8>) {
        let (h, w) = (self.height, self.width);
        let start = out.len();
        let (hf, wf) = (h as f64, w as f64);
        match self.view {
            View::Top | View::Front => {
                out.extend_from_slice(&self.background);
                let img = &mut out[start..];
                let project = |p: [f64; 3]| -> (f64, f64, f64) {
                    if self.view == View::Top {
                        (
                            wf * (0.5 - p[1] / 1.1),
                            hf * (1.0 - p[0] / 0.8),
                            1.0 + p[2] * 1.5,
                        )
                    } else {
                        (
                            wf * (0.5 - p[1] / 1.1),
                            hf * (0.95 - p[2] / 0.7),
                            1.0 + (0.6 - p[0]),
                        )
                    }
                };
                let (ox, oy, os) = project(s.object);
                fill_disk(img, h, w, ox, oy, wf * 0.035 * os, self.colour);
                let (gx, gy, gs) = project(s.ee.pos);
                fill_disk(img, h, w, gx, gy, wf * 0.03 * gs, [30, 30, 35]);
                fill_disk(img, h, w, gx, gy, wf * 0.012 * gs, [90, 90, 100]);
            }
            View::Wrist { task_arm } => {
                // Horizon height follows the approach pitch (pitch down → more table).
                let pitch = if task_arm { s.ee.pitch() } else { -0.1 };
                let horizon = (hf * (0.5 - 0.8 * pitch)).clamp(-1.0, hf + 1.0);
                for y in 0..h {
                    let c: [u8; 3] = if (y as f64) < horizon {
                        [185, 190, 198]
                    } else {
                        let d = ((y as f64 - horizon) / hf * 40.0) as i32;
                        [
                            (140 + d).min(255) as u8,
                            (108 + d).min(255) as u8,
                            (76 + d / 2) as u8,
                        ]
                    };
                    for _ in 0..w {
                        out.extend_from_slice(&c);
                    }
                }
                let img = &mut out[start..];
                if task_arm {
                    if s.held {
                        fill_disk(img, h, w, wf * 0.5, hf * 0.95, wf * 0.3, self.colour);
                    } else {
                        // Object in the gripper frame: x forward, y left, z up.
                        let d = [0, 1, 2].map(|i| s.object[i] - s.ee.pos[i]);
                        let local =
                            [0, 1, 2].map(|j| (0..3).map(|i| s.ee.rot[i][j] * d[i]).sum::<f64>());
                        if local[0] > 0.02 {
                            let f = wf * 0.8;
                            let u = wf * 0.5 - local[1] / local[0] * f;
                            let v = hf * 0.5 - local[2] / local[0] * f;
                            fill_disk(img, h, w, u, v, (0.03 * f / local[0]).min(wf), self.colour);
                        }
                    }
                }
                // Gripper fingers at the image edges.
                fill_disk(img, h, w, wf * 0.12, hf * 1.02, wf * 0.1, [40, 40, 45]);
                fill_disk(img, h, w, wf * 0.88, hf * 1.02, wf * 0.1, [40, 40, 45]);
            }
        }
        // Sensor noise: a cheap xorshift per byte, ±2 levels.
        self.noise = add_noise(&mut out[start..], self.noise, &self.quarter);
    }
}

/// The end-effector pose of arm joints `q` (first six of a 7-vector).
pub fn ee_pose(q: &[f64; 7]) -> Pose {
    vx300s_fk(&[q[0], q[1], q[2], q[3], q[4], q[5]])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The noise as one chain through the frame (the definition `add_noise` must match).
    fn serial(img: &mut [u8], mut x: u64) -> u64 {
        for px in img.iter_mut() {
            x = xorshift(x);
            let n = (x >> 61) as i32 - 3;
            *px = (*px as i32 + n / 2).clamp(0, 255) as u8;
        }
        x
    }

    #[test]
    fn four_chains_give_the_bytes_and_state_of_one() {
        for len in [0usize, 1, 3, 4, 5, 7, 64, 1001, 12288, 12291] {
            let quarter = Gf2Map::of(xorshift).pow(len / 4);
            let mut x = (0x9e37_79b9_7f4a_7c15u64 ^ len as u64) | 1;
            let mut y = x;
            for frame in 0..3u8 {
                // values at both clamps, and in between
                let base: Vec<u8> = (0..len)
                    .map(|i| [0, 1, 128, 254, 255][(i + frame as usize) % 5])
                    .collect();
                let (mut a, mut b) = (base.clone(), base);
                x = add_noise(&mut a, x, &quarter);
                y = serial(&mut b, y);
                assert_eq!(a, b, "{len} bytes, frame {frame}");
                assert_eq!(
                    x, y,
                    "{len} bytes, frame {frame}: the state after the frame"
                );
            }
        }
    }

    #[test]
    fn a_jump_is_that_many_steps() {
        let m = Gf2Map::of(xorshift);
        let mut x = 12345u64;
        for n in 0..40 {
            assert_eq!(m.pow(n).apply(12345), x, "{n} steps");
            x = xorshift(x);
        }
    }
}
