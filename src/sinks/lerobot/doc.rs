//! Ordered JSON as Python's `json.dumps` writes it: LeRobot's `info.json`, `stats.json` and the
//! `huggingface` schema metadata list keys in insertion order (serde_json's maps sort theirs).

use serde_json::Value;

/// A JSON document whose objects keep their key order: LeRobot's files list keys as Python
/// wrote them (serde_json's maps sort theirs).
#[derive(Debug, Clone)]
pub enum Doc {
    Obj(Vec<(String, Doc)>),
    Val(Value),
}

impl From<Value> for Doc {
    fn from(v: Value) -> Doc {
        Doc::Val(v)
    }
}

impl Doc {
    /// An object of `entries`, in this order.
    pub fn obj(entries: Vec<(&str, Doc)>) -> Doc {
        Doc::Obj(
            entries
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
        )
    }

    /// As Python's `json.dumps` writes it: `indent` spaces per level (`json.dump(indent=4)`),
    /// or on one line with `", "` and `": "` between items.
    pub fn render(&self, indent: Option<usize>) -> String {
        let mut out = String::new();
        self.write(indent, 0, &mut out);
        out
    }

    fn write(&self, indent: Option<usize>, depth: usize, out: &mut String) {
        fn seq<T>(
            items: &[T],
            (open, close): (char, char),
            indent: Option<usize>,
            depth: usize,
            out: &mut String,
            mut each: impl FnMut(&T, &mut String),
        ) {
            out.push(open);
            if items.is_empty() {
                out.push(close);
                return;
            }
            for (i, x) in items.iter().enumerate() {
                if i > 0 {
                    out.push_str(if indent.is_some() { "," } else { ", " });
                }
                if let Some(n) = indent {
                    out.push('\n');
                    out.push_str(&" ".repeat(n * (depth + 1)));
                }
                each(x, out);
            }
            if let Some(n) = indent {
                out.push('\n');
                out.push_str(&" ".repeat(n * depth));
            }
            out.push(close);
        }
        match self {
            Doc::Obj(entries) => seq(entries, ('{', '}'), indent, depth, out, |(k, v), out| {
                out.push_str(&serde_json::to_string(k).expect("json"));
                out.push_str(": ");
                v.write(indent, depth + 1, out);
            }),
            Doc::Val(Value::Array(a)) => seq(a, ('[', ']'), indent, depth, out, |x, out| {
                Doc::Val(x.clone()).write(indent, depth + 1, out)
            }),
            Doc::Val(Value::Object(m)) => {
                let entries: Vec<(String, Doc)> = m
                    .iter()
                    .map(|(k, v)| (k.clone(), Doc::Val(v.clone())))
                    .collect();
                Doc::Obj(entries).write(indent, depth, out)
            }
            Doc::Val(v) => out.push_str(&serde_json::to_string(v).expect("json")),
        }
    }
}
