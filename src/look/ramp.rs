//! Colour ramps: a colour for every height, from a named preset or a `gdaldem color-relief`
//! colour file.
//!
//! A ramp is a list of stops, each at a height in metres or at a share of the DEM's height
//! range (a file's `50%`), with linear interpolation between them and the end colours held
//! beyond them, as `gdaldem color-relief` does by default. Two ways to read it:
//! - [`Ramp::colour`] gives bytes by gdaldem's own rule (`int(0.45 + c0 + t * (c1 - c0))`
//!   per channel, in f64), so a colour file gives the same pixels here as in gdaldem;
//! - [`Ramp::colour_f32`] gives 0..1 floats for shading. For a ramp whose stops are all
//!   shares (the presets) it works in share space in f32, which makes the `elevation` preset
//!   the renderer's elevation tints to the bit.
//!
//! Rules: heights that are NaN take the last stop's colour (gdaldem's search ends there);
//! share stops are resolved against the range given (gdaldem: the band's minimum and
//! maximum, which for a DEM are its valid heights: [`crate::Dem::height_range`]). A file's
//! `nv` line gives the colour of voids ([`Ramp::nodata`]), which callers look up by the
//! DEM's void mask. A ramp may hold water: heights at or below 0 m take the water colour
//! when the range reaches 0 m (the `elevation` and `atlas` presets).
//!
//! Colour files: one stop a line, `value R G B [A]` or `value colour-name [A]` (gdaldem's
//! sixteen names), separated by spaces, tabs, commas or colons; `#` or `/` starts a comment
//! line. The value is a height, a percentage (`0%` to `100%`) or `nv`. Not read: GMT `.cpt`
//! palettes. Where two stops share a height gdaldem nudges them a few ulps apart, which
//! only changes the colour of that very height; here that height takes the first one's.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Where a stop stands.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum At {
    /// A height in metres.
    Height(f64),
    /// A share of the height range, 0 (lowest) to 1 (highest).
    Share(f64),
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stop {
    pub at: At,
    /// 0..1 per channel, as the renderer shades with it.
    pub rgba: [f32; 4],
    /// 0..255 per channel, as gdaldem interpolates it.
    pub rgba8: [u8; 4],
}

impl Stop {
    fn from_floats(at: At, [r, g, b]: [f32; 3]) -> Stop {
        let byte = |c: f32| (c as f64 * 255.0).round() as u8;
        Stop {
            at,
            rgba: [r, g, b, 1.0],
            rgba8: [byte(r), byte(g), byte(b), 255],
        }
    }

    fn from_bytes(at: At, rgba8: [u8; 4]) -> Stop {
        Stop {
            at,
            rgba: rgba8.map(|c| c as f32 / 255.0),
            rgba8,
        }
    }
}

/// A colour for every height.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ramp {
    /// The preset's name or the file it was read from.
    pub name: String,
    /// In order of position where all are shares; a file's as written (sorted when resolved).
    pub stops: Vec<Stop>,
    /// The colour of voids (a file's `nv` line).
    pub nodata: Option<[u8; 4]>,
    /// The colour of heights at or below 0 m, when the range reaches 0 m.
    pub water: Option<[f32; 3]>,
}

/// A ramp resolved for shading against one height range: 0..1 colours by height.
#[derive(Clone, Debug, PartialEq)]
pub struct Tints {
    range: (f32, f32),
    /// Whether the stops stand at shares of the range (else at heights).
    by_share: bool,
    /// Positions (shares or heights) in order, with their colours.
    stops: Vec<(f32, [f32; 4])>,
    water: Option<[f32; 3]>,
    /// The colour of voids, if the ramp has one.
    pub nodata: Option<[f32; 4]>,
}

impl Tints {
    /// The colour of `height`, interpolated in f32 between the stops around it, the end
    /// colours held beyond them. A ramp with no stops gives its nodata colour.
    pub fn colour(&self, height: f32) -> [f32; 4] {
        let (lo, hi) = self.range;
        if let Some([r, g, b]) = self.water
            && height <= 0.0
            && lo <= 0.0
        {
            return [r, g, b, 1.0];
        }
        let position = if !self.by_share {
            height
        } else if hi > lo {
            ((height - lo) / (hi - lo)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let stops = &self.stops;
        let Some(first) = stops.first() else {
            return self.nodata.unwrap_or([0.0; 4]);
        };
        if position <= first.0 {
            return first.1;
        }
        for pair in stops.windows(2) {
            let ((s0, c0), (s1, c1)) = (pair[0], pair[1]);
            if position <= s1 {
                let t = (position - s0) / (s1 - s0);
                return std::array::from_fn(|k| c0[k] * (1.0 - t) + c1[k] * t);
            }
        }
        stops[stops.len() - 1].1
    }
}

/// The presets' names, for `--help` and error messages.
pub const PRESETS: [&str; 4] = ["elevation", "atlas", "greys", "viridis"];

/// The renderer's water tint.
const WATER: [f32; 3] = [0.30, 0.45, 0.62];

/// The renderer's elevation tints: low green, yellow, brown, grey rock, snow.
const ELEVATION: [(f32, [f32; 3]); 5] = [
    (0.0, [0.36, 0.55, 0.33]),
    (0.25, [0.70, 0.70, 0.46]),
    (0.55, [0.62, 0.48, 0.34]),
    (0.8, [0.72, 0.69, 0.66]),
    (1.0, [0.98, 0.98, 0.98]),
];

/// Hypsometric tints by height, as atlases and topographic maps draw them: greens in the
/// lowlands through pale yellows and browns to grey and white above 4000 m.
const ATLAS: [(f64, [u8; 3]); 13] = [
    (0.0, [0xAC, 0xD0, 0xA5]),
    (100.0, [0x94, 0xBF, 0x8B]),
    (300.0, [0xA8, 0xC6, 0x8F]),
    (500.0, [0xBD, 0xCC, 0x96]),
    (750.0, [0xD1, 0xD7, 0xAB]),
    (1000.0, [0xE1, 0xE4, 0xB5]),
    (1300.0, [0xEF, 0xEB, 0xC0]),
    (1600.0, [0xDE, 0xD6, 0xA3]),
    (2000.0, [0xCA, 0xB9, 0x82]),
    (2500.0, [0xB9, 0x98, 0x5A]),
    (3000.0, [0xAC, 0x9A, 0x7C]),
    (4000.0, [0xCA, 0xC3, 0xB8]),
    (5000.0, [0xF5, 0xF4, 0xF2]),
];

/// The atlas's sea.
const ATLAS_WATER: [u8; 3] = [0x71, 0xAB, 0xD8];

/// Viridis (van der Walt and Smith, for matplotlib), perceptually uniform and legible to
/// colour-blind readers, at nine evenly spaced points.
const VIRIDIS: [[u8; 3]; 9] = [
    [0x44, 0x01, 0x54],
    [0x47, 0x2D, 0x7B],
    [0x3B, 0x52, 0x8B],
    [0x2C, 0x72, 0x8E],
    [0x21, 0x90, 0x8C],
    [0x27, 0xAD, 0x81],
    [0x5D, 0xC8, 0x63],
    [0xAA, 0xDC, 0x32],
    [0xFD, 0xE7, 0x25],
];

/// gdaldem's named colours (its channel values are 255 times these, truncated).
const NAMED: [(&str, [f32; 3]); 16] = [
    ("white", [1.0, 1.0, 1.0]),
    ("black", [0.0, 0.0, 0.0]),
    ("red", [1.0, 0.0, 0.0]),
    ("green", [0.0, 1.0, 0.0]),
    ("blue", [0.0, 0.0, 1.0]),
    ("yellow", [1.0, 1.0, 0.0]),
    ("magenta", [1.0, 0.0, 1.0]),
    ("cyan", [0.0, 1.0, 1.0]),
    ("aqua", [0.0, 0.75, 0.75]),
    ("grey", [0.75, 0.75, 0.75]),
    ("gray", [0.75, 0.75, 0.75]),
    ("orange", [1.0, 0.5, 0.0]),
    ("brown", [0.75, 0.5, 0.25]),
    ("purple", [0.5, 0.0, 1.0]),
    ("violet", [0.5, 0.0, 1.0]),
    ("indigo", [0.0, 0.5, 1.0]),
];

#[derive(Debug, thiserror::Error)]
pub enum RampError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}, line {line}: {reason}")]
    Syntax {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("{path}: no colour entries")]
    Empty { path: PathBuf },
    #[error("{name:?} is neither a ramp ({}) nor a readable colour file: {source}", PRESETS.join(", "))]
    Unknown {
        name: String,
        source: Box<RampError>,
    },
}

impl Ramp {
    /// The preset called `name` (one of [`PRESETS`]).
    pub fn preset(name: &str) -> Option<Ramp> {
        let shares = |colours: &[[u8; 3]]| -> Vec<Stop> {
            let last = (colours.len() - 1) as f64;
            colours
                .iter()
                .enumerate()
                .map(|(i, [r, g, b])| {
                    Stop::from_bytes(At::Share(i as f64 / last), [*r, *g, *b, 255])
                })
                .collect()
        };
        let (stops, water) = match name {
            "elevation" => (
                ELEVATION
                    .iter()
                    .map(|(s, c)| Stop::from_floats(At::Share(*s as f64), *c))
                    .collect(),
                Some(WATER),
            ),
            "atlas" => (
                ATLAS
                    .iter()
                    .map(|(h, [r, g, b])| Stop::from_bytes(At::Height(*h), [*r, *g, *b, 255]))
                    .collect(),
                Some(ATLAS_WATER.map(|c| c as f32 / 255.0)),
            ),
            "greys" => (shares(&[[0, 0, 0], [255, 255, 255]]), None),
            "viridis" => (shares(&VIRIDIS), None),
            _ => return None,
        };
        Some(Ramp {
            name: name.to_owned(),
            stops,
            nodata: None,
            water,
        })
    }

    /// A preset by name, or else a colour file at that path.
    pub fn preset_or_file(name_or_path: &str) -> Result<Ramp, RampError> {
        if let Some(ramp) = Ramp::preset(name_or_path) {
            return Ok(ramp);
        }
        Ramp::from_file(Path::new(name_or_path)).map_err(|e| match e {
            RampError::Io { .. } => RampError::Unknown {
                name: name_or_path.to_owned(),
                source: Box::new(e),
            },
            other => other,
        })
    }

    /// Reads a `gdaldem color-relief` colour file.
    pub fn from_file(path: &Path) -> Result<Ramp, RampError> {
        let text = std::fs::read_to_string(path).map_err(|source| RampError::Io {
            path: path.to_owned(),
            source,
        })?;
        Ramp::parse(&text, path)
    }

    /// Parses the text of a colour file; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Ramp, RampError> {
        let mut stops = Vec::new();
        let mut nodata = None;
        for (number, line) in text.lines().enumerate() {
            let error = |reason: String| RampError::Syntax {
                path: path.to_owned(),
                line: number + 1,
                reason,
            };
            if line.starts_with('#') && line.contains("COLOR_MODEL") {
                return Err(error("GMT .cpt palettes are not read".into()));
            }
            let tokens: Vec<&str> = line
                .split([' ', ',', '\t', ':'])
                .filter(|t| !t.is_empty())
                .collect();
            match tokens.first() {
                None => continue,
                Some(t) if t.starts_with('#') || t.starts_with('/') => continue,
                Some(_) if tokens.len() < 2 => {
                    return Err(error(format!("{line:?} has a value but no colour")));
                }
                Some(_) => {}
            }
            let rgba8 = parse_colour(&tokens[1..]).map_err(error)?;
            let value = tokens[0];
            if value.eq_ignore_ascii_case("nv") {
                nodata = Some(rgba8);
                continue;
            }
            let at = match value.strip_suffix('%') {
                Some(number) if !number.is_empty() => {
                    let pct: f64 = number
                        .parse()
                        .map_err(|_| error(format!("{value:?} is not a percentage")))?;
                    if !(0.0..=100.0).contains(&pct) {
                        return Err(error(format!("{value:?} is not from 0% to 100%")));
                    }
                    At::Share(pct / 100.0)
                }
                _ => match value.parse::<f64>() {
                    Ok(h) if h.is_finite() => At::Height(h),
                    _ => {
                        return Err(error(format!(
                            "{value:?} is not a height, a percentage or nv"
                        )));
                    }
                },
            };
            stops.push(Stop::from_bytes(at, rgba8));
        }
        if stops.is_empty() && nodata.is_none() {
            return Err(RampError::Empty {
                path: path.to_owned(),
            });
        }
        Ok(Ramp {
            name: path.display().to_string(),
            stops,
            nodata,
            water: None,
        })
    }

    /// The colour of `height` as `gdaldem color-relief` gives it, the DEM's heights spanning
    /// `range` (lowest, highest). A ramp with no stops (a file of `nv` alone) gives its
    /// nodata colour.
    pub fn colour(&self, height: f64, range: (f64, f64)) -> [u8; 4] {
        if let Some(water) = self.water
            && height <= 0.0
            && range.0 <= 0.0
        {
            return [water[0], water[1], water[2], 1.0].map(|c| (c as f64 * 255.0).round() as u8);
        }
        let stops = self.sorted(range);
        let Some(last) = stops.last() else {
            return self.nodata.unwrap_or([0, 0, 0, 0]);
        };
        // The first stop at or above the height (none for NaN: the last colour).
        let i = stops.partition_point(|(h, _)| *h < height);
        if height.is_nan() || i == stops.len() {
            return last.1.rgba8;
        }
        if i == 0 || stops[i].0 == height {
            return stops[i].1.rgba8;
        }
        let ((h0, s0), (h1, s1)) = (stops[i - 1], stops[i]);
        let (c0, c1) = (s0.rgba8, s1.rgba8);
        let t = (height - h0) / (h1 - h0);
        std::array::from_fn(|k| {
            let (a, b) = (c0[k] as f64, c1[k] as f64);
            ((0.45 + a + t * (b - a)) as i64).clamp(0, 255) as u8
        })
    }

    /// The colour of `height` in 0..1 floats, for shading (see the module's rules).
    pub fn colour_f32(&self, height: f32, range: (f32, f32)) -> [f32; 4] {
        self.tints(range).colour(height)
    }

    /// The ramp resolved against the DEM's height range (lowest, highest), made once per
    /// image so that each pixel's colour is a search over ready stops.
    pub fn tints(&self, (lo, hi): (f32, f32)) -> Tints {
        let shares: Option<Vec<(f32, [f32; 4])>> = self
            .stops
            .iter()
            .map(|s| match s.at {
                At::Share(v) => Some((v as f32, s.rgba)),
                At::Height(_) => None,
            })
            .collect();
        let (by_share, stops) = match shares {
            Some(stops) => (true, stops),
            None => (
                false,
                self.sorted((lo as f64, hi as f64))
                    .into_iter()
                    .map(|(h, stop)| (h as f32, stop.rgba))
                    .collect(),
            ),
        };
        Tints {
            range: (lo, hi),
            by_share,
            stops,
            water: self.water,
            nodata: self.nodata.map(|c| c.map(|v| v as f32 / 255.0)),
        }
    }

    /// The stops with their heights, shares resolved against the range (lowest, highest),
    /// sorted by height.
    fn sorted(&self, (lo, hi): (f64, f64)) -> Vec<(f64, &Stop)> {
        let mut stops: Vec<(f64, &Stop)> = self
            .stops
            .iter()
            .map(|s| {
                let height = match s.at {
                    At::Height(h) => h,
                    At::Share(share) => lo + share * (hi - lo),
                };
                (height, s)
            })
            .collect();
        stops.sort_by(|a, b| a.0.total_cmp(&b.0));
        stops
    }
}

/// `R G B [A]` or `name [A]`, as gdaldem reads them.
fn parse_colour(tokens: &[&str]) -> Result<[u8; 4], String> {
    let channel = |t: &str| {
        t.parse::<u8>()
            .map_err(|_| format!("{t:?} is not a colour channel from 0 to 255"))
    };
    if tokens.len() >= 3 {
        let alpha = tokens.get(3).map_or(Ok(255), |t| channel(t))?;
        if tokens.len() > 4 {
            return Err(format!("too many values: {}", tokens.join(" ")));
        }
        return Ok([
            channel(tokens[0])?,
            channel(tokens[1])?,
            channel(tokens[2])?,
            alpha,
        ]);
    }
    let name = tokens[0];
    let [r, g, b] = NAMED
        .iter()
        .find(|(n, _)| n.eq_ignore_ascii_case(name))
        .map(|(_, c)| c.map(|v| (255.0 * v) as u8))
        .ok_or_else(|| format!("{name:?} is not a colour (R G B, or one of gdaldem's names)"))?;
    let alpha = tokens.get(1).map_or(Ok(255), |t| channel(t))?;
    Ok([r, g, b, alpha])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_exists_and_runs_from_its_first_to_its_last_colour() {
        for name in PRESETS {
            let ramp = Ramp::preset(name).unwrap();
            let (lo, hi) = (100.0, 6000.0);
            let first = ramp.stops.first().unwrap().rgba8;
            let last = ramp.stops.last().unwrap().rgba8;
            assert_eq!(ramp.colour(-1e9, (lo, hi))[..3], first[..3], "{name}");
            assert_eq!(ramp.colour(1e9, (lo, hi))[..3], last[..3], "{name}");
            assert!(
                ramp.colour_f32(f32::NAN, (0.0, 1.0))
                    .iter()
                    .all(|c| c.is_finite())
            );
        }
        assert!(Ramp::preset("rainbow").is_none());
    }

    #[test]
    fn the_elevation_preset_is_the_renderers_tints() {
        let ramp = Ramp::preset("elevation").unwrap();
        // The renderer's tints at a quarter: exactly its second stop.
        assert_eq!(
            ramp.colour_f32(1000.0, (500.0, 2500.0)),
            [0.70, 0.70, 0.46, 1.0]
        );
        assert_eq!(ramp.colour_f32(0.0, (0.0, 100.0))[..3], WATER);
        // Halfway between the first two stops, each channel c0 * (1 - t) + c1 * t in f32.
        let c = ramp.colour_f32(62.5, (0.0, 500.0));
        let expected = 0.36f32 * (1.0 - 0.5) + 0.70 * 0.5;
        assert_eq!(c[0], expected);
    }

    #[test]
    fn a_colour_file_reads_every_separator_percentages_and_nodata() {
        let text = "# a comment\n/ another\n\n0 0 0 255\n50%,100,150,200\n1000:255:255:255:128\nnv\t1 2 3 0\n2000 white\n";
        let ramp = Ramp::parse(text, Path::new("ramp.txt")).unwrap();
        assert_eq!(ramp.stops.len(), 4);
        assert_eq!(ramp.stops[1].at, At::Share(0.5));
        assert_eq!(ramp.stops[2].rgba8, [255, 255, 255, 128]);
        assert_eq!(ramp.stops[3].rgba8, [255, 255, 255, 255]);
        assert_eq!(ramp.nodata, Some([1, 2, 3, 0]));
        // 50% of 0..400 is 200 m; halfway to it from blue (0 0 255) gdaldem gives
        // int(0.45 + 50) = 50 red and int(0.45 + 227.5) = 227 blue.
        assert_eq!(ramp.colour(100.0, (0.0, 400.0)), [50, 75, 227, 255]);
        assert_eq!(ramp.colour(200.0, (0.0, 400.0)), [100, 150, 200, 255]);
    }

    #[test]
    fn a_bad_colour_file_names_the_file_and_the_line() {
        let path = Path::new("bad.txt");
        for (text, line, part) in [
            ("0 0 0 0\n100 0 0\n", 2, "not a colour"),
            ("0 0 0 0\nhigh 1 2 3\n", 2, "not a height"),
            ("120% 1 2 3\n", 1, "0% to 100%"),
            ("0 300 0 0\n", 1, "0 to 255"),
            ("5\n", 1, "no colour"),
        ] {
            let message = Ramp::parse(text, path).unwrap_err().to_string();
            assert!(
                message.starts_with(&format!("bad.txt, line {line}: ")) && message.contains(part),
                "{message}"
            );
        }
        assert!(matches!(
            Ramp::parse("# nothing\n", path),
            Err(RampError::Empty { .. })
        ));
        let missing = Ramp::preset_or_file("/no/such/ramp.txt")
            .unwrap_err()
            .to_string();
        assert!(
            missing.contains("elevation") && missing.contains("/no/such/ramp.txt"),
            "{missing}"
        );
    }
}
