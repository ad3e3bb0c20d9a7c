//! Deterministic damage to encoded records, for tests that hold a decoder to a reference:
//! each call replaces, inserts or removes a byte, cuts the record, or repeats a span, one to
//! three times. The stream depends only on the seed (xorshift64), so a failing round can be
//! named and replayed.

/// A seeded source of mutated copies of a record.
pub struct Mutator {
    state: u64,
}

impl Mutator {
    /// A mutator whose stream is fixed by `seed` (0 is replaced by a fixed non-zero seed).
    pub fn new(seed: u64) -> Self {
        Mutator {
            state: if seed == 0 {
                0x9e37_79b9_7f4a_7c15
            } else {
                seed
            },
        }
    }

    /// A number in `0..n` (`n` > 0).
    pub fn below(&mut self, n: usize) -> usize {
        self.state ^= self.state << 13;
        self.state ^= self.state >> 7;
        self.state ^= self.state << 17;
        (self.state % n as u64) as usize
    }

    /// A damaged copy of `good` (empty when a cut leaves nothing). `max_span` bounds the
    /// length of a repeated span.
    pub fn mutate(&mut self, good: &[u8], max_span: usize) -> Vec<u8> {
        let mut b = good.to_vec();
        for _ in 0..1 + self.below(3) {
            if b.is_empty() {
                break;
            }
            let at = self.below(b.len());
            match self.below(5) {
                0 => b[at] = self.below(256) as u8,
                1 => b.insert(at, self.below(256) as u8),
                2 => {
                    b.remove(at);
                }
                3 => b.truncate(at),
                _ => {
                    let end = (at + 1 + self.below(max_span.max(1))).min(b.len());
                    let span = b[at..end].to_vec();
                    b.splice(at..at, span);
                }
            }
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stream_is_fixed_by_the_seed_and_every_copy_differs() {
        let good: Vec<u8> = (0..200u8).collect();
        let (mut a, mut b) = (Mutator::new(5), Mutator::new(5));
        let mut changed = 0;
        for _ in 0..500 {
            let m = a.mutate(&good, 40);
            assert_eq!(m, b.mutate(&good, 40));
            changed += usize::from(m != good);
        }
        // A byte replaced by itself, or a cut at the end, can leave the record as it was.
        assert!(changed > 480, "{changed} of 500 changed");
        assert_ne!(
            Mutator::new(5).mutate(&good, 40),
            Mutator::new(6).mutate(&good, 40)
        );
    }
}
