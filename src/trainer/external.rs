//! The external-process runner: start the spec's command with `MOMO_MANIFEST` set, turn its
//! stdout lines into events, keep its stderr (`RUN/stderr.log`, the tail for errors), enforce
//! `timeout_s`, and stop the whole process group on timeout or interrupt.

use std::path::Path;
use std::process::Stdio;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::spec::Spec;
use super::{Event, EventLog, Failure};
use crate::error::Invalid;

/// Lines of stderr kept for the error message.
const STDERR_TAIL_LINES: usize = 20;

pub(crate) use crate::child::kill_tree;
use crate::child::{Line, MAX_LINE, StderrLog, read_lines, tee_stderr};

/// Parse one stdout line: an event, a non-JSON line kept as a log, or a protocol error.
pub fn parse_line(line: &str) -> Result<Event, Invalid> {
    let trimmed = line.trim();
    let looks_json = trimmed.starts_with('{');
    if !looks_json {
        return Ok(Event::Log {
            message: line.trim_end().to_string(),
            stream: Some("stdout".into()),
        });
    }
    let v: serde_json::Value = match serde_json::from_str(trimmed) {
        Ok(v) => v,
        Err(_) => {
            return Ok(Event::Log {
                message: line.trim_end().to_string(),
                stream: Some("stdout".into()),
            });
        }
    };
    let Some(ty) = v.get("type").and_then(|t| t.as_str()).map(str::to_string) else {
        return Err("a JSON object without a \"type\" (progress, log or artifact)".into());
    };
    serde_json::from_value::<Event>(v).map_err(|e| format!("invalid {ty:?} event: {e}").into())
}

/// Record one stdout line; a protocol problem comes back as its message.
fn take_line(line: &str, line_no: usize, log: &mut EventLog) -> Option<String> {
    match parse_line(line) {
        Ok(ev) => log.record(ev).err().map(|e| e.to_string()),
        Err(e) => Some(format!("stdout line {line_no}: {e}")),
    }
}

/// Run an external trainer to completion; `Ok(exit code 0)` or the failure.
pub fn run(
    spec: &Spec,
    manifest: &Path,
    run_dir: &Path,
    timeout_s: Option<f64>,
    log: &mut EventLog,
) -> Result<Option<i32>, Failure> {
    let fail = |cause: String, code: Option<i32>, tail: Option<String>| Failure {
        cause,
        exit_code: code,
        stderr_tail: tail,
    };
    let mut child = spawn(spec, manifest).map_err(|e| {
        fail(
            format!(
                "could not start {:?} (in {}): {e}",
                spec.command[0],
                spec.dir.display()
            ),
            None,
            None,
        )
    })?;
    let pid = child.id();
    let stdout = child.stdout.take().expect("piped");
    let stderr = child.stderr.take().expect("piped");
    let child = Arc::new(Mutex::new(child));
    let _registered = crate::interrupt::register_child(pid);
    let (out_thread, rx) = read_lines(stdout, MAX_LINE);
    let (err_thread, tail) = tee_stderr(
        stderr,
        StderrLog::create(&run_dir.join("stderr.log")),
        String::new(),
        STDERR_TAIL_LINES,
    );
    let tail_text = || tail_of(&tail);

    let started = Instant::now();
    let deadline = timeout_s.map(|t| started + Duration::from_secs_f64(t));
    let mut said = Said::default();
    let mut stdout_open = true;
    let mut status = None;
    loop {
        if stdout_open {
            match said.read(&rx, log) {
                Read::Line { broken } => {
                    if broken {
                        // The protocol is broken: stop the trainer rather than guess.
                        kill_tree(&child, Some(pid));
                    }
                    continue;
                }
                Read::TooLong => {
                    kill_tree(&child, Some(pid));
                    stdout_open = false;
                }
                Read::Closed => stdout_open = false,
                Read::Nothing => {}
            }
        } else {
            std::thread::sleep(Duration::from_millis(20));
        }
        if crate::interrupt::requested() {
            kill_tree(&child, Some(pid));
            return Err(fail("interrupted (Ctrl-C)".into(), None, tail_text()));
        }
        if status.is_none() {
            let st = child
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .try_wait()
                .map_err(|e| fail(format!("waiting for the trainer: {e}"), None, None))?;
            status = st;
        }
        if let Some(d) = deadline
            && status.is_none()
            && Instant::now() >= d
        {
            kill_tree(&child, Some(pid));
            let _ = err_thread.join();
            return Err(fail(
                format!(
                    "timed out after {:.1} s (timeout_s) and was stopped",
                    timeout_s.unwrap_or_default()
                ),
                None,
                tail_text(),
            ));
        }
        if let Some(st) = status {
            if stdout_open {
                said.drain(&rx, log);
            } else {
                let _ = out_thread.join();
            }
            let _ = err_thread.join();
            return verdict(st, said.error, tail_text());
        }
    }
}

/// The stderr tail kept so far as one text, or `None` when the trainer wrote none.
fn tail_of(tail: &Mutex<std::collections::VecDeque<String>>) -> Option<String> {
    let t = tail.lock().unwrap_or_else(|e| e.into_inner());
    if t.is_empty() {
        None
    } else {
        Some(t.iter().cloned().collect::<Vec<_>>().join("\n"))
    }
}

/// What the trainer's stdout has said so far: its lines counted, the first protocol error.
#[derive(Default)]
struct Said {
    lines: usize,
    error: Option<String>,
}

/// What one wait of up to 20 ms on the trainer's stdout brought.
enum Read {
    /// A line, recorded; `broken` when it broke the protocol (the first error is kept).
    Line { broken: bool },
    /// A line over [`MAX_LINE`]: recorded as the protocol error, nothing more is read.
    TooLong,
    /// Stdout closed.
    Closed,
    /// Nothing yet.
    Nothing,
}

impl Said {
    /// Wait up to 20 ms for the next stdout line and record it.
    fn read(&mut self, rx: &mpsc::Receiver<Line>, log: &mut EventLog) -> Read {
        match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(Line::Text(line)) => Read::Line {
                broken: self.line(&line, log),
            },
            Ok(Line::TooLong) => {
                self.too_long();
                Read::TooLong
            }
            Ok(Line::End) | Err(mpsc::RecvTimeoutError::Disconnected) => Read::Closed,
            Err(mpsc::RecvTimeoutError::Timeout) => Read::Nothing,
        }
    }
}

impl Said {
    /// Take one line (its events go to `log`); whether it broke the protocol just now.
    fn line(&mut self, line: &str, log: &mut EventLog) -> bool {
        self.lines += 1;
        if self.error.is_some() {
            return false;
        }
        self.error = take_line(line, self.lines, log);
        self.error.is_some()
    }

    /// The next line was over the limit.
    fn too_long(&mut self) {
        if self.error.is_none() {
            self.error = Some(format!(
                "line {}: longer than {} MiB (an event is one short JSON line)",
                self.lines + 1,
                MAX_LINE >> 20
            ));
        }
    }

    /// What the trainer printed before it exited, for at most 2 s: grandchildren that keep
    /// the pipe open are not waited for.
    fn drain(&mut self, rx: &mpsc::Receiver<Line>, log: &mut EventLog) {
        let grace = Instant::now() + Duration::from_secs(2);
        while Instant::now() < grace {
            match rx.recv_timeout(Duration::from_millis(50)) {
                Ok(Line::Text(line)) => {
                    self.line(&line, log);
                }
                Ok(Line::TooLong) | Ok(Line::End) => break,
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
                Err(mpsc::RecvTimeoutError::Timeout) => {}
            }
        }
    }
}

/// The run's result from the trainer's exit status and what its stdout said.
fn verdict(
    st: std::process::ExitStatus,
    protocol_error: Option<String>,
    tail: Option<String>,
) -> Result<Option<i32>, Failure> {
    let fail = |cause: String, exit_code: Option<i32>| Failure {
        cause,
        exit_code,
        stderr_tail: tail.clone(),
    };
    if let Some(e) = protocol_error {
        return Err(fail(format!("broke the event protocol: {e}"), st.code()));
    }
    match st.code() {
        Some(0) => Ok(Some(0)),
        Some(c) => Err(fail(format!("exited with code {c}"), Some(c))),
        None => Err(fail(format!("was killed by a signal ({st})"), None)),
    }
}

/// Start the trainer in its own process group, with the manifest's path in `MOMO_MANIFEST`
/// and its stdout and stderr piped.
fn spawn(spec: &Spec, manifest: &Path) -> std::io::Result<std::process::Child> {
    // A SIGKILLed momo-data must not leave its trainer running (nor one stuck on a pipe).
    super::spec::supervised_command(spec)
        .env("MOMO_MANIFEST", manifest)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trainer::ArtifactKind;

    #[test]
    fn lines_become_events() {
        assert_eq!(
            parse_line(r#"{"type":"progress","step":2,"total":5,"metrics":{"loss":0.5}}"#).unwrap(),
            Event::Progress {
                step: 2,
                total: Some(5),
                metrics: [("loss".to_string(), 0.5)].into_iter().collect()
            }
        );
        assert_eq!(
            parse_line(r#"{"type":"artifact","kind":"latents","path":"l.parquet"}"#).unwrap(),
            Event::Artifact {
                kind: ArtifactKind::Latents,
                path: "l.parquet".into()
            }
        );
        assert!(matches!(
            parse_line("Epoch 1: loss 0.3\n").unwrap(),
            Event::Log {
                stream: Some(_),
                ..
            }
        ));
        assert!(
            parse_line(r#"{"type":"progress","total":5}"#)
                .unwrap_err()
                .contains("step")
        );
        assert!(parse_line(r#"{"type":"artifact","kind":"weights","path":"x"}"#).is_err());
        assert!(parse_line(r#"{"step":1}"#).is_err());
    }
}
