//! A TIFF's strips or tiles decoded on every thread, straight into the height grid.
//!
//! The grid is cut into *bands*: the rows one strip covers, or one row of tiles. A band's
//! chunks are inflated, their predictor undone and their samples converted by one thread,
//! which writes only that band's rows, so bands need no locking and the grid is the only
//! full-size buffer. The compressed bytes are read through the one reader in file order, a
//! batch of bands at a time (bounded in bytes), and each batch is decoded in parallel.
//!
//! This path covers what GDAL and most other writers produce: one sample per pixel,
//! uncompressed, LZW or Deflate, no predictor, horizontal differencing or the floating-point
//! predictor, 8- to 64-bit integers and 32- or 64-bit floats. [`Layout::of`] returns `None`
//! for anything else, which the `tiff` crate then decodes chunk by chunk.

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use rayon::prelude::*;
use tiff::TiffResult;
use tiff::decoder::{ChunkType, Decoder};
use tiff::tags::{ByteOrder, Tag};

use super::{Monitor, Nodata};
use crate::dem::DemError;

/// Compressed bytes read ahead of decoding at most, beyond one band: enough for every thread
/// to have bands to work on, little beside a grid of hundreds of megabytes.
const BATCH_BYTES: u64 = 64 << 20;

/// A chunk larger than this many samples (a 1024 x 1024 tile, beyond any writer's default)
/// or than the grid itself is left to the `tiff` crate, whose limits guard it.
const LARGEST_CHUNK_SAMPLES: usize = 1 << 20;

/// Progress reports per load at least, where the file has that many bands.
const PROGRESS_STEPS: usize = 16;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Codec {
    None,
    Lzw,
    Deflate,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Predictor {
    None,
    /// Each sample stored as its difference from the one before it in the row (TIFF 6.0,
    /// section 14), on the sample's bit pattern.
    Horizontal,
    /// Adobe's floating-point predictor: a row's samples split into byte planes, most
    /// significant first, then differenced byte by byte.
    FloatingPoint,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum SampleType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    U64,
    I64,
    F32,
    F64,
}

/// The compressed chunks of consecutive bands, read ahead of their decoding.
#[derive(Default)]
struct Batch {
    /// Buffers for the chunks, the first `used` of them holding this batch's.
    chunks: Vec<Vec<u8>>,
    used: usize,
    /// The band after the batch's last.
    end_band: usize,
}

/// Where a TIFF image's chunks lie and how they are coded.
pub(super) struct Layout {
    width: usize,
    height: usize,
    chunk_width: usize,
    chunk_height: usize,
    /// Chunks per band: tiles across, or 1 for strips.
    across: usize,
    offsets: Vec<u64>,
    byte_counts: Vec<u64>,
    codec: Codec,
    predictor: Predictor,
    sample: SampleType,
    big_endian: bool,
}

impl Layout {
    /// The layout of the decoder's current image if this path decodes it, `None` if it is
    /// for the `tiff` crate. `bits` is the sample size the caller found.
    pub(super) fn of<R: Read + Seek>(
        decoder: &mut Decoder<R>,
        bits: u8,
    ) -> TiffResult<Option<Layout>> {
        let codec = match decoder
            .find_tag_unsigned::<u16>(Tag::Compression)?
            .unwrap_or(1)
        {
            1 => Codec::None,
            5 => Codec::Lzw,
            8 | 32946 => Codec::Deflate,
            _ => return Ok(None),
        };
        let format = decoder
            .find_tag_unsigned::<u16>(Tag::SampleFormat)?
            .unwrap_or(1);
        let sample = match (format, bits) {
            (1, 8) => SampleType::U8,
            (2, 8) => SampleType::I8,
            (1, 16) => SampleType::U16,
            (2, 16) => SampleType::I16,
            (1, 32) => SampleType::U32,
            (2, 32) => SampleType::I32,
            (1, 64) => SampleType::U64,
            (2, 64) => SampleType::I64,
            (3, 32) => SampleType::F32,
            (3, 64) => SampleType::F64,
            _ => return Ok(None),
        };
        let predictor = match decoder
            .find_tag_unsigned::<u16>(Tag::Predictor)?
            .unwrap_or(1)
        {
            1 => Predictor::None,
            2 => Predictor::Horizontal,
            3 if matches!(sample, SampleType::F32 | SampleType::F64) => Predictor::FloatingPoint,
            _ => return Ok(None),
        };
        if decoder
            .find_tag_unsigned::<u16>(Tag::FillOrder)?
            .unwrap_or(1)
            != 1
        {
            return Ok(None);
        }
        let (width, height) = decoder.dimensions()?;
        let (width, height) = (width as usize, height as usize);
        let (chunk_w, chunk_h) = decoder.chunk_dimensions();
        let (tiled, offsets_tag, counts_tag) = match decoder.get_chunk_type() {
            ChunkType::Tile => (true, Tag::TileOffsets, Tag::TileByteCounts),
            ChunkType::Strip => (false, Tag::StripOffsets, Tag::StripByteCounts),
        };
        let chunk_width = if tiled { chunk_w as usize } else { width };
        let chunk_height = (chunk_h as usize).min(if tiled { usize::MAX } else { height });
        let chunk_samples = chunk_width.checked_mul(chunk_height);
        let fits =
            chunk_samples.is_some_and(|n| n > 0 && n <= LARGEST_CHUNK_SAMPLES.max(width * height));
        if !fits {
            return Ok(None);
        }
        let (Some(offsets), Some(byte_counts)) = (
            decoder.find_tag_unsigned_vec::<u64>(offsets_tag)?,
            decoder.find_tag_unsigned_vec::<u64>(counts_tag)?,
        ) else {
            return Ok(None);
        };
        Ok(Some(Layout {
            width,
            height,
            chunk_width,
            chunk_height,
            across: if tiled {
                width.div_ceil(chunk_width)
            } else {
                1
            },
            offsets,
            byte_counts,
            codec,
            predictor,
            sample,
            big_endian: decoder.byte_order() == ByteOrder::BigEndian,
        }))
    }

    fn bytes_per_sample(&self) -> usize {
        match self.sample {
            SampleType::U8 | SampleType::I8 => 1,
            SampleType::U16 | SampleType::I16 => 2,
            SampleType::U32 | SampleType::I32 | SampleType::F32 => 4,
            SampleType::U64 | SampleType::I64 | SampleType::F64 => 8,
        }
    }

    /// Decodes every chunk into `heights` (the `width` x `height` grid), reading the
    /// compressed bytes from `reader`, whose data are `file_len` bytes long.
    pub(super) fn decode_into<R: Read + Seek>(
        &self,
        path: &Path,
        reader: &mut R,
        file_len: u64,
        heights: &mut [f32],
        nodata: Nodata,
        monitor: &Monitor,
    ) -> Result<(), DemError> {
        let bands = self.bands(path)?;
        let band_cells = self.chunk_height * self.width;
        let most_bands = rayon::current_num_threads().max(bands.div_ceil(PROGRESS_STEPS));
        let cancel = monitor.cancel;
        // Two batches' buffers, kept from batch to batch: while one batch is decoded on every
        // thread, the next is read into the other, so the disk and the threads both work,
        // and no chunk's buffer is allocated (and its pages faulted in) afresh.
        let mut current = Batch::default();
        let mut next = Batch::default();
        self.read_batch(path, reader, file_len, 0, bands, most_bands, &mut current)?;
        let mut first_band = 0;
        let mut rest = heights;
        while first_band < bands {
            monitor.check()?;
            let end = current.end_band;
            let cells = ((end - first_band) * band_cells).min(rest.len());
            let (batch, after) = rest.split_at_mut(cells);
            rest = after;
            let chunks = &current.chunks[..current.used];
            let (decoded, read) = std::thread::scope(|scope| {
                let decoding = scope.spawn(|| {
                    batch
                        .par_chunks_mut(band_cells)
                        .zip(chunks.par_chunks(self.across))
                        .enumerate()
                        .try_for_each_init(Vec::new, |scratch, (k, (rows, chunks))| {
                            if cancel.is_cancelled() {
                                return Err(DemError::Cancelled {
                                    path: path.to_owned(),
                                });
                            }
                            self.decode_band(first_band + k, chunks, rows, scratch, nodata)
                                .map_err(|reason| DemError::malformed(path, reason))
                        })
                });
                let read =
                    self.read_batch(path, reader, file_len, end, bands, most_bands, &mut next);
                let decoded = decoding
                    .join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
                (decoded, read)
            });
            decoded?;
            read?;
            std::mem::swap(&mut current, &mut next);
            first_band = end;
            monitor.report(0.9 * first_band as f32 / bands as f32);
        }
        Ok(())
    }

    /// How many bands the image has, once its chunk tables are found to cover them.
    fn bands(&self, path: &Path) -> Result<usize, DemError> {
        let bands = self.height.div_ceil(self.chunk_height);
        let needed = bands * self.across;
        if self.offsets.len() < needed || self.byte_counts.len() < needed {
            return Err(DemError::malformed(
                path,
                format!(
                    "{} data chunks where {} x {} cells need {needed}",
                    self.offsets.len().min(self.byte_counts.len()),
                    self.width,
                    self.height
                ),
            ));
        }
        Ok(bands)
    }

    /// Decodes only the samples at `rows` x `cols` (both ascending), row by row, for a
    /// coarse copy of the image: bands that hold none of `rows` are not read at all, and a
    /// band is inflated only down to the last of `rows` in it, from as much of its stored
    /// bytes as that likely takes (all of them where it was not enough). So a striped file
    /// costs the strips of those rows, and band tops ([`Layout::band_tops`]) a sliver of
    /// each band.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn decode_sampled<R: Read + Seek>(
        &self,
        path: &Path,
        reader: &mut R,
        file_len: u64,
        rows: &[usize],
        cols: &[usize],
        nodata: Nodata,
        monitor: &Monitor,
    ) -> Result<Vec<f32>, DemError> {
        self.bands(path)?;
        // (band, how many of its rows are decoded: down to its last wanted row).
        let mut wanted: Vec<(usize, usize)> = Vec::new();
        for &row in rows {
            let (band, depth) = (row / self.chunk_height, row % self.chunk_height + 1);
            match wanted.last_mut() {
                Some((last, deepest)) if *last == band => *deepest = depth,
                _ => wanted.push((band, depth)),
            }
        }
        let batch_size = rayon::current_num_threads().max(wanted.len().div_ceil(PROGRESS_STEPS));
        let mut samples = Vec::with_capacity(rows.len() * cols.len());
        for (k, batch) in wanted.chunks(batch_size).enumerate() {
            monitor.check()?;
            let read = |(band, depth): (usize, usize), whole: bool, reader: &mut R| {
                (band * self.across..(band + 1) * self.across)
                    .map(|chunk| {
                        let mut bytes = Vec::new();
                        let most = (!whole).then(|| self.likely_prefix(chunk, depth));
                        self.read_chunk(path, reader, file_len, chunk, most, &mut bytes)?;
                        Ok(bytes)
                    })
                    .collect::<Result<Vec<_>, DemError>>()
            };
            let compressed = batch
                .iter()
                .map(|&band| read(band, false, reader))
                .collect::<Result<Vec<_>, _>>()?;
            let decode = |(band, depth): (usize, usize), chunks: &[Vec<u8>], scratch: &mut _| {
                let mut cells = vec![f32::NAN; depth * self.width];
                self.decode_band(band, chunks, &mut cells, scratch, nodata)
                    .map(|()| cells)
            };
            let decoded: Vec<_> = batch
                .par_iter()
                .zip(&compressed)
                .map_init(Vec::new, |scratch, (&band, chunks)| {
                    decode(band, chunks, scratch)
                })
                .collect();
            for (&(band, depth), cells) in batch.iter().zip(decoded) {
                // A prefix too short for the rows: the whole chunks, once.
                let cells = match cells {
                    Ok(cells) => cells,
                    Err(_) => decode(
                        (band, depth),
                        &read((band, depth), true, reader)?,
                        &mut Vec::new(),
                    )
                    .map_err(|reason| DemError::malformed(path, reason))?,
                };
                let first = band * self.chunk_height;
                for row in rows.iter().filter(|r| (first..first + depth).contains(*r)) {
                    let src = &cells[(row - first) * self.width..][..self.width];
                    samples.extend(cols.iter().map(|&c| src[c]));
                }
            }
            monitor.report(
                0.9 * ((k + 1) * batch_size).min(wanted.len()) as f32 / wanted.len() as f32,
            );
        }
        Ok(samples)
    }

    /// The rows a coarse copy `step` cells apart can take from band tops alone: the first
    /// row of every band and the image's last row. `None` unless a band is deeper than
    /// `step` (such a copy would inflate every band through) and the tops are at least
    /// `fewest` rows, enough for a picture.
    pub(super) fn band_tops(&self, step: usize, fewest: usize) -> Option<Vec<usize>> {
        let mut tops: Vec<usize> = (0..self.height).step_by(self.chunk_height).collect();
        if tops.len() < fewest || self.chunk_height <= step {
            return None;
        }
        if tops.last() != Some(&(self.height - 1)) {
            tops.push(self.height - 1);
        }
        Some(tops)
    }

    /// How many of chunk `index`'s stored bytes likely hold its first `depth` rows: their
    /// share of the chunk, doubled for the unevenness of compression, and 16 KiB more.
    fn likely_prefix(&self, index: usize, depth: usize) -> u64 {
        let count = self.byte_counts[index];
        let stored_rows = self.chunk_height.min(self.height) as u64;
        match self.codec {
            Codec::None => count.min((depth * self.chunk_width * self.bytes_per_sample()) as u64),
            Codec::Deflate | Codec::Lzw => {
                count.min(count * 2 * depth as u64 / stored_rows.max(1) + (16 << 10))
            }
        }
    }

    /// Reads the compressed bytes of the bands from `first_band` into `batch`: bands until the
    /// threads have enough (`most_bands`) or its bytes reach [`BATCH_BYTES`], at least one.
    #[allow(clippy::too_many_arguments)]
    fn read_batch<R: Read + Seek>(
        &self,
        path: &Path,
        reader: &mut R,
        file_len: u64,
        first_band: usize,
        bands: usize,
        most_bands: usize,
        batch: &mut Batch,
    ) -> Result<(), DemError> {
        let (mut band, mut bytes) = (first_band, 0u64);
        batch.used = 0;
        while band < bands
            && band - first_band < most_bands
            && (band == first_band || bytes < BATCH_BYTES)
        {
            for chunk in band * self.across..(band + 1) * self.across {
                if batch.used == batch.chunks.len() {
                    batch.chunks.push(Vec::new());
                }
                let buffer = &mut batch.chunks[batch.used];
                self.read_chunk(path, reader, file_len, chunk, None, buffer)?;
                bytes += buffer.len() as u64;
                batch.used += 1;
            }
            band += 1;
        }
        batch.end_band = band;
        Ok(())
    }

    /// The stored bytes of chunk `index`, or its first `most` of them, checked against the
    /// file's length first.
    fn read_chunk<R: Read + Seek>(
        &self,
        path: &Path,
        reader: &mut R,
        file_len: u64,
        index: usize,
        most: Option<u64>,
        bytes: &mut Vec<u8>,
    ) -> Result<(), DemError> {
        let (offset, count) = (self.offsets[index], self.byte_counts[index]);
        if offset.checked_add(count).is_none_or(|end| end > file_len) {
            return Err(DemError::malformed(
                path,
                format!(
                    "chunk {index} ({count} bytes at {offset}) lies beyond the file's {file_len} \
                     bytes: the TIFF ends early (truncated?)"
                ),
            ));
        }
        let io = |e| DemError::io(path, e);
        reader.seek(SeekFrom::Start(offset)).map_err(io)?;
        bytes.resize(most.map_or(count, |most| most.min(count)) as usize, 0);
        reader.read_exact(bytes).map_err(io)?;
        Ok(())
    }

    /// Decodes band `band`'s chunks into `rows`, its first rows in the grid: all of them,
    /// or as many as a coarse copy needs.
    fn decode_band(
        &self,
        band: usize,
        chunks: &[Vec<u8>],
        rows: &mut [f32],
        scratch: &mut Vec<u8>,
        nodata: Nodata,
    ) -> Result<(), String> {
        let band_rows = rows.len() / self.width;
        let row_bytes = self.chunk_width * self.bytes_per_sample();
        let expected = row_bytes * band_rows;
        for (k, stored) in chunks.iter().enumerate() {
            let index = band * self.across + k;
            let decoded = match self.codec {
                Codec::None if self.predictor != Predictor::FloatingPoint => false,
                Codec::None => {
                    scratch.clear();
                    scratch.extend_from_slice(stored);
                    true
                }
                Codec::Deflate => {
                    inflate(stored, expected, scratch)
                        .map_err(|e| format!("chunk {index}: {e}"))?;
                    true
                }
                Codec::Lzw => {
                    unlzw(stored, expected, scratch).map_err(|e| format!("chunk {index}: {e}"))?;
                    true
                }
            };
            let len = if decoded { scratch.len() } else { stored.len() };
            if len < expected {
                return Err(format!(
                    "chunk {index} holds {len} bytes where {expected} are needed"
                ));
            }
            if self.predictor == Predictor::FloatingPoint {
                undo_byte_differences(&mut scratch[..expected], row_bytes);
            }
            let data: &[u8] = if decoded { scratch } else { stored };
            let col0 = k * self.chunk_width;
            let cols = self.chunk_width.min(self.width - col0);
            for r in 0..band_rows {
                let src = &data[r * row_bytes..(r + 1) * row_bytes];
                let dst = &mut rows[r * self.width + col0..][..cols];
                self.convert_row(src, dst, nodata);
            }
        }
        Ok(())
    }

    fn convert_row(&self, src: &[u8], dst: &mut [f32], nodata: Nodata) {
        let (p, be) = (self.predictor, self.big_endian);
        match self.sample {
            SampleType::U8 => convert::<u8>(src, dst, p, be, nodata),
            SampleType::I8 => convert::<i8>(src, dst, p, be, nodata),
            SampleType::U16 => convert::<u16>(src, dst, p, be, nodata),
            SampleType::I16 => convert::<i16>(src, dst, p, be, nodata),
            SampleType::U32 => convert::<u32>(src, dst, p, be, nodata),
            SampleType::I32 => convert::<i32>(src, dst, p, be, nodata),
            SampleType::U64 => convert::<u64>(src, dst, p, be, nodata),
            SampleType::I64 => convert::<i64>(src, dst, p, be, nodata),
            SampleType::F32 => convert::<f32>(src, dst, p, be, nodata),
            SampleType::F64 => convert::<f64>(src, dst, p, be, nodata),
        }
    }
}

/// One stored sample type.
trait Sample: Copy {
    const BYTES: usize;
    /// The sample from its bytes, big- or little-endian.
    fn from_bytes(bytes: &[u8], big_endian: bool) -> Self;
    /// The sum of two samples' bit patterns, wrapping: the horizontal predictor's step.
    fn add_bits(self, previous: Self) -> Self;
    fn to_f64(self) -> f64;
}

macro_rules! sample {
    ($t:ty, $bits:ty) => {
        impl Sample for $t {
            const BYTES: usize = std::mem::size_of::<$t>();
            #[inline]
            fn from_bytes(bytes: &[u8], big_endian: bool) -> Self {
                let array = bytes.try_into().expect("a sample's bytes");
                if big_endian {
                    <$t>::from_be_bytes(array)
                } else {
                    <$t>::from_le_bytes(array)
                }
            }
            #[inline]
            fn add_bits(self, previous: Self) -> Self {
                <$t>::from_ne_bytes(
                    <$bits>::from_ne_bytes(self.to_ne_bytes())
                        .wrapping_add(<$bits>::from_ne_bytes(previous.to_ne_bytes()))
                        .to_ne_bytes(),
                )
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
        }
    };
}

sample!(u8, u8);
sample!(i8, u8);
sample!(u16, u16);
sample!(i16, u16);
sample!(u32, u32);
sample!(i32, u32);
sample!(u64, u64);
sample!(i64, u64);
sample!(f32, u32);
sample!(f64, u64);

/// Converts one stored row (`src`, at least `dst.len()` samples) into heights.
#[inline]
fn convert<S: Sample>(
    src: &[u8],
    dst: &mut [f32],
    predictor: Predictor,
    big_endian: bool,
    nodata: Nodata,
) {
    match predictor {
        Predictor::None => {
            for (h, b) in dst.iter_mut().zip(src.chunks_exact(S::BYTES)) {
                *h = nodata.height(S::from_bytes(b, big_endian).to_f64());
            }
        }
        Predictor::Horizontal => {
            let mut previous: Option<S> = None;
            for (h, b) in dst.iter_mut().zip(src.chunks_exact(S::BYTES)) {
                let stored = S::from_bytes(b, big_endian);
                let s = previous.map_or(stored, |p| stored.add_bits(p));
                previous = Some(s);
                *h = nodata.height(s.to_f64());
            }
        }
        Predictor::FloatingPoint => {
            // Plane p holds byte p (most significant first) of every sample in the row.
            let samples = src.len() / S::BYTES;
            let mut bytes = [0u8; 8];
            for (i, h) in dst.iter_mut().enumerate() {
                for (p, b) in bytes[..S::BYTES].iter_mut().enumerate() {
                    *b = src[p * samples + i];
                }
                *h = nodata.height(S::from_bytes(&bytes[..S::BYTES], true).to_f64());
            }
        }
    }
}

/// Undoes the floating-point predictor's byte differencing, row by row.
fn undo_byte_differences(data: &mut [u8], row_bytes: usize) {
    for row in data.chunks_exact_mut(row_bytes) {
        for i in 1..row.len() {
            row[i] = row[i].wrapping_add(row[i - 1]);
        }
    }
}

/// Inflates a zlib stream into `out`, which ends up `expected` bytes long or shorter.
fn inflate(stored: &[u8], expected: usize, out: &mut Vec<u8>) -> Result<(), String> {
    out.clear();
    out.resize(expected, 0);
    let mut decompressor = fdeflate::Decompressor::new();
    let (mut read, mut written) = (0, 0);
    while written < expected && !decompressor.is_done() {
        let (consumed, produced) = decompressor
            .read(&stored[read..], out, written, true)
            .map_err(|e| format!("bad Deflate data ({e:?})"))?;
        if consumed == 0 && produced == 0 {
            break;
        }
        (read, written) = (read + consumed, written + produced);
    }
    out.truncate(written);
    Ok(())
}

/// Decodes TIFF LZW (most significant bit first, with the early code-size switch).
fn unlzw(stored: &[u8], expected: usize, out: &mut Vec<u8>) -> Result<(), String> {
    out.clear();
    out.resize(expected, 0);
    let mut decoder = weezl::decode::Decoder::with_tiff_size_switch(weezl::BitOrder::Msb, 8);
    let (mut read, mut written) = (0, 0);
    while written < expected {
        let result = decoder.decode_bytes(&stored[read..], &mut out[written..]);
        (read, written) = (read + result.consumed_in, written + result.consumed_out);
        match result.status {
            Ok(weezl::LzwStatus::Ok) if result.consumed_in + result.consumed_out > 0 => {}
            Ok(_) => break,
            Err(e) => return Err(format!("bad LZW data ({e})")),
        }
    }
    out.truncate(written);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_floating_point_predictor_is_undone_plane_by_plane() {
        // Two f32 samples, 1.0 (3f800000) and -2.5 (c0200000), as Adobe's predictor stores
        // them: planes [3f, c0], [80, 20], [00, 00], [00, 00], then differenced.
        let planes = [0x3fu8, 0xc0, 0x80, 0x20, 0, 0, 0, 0];
        let mut stored = planes;
        for i in (1..stored.len()).rev() {
            stored[i] = stored[i].wrapping_sub(stored[i - 1]);
        }
        undo_byte_differences(&mut stored, 8);
        assert_eq!(stored, planes);
        let mut out = [0.0f32; 2];
        convert::<f32>(
            &stored,
            &mut out,
            Predictor::FloatingPoint,
            false,
            Nodata(None),
        );
        assert_eq!(out, [1.0, -2.5]);
    }

    #[test]
    fn horizontal_differences_wrap_on_the_bit_pattern() {
        // 65535 then 1 stored as differences: 65535, 2 (65535 + 2 wraps to 1).
        let stored: Vec<u8> = [65535u16, 2].iter().flat_map(|v| v.to_le_bytes()).collect();
        let mut out = [0.0f32; 2];
        convert::<u16>(
            &stored,
            &mut out,
            Predictor::Horizontal,
            false,
            Nodata(None),
        );
        assert_eq!(out, [65535.0, 1.0]);
    }
}
