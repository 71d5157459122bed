//! A maximum mipmap over a DEM's heights (Tevs, Ihrke and Seidel 2008, "Maximum mipmaps for
//! fast, accurate, and scalable dynamic height field rendering"): a quadtree whose node at
//! level k >= 1 holds the highest height of the (2^k + 1)^2 samples of its
//! 2^k x 2^k cells, and a ray walk that visits only the nodes a ray could meet.
//!
//! Rules of use:
//! - Building it is O(cells) (each level a quarter of the one below) and it takes 4 bytes per
//!   node from level 1 up, 4/3 of a byte per cell: a third of the grid's f32 heights; nodes
//!   of 8 x 8 cells and up keep their lowest height too, a 48th more.
//! - It is built once per DEM, on the raw heights: a node holds its samples' highest f32
//!   height exactly, and [`MaxMipmap::at_exaggeration`] scales the values as they are read
//!   (a scale keeps the order of heights). The product is then the highest of the samples'
//!   exaggerated heights computed in f64, to the bit, so skipping a node whose maximum the
//!   ray clears is exact. A negative exaggeration turns the highest samples into the lowest:
//!   it needs a pyramid built upside down.
//! - [`MaxMipmap::walk`] hands the caller blocks of at most 2 x 2 cells, nearest to the
//!   ray's origin first, with the stretch of the ray inside each; the caller tests its own
//!   surface there (the triangulated grid of [`crate::accel::sample_grid::SampleGrid`], for one) and says when to
//!   stop. A ray visits O(log cells) nodes where the terrain is below it.
//!   [`MaxMipmap::walk_coarsening`] hands a coarser node whole from a given distance on
//!   (2 x 2 cells of every 2^k-th sample), so that a ray from the eye walks no deeper than
//!   its pixel's footprint.

use std::sync::Arc;

use rayon::prelude::*;
use smallvec::SmallVec;

/// Padding of a node's box, in cells, so that a crossing on a node's edge is handed to both
/// nodes that share it whatever the rounding of the ray's parameter there.
const BOX_PAD: f64 = 1e-9;

/// One level of the pyramid: `width` x `height` nodes, row-major.
#[derive(Clone)]
struct Level {
    width: usize,
    height: usize,
    max: Vec<f32>,
    /// The lowest height of each node, from [`LOWEST_FROM`] up (empty below).
    min: Vec<f32>,
}

/// The first level (an index into the levels, nodes of `2 << LOWEST_FROM` cells a side) whose
/// nodes also keep their lowest height: 8 x 8 cells, a 48th of the grid's memory beside the
/// maxima's third. A ray that passes under a node's lowest sample cannot meet a face from
/// above in it, so a ray under the surface (looking at the grid's side from below its edge)
/// skips the terrain above it 8 cells at a time, where it visited every block.
const LOWEST_FROM: usize = 2;

/// Which extreme a level keeps.
#[derive(Clone, Copy)]
enum Extreme {
    Highest,
    Lowest,
}

impl Extreme {
    fn start(self) -> f64 {
        match self {
            Extreme::Highest => f64::NEG_INFINITY,
            Extreme::Lowest => f64::INFINITY,
        }
    }

    fn pick(self, a: f64, b: f64) -> f64 {
        match self {
            Extreme::Highest => a.max(b),
            Extreme::Lowest => a.min(b),
        }
    }

    fn opposite(self) -> Extreme {
        match self {
            Extreme::Highest => Extreme::Lowest,
            Extreme::Lowest => Extreme::Highest,
        }
    }
}

/// The grid's samples, row-major, and whether they are read upside down (negated).
#[derive(Clone, Copy)]
struct Samples<'a> {
    width: usize,
    height: usize,
    heights: &'a [f32],
    upside_down: bool,
}

impl Samples<'_> {
    /// Level 1's highest heights and the lowest of the first level to keep them (nodes of
    /// `2 << LOWEST_FROM` cells), straight from the samples in one pass: the level-1 node
    /// rows of one lower node row are made together, then that row, while its sample rows
    /// are still in the cache, so that the grid is read from memory about once.
    fn first_levels(&self) -> (Vec<f32>, Vec<f32>) {
        let span = 2 << LOWEST_FROM;
        let (cols, rows) = (self.width - 1, self.height - 1);
        // Nodes a row at level 1 and at the lower level, and level-1 rows to a lower one.
        let (high_w, low_w, rows_each) = (cols.div_ceil(2), cols.div_ceil(span), span / 2);
        let mut highest = vec![0.0f32; high_w * rows.div_ceil(2)];
        let mut lowest = vec![0.0f32; low_w * rows.div_ceil(span)];
        highest
            .par_chunks_mut(rows_each * high_w)
            .zip(lowest.par_chunks_mut(low_w))
            .enumerate()
            .for_each_init(Vec::new, |columns, (j, (highs, lows))| {
                for (k, row) in highs.chunks_mut(high_w).enumerate() {
                    self.node_row(2, Extreme::Highest, rows_each * j + k, columns, row);
                }
                self.node_row(span, Extreme::Lowest, j, columns, lows);
            });
        (highest, lowest)
    }

    /// Node row `j` of a level with nodes `span` cells a side into `row`: the node row's
    /// `span + 1` sample rows combined column by column into `columns` first, then each
    /// node's columns. The raw f32 heights are compared, and each node's extreme negated
    /// once upside down, where the highest of the negated heights is the lowest raw one.
    fn node_row(
        &self,
        span: usize,
        extreme: Extreme,
        j: usize,
        columns: &mut Vec<f32>,
        row: &mut [f32],
    ) {
        let (raw, sign) = match self.upside_down {
            true => (extreme.opposite(), -1.0),
            false => (extreme, 1.0),
        };
        let signed = |z: f32| sign * z;
        match raw {
            Extreme::Highest => self.node_row_by(span, j, f32::max, signed, columns, row),
            Extreme::Lowest => self.node_row_by(span, j, f32::min, signed, columns, row),
        }
    }

    /// [`Samples::node_row`] with the raw extreme `pick` (monomorphic, so that the rows'
    /// loop is vectorised) and each node's value passed through `signed`.
    fn node_row_by(
        &self,
        span: usize,
        j: usize,
        pick: impl Fn(f32, f32) -> f32 + Copy,
        signed: impl Fn(f32) -> f32,
        columns: &mut Vec<f32>,
        row: &mut [f32],
    ) {
        let (width, heights) = (self.width, self.heights);
        let first = span * j;
        columns.clear();
        columns.extend_from_slice(&heights[first * width..(first + 1) * width]);
        for r in first + 1..=(span * (j + 1)).min(self.height - 1) {
            let line = &heights[r * width..(r + 1) * width];
            columns
                .iter_mut()
                .zip(line)
                .for_each(|(m, z)| *m = pick(*m, *z));
        }
        // Node i spans columns span * i ..= span * (i + 1), the last perhaps fewer.
        let extreme = |cols: &[f32]| signed(cols[1..].iter().fold(cols[0], |m, z| pick(m, *z)));
        let nodes = row.len();
        let mut outs = row.iter_mut();
        // The windows first: zip takes from its first iterator first, and one past the last
        // whole window would lose the last node.
        for (cols, out) in columns.windows(span + 1).step_by(span).zip(&mut outs) {
            *out = extreme(cols);
        }
        if let Some(out) = outs.next() {
            *out = extreme(&columns[span * (nodes - 1)..]);
        }
    }
}

/// A level from the one below (`below`'s nodes, with the values `of_below`): each node the
/// extreme of its four children.
fn from_children(below: &Level, of_below: &[f32], extreme: Extreme) -> Vec<f32> {
    let (w, h) = (below.width.div_ceil(2), below.height.div_ceil(2));
    let mut out = vec![0.0f32; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(j, row)| {
        for (i, out) in row.iter_mut().enumerate() {
            let mut m = extreme.start();
            for (ci, cj) in [
                (2 * i, 2 * j),
                (2 * i + 1, 2 * j),
                (2 * i, 2 * j + 1),
                (2 * i + 1, 2 * j + 1),
            ] {
                if ci < below.width && cj < below.height {
                    m = extreme.pick(m, of_below[cj * below.width + ci] as f64);
                }
            }
            *out = m as f32;
        }
    });
    out
}

impl crate::stage::Bytes for MaxMipmap {
    fn bytes(&self) -> usize {
        MaxMipmap::bytes(self)
    }
}

/// The maximum mipmap of a `width` x `height` grid of samples, read at an exaggeration.
/// Cloning it shares the levels.
#[derive(Clone)]
pub struct MaxMipmap {
    width: usize,
    height: usize,
    /// Whether the levels hold the negated heights' extremes (for a negative exaggeration).
    upside_down: bool,
    /// The factor the levels' values are read at: the exaggeration's magnitude.
    scale: f64,
    /// Level 1 first: `levels[k - 1]` has nodes of 2^k x 2^k cells.
    levels: Arc<[Level]>,
}

/// A ray's ground track over the grid and its height along it: at parameter s >= 0 the ray is
/// above sample position (u0 + s du, v0 + s dv) at height z0 + s rise (u east along a row, v
/// south down a column, in samples).
#[derive(Clone, Copy, Debug)]
pub struct Track {
    pub u0: f64,
    pub v0: f64,
    pub z0: f64,
    pub du: f64,
    pub dv: f64,
    pub rise: f64,
    /// The largest parameter that matters.
    pub reach: f64,
}

/// A block of cells handed to [`MaxMipmap::walk`]'s visitor: samples `cols` x `rows`
/// (inclusive), and the ray's parameter on entering and leaving it (padded by a hair).
/// `step` is 1 for a block of the finest level; a coarser node handed whole (see
/// [`MaxMipmap::walk_coarsening`]) is 2 x 2 cells of `step` samples a side, its corners
/// every `step`-th sample (the last cut short at the grid's edge).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Block {
    pub cols: (usize, usize),
    pub rows: (usize, usize),
    pub s_in: f64,
    pub s_out: f64,
    pub step: usize,
    /// The highest of its samples, exaggerated.
    pub highest: f64,
}

/// What a visitor of [`MaxMipmap::walk_coarsening`] wants next.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Visit {
    /// Stop the walk.
    Stop,
    /// Go on to the next block along the ray.
    Next,
    /// Walk into this coarser block's nodes instead (as `Next` for a finest block).
    Finer,
}

impl MaxMipmap {
    /// The pyramid of `heights` (`width` x `height`, row-major) times `exaggeration`: built
    /// for the exaggeration's sign, and read at it.
    pub fn build(width: usize, height: usize, heights: &[f32], exaggeration: f64) -> MaxMipmap {
        assert_eq!(
            heights.len(),
            width * height,
            "heights do not match the grid"
        );
        let upside_down = exaggeration < 0.0;
        let (cells_w, cells_h) = (width.saturating_sub(1), height.saturating_sub(1));
        let mut levels = Vec::new();
        if cells_w > 0 && cells_h > 0 {
            // Level 1 from the samples (node (i, j) spans samples 2i..=2i + 2, clamped), and
            // the first lowest heights with it.
            let samples = Samples {
                width,
                height,
                heights,
                upside_down,
            };
            let (max, mut lowest) = samples.first_levels();
            levels.push(Level {
                width: cells_w.div_ceil(2),
                height: cells_h.div_ceil(2),
                max,
                min: Vec::new(),
            });
            while let Some(last) = levels.last()
                && (last.width > 1 || last.height > 1)
            {
                let k = levels.len();
                let min = match k {
                    LOWEST_FROM => std::mem::take(&mut lowest),
                    k if k > LOWEST_FROM => from_children(last, &last.min, Extreme::Lowest),
                    _ => Vec::new(),
                };
                let max = from_children(last, &last.max, Extreme::Highest);
                levels.push(Level {
                    width: last.width.div_ceil(2),
                    height: last.height.div_ceil(2),
                    max,
                    min,
                });
            }
        }
        MaxMipmap {
            width,
            height,
            upside_down,
            scale: exaggeration.abs(),
            levels: levels.into(),
        }
    }

    /// The same pyramid read at `exaggeration`, sharing the levels, or None where the
    /// exaggeration's sign needs the pyramid the other way up.
    pub fn at_exaggeration(&self, exaggeration: f64) -> Option<MaxMipmap> {
        (self.upside_down == (exaggeration < 0.0)).then(|| MaxMipmap {
            scale: exaggeration.abs(),
            ..self.clone()
        })
    }

    /// The highest exaggerated height of the grid, or -infinity for a
    /// grid without cells.
    pub fn highest(&self) -> f64 {
        self.levels
            .last()
            .map_or(f64::NEG_INFINITY, |top| top.max[0] as f64 * self.scale)
    }

    /// Each level's nodes across and down and their highest raw heights (the exaggeration
    /// not applied), level 1 first: what a copy of the pyramid elsewhere is made of.
    pub fn maxima(&self) -> impl Iterator<Item = ([usize; 2], &[f32])> {
        self.levels
            .iter()
            .map(|l| ([l.width, l.height], &l.max[..]))
    }

    /// How many levels the pyramid has above the samples.
    pub fn levels(&self) -> usize {
        self.levels.len()
    }

    /// The grid's samples, [width, height].
    pub fn size(&self) -> [usize; 2] {
        [self.width, self.height]
    }

    /// The factor the heights are read at.
    pub fn exaggeration(&self) -> f64 {
        if self.upside_down {
            -self.scale
        } else {
            self.scale
        }
    }

    /// Bytes the pyramid holds.
    pub fn bytes(&self) -> usize {
        self.levels
            .iter()
            .map(|l| (l.max.len() + l.min.len()) * 4)
            .sum()
    }

    /// Walks the nodes the ray `track` might meet within `clearance` metres (a node whose
    /// maximum is below the ray's lowest point in it by more than `clearance` is skipped;
    /// with `from_above`, for a ray that meets faces from above only, so is a node it passes
    /// wholly under), nearest first, and hands each level-1 block reached to `visit`; stops
    /// and returns true as soon as `visit` does. `ahead` is shown the samples and step of each
    /// block it may hand over (as a [`Block`]'s `cols`, `rows` and `step`) before the
    /// block's node is read (the node may yet be skipped), so that the caller can ask for
    /// the samples it would test there.
    pub fn walk(
        &self,
        track: &Track,
        clearance: f64,
        from_above: bool,
        ahead: impl Fn((usize, usize), (usize, usize), usize),
        mut visit: impl FnMut(Block) -> bool,
    ) -> bool {
        self.walk_coarsening(track, clearance, from_above, &[], ahead, |block| {
            if visit(block) {
                Visit::Stop
            } else {
                Visit::Next
            }
        })
    }

    /// [`MaxMipmap::walk`], but a node of 2^(k + 1) cells a side that the ray enters at a
    /// parameter of at least `coarse_from[k]` is handed whole, as a block with a `step` of
    /// 2^k, rather than walked into, unless the visitor asks for [`Visit::Finer`]: how a
    /// ray from the eye stops at its pixel's footprint. The parameters must not fall as k
    /// grows, and `coarse_from[0]` is never read (the finest blocks are always handed).
    pub fn walk_coarsening(
        &self,
        track: &Track,
        clearance: f64,
        from_above: bool,
        coarse_from: &[f64],
        ahead: impl Fn((usize, usize), (usize, usize), usize),
        mut visit: impl FnMut(Block) -> Visit,
    ) -> bool {
        let Some(top) = self.levels.len().checked_sub(1) else {
            return false;
        };
        let (last_col, last_row) = (self.width - 1, self.height - 1);
        // The samples a node spans, its cells 2^(level + 1) a side (the last cut short).
        let spans = |level: usize, i: usize, j: usize| {
            let span = 2usize << level;
            (
                (i * span, ((i + 1) * span).min(last_col)),
                (j * span, ((j + 1) * span).min(last_row)),
            )
        };
        let inverse = (1.0 / track.du, 1.0 / track.dv);
        let top_level = &self.levels[top];
        let mut stack: SmallVec<[Node; 64]> = SmallVec::new();
        for j in (0..top_level.height).rev() {
            for i in (0..top_level.width).rev() {
                let (cols, rows) = spans(top, i, j);
                if let Some((s_in, s_out)) = interval(track, inverse, cols, rows) {
                    stack.push(Node {
                        level: top,
                        i,
                        j,
                        s_in,
                        s_out,
                    });
                }
            }
        }
        while let Some(Node {
            level,
            i,
            j,
            s_in,
            s_out,
        }) = stack.pop()
        {
            let (cols, rows) = spans(level, i, j);
            let handed = level == 0 || coarse_from.get(level).is_some_and(|&from| s_in >= from);
            // Before the node's maximum is read (a cache miss of its own on a large DEM),
            // so that the two wait together.
            if handed {
                ahead(cols, rows, 1 << level);
            }
            let nodes = &self.levels[level];
            let max = nodes.max[j * nodes.width + i] as f64 * self.scale;
            let lowest = track.z0 + (s_in * track.rise).min(s_out * track.rise);
            if max <= lowest + clearance {
                continue;
            }
            // A ray that rises above the node's highest sample in it does not pass under its
            // lowest: the lowest is read only where it could.
            let highest = track.z0 + (s_in * track.rise).max(s_out * track.rise);
            if from_above
                && highest < max
                && let Some(min) = nodes.min.get(j * nodes.width + i)
                && highest < *min as f64 * self.scale
            {
                continue;
            }
            if handed {
                let block = Block {
                    cols,
                    rows,
                    s_in,
                    s_out,
                    step: 1 << level,
                    highest: max,
                };
                match visit(block) {
                    Visit::Stop => return true,
                    Visit::Finer if level > 0 => {}
                    Visit::Next | Visit::Finer => continue,
                }
            }
            // The children the ray passes, nearest its origin first: its track is monotone
            // in u and v, so it cannot visit both off-diagonal children of a node, and this
            // order is the order along the ray. A child's range is the node's cut at the
            // midlines, the same numbers as its own box would give. A child the ray clears
            // by the node's own highest sample is not pushed: its highest is no higher, so
            // it would be skipped when popped, and most rays from the eye clear most
            // children of the nodes they descend through.
            let below = &self.levels[level - 1];
            let half = 1usize << level; // cells per child side
            let split = |(p, d, inv): (f64, f64, f64), first: usize, node: usize, nodes: usize| {
                halves(p, d, inv, (first + half) as f64, 2 * node + 1 < nodes)
            };
            let along_u = split((track.u0, track.du, inverse.0), cols.0, i, below.width);
            let along_v = split((track.v0, track.dv, inverse.1), rows.0, j, below.height);
            for &(dj, v_range) in along_v.iter().rev() {
                let Some((v_in, v_out)) = v_range else {
                    continue;
                };
                for &(di, u_range) in along_u.iter().rev() {
                    let Some((u_in, u_out)) = u_range else {
                        continue;
                    };
                    let (c_in, c_out) = (s_in.max(u_in).max(v_in), s_out.min(u_out).min(v_out));
                    if c_in <= c_out
                        && max > track.z0 + (c_in * track.rise).min(c_out * track.rise) + clearance
                    {
                        stack.push(Node {
                            level: level - 1,
                            i: 2 * i + di,
                            j: 2 * j + dj,
                            s_in: c_in,
                            s_out: c_out,
                        });
                    }
                }
            }
        }
        false
    }
}

/// A node of a walk, at `level` (an index into the levels), and the ray's parameter range
/// inside its (padded) box.
#[derive(Clone, Copy)]
struct Node {
    level: usize,
    i: usize,
    j: usize,
    s_in: f64,
    s_out: f64,
}

/// Along one axis, the two halves of a node either side of its midline at `mid`, nearest
/// the ray's origin first: each as 0 (the lower) or 1, and the range of the ray's parameter
/// over it, padded as a box is (None where the ray misses it). A track at `p` moving `d`
/// (`inv` = 1 / d) a unit of the parameter; without an `upper` half (the grid ends at the
/// midline), the lower takes the whole node.
#[inline]
fn halves(p: f64, d: f64, inv: f64, mid: f64, upper: bool) -> [(usize, Option<(f64, f64)>); 2] {
    let whole = (f64::NEG_INFINITY, f64::INFINITY);
    if !upper {
        return [(0, Some(whole)), (1, None)];
    }
    let (below, above) = (mid + BOX_PAD, mid - BOX_PAD);
    let (lower, higher) = if d == 0.0 {
        ((p <= below).then_some(whole), (p >= above).then_some(whole))
    } else {
        let (to_below, to_above) = ((below - p) * inv, (above - p) * inv);
        if d > 0.0 {
            (
                Some((f64::NEG_INFINITY, to_below)),
                Some((to_above, f64::INFINITY)),
            )
        } else {
            (
                Some((to_below, f64::INFINITY)),
                Some((f64::NEG_INFINITY, to_above)),
            )
        }
    };
    if d < 0.0 {
        [(1, higher), (0, lower)]
    } else {
        [(0, lower), (1, higher)]
    }
}

/// The ray's parameter range inside the (padded) box of samples `cols` x `rows`, within
/// [0, reach], or None if it misses the box; `inverse` is (1 / du, 1 / dv).
#[inline]
fn interval(
    t: &Track,
    inverse: (f64, f64),
    cols: (usize, usize),
    rows: (usize, usize),
) -> Option<(f64, f64)> {
    let slab = |p: f64, d: f64, inv: f64, lo: usize, hi: usize| {
        let (lo, hi) = (lo as f64 - BOX_PAD, hi as f64 + BOX_PAD);
        if d == 0.0 {
            if (lo..=hi).contains(&p) {
                Some((f64::NEG_INFINITY, f64::INFINITY))
            } else {
                None
            }
        } else {
            let (a, b) = ((lo - p) * inv, (hi - p) * inv);
            Some((a.min(b), a.max(b)))
        }
    };
    let (a0, a1) = slab(t.u0, t.du, inverse.0, cols.0, cols.1)?;
    let (b0, b1) = slab(t.v0, t.dv, inverse.1, rows.0, rows.1)?;
    let (s0, s1) = (a0.max(b0).max(0.0), a1.min(b1).min(t.reach));
    (s0 <= s1).then_some((s0, s1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_node_holds_the_highest_of_its_samples() {
        // 6 x 4 cells: 3 x 2 nodes, then 2 x 1, then 1 with its lowest height too.
        let heights: Vec<f32> = (0..7 * 5).map(|i| ((i * 37) % 23) as f32 * 1.1).collect();
        let p = MaxMipmap::build(7, 5, &heights, 0.3);
        assert_eq!(p.levels.last().map(|l| (l.width, l.height)), Some((1, 1)));
        assert_eq!(p.bytes(), 4 * (6 + 2 + 1 + 1));
        // From the third level up, the lowest of the samples as well, on a larger grid; and
        // under a negative exaggeration, which turns the highest samples into the lowest.
        // Read at any exaggeration of its sign, a node is its samples' extreme to the bit.
        for (w, h) in [(7, 5), (42, 27)] {
            let heights: Vec<f32> = (0..w * h).map(|i| ((i * 37) % 23) as f32 * 1.1).collect();
            for (built, e) in [
                (0.3, 0.3),
                (1.0, 0.3),
                (1.0, 0.0),
                (-0.7, -0.7),
                (-1.0, -2.5),
            ] {
                let p = MaxMipmap::build(w, h, &heights, built);
                let p = p.at_exaggeration(e).expect("the same sign");
                assert_eq!(p.exaggeration(), e);
                let read = |v: f32| v as f64 * p.scale;
                for (k, level) in p.levels.iter().enumerate() {
                    assert_eq!(level.min.is_empty(), k < LOWEST_FROM);
                    let span = 2usize << k;
                    let exact = |n: usize| {
                        let (i, j) = (n % level.width, n / level.width);
                        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                        for r in j * span..=((j + 1) * span).min(h - 1) {
                            for c in i * span..=((i + 1) * span).min(w - 1) {
                                lo = lo.min(heights[r * w + c] as f64 * e);
                                hi = hi.max(heights[r * w + c] as f64 * e);
                            }
                        }
                        (lo, hi)
                    };
                    for (n, stored) in level.max.iter().enumerate() {
                        assert_eq!(read(*stored), exact(n).1, "{e} {k} {n}");
                    }
                    for (n, stored) in level.min.iter().enumerate() {
                        assert_eq!(read(*stored), exact(n).0, "{e} {k} {n}");
                    }
                }
            }
        }
        let upright = MaxMipmap::build(7, 5, &heights, 1.0);
        assert!(upright.at_exaggeration(-1.0).is_none());
    }

    #[test]
    fn a_ray_above_everything_visits_nothing() {
        let heights = vec![10.0f32; 64 * 64];
        let p = MaxMipmap::build(64, 64, &heights, 1.0);
        let track = Track {
            u0: 3.0,
            v0: 3.0,
            z0: 11.0,
            du: 1.0,
            dv: 0.5,
            rise: 0.0,
            reach: 100.0,
        };
        assert!(!p.walk(&track, 0.0, false, |_, _, _| {}, |_| panic!("visited")));
        let low = Track { z0: 9.0, ..track };
        let mut blocks = Vec::new();
        p.walk(
            &low,
            0.0,
            false,
            |_, _, _| {},
            |b| {
                blocks.push(b);
                false
            },
        );
        // Front to back along the ray.
        assert!(
            blocks.windows(2).all(|w| w[0].s_in <= w[1].s_in),
            "{blocks:?}"
        );
        assert_eq!(blocks.first().map(|b| (b.cols.0, b.rows.0)), Some((2, 2)));
    }
}
