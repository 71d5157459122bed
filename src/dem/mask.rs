//! One flag per sample, packed a bit each: where a DEM has data. A byte a sample was a fifth
//! of a large DEM's memory beside its f32 heights.

use std::fmt;
use std::ops::{Index, Range};

use rayon::prelude::*;

/// Per-sample flags of a grid, row-major, 64 to a word (the last word's spare bits clear).
#[derive(Clone, Default, PartialEq, Eq)]
pub struct Mask {
    len: usize,
    words: Vec<u64>,
}

impl Mask {
    /// The flags of `len` samples, `flag(i)` for sample i, made on every thread.
    pub fn from_fn(len: usize, flag: impl Fn(usize) -> bool + Sync) -> Mask {
        let words = (0..len.div_ceil(64))
            .into_par_iter()
            .map(|w| {
                let bits = (w * 64..((w + 1) * 64).min(len)).enumerate();
                bits.fold(0u64, |word, (b, i)| word | (u64::from(flag(i)) << b))
            })
            .collect();
        Mask { len, words }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Sample i's flag; like indexing, panics beyond the end.
    pub fn get(&self, i: usize) -> bool {
        assert!(i < self.len, "flag {i} of {}", self.len);
        self.words[i / 64] >> (i % 64) & 1 == 1
    }

    /// Asks for sample i's flag to be brought into the cache ([`crate::support::prefetch`]).
    pub fn prefetch(&self, i: usize) {
        if let Some(word) = self.words.get(i / 64) {
            crate::support::prefetch::line_of(word);
        }
    }

    pub fn set(&mut self, i: usize, flag: bool) {
        assert!(i < self.len, "flag {i} of {}", self.len);
        let bit = 1u64 << (i % 64);
        if flag {
            self.words[i / 64] |= bit;
        } else {
            self.words[i / 64] &= !bit;
        }
    }

    pub fn iter(&self) -> impl Iterator<Item = bool> + '_ {
        self.range(0..self.len)
    }

    /// The flags of samples `range`.
    pub fn range(&self, range: Range<usize>) -> impl Iterator<Item = bool> + '_ {
        range.map(|i| self.get(i))
    }

    /// How many flags are set.
    pub fn count(&self) -> usize {
        self.words.par_iter().map(|w| w.count_ones() as usize).sum()
    }
}

impl Index<usize> for Mask {
    type Output = bool;

    fn index(&self, i: usize) -> &bool {
        if self.get(i) { &true } else { &false }
    }
}

impl<'a> IntoIterator for &'a Mask {
    type Item = bool;
    type IntoIter = Box<dyn Iterator<Item = bool> + 'a>;

    fn into_iter(self) -> Self::IntoIter {
        Box::new(self.iter())
    }
}

impl FromIterator<bool> for Mask {
    fn from_iter<I: IntoIterator<Item = bool>>(flags: I) -> Mask {
        let mut mask = Mask::default();
        for flag in flags {
            if mask.len.is_multiple_of(64) {
                mask.words.push(0);
            }
            mask.words[mask.len / 64] |= u64::from(flag) << (mask.len % 64);
            mask.len += 1;
        }
        mask
    }
}

impl fmt::Debug for Mask {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let set = self.count();
        write!(f, "Mask({set} of {} set)", self.len)
    }
}

impl crate::stage::Bytes for Mask {
    fn bytes(&self) -> usize {
        crate::stage::bytes_of(&self.words)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_each_flag_apart_across_words() {
        let flag = |i: usize| i.is_multiple_of(3) || i == 64 || i == 129;
        let mask = Mask::from_fn(130, flag);
        assert_eq!(mask.len(), 130);
        assert!(mask.iter().enumerate().all(|(i, f)| f == flag(i)));
        assert_eq!(mask.count(), (0..130).filter(|i| flag(*i)).count());
        assert_eq!(mask, (0..130).map(flag).collect::<Mask>());
        let mut changed = mask.clone();
        changed.set(64, false);
        changed.set(65, true);
        assert!(!changed[64] && changed[65] && changed[63]);
        assert_eq!(changed.count(), mask.count());
        assert_ne!(changed, mask);
    }
}
