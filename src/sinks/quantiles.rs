//! Exact quantiles of columns too large to hold: a radix select over order-preserving keys,
//! 16 bits per pass over the data. For every dimension and every rank the numpy-linear
//! quantiles need (⌊q(n−1)⌋ and the one after), each pass counts the next 16-bit digit of the
//! keys that share the rank's prefix so far, then fixes that digit. 32-bit keys (float32
//! columns) need 2 passes, 64-bit keys (int64, float64) 4; memory is one 2¹⁶-bin histogram per
//! distinct prefix (at most two per quantile level and dimension), whatever the row count.

use crate::error::Result;

/// The order-preserving key of a value: `key(a) < key(b)` iff `a < b` (total order; -0 < +0).
pub fn key_f64(v: f64) -> u64 {
    let b = v.to_bits();
    if b >> 63 == 1 { !b } else { b | (1 << 63) }
}

/// The value of a [`key_f64`] key.
pub fn value_f64(k: u64) -> f64 {
    let b = if k >> 63 == 1 { k & !(1 << 63) } else { !k };
    f64::from_bits(b)
}

/// The key of a float32 value, in the top 32 bits (so 2 passes settle it).
pub fn key_f32(v: f32) -> u64 {
    let b = v.to_bits();
    let k = if b >> 31 == 1 { !b } else { b | (1 << 31) };
    (k as u64) << 32
}

/// The value of a [`key_f32`] key.
pub fn value_f32(k: u64) -> f32 {
    let k = (k >> 32) as u32;
    let b = if k >> 31 == 1 { k & !(1 << 31) } else { !k };
    f32::from_bits(b)
}

/// One rank being selected in one dimension.
#[derive(Debug, Clone)]
struct Target {
    dim: usize,
    /// 0-based rank among the dimension's `n` keys.
    rank: u64,
    /// The digits fixed so far (high bits), and how many bits that is.
    prefix: u64,
    bits: u32,
}

/// Exact keys at `ranks` (per dimension, 0-based, each < `n`) of a `dims`-wide column of `n`
/// rows whose keys carry `key_bits` significant high bits (32 or 64). `scan(sink)` must feed
/// every `(dim, key)` of the column to `sink`, the same data each time it is called; it is
/// called `key_bits / 16` times. Returns `[dim][i]` for `ranks[i]`.
pub fn select_keys(
    dims: usize,
    ranks: &[u64],
    key_bits: u32,
    mut scan: impl FnMut(&mut dyn FnMut(usize, u64)) -> Result<()>,
) -> Result<Vec<Vec<u64>>> {
    let mut targets: Vec<Target> = (0..dims)
        .flat_map(|dim| {
            ranks.iter().map(move |&rank| Target {
                dim,
                rank,
                prefix: 0,
                bits: 0,
            })
        })
        .collect();
    while targets.first().is_some_and(|t| t.bits < key_bits) {
        let bits = targets[0].bits;
        // the distinct prefixes of each dimension, each with its histogram
        let mut groups: Vec<Vec<(u64, Vec<u64>)>> = vec![Vec::new(); dims];
        for t in &targets {
            let g = &mut groups[t.dim];
            if !g.iter().any(|(p, _)| *p == t.prefix) {
                g.push((t.prefix, vec![0u64; 1 << 16]));
            }
        }
        let shift = 64 - 16 - bits;
        let high = |k: u64| if bits == 0 { 0 } else { k >> (64 - bits) };
        scan(&mut |dim, k| {
            for (p, hist) in groups[dim].iter_mut() {
                if high(k) == *p {
                    hist[((k >> shift) & 0xffff) as usize] += 1;
                    break;
                }
            }
        })?;
        for t in &mut targets {
            let (_, hist) = groups[t.dim]
                .iter()
                .find(|(p, _)| *p == t.prefix)
                .expect("group made for every target");
            let mut below = 0u64;
            let mut digit = 0xffff;
            for (d, &c) in hist.iter().enumerate() {
                if below + c > t.rank {
                    digit = d;
                    break;
                }
                below += c;
            }
            t.rank -= below;
            t.prefix = (t.prefix << 16) | digit as u64;
            t.bits += 16;
        }
    }
    let mut out = vec![Vec::with_capacity(ranks.len()); dims];
    for t in targets {
        out[t.dim].push(t.prefix << (64 - t.bits));
    }
    Ok(out)
}

/// numpy's `_lerp` between the two ranks' values with the upper one's weight `w`: from the
/// lower value below w = 0.5, from the upper one at and above it (the two forms round
/// differently, by an ulp, and the quantiles must be numpy's to the bit).
pub fn lerp(lo: f64, hi: f64, w: f64) -> f64 {
    let d = hi - lo;
    if w >= 0.5 {
        hi - d * (1.0 - w)
    } else {
        lo + d * w
    }
}

/// The ranks numpy's linear quantile at `q` interpolates between, for `n ≥ 1` values, and the
/// weight of the upper one.
pub fn linear_ranks(q: f64, n: u64) -> (u64, u64, f64) {
    let pos = q * (n - 1) as f64;
    let lo = pos.floor() as u64;
    ((lo), (lo + 1).min(n - 1), pos - lo as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn numpy_linear(sorted: &[f64], q: f64) -> f64 {
        let (lo, hi, w) = linear_ranks(q, sorted.len() as u64);
        let (a, b) = (sorted[lo as usize], sorted[hi as usize]);
        // numpy's _lerp, written out: a + (b − a)·w below 0.5, b − (b − a)·(1 − w) from it
        if w >= 0.5 {
            b - (b - a) * (1.0 - w)
        } else {
            a + (b - a) * w
        }
    }

    #[test]
    fn keys_preserve_order_and_round_trip() {
        let vals = [
            f64::NEG_INFINITY,
            -3.5,
            -1e-300,
            -0.0,
            0.0,
            1e-300,
            2.0,
            f64::INFINITY,
        ];
        for w in vals.windows(2) {
            assert!(key_f64(w[0]) < key_f64(w[1]), "{w:?}");
            assert!(key_f32(w[0] as f32) <= key_f32(w[1] as f32), "{w:?}");
        }
        for v in vals {
            assert_eq!(value_f64(key_f64(v)).to_bits(), v.to_bits());
            assert_eq!(value_f32(key_f32(v as f32)).to_bits(), (v as f32).to_bits());
        }
    }

    #[test]
    fn selected_ranks_equal_sorting() {
        let mut rng = crate::rng::Rng::new(7);
        let n = 5000;
        let dims = 3;
        // dim 0 continuous, dim 1 heavily tied, dim 2 negative and positive
        let data: Vec<[f32; 3]> = (0..n)
            .map(|_| {
                let u = rng.uniform() as f32;
                [u * 2.0 - 1.0, (u * 4.0).floor(), (u - 0.5) * 1e-3]
            })
            .collect();
        for (bits, as_key) in [(32u32, 0), (64u32, 1)] {
            let qs = [0.0, 0.01, 0.1, 0.5, 0.9, 0.99, 1.0];
            let ranks: Vec<u64> = qs
                .iter()
                .flat_map(|&q| {
                    let (a, b, _) = linear_ranks(q, n as u64);
                    [a, b]
                })
                .collect();
            let keys = select_keys(dims, &ranks, bits, |sink| {
                for row in &data {
                    for (d, v) in row.iter().enumerate() {
                        sink(
                            d,
                            if as_key == 0 {
                                key_f32(*v)
                            } else {
                                key_f64(*v as f64)
                            },
                        );
                    }
                }
                Ok(())
            })
            .unwrap();
            for d in 0..dims {
                let mut col: Vec<f64> = data.iter().map(|r| r[d] as f64).collect();
                col.sort_by(f64::total_cmp);
                for (i, &q) in qs.iter().enumerate() {
                    let v = |k: u64| {
                        if as_key == 0 {
                            value_f32(k) as f64
                        } else {
                            value_f64(k)
                        }
                    };
                    let (lo, hi) = (v(keys[d][2 * i]), v(keys[d][2 * i + 1]));
                    let (_, _, w) = linear_ranks(q, n as u64);
                    assert_eq!(lerp(lo, hi, w), numpy_linear(&col, q), "dim {d} q {q}");
                }
            }
        }
    }
}
