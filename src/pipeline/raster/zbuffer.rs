//! The z-buffer both passes draw into: per pixel the nearness and the id of the nearest
//! primitive, packed in one `u64` and updated with an atomic maximum, so that triangles can
//! be drawn in parallel and the result does not depend on the threads' order.

use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

use rayon::prelude::*;

/// What a pixel of a z-buffer holds once something was drawn there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub nearness: f32,
    pub id: u32,
}

impl crate::stage::Bytes for ZBuffer {
    fn bytes(&self) -> usize {
        crate::stage::bytes_of(&self.texels)
    }
}

/// A depth buffer with the id of the nearest triangle at each pixel.
pub struct ZBuffer {
    width: u32,
    height: u32,
    texels: Vec<AtomicU64>,
}

impl ZBuffer {
    pub fn new(width: u32, height: u32) -> ZBuffer {
        let n = width as usize * height as usize;
        ZBuffer {
            width,
            height,
            texels: (0..n).map(|_| AtomicU64::new(0)).collect(),
        }
    }

    /// `old`'s memory cleared for a `width` x `height` buffer (grown if it is too small), or
    /// a new buffer when there is none.
    pub fn reused(old: Option<ZBuffer>, width: u32, height: u32) -> ZBuffer {
        let Some(mut old) = old else {
            return ZBuffer::new(width, height);
        };
        let n = width as usize * height as usize;
        old.texels.truncate(n);
        old.clear();
        old.texels.resize_with(n, || AtomicU64::new(0));
        (old.width, old.height) = (width, height);
        old
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn len(&self) -> usize {
        self.texels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.texels.is_empty()
    }

    pub fn clear(&mut self) {
        self.texels.par_iter_mut().for_each(|t| *t.get_mut() = 0);
    }

    #[inline]
    pub fn at(&self, index: usize) -> Option<Sample> {
        let v = self.texels[index].load(Relaxed);
        (v != 0).then(|| Sample {
            nearness: f32::from_bits((v >> 32) as u32),
            id: u32::MAX - v as u32,
        })
    }

    #[inline]
    pub fn get(&self, x: u32, y: u32) -> Option<Sample> {
        self.at(y as usize * self.width as usize + x as usize)
    }

    /// Keeps (nearness, id) at `index` if it is nearer than what is there.
    #[inline]
    pub fn offer(&self, index: usize, nearness: f32, id: u32) {
        let v = ((nearness.max(f32::MIN_POSITIVE).to_bits() as u64) << 32) | (u32::MAX - id) as u64;
        let slot = &self.texels[index];
        if slot.load(Relaxed) < v {
            slot.fetch_max(v, Relaxed);
        }
    }
}
