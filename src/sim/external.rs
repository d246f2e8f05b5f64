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
use super::wire;
use crate::child::{Line, MAX_LINE, StderrLog, Tail, kill_tree, read_lines, tee_stderr};
use crate::error::Invalid;
use crate::trainer::spec::Spec;

/// Seconds an answer may take when the spec names no `timeout_s`.
pub const DEFAULT_TIMEOUT_S: f64 = 120.0;
/// Lines of the child's stderr kept for errors.
const TAIL: usize = 15;

/// Where a policy's messages go and its answer lines come from: a child process
/// ([`External::start`]), or a script of lines (the protocol fuzzer).
pub(crate) trait Pipe: Send {
    /// Write one message's pieces and flush.
    fn send(&mut self, pieces: &[&[u8]]) -> std::io::Result<()>;
    /// The next stdout item within `wait`.
    fn recv(&mut self, wait: Duration) -> Result<Line, mpsc::RecvTimeoutError>;
    /// How the policy ended, waiting up to `wait`; None while it runs.
    fn exit_status(&mut self, wait: Duration) -> Option<String>;
    /// Stop it and everything it started.
    fn stop(&mut self);
    /// Its last stderr lines, as the end of an error message.
    fn tail(&self) -> String;
}

/// A policy child: its process group, pipes, and the threads reading them.
struct ChildPipe {
    child: Arc<Mutex<Child>>,
    pid: u32,
    stdin: Option<ChildStdin>,
    lines: mpsc::Receiver<Line>,
    tail: Tail,
    _guard: crate::interrupt::ChildGuard,
}

impl Pipe for ChildPipe {
    fn send(&mut self, pieces: &[&[u8]]) -> std::io::Result<()> {
        let w = self
            .stdin
            .as_mut()
            .ok_or_else(|| std::io::Error::other("stdin closed"))?;
        for piece in pieces {
            w.write_all(piece)?;
        }
        w.flush()
    }

    fn recv(&mut self, wait: Duration) -> Result<Line, mpsc::RecvTimeoutError> {
        self.lines.recv_timeout(wait)
    }

    fn exit_status(&mut self, wait: Duration) -> Option<String> {
        let deadline = Instant::now() + wait;
        loop {
            if let Ok(mut c) = self.child.lock()
                && let Ok(Some(st)) = c.try_wait()
            {
                return Some(match st.code() {
                    Some(c) => format!("exit code {c}"),
                    None => "killed by a signal".into(),
                });
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn stop(&mut self) {
        self.stdin = None;
        kill_tree(&self.child, Some(self.pid));
        // Give the stderr reader a moment to collect the child's last words.
        std::thread::sleep(Duration::from_millis(50));
    }

    fn tail(&self) -> String {
        crate::child::tail_text(&self.tail, "policy")
    }
}

impl Drop for ChildPipe {
    fn drop(&mut self) {
        // the whole group, even when the child itself has exited (a grandchild may remain)
        self.stop();
    }
}

/// A running external policy.
pub struct External {
    name: String,
    pipe: Box<dyn Pipe>,
    timeout: Duration,
    /// The protocol version the first `ready` chose (0 before it).
    version: u32,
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
        let pipe = ChildPipe {
            child: Arc::new(Mutex::new(child)),
            pid,
            stdin,
            lines,
            tail,
            _guard: guard,
        };
        let timeout = Duration::from_secs_f64(spec.timeout_s.unwrap_or(DEFAULT_TIMEOUT_S));
        Ok(External::over(spec.name.clone(), Box::new(pipe), timeout))
    }

    /// A policy behind any pipe.
    pub(crate) fn over(name: String, pipe: Box<dyn Pipe>, timeout: Duration) -> External {
        External {
            name,
            pipe,
            timeout,
            version: 0,
        }
    }

    fn fail(&mut self, what: String) -> Invalid {
        self.pipe.stop();
        format!("policy {:?} {what}{}", self.name, self.pipe.tail()).into()
    }

    /// Send one message: a JSON header line and its payload, in pieces.
    fn send(&mut self, header: &serde_json::Value, payload: &[&[u8]]) -> Result<(), Invalid> {
        let mut line = serde_json::to_vec(header).expect("json");
        line.push(b'\n');
        let mut pieces = Vec::with_capacity(payload.len() + 1);
        pieces.push(line.as_slice());
        pieces.extend_from_slice(payload);
        let res = self.pipe.send(&pieces);
        res.map_err(|e| {
            self.fail(format!(
                "stopped reading its input ({e}): it exited or crashed"
            ))
        })
    }

    /// The next answer line, of type `expect`, within the timeout (parsed by the caller,
    /// with `wire`'s bounded visitors).
    fn answer(&mut self, expect: &str) -> Result<String, Invalid> {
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
            match self.pipe.recv(left.min(Duration::from_millis(100))) {
                Ok(Line::Text(line)) => {
                    let trimmed = line.trim();
                    if trimmed.is_empty() {
                        continue;
                    }
                    let shown = || trimmed.chars().take(120).collect::<String>();
                    let kind = match wire::kind_of(trimmed) {
                        Ok(k) => k,
                        Err(e) => {
                            let shown = shown();
                            return Err(self.fail(format!(
                                "answered {shown:?}, which is not a JSON line ({e}; NaN and Infinity are not JSON numbers); log to stderr, not stdout"
                            )));
                        }
                    };
                    if kind.as_deref() != Some(expect) {
                        let shown = shown();
                        let chose = if self.version == 2 {
                            " (its ready chose protocol version 2)"
                        } else {
                            ""
                        };
                        return Err(self.fail(format!(
                            "answered {shown:?}, expected a {{\"type\":\"{expect}\"}} message{chose}"
                        )));
                    }
                    return Ok(trimmed.to_string());
                }
                Ok(Line::TooLong) => {
                    return Err(self.fail(format!(
                        "sent an answer line longer than {} MiB instead of {expect:?} (an answer is one JSON line)",
                        MAX_LINE >> 20
                    )));
                }
                Ok(Line::End) | Err(mpsc::RecvTimeoutError::Disconnected) => {
                    let what = match self.pipe.exit_status(Duration::from_millis(500)) {
                        Some(code) => format!("exited ({code}) instead of sending {expect:?}"),
                        None => format!(
                            "closed its stdout (still running) instead of sending {expect:?}"
                        ),
                    };
                    return Err(self.fail(what));
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    // An exit whose stdout a grandchild still holds sends no end of file.
                    if let Some(code) = self.pipe.exit_status(Duration::ZERO) {
                        match self.pipe.recv(Duration::from_millis(200)) {
                            Ok(Line::Text(_)) | Ok(Line::TooLong) => {
                                return Err(self.fail(format!(
                                    "exited ({code}) after its last answer, with {expect:?} still due"
                                )));
                            }
                            _ => {
                                return Err(self.fail(format!(
                                    "exited ({code}) instead of sending {expect:?}"
                                )));
                            }
                        }
                    }
                }
            }
        }
    }

    /// Ask the policy to finish (`close`), then make sure it has, and its whole group.
    pub fn close(mut self) {
        let _ = self.send(&json!({"type": "close"}), &[]);
        let _ = self.pipe.exit_status(Duration::from_millis(1500));
        self.pipe.stop();
    }
}

impl Policy for External {
    fn reset(&mut self, info: &ResetInfo, _demo: &[[f64; 7]]) -> Result<(), Invalid> {
        self.send(&serde_json::to_value(info).expect("json"), &[])?;
        let line = self.answer("ready")?;
        let named = wire::ready_version(&line)
            .map_err(|e| self.fail(format!("sent a malformed ready: {e}")))?;
        let chose = match &named {
            None => 1,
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
        } else if chose != self.version && named.is_some() {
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
        let line = self.answer("chunk")?;
        wire::chunk(&line, obs.qpos.len())
            .map_err(|e| self.fail(format!("sent a malformed chunk: {e}")))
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
        let line = self.answer("chunk_batch")?;
        let want: Vec<usize> = obs.iter().map(|o| o.episode_index).collect();
        wire::chunk_batch(&line, 7, &want)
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
