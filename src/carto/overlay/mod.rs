//! Vector overlays, their labels and contour lines drawn over a still: the settings a scene
//! keeps ([`Overlay`], [`ContourOverlay`]), what is made of them once per DEM
//! ([`prepare::Prepared`]: the files read and carried into the local frame, the polygons'
//! coverage of the grid, the contour lines), and the drawing of it per frame through one
//! [`paint::Projector`], either the 3-D view's ([`perspective`], hidden where terrain stands
//! in front) or the map's ([`map_view`]).
//!
//! On the command line and in scene files an overlay is written `PATH[:KEY=VALUE,...]`,
//! the keys `line` (colour), `width` (pixels), `fill` (polygons' colour), `marker` (points'
//! radius in pixels), `shaded` (true: lines darken with the sun's light on the slope) and
//! `label` (the attribute points are labelled with), `shown` (false: kept but not drawn); contours `INTERVAL[:KEY=VALUE,...]`
//! with `index` (every how many levels a thicker, labelled line comes), `line`, `width`.

pub mod labels;
pub mod map_view;
pub mod paint;
pub mod perspective;
pub mod prepare;

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::draw::Colour;

/// One vector file drawn over the terrain, and how.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Overlay {
    pub path: PathBuf,
    /// Drawn, or kept in the list but hidden.
    pub shown: bool,
    /// The colour of lines, polygons' outlines and markers' rims.
    pub line: Colour,
    /// Lines' width in pixels.
    pub width: f32,
    /// Polygons' fill (None: the line colour at a quarter of its opacity).
    pub fill: Option<Colour>,
    /// Points' marker radius in pixels.
    pub marker: f32,
    /// Lines shaded by the light on the slope under them, or drawn in their own colour.
    pub shaded: bool,
    /// The attribute points are labelled with (None: `name`).
    pub label: Option<String>,
}

impl Default for Overlay {
    fn default() -> Self {
        Overlay {
            path: PathBuf::new(),
            shown: true,
            line: Colour([0xd6, 0x27, 0x28, 255]),
            width: 2.0,
            fill: None,
            marker: 4.0,
            shaded: false,
            label: None,
        }
    }
}

impl Overlay {
    /// The polygons' fill colour.
    pub fn fill_colour(&self) -> Colour {
        self.fill.unwrap_or(self.line.faded(64))
    }
}

/// Contour lines of the DEM drawn over the terrain.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ContourOverlay {
    /// Metres between levels.
    pub interval: f64,
    /// Every how many levels a thicker line comes, labelled with its height.
    pub index_every: u32,
    pub line: Colour,
    /// The lines' width in pixels; index lines are twice as wide.
    pub width: f32,
}

impl Default for ContourOverlay {
    fn default() -> Self {
        ContourOverlay {
            interval: 50.0,
            index_every: 5,
            line: Colour([0x5a, 0x3a, 0x1e, 0xc0]),
            width: 1.0,
        }
    }
}

/// Splits `PATH[:KEY=VALUE,...]` at the last colon followed by `KEY=`, so that a path with
/// colons of its own still reads.
fn split_options(spec: &str) -> (&str, Vec<(&str, &str)>) {
    if let Some((head, tail)) = spec.rsplit_once(':')
        && !head.is_empty()
        && tail.split(',').all(|pair| pair.contains('='))
    {
        let pairs = tail
            .split(',')
            .filter_map(|pair| pair.split_once('='))
            .map(|(k, v)| (k.trim(), v.trim()))
            .collect();
        return (head, pairs);
    }
    (spec, Vec::new())
}

fn number<T: FromStr>(key: &str, value: &str) -> Result<T, String> {
    value
        .parse()
        .map_err(|_| format!("{key}={value}: not a number"))
}

fn positive(key: &str, value: &str) -> Result<f32, String> {
    let v: f32 = number(key, value)?;
    if (0.0..=1000.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{key}={value}: must be from 0 to 1000 pixels"))
    }
}

impl FromStr for Overlay {
    type Err = String;

    fn from_str(spec: &str) -> Result<Overlay, String> {
        let (path, options) = split_options(spec.trim());
        if path.is_empty() {
            return Err("an overlay needs a file: PATH[:line=#rrggbb,width=2,...]".into());
        }
        let mut overlay = Overlay {
            path: PathBuf::from(path),
            ..Overlay::default()
        };
        for (key, value) in options {
            match key {
                "line" => overlay.line = value.parse()?,
                "fill" => overlay.fill = Some(value.parse()?),
                "width" => overlay.width = positive(key, value)?,
                "marker" => overlay.marker = positive(key, value)?,
                "shaded" => overlay.shaded = number(key, value)?,
                "label" => overlay.label = Some(value.to_owned()),
                "shown" => overlay.shown = number(key, value)?,
                _ => {
                    return Err(format!(
                        "{key}: not an overlay setting (line, fill, width, marker, shaded, \
                         label, shown)"
                    ));
                }
            }
        }
        Ok(overlay)
    }
}

impl fmt::Display for Overlay {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let Overlay {
            path,
            shown,
            line,
            width,
            fill,
            marker,
            shaded,
            label,
        } = self;
        write!(
            f,
            "{}:line={line},width={width},marker={marker},shaded={shaded}",
            path.display()
        )?;
        if let Some(fill) = fill {
            write!(f, ",fill={fill}")?;
        }
        if let Some(label) = label {
            write!(f, ",label={label}")?;
        }
        if !shown {
            write!(f, ",shown=false")?;
        }
        Ok(())
    }
}

impl FromStr for ContourOverlay {
    type Err = String;

    fn from_str(spec: &str) -> Result<ContourOverlay, String> {
        let (interval, options) = split_options(spec.trim());
        let interval: f64 = number("interval", interval)?;
        if !(interval.is_finite() && interval > 0.0) {
            return Err(format!(
                "{interval}: the interval must be a positive number of metres"
            ));
        }
        let mut contours = ContourOverlay {
            interval,
            ..ContourOverlay::default()
        };
        for (key, value) in options {
            match key {
                "index" => {
                    contours.index_every = number(key, value)?;
                    if contours.index_every == 0 {
                        return Err("index=0: index lines come every 1 or more levels".into());
                    }
                }
                "line" => contours.line = value.parse()?,
                "width" => contours.width = positive(key, value)?,
                _ => return Err(format!("{key}: not a contour setting (index, line, width)")),
            }
        }
        Ok(contours)
    }
}

impl fmt::Display for ContourOverlay {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let ContourOverlay {
            interval,
            index_every,
            line,
            width,
        } = self;
        write!(
            f,
            "{interval}:index={index_every},line={line},width={width}"
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlays_read_back_what_they_write() {
        let overlay: Overlay = "C:/maps/lakes.shp:fill=#3b7dd880,line=#1d4f91,width=2.5"
            .parse()
            .unwrap();
        assert_eq!(overlay.path, PathBuf::from("C:/maps/lakes.shp"));
        assert_eq!(overlay.fill, Some(Colour([0x3b, 0x7d, 0xd8, 0x80])));
        assert_eq!(overlay.width, 2.5);
        assert_eq!(overlay.to_string().parse::<Overlay>(), Ok(overlay));
        let plain: Overlay = "trail.gpx".parse().unwrap();
        assert_eq!(plain.path, PathBuf::from("trail.gpx"));
        assert_eq!(plain.line, Overlay::default().line);
        assert!("trail.gpx:colour=#ffffff".parse::<Overlay>().is_err());
        assert!("trail.gpx:width=-1".parse::<Overlay>().is_err());
        let contours: ContourOverlay = "25:index=4".parse().unwrap();
        assert_eq!((contours.interval, contours.index_every), (25.0, 4));
        assert_eq!(contours.to_string().parse::<ContourOverlay>(), Ok(contours));
        assert!("0".parse::<ContourOverlay>().is_err());
    }
}
