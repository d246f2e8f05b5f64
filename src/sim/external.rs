//! The policy protocol, momo-data's side: a spec file (`command`, `env`, `timeout_s`,
//! `params`, as a trainer spec) starts one long-lived child; each message to it is a JSON
//! header line, followed for `observe` (v1) and `observe_batch` (v2) by `payload_bytes` of raw
//! camera images; each answer is one JSON line of at most [`crate::child::MAX_LINE`] bytes.
//! The version is chosen by the child's first `ready`. A child that dies, misses `timeout_s`
//! for an answer, or answers with anything but well-formed chunks for the episodes asked is
//! an error naming the episode and the frame.

use std::io::Write;
use std::process::{Child, ChildStdin, Stdio};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::json;

use super::policy::{BatchObservation, Chunk, ImageRef, Observation, Policy, ResetInfo};
use crate::child::{Line, MAX_LINE, StderrLog, Tail, kill_tree, read_lines, tee_stderr};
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
    lines: mpsc::Receiver<Line>,
    tail: Tail,
    timeout: Duration,
    /// The protocol version the first `ready` chose (0 before it).
    version: u32,
    _guard: crate::interrupt::ChildGuard,
}

impl External {
    /// Start the spec's command (in the spec's directory); its stderr goes to `log`, each
    /// line after `prefix` (several children may share one log).
    pub fn start(
        spec: &Spec,
        log: Arc<Mutex<StderrLog>>,
        prefix: String,
    ) -> Result<External, Invalid> {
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
        let (_, lines) = read_lines(stdout, MAX_LINE);
        let (_, tail) = tee_stderr(stderr, log, prefix, TAIL);
        Ok(External {
            name: spec.name.clone(),
            child: Arc::new(Mutex::new(child)),
            pid,
            stdin,
            lines,
            tail,
            timeout: Duration::from_secs_f64(spec.timeout_s.unwrap_or(DEFAULT_TIMEOUT_S)),
            version: 0,
            _guard: guard,
        })
    }

    fn stderr_tail(&self) -> String {
        crate::child::tail_text(&self.tail, "policy")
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
                Ok(Line::Text(line)) => {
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
                        let chose = if self.version == 2 {
                            " (its ready chose protocol version 2)"
                        } else {
                            ""
                        };
                        return Err(self.fail(format!(
                            "answered {shown:?}, expected a {{\"type\":\"{expect}\"}} message{chose}"
                        )));
                    }
                    return Ok(v);
                }
                Ok(Line::TooLong) => {
                    return Err(self.fail(format!(
                        "sent an answer line longer than {} MiB instead of {expect:?} (an answer is one JSON line)",
                        MAX_LINE >> 20
                    )));
                }
                Ok(Line::End) | Err(mpsc::RecvTimeoutError::Disconnected) => {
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
        kill_tree(&self.child, Some(self.pid));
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
        let v = self.answer("ready")?;
        let chose = match v.get("protocol_version") {
            None | Some(serde_json::Value::Null) => 1,
            Some(x) => match x.as_u64() {
                Some(n @ (1 | 2)) => n as u32,
                _ => {
                    return Err(self.fail(format!(
                        "chose protocol_version {x} in its ready; momo-data speaks 1 and 2"
                    )));
                }
            },
        };
        if self.version == 0 {
            self.version = chose;
        } else if chose != self.version && v.get("protocol_version").is_some() {
            return Err(self.fail(format!(
                "chose protocol_version {chose} in a ready after choosing {} in its first",
                self.version
            )));
        }
        Ok(())
    }

    fn act(&mut self, obs: &Observation) -> Result<Chunk, Invalid> {
        if self.version == 2 {
            return Ok(self.act_batch(std::slice::from_ref(obs))?.remove(0));
        }
        let (images, offset) = image_refs(obs, 0);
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

    fn batched(&self) -> bool {
        self.version == 2
    }

    fn act_batch(&mut self, obs: &[Observation]) -> Result<Vec<Chunk>, Invalid> {
        if self.version != 2 {
            return obs.iter().map(|o| self.act(o)).collect();
        }
        let mut observations = Vec::with_capacity(obs.len());
        let mut offset = 0usize;
        for o in obs {
            let (images, end) = image_refs(o, offset);
            offset = end;
            observations.push(BatchObservation {
                episode_index: o.episode_index,
                frame: o.frame,
                qpos: o.qpos,
                qvel: o.qvel,
                images,
            });
        }
        let header = serde_json::to_value(super::policy::ObserveBatchMessage {
            kind: "observe_batch",
            frame: obs.first().map_or(0, |o| o.frame),
            observations,
            payload_bytes: offset,
        })
        .expect("json");
        let pieces: Vec<&[u8]> = obs
            .iter()
            .flat_map(|o| o.images.iter().map(|(_, img)| img.as_slice()))
            .collect();
        self.send(&header, &pieces)?;
        let v = self.answer("chunk_batch")?;
        let want: Vec<usize> = obs.iter().map(|o| o.episode_index).collect();
        parse_chunk_batch(&v, &want)
            .map_err(|e| self.fail(format!("sent a malformed chunk_batch: {e}")))
    }
}

/// The `images` of an observation whose payload starts at `offset`; and the offset after it.
fn image_refs(obs: &Observation, mut offset: usize) -> (Vec<ImageRef>, usize) {
    let mut images = Vec::with_capacity(obs.images.len());
    for (cam, img) in obs.images {
        images.push(ImageRef {
            camera: cam.clone(),
            shape: obs.image_shape.unwrap_or([0, 0, 3]),
            offset,
            bytes: img.len(),
        });
        offset += img.len();
    }
    (images, offset)
}

/// A `chunk_batch` answer to the observations of episodes `want`, in order: one chunk each,
/// each naming its episode.
pub fn parse_chunk_batch(v: &serde_json::Value, want: &[usize]) -> Result<Vec<Chunk>, Invalid> {
    let chunks = v
        .get("chunks")
        .and_then(|a| a.as_array())
        .ok_or("no \"chunks\" array")?;
    if chunks.len() != want.len() {
        return Err(format!(
            "{} chunks for {} observations (episodes {})",
            chunks.len(),
            want.len(),
            list(want)
        )
        .into());
    }
    let mut out = Vec::with_capacity(chunks.len());
    for (i, (c, &ep)) in chunks.iter().zip(want).enumerate() {
        match c.get("episode_index").and_then(|e| e.as_u64()) {
            Some(e) if e as usize == ep => {}
            Some(e) => {
                return Err(format!(
                    "chunks[{i}] answers episode_index {e}, but observation {i} is episode {ep} (chunks go in the order of the observations: {})",
                    list(want)
                )
                .into());
            }
            None => return Err(format!("chunks[{i}] has no integer \"episode_index\"").into()),
        }
        out.push(parse_chunk(c).map_err(|e| format!("chunks[{i}] (episode {ep}): {e}"))?);
    }
    Ok(out)
}

fn list(eps: &[usize]) -> String {
    let shown: Vec<String> = eps.iter().take(8).map(|e| e.to_string()).collect();
    let more = if eps.len() > 8 { ", …" } else { "" };
    format!("{}{more}", shown.join(", "))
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
