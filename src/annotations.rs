//! Task / motion-mode annotations of episodes, from a CSV (`episode,task[,mode][,mode_scaler]
//! [,split][,segment_start,segment_end]`) and from the directory convention
//! `<task>/<mode_a|mode_b>/…`. Sources that disagree are an error, never a guess.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::episode::{Annotation, Mode, Split};
use crate::error::Invalid;
use crate::error::{Error, Result};

/// One CSV row, as written.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvRow {
    pub line: usize,
    /// `episode` column, as written (relative to the CSV's directory).
    pub episode: String,
    pub task: Option<String>,
    pub mode: Option<Mode>,
    pub mode_scaler: Option<f64>,
    pub split: Option<Split>,
    /// `[segment_start, segment_end)` in frames, when both columns are given.
    pub segment: Option<(usize, usize)>,
}

/// An annotations CSV, keyed by the canonical path of each episode file.
#[derive(Debug, Clone)]
pub struct CsvAnnotations {
    pub path: PathBuf,
    pub rows: BTreeMap<PathBuf, CsvRow>,
}

const COLUMNS: [&str; 7] = [
    "episode",
    "task",
    "mode",
    "mode_scaler",
    "split",
    "segment_start",
    "segment_end",
];

impl CsvAnnotations {
    /// Read and check a CSV; every bad row is reported at once.
    pub fn read(path: &Path) -> Result<Self> {
        let csv = CsvReader::open(path)?;
        let headers = csv.headers.clone();
        let col = |name: &str| csv.column(name);
        for h in headers.iter() {
            if !COLUMNS.contains(&h) {
                return Err(Error::input(
                    path,
                    format!("column {h:?}"),
                    format!("unknown column (expected some of: {})", COLUMNS.join(", ")),
                ));
            }
        }
        let (Some(c_ep), Some(c_task)) = (col("episode"), col("task")) else {
            return Err(Error::input(
                path,
                "header",
                "needs at least the columns episode,task",
            ));
        };
        let cols = Columns {
            episode: c_ep,
            task: c_task,
            mode: col("mode"),
            mode_scaler: col("mode_scaler"),
            split: col("split"),
            segment: (col("segment_start"), col("segment_end")),
        };
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let dir = if dir.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            dir
        };
        let mut rows = BTreeMap::new();
        csv.rows("annotation", |line, rec, problems| {
            match cols.row(line, rec, &dir) {
                Err(why) => problems.push(why),
                Ok((key, row)) => {
                    let episode = row.episode.clone();
                    if let Some(prev) = rows.insert(key, row) {
                        problems.push(format!(
                            "line {line}: episode {episode} is annotated again (first on line {})",
                            prev.line
                        ));
                    }
                }
            }
        })?;
        Ok(CsvAnnotations {
            path: path.to_path_buf(),
            rows,
        })
    }
}

/// Where each column of an annotations CSV is (the optional ones may be absent).
struct Columns {
    episode: usize,
    task: usize,
    mode: Option<usize>,
    mode_scaler: Option<usize>,
    split: Option<usize>,
    segment: (Option<usize>, Option<usize>),
}

impl Columns {
    /// One record as (the episode file's canonical path, its row), or the problem with it,
    /// naming the line and the episode.
    fn row(
        &self,
        line: usize,
        rec: &csv::StringRecord,
        dir: &Path,
    ) -> std::result::Result<(PathBuf, CsvRow), String> {
        let get = |c: Option<usize>| c.and_then(|c| rec.get(c)).filter(|s| !s.is_empty());
        let episode = get(Some(self.episode)).unwrap_or("").to_string();
        if episode.is_empty() {
            return Err(format!("line {line}: empty episode"));
        }
        let at = |what: &str, why: String| format!("line {line} ({episode}): {what}: {why}");
        let mode = match get(self.mode) {
            None => None,
            Some(m) => Some(
                Mode::parse(m)
                    .ok_or_else(|| at("mode", format!("unknown mode {m:?} (expected A or B)")))?,
            ),
        };
        let mode_scaler = match get(self.mode_scaler) {
            None => None,
            Some(s) => Some(
                crate::episode::ModeScaler::parse(s)
                    .map_err(|e| at("mode_scaler", e.to_string()))?
                    .get(),
            ),
        };
        let split = match get(self.split) {
            None => None,
            Some(s) => Some(
                Split::parse(s)
                    .ok_or_else(|| at("split", format!("{s:?} is not train or valid")))?,
            ),
        };
        let segment = parse_segment(get(self.segment.0), get(self.segment.1))
            .map_err(|why| format!("line {line} ({episode}): {why}"))?;
        let file = dir.join(&episode);
        let key = file.canonicalize().map_err(|_| {
            format!(
                "line {line}: episode file {} does not exist",
                file.display()
            )
        })?;
        let task = get(Some(self.task)).map(str::to_string);
        if let Some(t) = &task
            && let Err(why) = crate::episode::check_name(t)
        {
            return Err(at("task", why.to_string()));
        }
        let row = CsvRow {
            line,
            episode,
            task,
            mode,
            mode_scaler,
            split,
            segment,
        };
        Ok((key, row))
    }
}

/// What a recording says of itself (an MCAP file's `momo` metadata record: `task`, `mode`,
/// `mode_scaler`), the third annotation source beside the CSV and the directory convention.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MetaAnnotation {
    pub task: Option<String>,
    pub mode: Option<Mode>,
    pub mode_scaler: Option<f64>,
}

/// A CSV read the way every momo-data CSV is read: cells trimmed, `#` lines are comments, rows
/// numbered by the line they start on, every bad row reported at once.
pub struct CsvReader {
    path: PathBuf,
    rdr: csv::Reader<std::fs::File>,
    /// The header row.
    pub headers: csv::StringRecord,
}

impl CsvReader {
    /// Open `path` and read its header.
    pub fn open(path: &Path) -> Result<Self> {
        let mut rdr = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_path(path)
            .map_err(|e| Error::input(path, "file", crate::error::Invalid::from_error(e)))?;
        let headers = rdr
            .headers()
            .map_err(|e| Error::input(path, "header", crate::error::Invalid::from_error(e)))?
            .clone();
        Ok(CsvReader {
            path: path.to_path_buf(),
            rdr,
            headers,
        })
    }

    /// The position of column `name`, if the header has it.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.headers.iter().position(|h| h == name)
    }

    /// The positions of the columns `need`, all required.
    pub fn columns(&self, need: &[&str]) -> Result<Vec<usize>> {
        need.iter()
            .map(|n| {
                self.column(n).ok_or_else(|| {
                    Error::input(
                        &self.path,
                        "header",
                        format!("missing column {n:?} (expected {})", need.join(",")),
                    )
                })
            })
            .collect()
    }

    /// Call `each(line, row, problems)` for every row (a row that does not parse is a problem
    /// of its line); then fail with every problem at once as "`N` bad `what` row(s)".
    pub fn rows(
        mut self,
        what: &str,
        mut each: impl FnMut(usize, &csv::StringRecord, &mut Vec<String>),
    ) -> Result<()> {
        let mut problems = Vec::new();
        // The reader's position of a record is where it started reading, before the comment
        // and blank lines it skipped: step over those in the raw bytes for the record's line.
        let raw = std::fs::read(&self.path).unwrap_or_default();
        let line_of = |p: &csv::Position| {
            let (mut at, mut line) = (p.byte() as usize, p.line() as usize);
            while at < raw.len() {
                let end = raw[at..]
                    .iter()
                    .position(|b| *b == b'\n')
                    .map_or(raw.len(), |k| at + k);
                let text = String::from_utf8_lossy(&raw[at..end]);
                let t = text.trim();
                if !(t.is_empty() || t.starts_with('#')) {
                    break;
                }
                at = end + 1;
                line += 1;
            }
            line
        };
        for rec in self.rdr.records() {
            match rec {
                Ok(r) => {
                    let line = r.position().map_or(0, line_of);
                    each(line, &r, &mut problems);
                }
                Err(e) => {
                    let line = e.position().map_or(0, line_of);
                    problems.push(format!("line {line}: {e}"));
                }
            }
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(Error::Many {
                summary: format!(
                    "{}: {} bad {what} row(s)",
                    self.path.display(),
                    problems.len()
                ),
                list: problems,
            })
        }
    }
}

/// A `[start, end)` frame range from the `segment_start` / `segment_end` cells (both or neither).
pub fn parse_segment(
    start: Option<&str>,
    end: Option<&str>,
) -> std::result::Result<Option<(usize, usize)>, Invalid> {
    match (start, end) {
        (None, None) => Ok(None),
        (Some(a), Some(b)) => {
            let (Ok(a), Ok(b)) = (a.parse::<usize>(), b.parse::<usize>()) else {
                return Err(format!(
                    "segment_start/segment_end: {a:?}, {b:?} are not frame numbers"
                )
                .into());
            };
            if a >= b {
                return Err(format!(
                    "segment_start {a} is not before segment_end {b} (the range is [start, end))"
                )
                .into());
            }
            Ok(Some((a, b)))
        }
        _ => Err("segment_start and segment_end must be given together".into()),
    }
}

/// `(task, mode)` from the directory convention `<task>/<mode_a|mode_b>/…`, if the path has it.
pub fn from_directory(path: &Path) -> Option<(String, Mode)> {
    let comps: Vec<String> = path
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    for i in (1..comps.len().saturating_sub(1)).rev() {
        if let Some(m) = match comps[i].to_ascii_lowercase().as_str() {
            "mode_a" => Some(Mode::A),
            "mode_b" => Some(Mode::B),
            _ => None,
        } {
            return Some((comps[i - 1].clone(), m));
        }
    }
    None
}

/// Combine what the CSV row, the directory and the recording's own `momo` metadata record
/// (MCAP) say about one episode. Any two sources that disagree on task, mode or s are an error.
pub fn resolve_with_metadata(
    csv: Option<&CsvRow>,
    dir: Option<(String, Mode)>,
    meta: Option<&MetaAnnotation>,
) -> std::result::Result<Annotation, Invalid> {
    let csv_owned = with_metadata(csv, meta)?;
    let csv = csv_owned.as_ref();
    // Where the "CSV" values came from: a row of the CSV, or the recording's metadata alone.
    let said = match csv {
        Some(r) if r.line == 0 => "the MCAP metadata record momo",
        _ => "CSV",
    };
    let (dir_task, dir_mode) = match dir {
        Some((t, m)) => (Some(t), Some(m)),
        None => (None, None),
    };
    let csv_task = csv.and_then(|r| r.task.clone());
    let task = match (&csv_task, &dir_task) {
        (Some(a), Some(b)) if a != b => {
            return Err(format!(
                "task conflict: {said} says {a:?}, directory says {b:?}"
            ).into());
        }
        (Some(a), _) => a.clone(),
        (None, Some(b)) => b.clone(),
        (None, None) => return Err(match csv {
            Some(r) if r.line > 0 => format!(
                "no task: line {} of the annotations CSV has an empty task cell, and the file is not under <task>/<mode_a|mode_b>/",
                r.line
            )
            .into(),
            _ => "no annotation: not in the annotations CSV and not under <task>/<mode_a|mode_b>/"
                .into(),
        }),
    };
    let csv_mode = csv.and_then(|r| r.mode);
    let mode = match (csv_mode, dir_mode) {
        (Some(a), Some(b)) if a != b => {
            return Err(format!(
                "mode conflict: {said} says {}, directory says {}",
                a.as_str(),
                b.as_str()
            )
            .into());
        }
        (a, b) => a.or(b),
    };
    let s = csv.and_then(|r| r.mode_scaler);
    let (mode, mode_scaler) = match (mode, s) {
        (Some(m), Some(s)) => {
            if Mode::from_scaler(s).is_some_and(|implied| implied != m) {
                return Err(format!(
                    "mode {} contradicts mode_scaler {s} (s > 0.5 is A, s < 0.5 is B)",
                    m.as_str()
                )
                .into());
            }
            (Some(m), s)
        }
        (Some(m), None) => (Some(m), m.default_scaler()),
        (None, Some(s)) => (Mode::from_scaler(s), s),
        (None, None) => return Err("neither mode nor mode_scaler is given".into()),
    };
    Ok(Annotation {
        task,
        mode,
        mode_scaler,
        split: csv.and_then(|r| r.split),
        segment: csv.and_then(|r| r.segment),
    })
}

/// The CSV row with the MCAP metadata record's task, mode and s filled in where the row has
/// none (a row of its own, line 0, when the CSV has none); a value both give differently is
/// a conflict.
fn with_metadata(
    csv: Option<&CsvRow>,
    meta: Option<&MetaAnnotation>,
) -> std::result::Result<Option<CsvRow>, Invalid> {
    let mut csv_owned = csv.cloned();
    let Some(m) = meta else {
        return Ok(csv_owned);
    };
    let row = csv_owned.get_or_insert_with(|| CsvRow {
        line: 0,
        episode: String::new(),
        task: None,
        mode: None,
        mode_scaler: None,
        split: None,
        segment: None,
    });
    let from = |r: &CsvRow| {
        if r.line == 0 {
            "the momo metadata".to_string()
        } else {
            "CSV".to_string()
        }
    };
    if let Some(t) = &m.task
        && let Err(why) = crate::episode::check_name(t)
    {
        return Err(format!("the MCAP metadata record momo: task {why}").into());
    }
    match (&row.task, &m.task) {
        (Some(a), Some(b)) if a != b => {
            return Err(format!(
                "task conflict: {} says {a:?}, the MCAP metadata record momo says {b:?}",
                from(row)
            )
            .into());
        }
        (None, Some(b)) => row.task = Some(b.clone()),
        _ => {}
    }
    match (row.mode, m.mode) {
        (Some(a), Some(b)) if a != b => {
            return Err(format!(
                "mode conflict: CSV says {}, the MCAP metadata record momo says {}",
                a.as_str(),
                b.as_str()
            )
            .into());
        }
        (None, Some(b)) => row.mode = Some(b),
        _ => {}
    }
    match (row.mode_scaler, m.mode_scaler) {
        (Some(a), Some(b)) if a != b => {
            return Err(format!(
                "mode_scaler conflict: CSV says {a}, the MCAP metadata record momo says {b}"
            )
            .into());
        }
        (None, Some(b)) => row.mode_scaler = Some(b),
        _ => {}
    }
    Ok(csv_owned)
}

#[cfg(test)]
mod tests {
    fn resolve(
        csv: Option<&CsvRow>,
        dir: Option<(String, Mode)>,
    ) -> std::result::Result<Annotation, Invalid> {
        resolve_with_metadata(csv, dir, None)
    }

    #[test]
    fn rows_are_numbered_by_their_line_in_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.csv");
        std::fs::write(&p, "a,b\n# a comment\n\n1,2\nx,\n").unwrap();
        let mut seen = Vec::new();
        let err = CsvReader::open(&p)
            .unwrap()
            .rows("test", |line, rec, problems| {
                seen.push(line);
                if rec.get(1) == Some("") {
                    problems.push(format!("line {line}: empty b"));
                }
            })
            .unwrap_err();
        assert_eq!(seen, [4, 5]);
        assert!(
            err.to_string().contains("1 bad test row(s)") && err.to_string().contains("line 5")
        );
    }

    use super::*;

    fn row(task: Option<&str>, mode: Option<Mode>, s: Option<f64>) -> CsvRow {
        CsvRow {
            line: 2,
            episode: "e.hdf5".into(),
            task: task.map(str::to_string),
            mode,
            mode_scaler: s,
            split: None,
            segment: None,
        }
    }

    #[test]
    fn directory_convention() {
        let p = Path::new("/x/data/pick/mode_b/sub/episode_3.hdf5");
        assert_eq!(from_directory(p), Some(("pick".into(), Mode::B)));
        assert_eq!(from_directory(Path::new("/x/pick/episode_3.hdf5")), None);
    }

    #[test]
    fn defaults_and_conflicts() {
        let a = resolve(None, Some(("pick".into(), Mode::A))).unwrap();
        assert_eq!((a.mode, a.mode_scaler), (Some(Mode::A), 0.9));
        let b = resolve(Some(&row(Some("pour"), None, Some(0.2))), None).unwrap();
        assert_eq!(b.mode, Some(Mode::B));
        let mid = resolve(Some(&row(Some("pour"), None, Some(0.5))), None).unwrap();
        assert_eq!(mid.mode, None);
        assert!(resolve(Some(&row(Some("pour"), Some(Mode::A), Some(0.2))), None).is_err());
        assert!(
            resolve(
                Some(&row(Some("pour"), None, None)),
                Some(("pick".into(), Mode::A))
            )
            .is_err()
        );
        assert!(
            resolve(
                Some(&row(Some("pick"), Some(Mode::B), None)),
                Some(("pick".into(), Mode::A))
            )
            .is_err()
        );
        assert!(resolve(None, None).is_err());
    }
}
