//! A policy's answer lines, parsed with bounded memory: serde visitors that read a chunk's
//! rows, codes and latents straight into their arrays and refuse, as they read, more rows than
//! [`MAX_CHUNK_ROWS`], a row longer than the joints, more values than [`MAX_VALUES`], or more
//! chunks than observations — so no answer, however large, is first built as a JSON tree.

use std::fmt;

use serde::de::{self, DeserializeSeed, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};

use super::policy::Chunk;
use crate::error::Invalid;

/// Most rows a chunk may have (200 s at 50 Hz; a horizon is at most 120 s).
pub const MAX_CHUNK_ROWS: usize = 10_000;
/// Most values in one chunk's codes or latents array.
pub const MAX_VALUES: usize = 1 << 20;

/// The `type` of an answer line, reading nothing else into memory.
pub fn kind_of(line: &str) -> Result<Option<String>, serde_json::Error> {
    #[derive(serde::Deserialize)]
    struct Kind {
        #[serde(rename = "type")]
        kind: Option<String>,
    }
    serde_json::from_str::<Kind>(line).map(|k| k.kind)
}

/// The `protocol_version` a `ready` line names (None when it names none).
pub fn ready_version(line: &str) -> Result<Option<serde_json::Value>, Invalid> {
    #[derive(serde::Deserialize)]
    struct Ready {
        protocol_version: Option<serde_json::Value>,
    }
    serde_json::from_str::<Ready>(line)
        .map(|r| r.protocol_version.filter(|v| !v.is_null()))
        .map_err(message)
}

/// A v1 `chunk` line, rows of `joints` values.
pub fn chunk(line: &str, joints: usize) -> Result<Chunk, Invalid> {
    let mut de = serde_json::Deserializer::from_str(line);
    let (c, _) = ChunkSeed { joints, at: None }
        .deserialize(&mut de)
        .map_err(message)?;
    Ok(c)
}

/// A v2 `chunk_batch` line answering the observations of episodes `want`, in order.
pub fn chunk_batch(line: &str, joints: usize, want: &[usize]) -> Result<Vec<Chunk>, Invalid> {
    let mut de = serde_json::Deserializer::from_str(line);
    BatchSeed { joints, want }
        .deserialize(&mut de)
        .map_err(message)
}

/// serde_json's message without its " at line 1 column N".
fn message(e: serde_json::Error) -> Invalid {
    let s = e.to_string();
    let s = s.rsplit_once(" at line ").map_or(s.as_str(), |(m, _)| m);
    s.to_string().into()
}

fn episodes(eps: &[usize]) -> String {
    let shown: Vec<String> = eps.iter().take(8).map(|e| e.to_string()).collect();
    let more = if eps.len() > 8 { ", …" } else { "" };
    format!("{}{more}", shown.join(", "))
}

/// `{"chunks": [...]}`, each chunk checked against its observation's episode.
struct BatchSeed<'a> {
    joints: usize,
    want: &'a [usize],
}

impl<'de> DeserializeSeed<'de> for BatchSeed<'_> {
    type Value = Vec<Chunk>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Vec<Chunk>, D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for BatchSeed<'_> {
    type Value = Vec<Chunk>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a chunk_batch object")
    }
    fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<Vec<Chunk>, A::Error> {
        let mut chunks = None;
        while let Some(k) = m.next_key::<std::borrow::Cow<str>>()? {
            if k == "chunks" {
                chunks = Some(m.next_value_seed(ChunksSeed {
                    joints: self.joints,
                    want: self.want,
                })?);
            } else {
                m.next_value::<IgnoredAny>()?;
            }
        }
        let chunks = chunks.ok_or_else(|| de::Error::custom("no \"chunks\" array"))?;
        if chunks.len() != self.want.len() {
            return Err(de::Error::custom(format!(
                "{} chunks for {} observations (episodes {})",
                chunks.len(),
                self.want.len(),
                episodes(self.want)
            )));
        }
        Ok(chunks)
    }
}

struct ChunksSeed<'a> {
    joints: usize,
    want: &'a [usize],
}

impl<'de> DeserializeSeed<'de> for ChunksSeed<'_> {
    type Value = Vec<Chunk>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Vec<Chunk>, D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for ChunksSeed<'_> {
    type Value = Vec<Chunk>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("\"chunks\" as an array of chunks")
    }
    fn visit_seq<S: SeqAccess<'de>>(self, mut s: S) -> Result<Vec<Chunk>, S::Error> {
        let mut out = Vec::with_capacity(self.want.len());
        loop {
            let i = out.len();
            if i == self.want.len() {
                if s.next_element::<IgnoredAny>()?.is_some() {
                    return Err(de::Error::custom(format!(
                        "more chunks than the {} observations (episodes {})",
                        self.want.len(),
                        episodes(self.want)
                    )));
                }
                return Ok(out);
            }
            let seed = ChunkSeed {
                joints: self.joints,
                at: Some((i, self.want[i])),
            };
            match s.next_element_seed(seed)? {
                None => return Ok(out),
                Some((c, ep)) => {
                    match ep {
                        Some(e) if e == self.want[i] as u64 => {}
                        Some(e) => {
                            return Err(de::Error::custom(format!(
                                "chunks[{i}] answers episode_index {e}, but observation {i} is episode {} (chunks go in the order of the observations: {})",
                                self.want[i],
                                episodes(self.want)
                            )));
                        }
                        None => {
                            return Err(de::Error::custom(format!(
                                "chunks[{i}] has no integer \"episode_index\""
                            )));
                        }
                    }
                    out.push(c);
                }
            }
        }
    }
}

/// One chunk object (v1's line, or an element of v2's `chunks`): the chunk and its
/// `episode_index` when it has one.
struct ChunkSeed {
    joints: usize,
    /// In a batch: (position, the episode it should answer).
    at: Option<(usize, usize)>,
}

impl ChunkSeed {
    fn prefix(&self) -> String {
        match self.at {
            Some((i, ep)) => format!("chunks[{i}] (episode {ep}): "),
            None => String::new(),
        }
    }
}

impl<'de> DeserializeSeed<'de> for ChunkSeed {
    type Value = (Chunk, Option<u64>);
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for ChunkSeed {
    type Value = (Chunk, Option<u64>);
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{}a chunk object", self.prefix())
    }
    fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<Self::Value, A::Error> {
        let p = self.prefix();
        let mut c = Chunk {
            actions: Vec::new(),
            codes_sp: None,
            codes_te: None,
            z_sp: None,
            z_te: None,
        };
        let (mut actions, mut episode) = (false, None);
        while let Some(k) = m.next_key::<std::borrow::Cow<str>>()? {
            match k.as_ref() {
                "actions" => {
                    c.actions = m.next_value_seed(RowsSeed {
                        joints: self.joints,
                        prefix: &p,
                    })?;
                    actions = true;
                }
                "codes_sp" | "codes_te" | "z_sp" | "z_te" => {
                    let ints = k.starts_with("codes");
                    let v = m.next_value_seed(Opt(ValuesSeed {
                        name: &k,
                        ints,
                        prefix: &p,
                    }))?;
                    match k.as_ref() {
                        "codes_sp" => {
                            c.codes_sp = v.map(|v| v.into_iter().map(|x| x as i64).collect())
                        }
                        "codes_te" => {
                            c.codes_te = v.map(|v| v.into_iter().map(|x| x as i64).collect())
                        }
                        "z_sp" => c.z_sp = v,
                        _ => c.z_te = v,
                    }
                }
                "episode_index" if self.at.is_some() => {
                    episode = m
                        .next_value::<Option<serde_json::Value>>()?
                        .and_then(|v| v.as_u64());
                }
                _ => {
                    m.next_value::<IgnoredAny>()?;
                }
            }
        }
        if !actions {
            return Err(de::Error::custom(format!("{p}no \"actions\" array")));
        }
        Ok((c, episode))
    }
}

/// `actions`: at most [`MAX_CHUNK_ROWS`] rows of at most `joints` finite numbers.
struct RowsSeed<'a> {
    joints: usize,
    prefix: &'a str,
}

impl<'de> DeserializeSeed<'de> for RowsSeed<'_> {
    type Value = Vec<Vec<f64>>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for RowsSeed<'_> {
    type Value = Vec<Vec<f64>>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{}\"actions\" as an array of rows", self.prefix)
    }
    fn visit_seq<S: SeqAccess<'de>>(self, mut s: S) -> Result<Self::Value, S::Error> {
        let mut rows = Vec::new();
        loop {
            let r = rows.len();
            let seed = RowSeed {
                r,
                joints: self.joints,
                prefix: self.prefix,
            };
            match s.next_element_seed(seed)? {
                None => return Ok(rows),
                Some(row) => {
                    if r == MAX_CHUNK_ROWS {
                        return Err(de::Error::custom(format!(
                            "{}a chunk of more than {MAX_CHUNK_ROWS} rows",
                            self.prefix
                        )));
                    }
                    rows.push(row)
                }
            }
        }
    }
}

struct RowSeed<'a> {
    r: usize,
    joints: usize,
    prefix: &'a str,
}

impl<'de> DeserializeSeed<'de> for RowSeed<'_> {
    type Value = Vec<f64>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for RowSeed<'_> {
    type Value = Vec<f64>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(
            f,
            "{}actions[{}] as an array of numbers",
            self.prefix, self.r
        )
    }
    fn visit_seq<S: SeqAccess<'de>>(self, mut s: S) -> Result<Self::Value, S::Error> {
        let mut row = Vec::with_capacity(self.joints);
        loop {
            let name = format!("{}actions[{}][{}]", self.prefix, self.r, row.len());
            match s.next_element_seed(NumSeed {
                name: &name,
                int: false,
            })? {
                None => return Ok(row),
                Some(x) => {
                    if row.len() == self.joints {
                        return Err(de::Error::custom(format!(
                            "{}chunk row {} has more than {} values (one per joint)",
                            self.prefix, self.r, self.joints
                        )));
                    }
                    row.push(x)
                }
            }
        }
    }
}

/// `null` or the inner seed's value.
struct Opt<T>(T);

impl<'de, T: DeserializeSeed<'de>> DeserializeSeed<'de> for Opt<T> {
    type Value = Option<T::Value>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_option(self)
    }
}

impl<'de, T: DeserializeSeed<'de>> Visitor<'de> for Opt<T> {
    type Value = Option<T::Value>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("null or an array")
    }
    fn visit_none<E: de::Error>(self) -> Result<Self::Value, E> {
        Ok(None)
    }
    fn visit_unit<E: de::Error>(self) -> Result<Self::Value, E> {
        Ok(None)
    }
    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        self.0.deserialize(d).map(Some)
    }
}

/// A codes array (non-negative integers, kept as f64 here) or a latents array (finite
/// numbers), at most [`MAX_VALUES`] long.
struct ValuesSeed<'a> {
    name: &'a str,
    ints: bool,
    prefix: &'a str,
}

impl<'de> DeserializeSeed<'de> for ValuesSeed<'_> {
    type Value = Vec<f64>;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for ValuesSeed<'_> {
    type Value = Vec<f64>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let what = if self.ints { "integers" } else { "numbers" };
        write!(f, "{}{} as an array of {what}", self.prefix, self.name)
    }
    fn visit_seq<S: SeqAccess<'de>>(self, mut s: S) -> Result<Self::Value, S::Error> {
        let mut out = Vec::new();
        let name = format!("{}{}", self.prefix, self.name);
        while let Some(x) = s.next_element_seed(NumSeed {
            name: &name,
            int: self.ints,
        })? {
            if out.len() == MAX_VALUES {
                return Err(de::Error::custom(format!(
                    "{name} has more than {MAX_VALUES} values"
                )));
            }
            out.push(x);
        }
        Ok(out)
    }
}

/// One number: an integer when `int` (codes), else any finite number.
struct NumSeed<'a> {
    name: &'a str,
    int: bool,
}

impl<'de> DeserializeSeed<'de> for NumSeed<'_> {
    type Value = f64;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<f64, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for NumSeed<'_> {
    type Value = f64;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let what = if self.int {
            "an integer"
        } else {
            "a finite number"
        };
        write!(f, "{} values as {what}", self.name)
    }
    fn visit_u64<E: de::Error>(self, v: u64) -> Result<f64, E> {
        if self.int && v > i64::MAX as u64 {
            return Err(E::custom(format!(
                "{} holds {v}, too large a code",
                self.name
            )));
        }
        Ok(v as f64)
    }
    fn visit_i64<E: de::Error>(self, v: i64) -> Result<f64, E> {
        if self.int && v < 0 {
            return Err(E::custom(format!(
                "{} holds {v}: codes are non-negative",
                self.name
            )));
        }
        Ok(v as f64)
    }
    fn visit_f64<E: de::Error>(self, v: f64) -> Result<f64, E> {
        if self.int {
            return Err(E::custom(format!(
                "{} holds {v}, not an integer",
                self.name
            )));
        }
        Ok(v)
    }
    fn visit_unit<E: de::Error>(self) -> Result<f64, E> {
        let what = if self.int {
            "an integer"
        } else {
            "a finite number"
        };
        Err(E::custom(format!("{} is null, not {what}", self.name)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_parse_and_bad_ones_say_where() {
        let c = chunk(
            r#"{"type":"chunk","actions":[[1,2],[3,4.5]],"codes_sp":[1,2],"z_te":[0.5],"x":{"y":[1]}}"#,
            2,
        )
        .unwrap();
        assert_eq!(c.actions, vec![vec![1.0, 2.0], vec![3.0, 4.5]]);
        assert_eq!(c.codes_sp, Some(vec![1, 2]));
        assert_eq!((c.codes_te, c.z_te), (None, Some(vec![0.5])));
        for (line, want) in [
            (
                r#"{"actions":[[1,null]]}"#,
                "actions[0][1] is null, not a finite number",
            ),
            (
                r#"{"actions":[[1,2,3]]}"#,
                "chunk row 0 has more than 2 values",
            ),
            (
                r#"{"actions":["ab"]}"#,
                "expected actions[0] as an array of numbers",
            ),
            (
                r#"{"actions":[[1,[2]]]}"#,
                "expected actions[0][1] values as a finite number",
            ),
            (
                r#"{"actions":[[1,"2"]]}"#,
                "expected actions[0][1] values as a finite number",
            ),
            (r#"{"actions":[[1,1e400]]}"#, "number out of range"),
            (
                r#"{"actions":[[1,2]],"codes_sp":[1.5]}"#,
                "codes_sp holds 1.5, not an integer",
            ),
            (
                r#"{"actions":[[1,2]],"codes_te":[-3]}"#,
                "codes_te holds -3: codes are non-negative",
            ),
            (
                r#"{"actions":[[1,2]],"codes_te":"x"}"#,
                "expected codes_te as an array of integers",
            ),
            (r#"{"type":"chunk"}"#, "no \"actions\" array"),
        ] {
            let e = chunk(line, 2).unwrap_err().to_string();
            assert!(e.contains(want), "{line}: {e}");
            assert!(!e.contains(" at line "), "{e}");
        }
    }

    #[test]
    fn a_chunk_stops_being_read_at_its_row_cap() {
        let mut line = String::from(r#"{"actions":["#);
        for _ in 0..MAX_CHUNK_ROWS + 1 {
            line.push_str("[0],");
        }
        line.push_str("[0]]}");
        let e = chunk(&line, 1).unwrap_err().to_string();
        assert!(e.contains("more than 10000 rows"), "{e}");
    }

    #[test]
    fn batches_are_checked_against_their_observations() {
        let ok = r#"{"type":"chunk_batch","chunks":[{"episode_index":4,"actions":[[1]]},{"actions":[[2]],"episode_index":7}]}"#;
        let got = chunk_batch(ok, 1, &[4, 7]).unwrap();
        assert_eq!(got[1].actions, vec![vec![2.0]]);
        for (want_eps, want) in [
            (
                &[7usize, 4][..],
                "chunks[0] answers episode_index 4, but observation 0 is episode 7",
            ),
            (
                &[4, 7, 9][..],
                "2 chunks for 3 observations (episodes 4, 7, 9)",
            ),
            (&[4][..], "more chunks than the 1 observations (episodes 4)"),
        ] {
            let e = chunk_batch(ok, 1, want_eps).unwrap_err().to_string();
            assert!(e.contains(want), "{e}");
        }
        let e = chunk_batch(r#"{"chunks":[{"actions":[[1]]}]}"#, 1, &[0])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("chunks[0] has no integer \"episode_index\""),
            "{e}"
        );
        let e = chunk_batch(
            r#"{"chunks":[{"episode_index":0,"actions":[[1, null]]}]}"#,
            2,
            &[0],
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("chunks[0] (episode 0): actions[0][1] is null"),
            "{e}"
        );
        assert_eq!(
            kind_of(r#"{"x":[1,2],"type":"ready"}"#).unwrap().as_deref(),
            Some("ready")
        );
        assert!(kind_of("hello").is_err());
    }
}
