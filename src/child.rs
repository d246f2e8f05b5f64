//! The child processes momo-data supervises (trainers and policies): a stdout line reader
//! whose lines have a bounded length, a stderr copy into a log of bounded size that keeps the
//! last lines for error messages, and the stop of a child's whole process group.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;
use std::process::Child;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Longest stdout line a child may send (bytes): an answer or an event line beyond it is a
/// protocol error, so a line that never ends cannot grow momo-data's memory.
pub const MAX_LINE: usize = 32 << 20;

/// Most bytes of a child's stderr kept in its log file; beyond it the log ends with a note of
/// how much was left out (the last lines are still kept for error messages).
pub const MAX_STDERR_LOG: u64 = 64 << 20;

/// One item from a child's stdout.
#[derive(Debug, Clone, PartialEq)]
pub enum Line {
    /// A line (its newline included, invalid UTF-8 replaced).
    Text(String),
    /// A line longer than [`MAX_LINE`]; nothing more is read.
    TooLong,
    /// stdout closed.
    End,
}

/// A thread sending each stdout line of at most `max` bytes, then [`Line::End`] (or
/// [`Line::TooLong`] for a longer one, after which it stops reading).
pub fn read_lines<R: Read + Send + 'static>(
    stdout: R,
    max: usize,
) -> (std::thread::JoinHandle<()>, mpsc::Receiver<Line>) {
    let (tx, rx) = mpsc::channel::<Line>();
    let t = std::thread::spawn(move || {
        let mut r = BufReader::with_capacity(1 << 16, stdout);
        let mut buf = Vec::new();
        loop {
            buf.clear();
            match read_bounded(&mut r, &mut buf, max) {
                Ok(0) | Err(_) => break,
                Ok(_) if buf.last() != Some(&b'\n') && buf.len() >= max => {
                    let _ = tx.send(Line::TooLong);
                    return;
                }
                Ok(_) => {
                    let line = String::from_utf8_lossy(&buf).into_owned();
                    if tx.send(Line::Text(line)).is_err() {
                        return;
                    }
                }
            }
        }
        let _ = tx.send(Line::End);
    });
    (t, rx)
}

/// `read_until(b'\n')` that stops after `max` bytes.
fn read_bounded<R: BufRead>(r: &mut R, buf: &mut Vec<u8>, max: usize) -> std::io::Result<usize> {
    let start = buf.len();
    loop {
        let (done, used) = {
            let avail = match r.fill_buf() {
                Ok(b) => b,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            };
            if avail.is_empty() {
                return Ok(buf.len() - start);
            }
            let room = max.saturating_sub(buf.len() - start);
            let take = avail.len().min(room);
            match avail[..take].iter().position(|&b| b == b'\n') {
                Some(i) => {
                    buf.extend_from_slice(&avail[..=i]);
                    (true, i + 1)
                }
                None => {
                    buf.extend_from_slice(&avail[..take]);
                    (buf.len() - start >= max, take)
                }
            }
        };
        r.consume(used);
        if done {
            return Ok(buf.len() - start);
        }
    }
}

/// A log file several children's stderr copies may share, of at most [`MAX_STDERR_LOG`] bytes.
pub struct StderrLog {
    file: Option<std::fs::File>,
    written: u64,
    dropped: u64,
    cap: u64,
}

impl StderrLog {
    /// Create (truncate) the log; a log that cannot be created is skipped, not an error.
    pub fn create(path: &Path) -> Arc<Mutex<StderrLog>> {
        Self::with_cap(path, MAX_STDERR_LOG)
    }

    /// As [`StderrLog::create`], with another cap (tests).
    pub fn with_cap(path: &Path, cap: u64) -> Arc<Mutex<StderrLog>> {
        Arc::new(Mutex::new(StderrLog {
            file: std::fs::File::create(path).ok(),
            written: 0,
            dropped: 0,
            cap,
        }))
    }

    fn write(&mut self, bytes: &[u8]) {
        let Some(f) = self.file.as_mut() else { return };
        let room = self.cap.saturating_sub(self.written) as usize;
        let n = bytes.len().min(room);
        if n > 0 {
            let _ = f.write_all(&bytes[..n]);
            self.written += n as u64;
        }
        self.dropped += (bytes.len() - n) as u64;
    }
}

impl Drop for StderrLog {
    fn drop(&mut self) {
        if self.dropped > 0
            && let Some(f) = self.file.as_mut()
        {
            let _ = writeln!(
                f,
                "\n[momo-data: this log stops at its cap of {} MiB; {} more bytes of stderr were left out]",
                self.cap >> 20,
                self.dropped
            );
        }
    }
}

/// The last stderr lines, kept for the failure message.
pub type Tail = Arc<Mutex<VecDeque<String>>>;

/// A thread copying `stderr` into `log` (each line after `prefix`) and keeping its last
/// `keep` lines (each cut to 400 characters) in the returned tail.
pub fn tee_stderr<R: Read + Send + 'static>(
    stderr: R,
    log: Arc<Mutex<StderrLog>>,
    prefix: String,
    keep: usize,
) -> (std::thread::JoinHandle<()>, Tail) {
    let tail = Arc::new(Mutex::new(VecDeque::<String>::new()));
    let tail_w = tail.clone();
    let t = std::thread::spawn(move || {
        let mut r = BufReader::with_capacity(1 << 16, stderr);
        let mut buf = Vec::new();
        let push = |line: &[u8]| {
            let text = String::from_utf8_lossy(line);
            let text: String = text.trim_end().chars().take(400).collect();
            let mut t = tail_w.lock().unwrap_or_else(|e| e.into_inner());
            t.push_back(text);
            if t.len() > keep {
                t.pop_front();
            }
        };
        let mut at_line_start = true;
        loop {
            buf.clear();
            // Lines of at most 64 KiB at a time, so one endless line is copied in pieces.
            match read_bounded(&mut r, &mut buf, 1 << 16) {
                Ok(0) | Err(_) => break,
                Ok(_) => {
                    {
                        let mut l = log.lock().unwrap_or_else(|e| e.into_inner());
                        if at_line_start && !prefix.is_empty() {
                            l.write(prefix.as_bytes());
                        }
                        l.write(&buf);
                    }
                    at_line_start = buf.last() == Some(&b'\n');
                    push(&buf);
                }
            }
        }
    });
    (t, tail)
}

/// The tail as the end of an error message (empty when the child printed nothing).
pub fn tail_text(tail: &Tail, what: &str) -> String {
    let t = tail.lock().unwrap_or_else(|e| e.into_inner());
    if t.is_empty() {
        String::new()
    } else {
        format!(
            "\n--- {what} stderr (last lines) ---\n{}",
            t.iter().cloned().collect::<Vec<_>>().join("\n")
        )
    }
}

/// Stop the child and everything it started (its process group), politely first.
pub fn kill_tree(child: &Arc<Mutex<Child>>, pgid: Option<u32>) {
    #[cfg(unix)]
    if let Some(pg) = pgid {
        // SAFETY: kill(2) with a negative pid signals a process group; no memory is touched.
        unsafe {
            libc::kill(-(pg as i32), libc::SIGTERM);
        }
        let deadline = Instant::now() + Duration::from_millis(1500);
        while Instant::now() < deadline {
            let done = child
                .lock()
                .map(|mut c| matches!(c.try_wait(), Ok(Some(_))))
                .unwrap_or(true);
            if done {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        // SAFETY: as above.
        unsafe {
            libc::kill(-(pg as i32), libc::SIGKILL);
        }
    }
    #[cfg(not(unix))]
    let _ = pgid;
    if let Ok(mut c) = child.lock() {
        let _ = c.kill();
        let _ = c.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines(input: &'static [u8], max: usize) -> Vec<Line> {
        let (t, rx) = read_lines(input, max);
        t.join().unwrap();
        rx.into_iter().collect()
    }

    #[test]
    fn lines_are_read_whole_and_a_long_one_stops_the_reader() {
        assert_eq!(
            lines(b"a\nbc\nd", 8),
            vec![
                Line::Text("a\n".into()),
                Line::Text("bc\n".into()),
                Line::Text("d".into()),
                Line::End
            ]
        );
        assert_eq!(
            lines(b"ok\n0123456789abcdef\nnever read\n", 8),
            vec![Line::Text("ok\n".into()), Line::TooLong]
        );
        // exactly max bytes with its newline is still a line
        assert_eq!(
            lines(b"1234567\n", 8),
            vec![Line::Text("1234567\n".into()), Line::End]
        );
    }

    #[test]
    fn the_log_stops_at_its_cap_and_says_so_and_the_tail_keeps_the_last_lines() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("err.log");
        let log = StderrLog::with_cap(&path, 100);
        let text: String = (0..50).map(|i| format!("line {i}\n")).collect();
        let (t, tail) = tee_stderr(
            std::io::Cursor::new(text.into_bytes()),
            log.clone(),
            "[1] ".into(),
            3,
        );
        t.join().unwrap();
        drop(log);
        let written = std::fs::read_to_string(&path).unwrap();
        assert!(written.starts_with("[1] line 0\n[1] line 1\n"), "{written}");
        let (head, note) = written.split_once("\n[momo-data").unwrap();
        assert!(head.len() <= 100, "{}", head.len());
        assert!(
            note.contains("more bytes of stderr were left out"),
            "{note}"
        );
        let t = tail.lock().unwrap();
        assert_eq!(
            t.iter().cloned().collect::<Vec<_>>(),
            vec!["line 47", "line 48", "line 49"]
        );
    }
}
