//! Parser of ROS 2 `.msg` definitions as MCAP carries them (`ros2msg` schema encoding): the
//! top-level definition, then each dependency after a line of `=` and a `MSG: pkg/Name` line.
//! Handles primitive types, nested and relative types (`Header` = `std_msgs/Header`), fixed
//! (`T[N]`), bounded (`T[<=N]`) and unbounded (`T[]`) arrays, bounded strings (`string<=N`),
//! constants and defaults (skipped: they are not on the wire), and `builtin_interfaces/Time` /
//! `Duration`, which need no block. Type cycles that the data could never end are rejected.

use crate::error::Invalid;
use std::collections::{BTreeMap, BTreeSet};

/// A primitive field type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prim {
    Bool,
    Byte,
    Char,
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
    String,
    WString,
}

impl Prim {
    fn parse(s: &str) -> Option<Prim> {
        Some(match s {
            "bool" => Prim::Bool,
            "byte" => Prim::Byte,
            "char" => Prim::Char,
            "int8" => Prim::I8,
            "uint8" => Prim::U8,
            "int16" => Prim::I16,
            "uint16" => Prim::U16,
            "int32" => Prim::I32,
            "uint32" => Prim::U32,
            "int64" => Prim::I64,
            "uint64" => Prim::U64,
            "float32" => Prim::F32,
            "float64" => Prim::F64,
            "string" => Prim::String,
            "wstring" => Prim::WString,
            _ => return None,
        })
    }

    /// Size on the wire (strings: their length prefix).
    pub fn size(self) -> usize {
        match self {
            Prim::Bool | Prim::Byte | Prim::Char | Prim::I8 | Prim::U8 => 1,
            Prim::I16 | Prim::U16 => 2,
            Prim::I32 | Prim::U32 | Prim::F32 | Prim::String | Prim::WString => 4,
            Prim::I64 | Prim::U64 | Prim::F64 => 8,
        }
    }
}

/// A field's element type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FieldType {
    Prim(Prim),
    /// A message type, by its normalized name `pkg/Name`.
    Msg(String),
}

/// Array-ness of a field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Array {
    Scalar,
    Fixed(usize),
    /// `T[]` (no bound) or `T[<=N]`: a length prefix on the wire.
    Sequence(Option<usize>),
}

/// One field of a message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// Shared, so decoded messages carry their field names without allocating.
    pub name: std::sync::Arc<str>,
    pub ty: FieldType,
    pub array: Array,
}

/// A parsed schema: the top-level type and every definition it uses.
#[derive(Debug, Clone)]
pub struct Schema {
    pub top: String,
    pub defs: BTreeMap<String, Vec<Field>>,
}

/// `pkg/msg/Name` → `pkg/Name`.
pub fn normalize(name: &str) -> String {
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [pkg, "msg", n] => format!("{pkg}/{n}"),
        _ => name.to_string(),
    }
}

fn builtin(name: &str) -> Option<Vec<Field>> {
    let f = |n: &str, p| Field {
        name: std::sync::Arc::from(n),
        ty: FieldType::Prim(p),
        array: Array::Scalar,
    };
    match name {
        "builtin_interfaces/Time" | "builtin_interfaces/Duration" => {
            Some(vec![f("sec", Prim::I32), f("nanosec", Prim::U32)])
        }
        _ => None,
    }
}

fn is_separator(line: &str) -> bool {
    let t = line.trim();
    t.len() >= 3 && t.chars().all(|c| c == '=')
}

/// Parse the schema `text` whose top-level type is `name` (`pkg/msg/Name` or `pkg/Name`).
pub fn parse(name: &str, text: &str) -> Result<Schema, Invalid> {
    let top = normalize(name);
    let mut blocks: Vec<(String, Vec<(usize, &str)>)> = vec![(top.clone(), Vec::new())];
    for (i, line) in text.lines().enumerate() {
        if is_separator(line) {
            blocks.push((String::new(), Vec::new()));
            continue;
        }
        let last = blocks.last_mut().expect("one block");
        if last.0.is_empty() {
            if let Some(rest) = line.trim().strip_prefix("MSG:") {
                last.0 = normalize(rest.trim());
                continue;
            }
            if line.trim().is_empty() || line.trim_start().starts_with('#') {
                continue;
            }
            return Err(format!(
                "line {}: expected \"MSG: pkg/Name\" after a separator, found {line:?}",
                i + 1
            )
            .into());
        }
        last.1.push((i + 1, line));
    }
    let mut defs = BTreeMap::new();
    for (msg, lines) in &blocks {
        if msg.is_empty() {
            return Err("a separator line is not followed by a MSG: block".into());
        }
        let pkg = msg.split('/').next().unwrap_or("").to_string();
        let mut fields = Vec::new();
        for &(ln, raw) in lines {
            if let Some(f) = parse_line(raw, &pkg).map_err(|e| format!("{msg}, line {ln}: {e}"))? {
                fields.push(f);
            }
        }
        if defs.insert(msg.clone(), fields).is_some() {
            return Err(format!("{msg} is defined twice").into());
        }
    }
    // every referenced type must be defined (or built in)
    let mut missing = BTreeSet::new();
    let names: Vec<String> = defs.keys().cloned().collect();
    for n in &names {
        for f in defs[n].clone() {
            if let FieldType::Msg(t) = &f.ty
                && !defs.contains_key(t)
            {
                match builtin(t) {
                    Some(b) => {
                        defs.insert(t.clone(), b);
                    }
                    None => {
                        missing.insert(t.clone());
                    }
                }
            }
        }
    }
    if !missing.is_empty() {
        return Err(format!(
            "type(s) {} used but not defined in the schema",
            missing.into_iter().collect::<Vec<_>>().join(", ")
        )
        .into());
    }
    let s = Schema { top, defs };
    check_cycles(&s)?;
    Ok(s)
}

fn parse_line(raw: &str, pkg: &str) -> Result<Option<Field>, Invalid> {
    // strip a comment (constants with string values may contain '#', but they are skipped)
    let line = match raw.find('#') {
        Some(i) => &raw[..i],
        None => raw,
    };
    let line = line.trim();
    if line.is_empty() {
        return Ok(None);
    }
    let mut it = line.split_whitespace();
    let ty = it.next().expect("non-empty");
    let Some(rest) = it.next() else {
        return Err(format!("{line:?} has a type but no field name").into());
    };
    // constants: `TYPE NAME=VALUE` (or `NAME = VALUE`)
    if rest.contains('=') || it.clone().next().is_some_and(|t| t.starts_with('=')) {
        return Ok(None);
    }
    let name = rest;
    if !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        return Err(format!("{name:?} is not a field name").into());
    }
    let (base, array) = match ty.find('[') {
        None => (ty, Array::Scalar),
        Some(i) => {
            let inner = ty[i + 1..]
                .strip_suffix(']')
                .ok_or_else(|| format!("unclosed array in {ty:?}"))?;
            let arr = if inner.is_empty() {
                Array::Sequence(None)
            } else if let Some(n) = inner.strip_prefix("<=") {
                Array::Sequence(Some(
                    n.parse()
                        .map_err(|_| format!("bad array bound in {ty:?}"))?,
                ))
            } else {
                Array::Fixed(
                    inner
                        .parse()
                        .map_err(|_| format!("bad array size in {ty:?}"))?,
                )
            };
            (&ty[..i], arr)
        }
    };
    // bounded strings: string<=N
    let base = base.split("<=").next().unwrap_or(base);
    let ftype = match Prim::parse(base) {
        Some(p) => FieldType::Prim(p),
        None => match base {
            "time" => FieldType::Msg("builtin_interfaces/Time".into()),
            "duration" => FieldType::Msg("builtin_interfaces/Duration".into()),
            "Header" => FieldType::Msg("std_msgs/Header".into()),
            t if t.contains('/') => FieldType::Msg(normalize(t)),
            t if t.chars().next().is_some_and(|c| c.is_ascii_uppercase()) => {
                FieldType::Msg(format!("{pkg}/{t}"))
            }
            t => return Err(format!("unknown type {t:?}").into()),
        },
    };
    Ok(Some(Field {
        name: std::sync::Arc::from(name),
        ty: ftype,
        array,
    }))
}

/// A type that contains itself other than through a sequence would need infinite data.
fn check_cycles(s: &Schema) -> Result<(), Invalid> {
    fn visit(s: &Schema, t: &str, stack: &mut Vec<String>) -> Result<(), Invalid> {
        if stack.iter().any(|x| x == t) {
            return Err(format!("type cycle: {} → {t}", stack.join(" → ")).into());
        }
        stack.push(t.to_string());
        for f in &s.defs[t] {
            if let (FieldType::Msg(m), Array::Scalar | Array::Fixed(_)) = (&f.ty, f.array) {
                visit(s, m, stack)?;
            }
        }
        stack.pop();
        Ok(())
    }
    for t in s.defs.keys() {
        visit(s, t, &mut Vec::new())?;
    }
    Ok(())
}

/// The `ros2msg` text of the message types momo-data writes (synth) and maps by default.
pub mod defs {
    const HEADER: &str = "================================================================================\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";

    /// `sensor_msgs/msg/JointState`.
    pub fn joint_state() -> String {
        format!(
            "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n{HEADER}"
        )
    }
    /// `sensor_msgs/msg/Image`.
    pub fn image() -> String {
        format!(
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n{HEADER}"
        )
    }
    /// `sensor_msgs/msg/CompressedImage`.
    pub fn compressed_image() -> String {
        format!("std_msgs/Header header\nstring format\nuint8[] data\n{HEADER}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_state_with_header_block() {
        let s = parse("sensor_msgs/msg/JointState", &defs::joint_state()).unwrap();
        assert_eq!(s.top, "sensor_msgs/JointState");
        let f = &s.defs["sensor_msgs/JointState"];
        assert_eq!(f.len(), 5);
        assert_eq!(f[1].array, Array::Sequence(None));
        assert_eq!(
            s.defs["std_msgs/Header"][0].ty,
            FieldType::Msg("builtin_interfaces/Time".into())
        );
        assert!(s.defs.contains_key("builtin_interfaces/Time"));
    }

    #[test]
    fn arrays_constants_relative_types_and_errors() {
        let text = "int32 FOO=3\nstring<=8 BAR = \"a#b\"\nfloat64[9] cov  # comment\nuint8[<=4] small\nPoint p\n\
            ================================================================================\nMSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z 0.0\n";
        let s = parse("geometry_msgs/msg/Thing", text).unwrap();
        let f = &s.defs["geometry_msgs/Thing"];
        assert_eq!(f.len(), 3);
        assert_eq!(f[0].array, Array::Fixed(9));
        assert_eq!(f[1].array, Array::Sequence(Some(4)));
        assert_eq!(f[2].ty, FieldType::Msg("geometry_msgs/Point".into()));
        assert!(parse("a/B", "c/D d\n").unwrap_err().contains("c/D"));
        assert!(parse("a/B", "floaty x\n").is_err());
        assert!(parse("a/B", "B self\n").unwrap_err().contains("cycle"));
        assert!(parse("a/B", "B[] children\n").is_ok());
    }
}
