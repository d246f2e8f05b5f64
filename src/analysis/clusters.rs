//! How well a clustering separates labels: purity and normalized mutual information (NMI,
//! arithmetic-mean normalization, as sklearn's `normalized_mutual_info_score`). Pure numerics.

use std::collections::BTreeMap;

/// Purity and NMI of `codes` against `labels` (same length).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Separation {
    /// Fraction of samples whose cluster's majority label is their own.
    pub purity: f64,
    /// I(codes; labels) / mean(H(codes), H(labels)); 1 when either entropy is 0 and both are.
    pub nmi: f64,
    /// Samples counted.
    pub n: usize,
    /// Distinct clusters used.
    pub clusters: usize,
}

fn entropy(counts: impl Iterator<Item = usize>, n: f64) -> f64 {
    counts
        .filter(|c| *c > 0)
        .map(|c| {
            let p = c as f64 / n;
            -p * p.ln()
        })
        .sum()
}

/// Purity and NMI; `None` when there are no samples.
pub fn separation<L: Ord + Clone>(codes: &[i64], labels: &[L]) -> Option<Separation> {
    assert_eq!(codes.len(), labels.len());
    let n = codes.len();
    if n == 0 {
        return None;
    }
    let mut joint: BTreeMap<(i64, L), usize> = BTreeMap::new();
    let mut by_code: BTreeMap<i64, usize> = BTreeMap::new();
    let mut by_label: BTreeMap<L, usize> = BTreeMap::new();
    for (c, l) in codes.iter().zip(labels) {
        *joint.entry((*c, l.clone())).or_default() += 1;
        *by_code.entry(*c).or_default() += 1;
        *by_label.entry(l.clone()).or_default() += 1;
    }
    let mut majority: BTreeMap<i64, usize> = BTreeMap::new();
    for ((c, _), k) in &joint {
        let m = majority.entry(*c).or_default();
        *m = (*m).max(*k);
    }
    let nf = n as f64;
    let purity = majority.values().sum::<usize>() as f64 / nf;
    let hc = entropy(by_code.values().copied(), nf);
    let hl = entropy(by_label.values().copied(), nf);
    let mi: f64 = joint
        .iter()
        .map(|((c, l), k)| {
            let pj = *k as f64 / nf;
            let pc = by_code[c] as f64 / nf;
            let pl = by_label[l] as f64 / nf;
            pj * (pj / (pc * pl)).ln()
        })
        .sum();
    let nmi = if hc == 0.0 && hl == 0.0 {
        1.0
    } else if hc == 0.0 || hl == 0.0 {
        0.0
    } else {
        (mi / (0.5 * (hc + hl))).clamp(0.0, 1.0)
    };
    Some(Separation {
        purity,
        nmi,
        n,
        clusters: by_code.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_and_useless_clusterings() {
        let labels = ["a", "a", "b", "b"];
        let s = separation(&[0, 0, 1, 1], &labels).unwrap();
        assert_eq!((s.purity, s.nmi), (1.0, 1.0));
        let s = separation(&[0, 1, 0, 1], &labels).unwrap();
        assert_eq!(s.purity, 0.5);
        assert!(s.nmi.abs() < 1e-12);
    }

    #[test]
    fn nmi_matches_sklearn() {
        // sklearn.metrics.normalized_mutual_info_score([0,0,1,1,2,2], [0,0,0,1,1,1])
        let s = separation(&[0, 0, 1, 1, 2, 2], &[0, 0, 0, 1, 1, 1]).unwrap();
        assert!((s.nmi - 0.5158037429793889).abs() < 1e-12, "{}", s.nmi);
        assert!((s.purity - 5.0 / 6.0).abs() < 1e-12);
        assert_eq!(s.clusters, 3);
    }
}
