//! `momo-data train`: run a trainer plugin on a dataset (the protocol and runners live in
//! [`crate::trainer`]); this file renders its summary.

pub use crate::trainer::{TrainOptions, TrainSummary, run};

/// The human-readable summary.
pub fn to_text(s: &TrainSummary) -> String {
    let mut t = format!(
        "trainer {} finished: {} events → {}\n",
        s.trainer,
        s.events,
        s.run.display()
    );
    for a in &s.artifacts {
        match a.rows {
            Some(r) => t.push_str(&format!(
                "  {:<10} {} ({r} rows)\n",
                a.kind.as_str(),
                a.path
            )),
            None => t.push_str(&format!("  {:<10} {}\n", a.kind.as_str(), a.path)),
        }
    }
    if let Some(m) = &s.rvq {
        for (name, st) in [("spatial", &m.spatial), ("temporal", &m.temporal)] {
            let last = st
                .levels
                .last()
                .map(|l| l.relative_error)
                .unwrap_or(f64::NAN);
            let nmi = |x: &Option<crate::analysis::clusters::Separation>| {
                x.map(|v| format!("{:.3}", v.nmi))
                    .unwrap_or_else(|| "-".into())
            };
            t.push_str(&format!(
                "  {name:<9} {} levels, residual {:.4}; level-1 NMI task {} mode {}\n",
                st.levels.len(),
                last,
                nmi(&st.task),
                nmi(&st.mode)
            ));
        }
    }
    t
}
