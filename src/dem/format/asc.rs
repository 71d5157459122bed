//! ESRI ASCII grids (`.asc`): a header of `key value` lines (`ncols`, `nrows`, `xllcorner`
//! or `xllcenter`, `yllcorner` or `yllcenter`, `cellsize` or `dx` and `dy`, optional
//! `NODATA_value`), then `nrows` rows of `ncols` heights, the northern row first.
//!
//! The CRS comes from a `.prj` file beside the grid when there is one, else it is guessed
//! from the numbers (see `guess_crs`). The text is read token by token, never whole, so a
//! grid written on one enormous line costs no more memory than any other.

use std::io::BufRead;
use std::path::Path;

use super::{Grid, LoadOptions, Monitor, Nodata, allocate_grid, guess_crs};
use crate::dem::{Crs, DemError, GeoRef};

const HEADER_KEYS: [&str; 10] = [
    "ncols",
    "nrows",
    "xllcorner",
    "xllcenter",
    "yllcorner",
    "yllcenter",
    "cellsize",
    "dx",
    "dy",
    "nodata_value",
];

/// Whether a file's first bytes read like an ESRI ASCII grid header.
pub(super) fn looks_like_header(head: &[u8]) -> bool {
    let text = String::from_utf8_lossy(head).to_ascii_lowercase();
    let first = text.split_ascii_whitespace().next().unwrap_or("");
    HEADER_KEYS[..7].contains(&first)
}

pub(super) fn read(
    path: &Path,
    reader: impl BufRead,
    file_len: u64,
    options: &LoadOptions,
    monitor: &Monitor,
) -> Result<Grid, DemError> {
    let mut tokens = Tokens {
        reader,
        token: Vec::new(),
        consumed: 0,
    };
    let bad = |reason: String| DemError::malformed(path, reason);
    let mut header: Vec<(String, f64)> = Vec::new();
    // The header ends at the first token that is not one of its keys: the first height.
    let first_height = loop {
        let Some(token) = tokens.next(path)? else {
            return Err(bad("the file ends inside the header".into()));
        };
        let key = token.to_ascii_lowercase();
        if !HEADER_KEYS.contains(&key.as_str()) {
            break token.to_owned();
        }
        let value = tokens.next(path)?.unwrap_or("");
        let number: f64 = value
            .parse()
            .map_err(|_| bad(format!("the header's {key} is {value:?}, not a number")))?;
        header.push((key, number));
    };
    let get = |key: &str| header.iter().find(|(k, _)| k == key).map(|(_, v)| *v);
    let need = |key: &str| get(key).ok_or_else(|| bad(format!("the header has no {key}")));
    let count = |key: &str| -> Result<u64, DemError> {
        let v = need(key)?;
        if v.fract() != 0.0 || !(0.0..=u32::MAX as f64).contains(&v) {
            return Err(bad(format!(
                "the header's {key} {v} is not a count of cells"
            )));
        }
        Ok(v as u64)
    };
    let (width, height) = (count("ncols")?, count("nrows")?);
    let (dx, dy) = match (get("cellsize"), get("dx"), get("dy")) {
        (Some(size), _, _) => (size, size),
        (None, Some(dx), Some(dy)) => (dx, dy),
        _ => return Err(bad("the header has no cellsize (nor dx and dy)".into())),
    };
    if !(dx > 0.0 && dy > 0.0 && dx.is_finite() && dy.is_finite()) {
        return Err(bad(format!(
            "the cell size {dx} x {dy} is not a positive size"
        )));
    }
    let (x_west, y_south) = match (get("xllcorner"), get("xllcenter")) {
        (Some(x), _) => (
            x,
            need("yllcorner").or_else(|_| need("yllcenter").map(|y| y - dy / 2.0))?,
        ),
        (None, Some(x)) => (
            x - dx / 2.0,
            need("yllcenter").or_else(|_| need("yllcorner").map(|y| y + dy / 2.0))? - dy / 2.0,
        ),
        (None, None) => return Err(bad("the header has no xllcorner (nor xllcenter)".into())),
    };
    // Each height takes at least one character and one separator.
    let mut heights = allocate_grid(path, width, height, 2.0, file_len, 1.0, options)?;
    let nodata = Nodata(get("nodata_value").map(|v| v as f32));
    let total = heights.len();
    let cell = |i: usize| (i % width as usize, i / width as usize);
    let parse = |i: usize, token: &str| -> Result<f32, DemError> {
        let value: f32 = token
            .parse()
            .map_err(|_| bad(format!("{token:?} at cell {:?} is not a height", cell(i))))?;
        Ok(nodata.height(value as f64))
    };
    heights[0] = parse(0, &first_height)?;
    for (i, h) in heights.iter_mut().enumerate().skip(1) {
        let Some(token) = tokens.next(path)? else {
            return Err(bad(format!(
                "the file ends after {i} of {total} heights (truncated?)"
            )));
        };
        *h = parse(i, token)?;
        if i % 4096 == 0 {
            monitor.check()?;
            monitor.report(0.9 * tokens.consumed as f32 / file_len as f32);
        }
    }
    if tokens.next(path)?.is_some() {
        return Err(bad(format!(
            "the file holds more than the {width} x {height} heights its header announces"
        )));
    }
    let transform = [x_west, dx, 0.0, y_south + height as f64 * dy, 0.0, -dy];
    let crs = crs_from_prj(path)
        .unwrap_or_else(|| guess_crs(&transform, width as usize, height as usize));
    Ok(Grid {
        width: width as usize,
        height: height as usize,
        heights,
        georef: Some(GeoRef {
            crs,
            transform,
            geo_keys: None,
            geotiff: None,
        }),
        cell_size: [dx, dy],
        format: "ESRI ASCII grid".into(),
    })
}

/// The CRS kind from a `.prj` beside the grid (WKT, ESRI or OGC flavour): projected with
/// its last `UNIT` as the linear unit, or geographic.
pub(crate) fn crs_from_prj(path: &Path) -> Option<Crs> {
    crs_from_wkt(&std::fs::read_to_string(path.with_extension("prj")).ok()?)
}

/// The CRS kind a WKT text (ESRI or OGC flavour) describes, as [`crs_from_prj`] reads it.
pub(crate) fn crs_from_wkt(wkt: &str) -> Option<Crs> {
    let upper = wkt.to_ascii_uppercase();
    let epsg = upper
        .rfind("\"EPSG\",")
        .and_then(|at| {
            upper[at + 7..]
                .split(|c: char| !c.is_ascii_digit() && c != '"')
                .next()
        })
        .and_then(|code| code.trim_matches('"').parse().ok());
    if upper.contains("PROJCS[") || upper.contains("PROJCRS[") {
        let unit = upper.rfind("UNIT[").and_then(|at| {
            let args = &upper[at + 5..];
            args.split(',')
                .nth(1)?
                .trim_end_matches([']', ' '])
                .trim()
                .parse()
                .ok()
        });
        Some(Crs::Projected {
            epsg,
            metres_per_unit: unit.unwrap_or(1.0),
        })
    } else if upper.contains("GEOGCS[") || upper.contains("GEOGCRS[") {
        Some(Crs::Geographic { epsg })
    } else {
        None
    }
}

/// Whitespace-separated tokens from a reader, one buffer at a time.
struct Tokens<R> {
    reader: R,
    token: Vec<u8>,
    /// Bytes read so far, for progress.
    consumed: u64,
}

impl<R: BufRead> Tokens<R> {
    /// The next token; `None` at the end of the file.
    fn next(&mut self, path: &Path) -> Result<Option<&str>, DemError> {
        self.token.clear();
        loop {
            let buf = self.reader.fill_buf().map_err(|e| DemError::io(path, e))?;
            if buf.is_empty() {
                break;
            }
            let mut used = 0;
            let mut ended = false;
            for &b in buf {
                used += 1;
                if b.is_ascii_whitespace() {
                    if !self.token.is_empty() {
                        ended = true;
                        break;
                    }
                } else if self.token.len() < 64 {
                    self.token.push(b);
                } else {
                    return Err(DemError::malformed(
                        path,
                        "a token longer than 64 characters: not a grid of numbers",
                    ));
                }
            }
            self.reader.consume(used);
            self.consumed += used as u64;
            if ended {
                break;
            }
        }
        if self.token.is_empty() {
            return Ok(None);
        }
        std::str::from_utf8(&self.token)
            .map(Some)
            .map_err(|_| DemError::malformed(path, "the grid holds bytes that are not text"))
    }
}
