//! ACT's temporal ensembling (Zhao et al. 2023, `imitate_episodes.py`): every chunk predicted
//! so far that covers frame t votes for it, weighted w_i = exp(−m·i) with i = 0 the oldest
//! prediction, normalised. One implementation for every policy the driver runs.

use std::collections::VecDeque;

/// ACT's weight decay m.
pub const ACT_M: f64 = 0.01;

/// The chunks still covering the present, oldest first.
pub struct Ensembler {
    m: f64,
    /// Use at most this many of the newest covering chunks (0: all).
    limit: usize,
    chunks: VecDeque<(usize, Vec<Vec<f64>>)>,
}

impl Ensembler {
    pub fn new(m: f64, limit: usize) -> Self {
        Ensembler {
            m,
            limit,
            chunks: VecDeque::new(),
        }
    }

    /// A chunk predicted at `frame`: row r is the action for frame `frame + r`.
    pub fn push(&mut self, frame: usize, chunk: Vec<Vec<f64>>) {
        self.chunks.push_back((frame, chunk));
    }

    /// The ensembled action for `frame` (frames only move forward), or `None` when no chunk
    /// covers it.
    pub fn action(&mut self, frame: usize) -> Option<Vec<f64>> {
        while let Some((start, c)) = self.chunks.front() {
            if start + c.len() <= frame {
                self.chunks.pop_front();
            } else {
                break;
            }
        }
        // chunks may differ in length: one behind the front may already have ended
        let covering: Vec<&(usize, Vec<Vec<f64>>)> = self
            .chunks
            .iter()
            .filter(|(s, c)| *s <= frame && s + c.len() > frame)
            .collect();
        if covering.is_empty() {
            return None;
        }
        let skip = match self.limit {
            0 => 0,
            l => covering.len().saturating_sub(l),
        };
        let used = &covering[skip..];
        let width = used[0].1[0].len();
        let mut sum = vec![0.0; width];
        let mut total = 0.0;
        for (i, (start, c)) in used.iter().enumerate() {
            let w = (-self.m * i as f64).exp();
            total += w;
            for (s, a) in sum.iter_mut().zip(&c[frame - start]) {
                *s += w * a;
            }
        }
        Some(sum.into_iter().map(|s| s / total).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_favour_the_oldest_prediction_and_the_limit_keeps_the_newest() {
        let mut e = Ensembler::new(0.5, 0);
        e.push(0, vec![vec![1.0]; 3]);
        e.push(1, vec![vec![3.0]; 3]);
        assert_eq!(e.action(0), Some(vec![1.0]));
        let w1 = (-0.5f64).exp();
        let want = (1.0 + 3.0 * w1) / (1.0 + w1);
        assert!((e.action(1).unwrap()[0] - want).abs() < 1e-12);
        assert_eq!(e.action(3), Some(vec![3.0]));
        assert_eq!(e.action(4), None);
        let mut e = Ensembler::new(0.5, 1);
        e.push(0, vec![vec![1.0]; 3]);
        e.push(1, vec![vec![3.0]; 3]);
        assert_eq!(e.action(1), Some(vec![3.0]));
    }

    #[test]
    fn a_short_chunk_behind_a_long_one_stops_voting_when_it_ends() {
        // found by the protocol fuzzer: chunks of a policy may differ in length
        let mut e = Ensembler::new(0.0, 0);
        e.push(0, vec![vec![1.0]; 10]);
        e.push(1, vec![vec![3.0]; 1]);
        assert_eq!(e.action(1), Some(vec![2.0]));
        assert_eq!(e.action(2), Some(vec![1.0]));
    }
}
