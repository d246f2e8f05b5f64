//! Spearman rank correlation with its two-sided p-value, as `scipy.stats.spearmanr`: average
//! ranks for ties, Pearson correlation of the ranks, p from Student's t with n − 2 degrees of
//! freedom. The t tail is evaluated as a regularized incomplete beta function so that tiny
//! p-values keep their relative precision.

use serde::Serialize;

/// ρ, p and the sample size; `note` says why ρ or p is NaN.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spearman {
    pub rho: f64,
    pub p: f64,
    pub n: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// Average ranks (1-based), ties sharing the mean of their positions (`rankdata('average')`).
pub fn average_ranks(x: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..x.len()).collect();
    idx.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut ranks = vec![0.0; x.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i + 1;
        while j < idx.len() && x[idx[j]] == x[idx[i]] {
            j += 1;
        }
        // positions i..j (0-based) share the rank mean((i+1)..=j)
        let r = (i + 1 + j) as f64 / 2.0;
        for &k in &idx[i..j] {
            ranks[k] = r;
        }
        i = j;
    }
    ranks
}

/// Pearson correlation of two rank vectors. Average ranks of n values always have the mean
/// (n + 1)/2 and are multiples of ½, so the centred ranks, their products and sums are exact
/// (up to 2⁵³): a perfect rank correlation comes out as exactly ±1, as in scipy.
fn rank_pearson(a: &[f64], b: &[f64]) -> f64 {
    let mean = (a.len() as f64 + 1.0) / 2.0;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        let (dx, dy) = (x - mean, y - mean);
        sab += dx * dy;
        saa += dx * dx;
        sbb += dy * dy;
    }
    (sab / (saa * sbb).sqrt()).clamp(-1.0, 1.0)
}

/// Spearman's ρ of `x` and `y` (same length) and its two-sided p-value.
///
/// Fewer than three pairs, a constant input, or a NaN give NaN with a note (scipy returns ±1
/// for n = 2, whose p-value is undefined; we report neither).
pub fn spearman(x: &[f64], y: &[f64]) -> Spearman {
    assert_eq!(x.len(), y.len(), "spearman: inputs of different lengths");
    let n = x.len();
    let nan = |note: &str| Spearman {
        rho: f64::NAN,
        p: f64::NAN,
        n,
        note: Some(note.to_string()),
    };
    if n < 3 {
        return nan("fewer than 3 samples");
    }
    if x.iter().chain(y).any(|v| v.is_nan()) {
        return nan("NaN in the input");
    }
    let constant = |v: &[f64]| v.iter().all(|a| *a == v[0]);
    if constant(x) || constant(y) {
        return nan("constant input: correlation undefined");
    }
    let rho = rank_pearson(&average_ranks(x), &average_ranks(y));
    Spearman {
        rho,
        p: t_two_sided_p(rho, n),
        n,
        note: None,
    }
}

/// Two-sided p of a correlation `r` from `n` pairs: 2·sf_t(|t|; n − 2) with
/// t = r·√((n − 2)/(1 − r²)), which equals I_{1−r²}((n − 2)/2, 1/2).
fn t_two_sided_p(r: f64, n: usize) -> f64 {
    let df = (n - 2) as f64;
    let x = (1.0 + r) * (1.0 - r);
    if x <= 0.0 {
        return 0.0;
    }
    beta_reg(df / 2.0, 0.5, x, r * r)
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, n = 9; relative error about 1e-15).
fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // reflection: Γ(x)Γ(1 − x) = π / sin(πx)
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularized incomplete beta I_x(a, b), given x and 1 − x separately (so that neither
/// loses precision to a subtraction). Continued fraction (modified Lentz).
pub fn beta_reg(a: f64, b: f64, x: f64, one_minus_x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if one_minus_x <= 0.0 {
        return 1.0;
    }
    let ln_front =
        a * x.ln() + b * one_minus_x.ln() - (ln_gamma(a) + ln_gamma(b) - ln_gamma(a + b));
    if x < (a + 1.0) / (a + b + 2.0) {
        ln_front.exp() * beta_cf(a, b, x) / a
    } else {
        1.0 - ln_front.exp() * beta_cf(b, a, one_minus_x) / b
    }
}

fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    const EPS: f64 = 1e-16;
    let nonzero = |v: f64| if v.abs() < TINY { TINY } else { v };
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 / nonzero(1.0 - qab * x / qap);
    let mut h = d;
    // one Lentz step with coefficient aa: returns the factor h is multiplied by
    let mut step = |aa: f64| {
        d = 1.0 / nonzero(1.0 + aa * d);
        c = nonzero(1.0 + aa / c);
        d * c
    };
    for m in 1..200_000 {
        let m = m as f64;
        let m2 = 2.0 * m;
        h *= step(m * (b - m) * x / ((qam + m2) * (a + m2)));
        let del = step(-(a + m) * (qab + m) * x / ((a + m2) * (qap + m2)));
        h *= del;
        if (del - 1.0).abs() < EPS {
            break;
        }
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_average_ties() {
        assert_eq!(
            average_ranks(&[1.0, 2.0, 2.0, 3.0]),
            vec![1.0, 2.5, 2.5, 4.0]
        );
        assert_eq!(average_ranks(&[3.0, 1.0, 2.0]), vec![3.0, 1.0, 2.0]);
    }

    #[test]
    fn scipy_reference_values() {
        // scipy.stats.spearmanr([1,2,3,4,5], [5,6,7,8,7]) → (0.8207826816681233, 0.08858700531354381)
        let s = spearman(&[1.0, 2.0, 3.0, 4.0, 5.0], &[5.0, 6.0, 7.0, 8.0, 7.0]);
        assert!((s.rho - 0.820_782_681_668_123_3).abs() < 1e-14);
        assert!(
            (s.p / 0.088_587_005_313_543_81 - 1.0).abs() < 1e-9,
            "{}",
            s.p
        );
        let perfect = spearman(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]);
        assert_eq!((perfect.rho, perfect.p), (-1.0, 0.0));
        assert!(spearman(&[1.0, 2.0], &[1.0, 2.0]).rho.is_nan());
        assert!(spearman(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]).p.is_nan());
    }

    #[test]
    fn ln_gamma_known_values() {
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-14);
        assert!((ln_gamma(10.0) - 362_880f64.ln()).abs() < 1e-12);
    }
}
