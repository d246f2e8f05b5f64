//! Dynamic CDR decoder: any message whose `ros2msg` schema [`super::msg`] parsed, from the
//! bytes of an MCAP message (`cdr` encoding): the 4-byte encapsulation header (CDR / CDR2,
//! little or big endian), then the fields with each primitive aligned to its size relative to
//! the byte after the header (XCDR1: 8-byte types to 8; XCDR2: at most 4). Every read is
//! bounds-checked and sequence lengths are checked against the bytes left, so corrupt input is
//! an error, never a panic or a huge allocation.

use super::msg::{Array, FieldType, Prim, Schema};
use crate::error::Invalid;

/// A decoded value. Numeric sequences and arrays are kept flat.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Bool(bool),
    Int(i64),
    UInt(u64),
    Float(f64),
    Str(String),
    /// `uint8[]`, `byte[]`, `char[]` (and fixed arrays of them).
    Bytes(Vec<u8>),
    /// Any other numeric or bool array, widened to f64.
    Numbers(Vec<f64>),
    Strings(Vec<String>),
    Structs(Vec<Value>),
    /// A message: its fields in definition order.
    Struct(Vec<(std::sync::Arc<str>, Value)>),
}

impl Value {
    /// The field `name` of a struct.
    pub fn get(&self, name: &str) -> Option<&Value> {
        match self {
            Value::Struct(fields) => fields.iter().find(|(n, _)| &**n == name).map(|(_, v)| v),
            _ => None,
        }
    }
    /// Move the field `name` out of a struct (leaving `Bool(false)`), to keep big arrays uncopied.
    pub fn take(&mut self, name: &str) -> Option<Value> {
        match self {
            Value::Struct(fields) => fields
                .iter_mut()
                .find(|(n, _)| &**n == name)
                .map(|(_, v)| std::mem::replace(v, Value::Bool(false))),
            _ => None,
        }
    }
    /// A path of field names, `header.stamp.sec`.
    pub fn path(&self, path: &str) -> Option<&Value> {
        path.split('.').try_fold(self, |v, p| v.get(p))
    }
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Int(v) => Some(v as f64),
            Value::UInt(v) => Some(v as f64),
            Value::Float(v) => Some(v),
            Value::Bool(b) => Some(b as u8 as f64),
            _ => None,
        }
    }
    pub fn as_i64(&self) -> Option<i64> {
        match *self {
            Value::Int(v) => Some(v),
            Value::UInt(v) => i64::try_from(v).ok(),
            _ => None,
        }
    }
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }
}

/// Nesting deeper than this is rejected (schemas are checked for cycles; this bounds the stack
/// for legitimately recursive types such as trees through sequences).
const MAX_DEPTH: usize = 64;

struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    le: bool,
    max_align: usize,
}

impl<'a> Reader<'a> {
    fn align(&mut self, n: usize) -> Result<(), Invalid> {
        let n = n.min(self.max_align);
        let rel = self.pos - 4;
        let pad = (n - rel % n) % n;
        if self.pos + pad > self.buf.len() {
            return Err(format!(
                "truncated: {} bytes, needed {}",
                self.buf.len(),
                self.pos + pad
            )
            .into());
        }
        self.pos += pad;
        Ok(())
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], Invalid> {
        if n > self.buf.len() - self.pos {
            return Err(format!(
                "truncated: needed {n} bytes at offset {}, {} left",
                self.pos,
                self.buf.len() - self.pos
            )
            .into());
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn fixed<const N: usize>(&mut self) -> Result<[u8; N], Invalid> {
        self.align(N)?;
        let mut b = [0u8; N];
        b.copy_from_slice(self.take(N)?);
        if !self.le {
            b.reverse();
        }
        Ok(b)
    }
    fn u32(&mut self) -> Result<u32, Invalid> {
        Ok(u32::from_le_bytes(self.fixed::<4>()?))
    }
    fn prim(&mut self, p: Prim) -> Result<Value, Invalid> {
        Ok(match p {
            Prim::Bool => Value::Bool(self.take(1)?[0] != 0),
            Prim::Byte | Prim::Char | Prim::U8 => Value::UInt(self.take(1)?[0] as u64),
            Prim::I8 => Value::Int(self.take(1)?[0] as i8 as i64),
            Prim::I16 => Value::Int(i16::from_le_bytes(self.fixed::<2>()?) as i64),
            Prim::U16 => Value::UInt(u16::from_le_bytes(self.fixed::<2>()?) as u64),
            Prim::I32 => Value::Int(i32::from_le_bytes(self.fixed::<4>()?) as i64),
            Prim::U32 => Value::UInt(self.u32()? as u64),
            Prim::I64 => Value::Int(i64::from_le_bytes(self.fixed::<8>()?)),
            Prim::U64 => Value::UInt(u64::from_le_bytes(self.fixed::<8>()?)),
            Prim::F32 => Value::Float(f32::from_le_bytes(self.fixed::<4>()?) as f64),
            Prim::F64 => Value::Float(f64::from_le_bytes(self.fixed::<8>()?)),
            Prim::String => Value::Str(self.string()?),
            Prim::WString => return Err("wstring fields are not supported".into()),
        })
    }
    fn string(&mut self) -> Result<String, Invalid> {
        let n = self.u32()? as usize;
        let bytes = self.take(n)?;
        // the length counts the terminating NUL; tolerate writers that omit it
        let bytes = bytes.strip_suffix(&[0]).unwrap_or(bytes);
        String::from_utf8(bytes.to_vec()).map_err(|_| "string is not UTF-8".into())
    }
    fn count(&mut self, array: Array, elem_min: usize) -> Result<usize, Invalid> {
        let n = match array {
            Array::Fixed(n) => n,
            Array::Sequence(bound) => {
                let n = self.u32()? as usize;
                if let Some(b) = bound
                    && n > b
                {
                    return Err(format!("sequence of {n} exceeds its bound {b}").into());
                }
                n
            }
            Array::Scalar => 1,
        };
        if n.saturating_mul(elem_min.max(1)) > self.buf.len() - self.pos {
            return Err(format!(
                "truncated: {n} elements announced, {} bytes left",
                self.buf.len() - self.pos
            )
            .into());
        }
        Ok(n)
    }
}

/// Decode one CDR message of `schema`'s top-level type.
pub fn decode(schema: &Schema, data: &[u8]) -> Result<Value, Invalid> {
    if data.len() < 4 {
        return Err(format!("{} bytes: no CDR encapsulation header", data.len()).into());
    }
    let (le, max_align) = match (data[0], data[1]) {
        (0, 0) => (false, 8),
        (0, 1) => (true, 8),
        (0, 6) => (false, 4),
        (0, 7) => (true, 4),
        (a, b) => {
            return Err(format!(
                "encapsulation {a:02x} {b:02x} is not plain CDR/CDR2 (parameter lists and delimited CDR2 are not supported)"
            ).into());
        }
    };
    let mut r = Reader {
        buf: data,
        pos: 4,
        le,
        max_align,
    };
    decode_struct(schema, &schema.top, &mut r, 0)
}

fn decode_struct(
    schema: &Schema,
    ty: &str,
    r: &mut Reader,
    depth: usize,
) -> Result<Value, Invalid> {
    if depth > MAX_DEPTH {
        return Err(format!("nesting deeper than {MAX_DEPTH}").into());
    }
    let fields = schema
        .defs
        .get(ty)
        .ok_or_else(|| format!("type {ty} not in the schema"))?;
    let mut out = Vec::with_capacity(fields.len());
    for f in fields {
        let v = match (&f.ty, f.array) {
            (FieldType::Prim(p), Array::Scalar) => r.prim(*p),
            (FieldType::Prim(p), arr) => decode_prim_array(*p, arr, r),
            (FieldType::Msg(m), Array::Scalar) => decode_struct(schema, m, r, depth + 1),
            (FieldType::Msg(m), arr) => (|| {
                let n = r.count(arr, 1)?;
                let mut items = Vec::with_capacity(n.min(4096));
                for _ in 0..n {
                    items.push(decode_struct(schema, m, r, depth + 1)?);
                }
                Ok(Value::Structs(items))
            })(),
        }
        .map_err(|e| format!("{ty}.{}: {e}", f.name))?;
        out.push((f.name.clone(), v));
    }
    Ok(Value::Struct(out))
}

fn decode_prim_array(p: Prim, arr: Array, r: &mut Reader) -> Result<Value, Invalid> {
    match p {
        Prim::U8 | Prim::Byte | Prim::Char => {
            let n = r.count(arr, 1)?;
            Ok(Value::Bytes(r.take(n)?.to_vec()))
        }
        Prim::String => {
            let n = r.count(arr, 4)?;
            let mut v = Vec::with_capacity(n);
            for _ in 0..n {
                v.push(r.string()?);
            }
            Ok(Value::Strings(v))
        }
        Prim::WString => Err("wstring fields are not supported".into()),
        _ => {
            let n = r.count(arr, p.size())?;
            let mut v = Vec::with_capacity(n);
            for _ in 0..n {
                v.push(r.prim(p)?.as_f64().expect("numeric"));
            }
            Ok(Value::Numbers(v))
        }
    }
}

/// A little-endian XCDR1 encoder for the messages `synth` writes (JointState, Image,
/// CompressedImage); the inverse of [`decode`] for those layouts.
#[derive(Default)]
pub struct Encoder {
    pub buf: Vec<u8>,
}

impl Encoder {
    pub fn new() -> Self {
        Encoder {
            buf: vec![0, 1, 0, 0],
        }
    }
    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    pub fn strings(&mut self, v: &[&str]) {
        self.u32(v.len() as u32);
        for s in v {
            self.string(s);
        }
    }
    pub fn f64s(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        for x in v {
            self.f64(*x);
        }
    }
    pub fn bytes(&mut self, v: &[u8]) {
        self.u32(v.len() as u32);
        self.buf.extend_from_slice(v);
    }
    /// `std_msgs/Header` with a stamp in nanoseconds.
    pub fn header(&mut self, stamp_ns: u64, frame_id: &str) {
        self.i32((stamp_ns / 1_000_000_000) as i32);
        self.u32((stamp_ns % 1_000_000_000) as u32);
        self.string(frame_id);
    }
}

#[cfg(test)]
mod tests {
    use super::super::msg::{defs, parse};
    use super::*;

    #[test]
    fn joint_state_roundtrip_and_alignment() {
        let s = parse("sensor_msgs/msg/JointState", &defs::joint_state()).unwrap();
        let mut e = Encoder::new();
        e.header(1_500_000_000, "base");
        e.strings(&["waist", "shoulder"]);
        e.f64s(&[0.5, -1.25]);
        e.f64s(&[]);
        e.f64s(&[2.0, 3.0]);
        let v = decode(&s, &e.buf).unwrap();
        assert_eq!(v.path("header.stamp.sec").unwrap().as_i64(), Some(1));
        assert_eq!(
            v.path("header.stamp.nanosec").unwrap().as_i64(),
            Some(500_000_000)
        );
        assert_eq!(
            v.get("name"),
            Some(&Value::Strings(vec!["waist".into(), "shoulder".into()]))
        );
        assert_eq!(v.get("position"), Some(&Value::Numbers(vec![0.5, -1.25])));
        assert_eq!(v.get("effort"), Some(&Value::Numbers(vec![2.0, 3.0])));
        // every strict prefix fails cleanly
        for n in 0..e.buf.len() - 1 {
            assert!(decode(&s, &e.buf[..n]).is_err(), "prefix {n}");
        }
    }

    /// A cheap stand-in for the cargo-fuzz targets (`fuzz/`) that runs in every test run:
    /// random bytes and random mutations of a valid message never panic.
    #[test]
    fn mutated_messages_never_panic() {
        let s = parse("sensor_msgs/msg/JointState", &defs::joint_state()).unwrap();
        let img = parse("sensor_msgs/msg/Image", &defs::image()).unwrap();
        let mut e = Encoder::new();
        e.header(7, "frame");
        e.strings(&["a", "b", "c"]);
        e.f64s(&[1.0, 2.0, 3.0]);
        e.f64s(&[4.0]);
        e.f64s(&[]);
        let mut rng = crate::rng::Rng::new(42);
        for _ in 0..20_000 {
            let mut b = e.buf.clone();
            for _ in 0..(rng.next_u64() % 4 + 1) {
                let i = (rng.next_u64() as usize) % b.len();
                b[i] = rng.next_u64() as u8;
            }
            b.truncate((rng.next_u64() as usize) % (b.len() + 1));
            let _ = decode(&s, &b);
            let _ = decode(&img, &b);
        }
    }

    #[test]
    fn big_endian_and_huge_counts() {
        let s = parse("a/B", "uint32 x\nfloat64 y\nuint8[] d\n").unwrap();
        let mut b = vec![0, 0, 0, 0];
        b.extend_from_slice(&7u32.to_be_bytes());
        b.extend_from_slice(&[0; 4]);
        b.extend_from_slice(&2.5f64.to_be_bytes());
        b.extend_from_slice(&u32::MAX.to_be_bytes());
        let err = decode(&s, &b).unwrap_err();
        assert!(err.contains("elements announced"), "{err}");
        b.truncate(b.len() - 4);
        b.extend_from_slice(&1u32.to_be_bytes());
        b.push(9);
        let v = decode(&s, &b).unwrap();
        assert_eq!(v.get("x").unwrap().as_f64(), Some(7.0));
        assert_eq!(v.get("y").unwrap().as_f64(), Some(2.5));
        assert_eq!(v.get("d"), Some(&Value::Bytes(vec![9])));
    }
}
