//! Policy protocol v1, momo-data's side: a spec file (`command`, `env`, `timeout_s`,
//! `params`, as a trainer spec) starts one long-lived child; each message to it is a JSON
//! header line, followed for `observe` by `payload_bytes` of raw camera images; each answer is
//! one JSON line. A child that dies, misses `timeout_s` for an answer, or answers with anything
//! but a well-formed chunk is an error naming the episode and the frame.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, Stdio};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::json;

use super::policy::{Chunk, Observation, Policy, ResetInfo};
use crate::error::Invalid;
use crate::trainer::spec::Spec;

/// Seconds an answer may take when the spec names no `timeout_s`.
pub const DEFAULT_TIMEOUT_S: f64 = 120.0;
/// Lines of the child's stderr kept for errors.
const TAIL: usize = 15;

/// A running external policy.
pub struct External {
    name: String,
    child: Arc<Mutex<Child>>,
    pid: u32,
    stdin: Option<ChildStdin>,
    lines: mpsc::Receiver<Option<String>>,
    tail: Arc<Mutex<VecDeque<String>>>,
    timeout: Duration,
    _guard: crate::interrupt::ChildGuard,
}

impl External {
    /// Start the spec's command (in the spec's directory); its stderr goes to `stderr_log`.
    pub fn start(spec: &Spec, stderr_log: &Path) -> Result<External, Invalid> {
        let mut child = crate::trainer::spec::supervised_command(spec)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                Invalid::from(format!(
                    "could not start {:?} (in {}): {e}",
                    spec.command[0],
                    spec.dir.display()
                ))
            })?;
        let pid = child.id();
        let guard = crate::interrupt::register_child(pid);
        let stdin = child.stdin.take();
        let stdout = child.stdout.take().expect("piped");
        let stderr = child.stderr.take().expect("piped");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            let mut r = BufReader::new(stdout);
            let mut buf = Vec::new();
            loop {
                buf.clear();
                match r.read_until(b'\n', &mut buf) {
                    Ok(0) | Err(_) => {
                        let _ = tx.send(None);
                        break;
                    }
                    Ok(_) => {
                        if tx
                            .send(Some(String::from_utf8_lossy(&buf).into_owned()))
                            .is_err()
                        {
                            break;
                        }
                    }
                }
            }
        });
        let tail = Arc::new(Mutex::new(VecDeque::new()));
        let t2 = tail.clone();
        let mut log = std::fs::File::create(stderr_log).ok();
        std::thread::spawn(move || {
            let mut r = BufReader::new(stderr);
            let mut buf = Vec::new();
            while let Ok(n) = r.read_until(b'\n', &mut buf) {
                if n == 0 {
                    break;
                }
                if let Some(f) = log.as_mut() {
                    let _ = f.write_all(&buf);
                }
                let mut t = t2.lock().unwrap_or_else(|e| e.into_inner());
                t.push_back(String::from_utf8_lossy(&buf).trim_end().to_string());
                if t.len() > TAIL {
                    t.pop_front();
                }
                buf.clear();
            }
        });
        Ok(External {
            name: spec.name.clone(),
            child: Arc::new(Mutex::new(child)),
            pid,
            stdin,
            lines,
            tail,
            timeout: Duration::from_secs_f64(spec.timeout_s.unwrap_or(DEFAULT_TIMEOUT_S)),
            _guard: guard,
        })
    }

    fn stderr_tail(&self) -> String {
        let t = self.tail.lock().unwrap_or_else(|e| e.into_inner());
        if t.is_empty() {
            String::new()
        } else {
            format!(
                "\n--- policy stderr (last lines) ---\n{}",
                t.iter().cloned().collect::<Vec<_>>().join("\n")
            )
        }
    }

    fn fail(&mut self, what: String) -> Invalid {
        self.stop();
        // Give the stderr reader a moment to collect the child's last words.
        std::thread::sleep(Duration::from_millis(50));
        format!("policy {:?} {what}{}", self.name, self.stderr_tail()).into()
    }

    /// Send one message: a JSON header line and its payload, in pieces.
    fn send(&mut self, header: &serde_json::Value, payload: &[&[u8]]) -> Result<(), Invalid> {
        let mut line = serde_json::to_vec(header).expect("json");
        line.push(b'\n');
        let res = match self.stdin.as_mut() {
            Some(w) => {
                let mut r = w.write_all(&line);
                for piece in payload {
                    r = r.and_then(|_| w.write_all(piece));
                }
                r.and_then(|_| w.flush())
            }
            None => Err(std::io::Error::other("stdin closed")),
        };
        res.map_err(|e| {
            self.fail(format!(
                "stopped reading its input ({e}): it exited or crashed"
            ))
        })
    }

    /// The next answer line, parsed, within the timeout.
    fn answer(&mut self, expect: &str) -> Result<serde_json::Value, Invalid> {
        let deadline = Instant::now() + self.timeout;
        loop {
            if crate::interrupt::requested() {
                return Err(self.fail("interrupted".into()));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(self.fail(format!(
                    "sent no {expect:?} within {:.0} s (timeout_s)",
                    self.timeout.as_secs_f64()
                )));
            }
            match self
                .lines
                .recv_timeout(left.min(Duration::from_millis(100)))
            {
                Ok(Some(line)) => {
                    let trimmed = line.trim();
                    if trimmed.is_empty() {
                        continue;
                    }
                    let v: serde_json::Value = match serde_json::from_str(trimmed) {
                        Ok(v) => v,
                        Err(e) => {
                            let shown: String = trimmed.chars().take(120).collect();
                            return Err(self.fail(format!(
                                "answered {shown:?}, which is not a JSON line ({e}; NaN and Infinity are not JSON numbers); log to stderr, not stdout"
                            )));
                        }
                    };
                    if v.get("type").and_then(|t| t.as_str()) != Some(expect) {
                        let shown: String = trimmed.chars().take(120).collect();
                        return Err(self.fail(format!(
                            "answered {shown:?}, expected a {{\"type\":\"{expect}\"}} message"
                        )));
                    }
                    return Ok(v);
                }
                Ok(None) | Err(mpsc::RecvTimeoutError::Disconnected) => {
                    let code = self.wait_exit();
                    return Err(self.fail(format!("exited ({code}) instead of sending {expect:?}")));
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
            }
        }
    }

    fn wait_exit(&mut self) -> String {
        let deadline = Instant::now() + Duration::from_millis(500);
        while Instant::now() < deadline {
            if let Ok(mut c) = self.child.lock()
                && let Ok(Some(st)) = c.try_wait()
            {
                return match st.code() {
                    Some(c) => format!("exit code {c}"),
                    None => "killed by a signal".into(),
                };
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        "still running, stdout closed".into()
    }

    /// Stop the child and its process group.
    pub fn stop(&mut self) {
        self.stdin = None;
        crate::trainer::external::kill_tree(&self.child, Some(self.pid));
    }

    /// Ask the child to finish (`close`), then make sure it has.
    pub fn close(mut self) {
        let _ = self.send(&json!({"type": "close"}), &[]);
        self.stdin = None;
        let deadline = Instant::now() + Duration::from_millis(1500);
        while Instant::now() < deadline {
            if let Ok(mut c) = self.child.lock()
                && matches!(c.try_wait(), Ok(Some(_)))
            {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.stop();
    }
}

impl Drop for External {
    fn drop(&mut self) {
        if let Ok(mut c) = self.child.lock()
            && matches!(c.try_wait(), Ok(Some(_)))
        {
            return;
        }
        self.stop();
    }
}

impl Policy for External {
    fn reset(&mut self, info: &ResetInfo, _demo: &[[f64; 7]]) -> Result<(), Invalid> {
        self.send(&serde_json::to_value(info).expect("json"), &[])?;
        self.answer("ready").map(|_| ())
    }

    fn act(&mut self, obs: &Observation) -> Result<Chunk, Invalid> {
        let mut images = Vec::new();
        let mut offset = 0usize;
        for (cam, img) in obs.images {
            images.push(super::policy::ImageRef {
                camera: cam.clone(),
                shape: obs.image_shape.unwrap_or([0, 0, 3]),
                offset,
                bytes: img.len(),
            });
            offset += img.len();
        }
        let header = serde_json::to_value(super::policy::ObserveMessage {
            kind: "observe",
            frame: obs.frame,
            qpos: obs.qpos,
            qvel: obs.qvel,
            images,
            payload_bytes: offset,
        })
        .expect("json");
        let pieces: Vec<&[u8]> = obs.images.iter().map(|(_, img)| img.as_slice()).collect();
        self.send(&header, &pieces)?;
        let v = self.answer("chunk")?;
        parse_chunk(&v).map_err(|e| self.fail(format!("sent a malformed chunk: {e}")))
    }
}

/// A `chunk` answer: `actions` (rows of numbers), optional `codes_sp` / `codes_te` (integers).
pub fn parse_chunk(v: &serde_json::Value) -> Result<Chunk, Invalid> {
    let rows = v
        .get("actions")
        .and_then(|a| a.as_array())
        .ok_or("no \"actions\" array")?;
    let mut actions = Vec::with_capacity(rows.len());
    for (r, row) in rows.iter().enumerate() {
        let row = row
            .as_array()
            .ok_or_else(|| format!("actions[{r}] is not an array of numbers"))?;
        let mut out = Vec::with_capacity(row.len());
        for (j, x) in row.iter().enumerate() {
            // JSON has no NaN or Infinity; a policy that prints them (Python's json does)
            // sends a line serde reads as null or not at all.
            out.push(
                x.as_f64()
                    .ok_or_else(|| format!("actions[{r}][{j}] is {x}, not a finite number"))?,
            );
        }
        actions.push(out);
    }
    let codes = |k: &str| -> Result<Option<Vec<i64>>, Invalid> {
        match v.get(k) {
            None | Some(serde_json::Value::Null) => Ok(None),
            Some(serde_json::Value::Array(a)) => a
                .iter()
                .map(|x| {
                    x.as_i64()
                        .ok_or_else(|| format!("{k} holds {x}, not an integer").into())
                })
                .collect::<Result<Vec<_>, Invalid>>()
                .map(Some),
            Some(x) => Err(format!("{k} is {x}, not an array of integers").into()),
        }
    };
    let floats = |k: &str| -> Result<Option<Vec<f64>>, Invalid> {
        match v.get(k) {
            None | Some(serde_json::Value::Null) => Ok(None),
            Some(serde_json::Value::Array(a)) => a
                .iter()
                .map(|x| {
                    x.as_f64()
                        .ok_or_else(|| format!("{k} holds {x}, not a number").into())
                })
                .collect::<Result<Vec<_>, Invalid>>()
                .map(Some),
            Some(x) => Err(format!("{k} is {x}, not an array of numbers").into()),
        }
    };
    Ok(Chunk {
        actions,
        codes_sp: codes("codes_sp")?,
        codes_te: codes("codes_te")?,
        z_sp: floats("z_sp")?,
        z_te: floats("z_te")?,
    })
}
