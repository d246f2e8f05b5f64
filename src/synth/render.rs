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
        // Sensor noise: a cheap xorshift per frame, ±2 levels.
        let img = &mut out[start..];
        let mut x = self.noise;
        for px in img.iter_mut() {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let n = (x >> 61) as i32 - 3; // -3..=4
            *px = (*px as i32 + n / 2).clamp(0, 255) as u8;
        }
        self.noise = x;
    }
}

/// The end-effector pose of arm joints `q` (first six of a 7-vector).
pub fn ee_pose(q: &[f64; 7]) -> Pose {
    vx300s_fk(&[q[0], q[1], q[2], q[3], q[4], q[5]])
}
