//! The scene as command-line flags: one table, read both ways. `demray render` builds its
//! scene flags from it and applies each one given as an override on the scene it starts
//! from; the viewer's "Copy as command line" and an export's sidecar write a scene through
//! it. So the two directions cannot drift apart, and no default is written here: a flag not
//! given leaves the scene's own value.
//!
//! Values are written with Rust's shortest round-trip formatting, so a scene written as flags
//! and read back is the same scene, bit for bit.

use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;

use super::file::DemSource;
use super::{Light, Scene};
use crate::carto::overlay::Overlay;
use crate::pipeline::shade::{LightSpace, Normals, Texture};
use crate::pipeline::shadow::ShadowMethod;

/// The largest image side a flag accepts (the renderer checks the same).
const MAX_SIDE: f64 = crate::render::MAX_IMAGE_SIDE as f64;

/// One scene setting on the command line.
pub struct Flag {
    /// The long name, without the dashes.
    pub name: &'static str,
    pub value_name: &'static str,
    pub help: &'static str,
    /// A switch may be given without a value, meaning true.
    pub switch: bool,
    /// The value names it accepts, where they are a fixed set.
    pub choices: &'static [&'static str],
    /// Another flag that sets the same part of the scene.
    pub conflicts_with: Option<&'static str>,
    /// A flag given once for each item of a list (`--overlay A --overlay B`): each value
    /// given adds an item, `none` empties the list.
    pub repeated: bool,
    /// A repeated flag's values in `scene`, one an item.
    items: fn(&Scene) -> Vec<String>,
    /// The flag's value in `scene`; None where it does not apply (`--light` for a sun) or a
    /// switch is off.
    get: fn(&Scene) -> Option<String>,
    set: fn(&mut Scene, &str) -> Result<(), String>,
}

impl Flag {
    /// A flag that takes a value.
    const fn value(
        name: &'static str,
        value_name: &'static str,
        help: &'static str,
        get: fn(&Scene) -> Option<String>,
        set: fn(&mut Scene, &str) -> Result<(), String>,
    ) -> Flag {
        Flag {
            name,
            value_name,
            help,
            switch: false,
            choices: &[],
            conflicts_with: None,
            repeated: false,
            items: |_| Vec::new(),
            get,
            set,
        }
    }

    /// A flag given once for each item of a list; `add` adds the item a value names (or
    /// empties the list for `none`).
    const fn list(
        name: &'static str,
        value_name: &'static str,
        help: &'static str,
        items: fn(&Scene) -> Vec<String>,
        add: fn(&mut Scene, &str) -> Result<(), String>,
    ) -> Flag {
        Flag {
            repeated: true,
            items,
            ..Flag::value(name, value_name, help, |_| None, add)
        }
    }

    /// A flag that may be given alone, meaning true, or as `--name=true|false`.
    const fn switch(
        name: &'static str,
        value_name: &'static str,
        help: &'static str,
        get: fn(&Scene) -> Option<String>,
        set: fn(&mut Scene, &str) -> Result<(), String>,
    ) -> Flag {
        Flag {
            switch: true,
            choices: &["true", "false"],
            ..Flag::value(name, value_name, help, get, set)
        }
    }

    const fn choosing(self, choices: &'static [&'static str]) -> Flag {
        Flag { choices, ..self }
    }

    const fn conflicting(self, other: &'static str) -> Flag {
        Flag {
            conflicts_with: Some(other),
            ..self
        }
    }

    /// Sets this flag's part of `scene` from `value`, or says why the value is wrong.
    pub fn apply(&self, scene: &mut Scene, value: &str) -> Result<(), String> {
        (self.set)(scene, value)
    }

    /// The flag's value in `scene`, if it applies.
    pub fn value_in(&self, scene: &Scene) -> Option<String> {
        (self.get)(scene)
    }

    /// `--name=value` for each value of the flag in `scene`: one for a flag that applies,
    /// one an item for a repeated flag.
    pub fn words(&self, scene: &Scene) -> Vec<String> {
        if self.repeated {
            let name = self.name;
            (self.items)(scene)
                .into_iter()
                .map(|v| format!("--{name}={v}"))
                .collect()
        } else {
            self.word(scene).into_iter().collect()
        }
    }

    /// `--name=value` for `scene`, if the flag applies.
    pub fn word(&self, scene: &Scene) -> Option<String> {
        let value = (self.get)(scene)?;
        Some(if self.switch {
            format!("--{}", self.name)
        } else {
            format!("--{}={value}", self.name)
        })
    }
}

const SHADOW_CHOICES: &[&str] = &[
    "horizon",
    "hybrid",
    "indirect",
    "shadow-map",
    "reference",
    "exact",
    "none",
];
const NORMAL_CHOICES: &[&str] = &["smooth", "flat"];
const TEXTURE_CHOICES: &[&str] = &["elevation", "none"];
const LIGHT_SPACE_CHOICES: &[&str] = &["display", "linear"];

/// The flags of what is drawn over a still (the map plate, the overlays, contours and
/// labels), which `demray hillshade` takes too.
pub const MAP_FLAGS: [&str; 7] = [
    "title",
    "scale-bar",
    "north-arrow",
    "legend",
    "overlay",
    "contours",
    "labels",
];

/// Every scene setting, in the order a command line lists them.
pub const FLAGS: &[Flag] = &[
    Flag::value(
        "size",
        "WIDTHxHEIGHT",
        "Image size in pixels",
        |s| Some(format!("{}x{}", s.size[0], s.size[1])),
        |s, v| {
            let [w, h] = numbers::<2>(&v.to_ascii_lowercase(), 'x', "WIDTHxHEIGHT")?;
            if w < 1.0
                || h < 1.0
                || w.fract() != 0.0
                || h.fract() != 0.0
                || w > MAX_SIDE
                || h > MAX_SIDE
            {
                return Err(format!(
                    "{v:?}: width and height must be whole numbers from 1 to {MAX_SIDE}"
                ));
            }
            s.size = [w as u32, h as u32];
            Ok(())
        },
    ),
    Flag::value(
        "eye",
        "X,Y,Z",
        "Eye position in metres (default: south of the DEM, looking at all of it)",
        |s| Some(join(&s.eye)),
        |s, v| {
            s.eye = numbers(v, ',', "x,y,z")?;
            Ok(())
        },
    ),
    Flag::value(
        "target",
        "X,Y,Z",
        "Point looked at, in metres (default: the DEM's centre at its mean height)",
        |s| Some(join(&s.target)),
        |s, v| {
            s.target = numbers(v, ',', "x,y,z")?;
            Ok(())
        },
    ),
    Flag::value(
        "sun",
        "AZIMUTH,ALTITUDE",
        "A sun, in degrees clockwise from north and above the horizon (default: 315,25)",
        |s| match s.light {
            Light::Sun { azimuth, altitude } => Some(join(&[azimuth, altitude])),
            Light::Point { .. } => None,
        },
        |s, v| {
            let [azimuth, altitude] = numbers(v, ',', "azimuth,altitude")?;
            s.light = Light::Sun { azimuth, altitude };
            Ok(())
        },
    )
    .conflicting("light"),
    Flag::value(
        "light",
        "X,Y,Z",
        "A point light at a position in metres, instead of the sun",
        |s| match s.light {
            Light::Point { position } => Some(join(&position)),
            Light::Sun { .. } => None,
        },
        |s, v| {
            s.light = Light::Point {
                position: numbers(v, ',', "x,y,z")?,
            };
            Ok(())
        },
    ),
    Flag::value(
        "light-colour",
        "R,G,B",
        "The light's colour, 0 to 1 per channel",
        |s| Some(join_f32(&s.light_colour)),
        |s, v| {
            s.light_colour = rgb(v)?;
            Ok(())
        },
    ),
    Flag::value(
        "light-intensity",
        "I",
        "The light's intensity (1: as the coefficients say)",
        |s| Some(s.light_intensity.to_string()),
        |s, v| {
            s.light_intensity = number(v)? as f32;
            Ok(())
        },
    ),
    Flag::value(
        "f",
        "F",
        "View distance f in image widths (horizontal field of view 2 atan(1 / 2f))",
        |s| Some(s.f.to_string()),
        |s, v| {
            s.f = number(v)?;
            Ok(())
        },
    ),
    Flag::value(
        "precision",
        "P",
        "Mesh vertices per DEM cell (1: one per sample, 0.25: every fourth, 2: subdivided)",
        |s| Some(s.precision.to_string()),
        |s, v| {
            s.precision = number(v)?;
            Ok(())
        },
    ),
    Flag::value(
        "lod-error",
        "PX",
        "Level of detail: the most pixels by which drawing part of the mesh with fewer \
               triangles, or meeting coarser cells of the samples, may move a point of the \
               terrain (0: every triangle, but flat ground)",
        |s| Some(s.lod_error_px.to_string()),
        |s, v| {
            s.lod_error_px = number(v)?;
            Ok(())
        },
    ),
    Flag::value(
        "light-res",
        "R",
        "Light-buffer samples along its longer side (0: from the mesh's density)",
        |s| Some(s.light_resolution.to_string()),
        |s, v| {
            s.light_resolution = v
                .trim()
                .parse()
                .map_err(|_| format!("{v:?} is not a whole number of samples"))?;
            Ok(())
        },
    ),
    Flag::value(
        "shadows",
        "METHOD",
        "How cast shadows are decided: horizon (a sun's sweep, exact rays at shadow \
               edges; beyond the vertex budget its rays meet the samples), hybrid (the light \
               buffer, exact rays where unsure), indirect (the paper's lit flags), shadow-map, \
               reference (exact ray tracing of the mesh), exact (exact ray tracing of every \
               sample, whatever the precision), none",
        |s| Some(name_of(&s.shadows)),
        |s, v| {
            s.shadows = parse_name::<ShadowMethod>(v, SHADOW_CHOICES)?;
            Ok(())
        },
    )
    .choosing(SHADOW_CHOICES),
    Flag::value(
        "ambient",
        "R,G,B",
        "Ambient coefficients, 0 to 1 per channel",
        |s| Some(join_f32(&s.material.ambient)),
        |s, v| {
            s.material.ambient = rgb(v)?;
            Ok(())
        },
    ),
    Flag::value(
        "diffuse",
        "R,G,B",
        "Diffuse coefficients, 0 to 1 per channel",
        |s| Some(join_f32(&s.material.diffuse)),
        |s, v| {
            s.material.diffuse = rgb(v)?;
            Ok(())
        },
    ),
    Flag::value(
        "specular",
        "R,G,B",
        "Specular coefficients, 0 to 1 per channel",
        |s| Some(join_f32(&s.material.specular)),
        |s, v| {
            s.material.specular = rgb(v)?;
            Ok(())
        },
    ),
    Flag::value(
        "gloss",
        "G",
        "Gloss: the specular exponent",
        |s| Some(s.material.gloss.to_string()),
        |s, v| {
            s.material.gloss = number(v)? as f32;
            Ok(())
        },
    ),
    Flag::value(
        "texture",
        "TEXTURE",
        "Surface colour: elevation (hypsometric tints) or none (the coefficients alone)",
        |s| Some(name_of(&s.material.texture)),
        |s, v| {
            s.material.texture = parse_name::<Texture>(v, TEXTURE_CHOICES)?;
            Ok(())
        },
    )
    .choosing(TEXTURE_CHOICES),
    Flag::value(
        "ramp",
        "NAME|FILE",
        "The colours by height of the elevation texture: elevation (the renderer's tints), \
               atlas (hypsometric tints by height), greys, viridis, or a gdaldem color-relief \
               colour file",
        |s| Some(s.ramp.clone()),
        |s, v| {
            s.ramp = if crate::look::ramp::PRESETS.contains(&v.trim()) {
                v.trim().to_owned()
            } else {
                file_path(v)?.display().to_string()
            };
            Ok(())
        },
    ),
    Flag::value(
        "drape",
        "IMAGE",
        "A georeferenced RGB(A) image in the DEM's CRS (a GeoTIFF, or a PNG or JPEG with a \
               world file) whose colours the terrain takes where it covers it (none: no drape)",
        |s| s.drape.as_ref().map(|p| p.display().to_string()),
        |s, v| {
            s.drape = if v.trim() == "none" {
                None
            } else {
                Some(file_path(v)?)
            };
            Ok(())
        },
    ),
    Flag::value(
        "normals",
        "NORMALS",
        "smooth (per-pixel surface normals) or flat (the paper's one per triangle)",
        |s| Some(name_of(&s.normals)),
        |s, v| {
            s.normals = parse_name::<Normals>(v, NORMAL_CHOICES)?;
            Ok(())
        },
    )
    .choosing(NORMAL_CHOICES),
    Flag::value(
        "exaggeration",
        "Z",
        "Vertical exaggeration",
        |s| Some(s.exaggeration.to_string()),
        |s, v| {
            s.exaggeration = number(v)?;
            Ok(())
        },
    ),
    Flag::switch(
        "show-voids",
        "BOOL",
        "Tint cells that were voids in the file",
        |s| s.show_voids.then(|| "true".to_owned()),
        |s, v| {
            s.show_voids = boolean(v)?;
            Ok(())
        },
    ),
    Flag::value(
        "light-space",
        "SPACE",
        "What shading adds: display (display values, the paper's) or linear (linear light, \
               encoded to sRGB)",
        |s| Some(name_of(&s.light_space)),
        |s, v| {
            s.light_space = parse_name::<LightSpace>(v, LIGHT_SPACE_CHOICES)?;
            Ok(())
        },
    )
    .choosing(LIGHT_SPACE_CHOICES),
    Flag::value(
        "exposure",
        "EV",
        "Exposure in stops: the shaded values times 2^EV before encoding",
        |s| Some(s.exposure.to_string()),
        |s, v| {
            s.exposure = number(v)? as f32;
            Ok(())
        },
    ),
    Flag::value(
        "sun-radius",
        "DEG",
        "The sun's angular radius in degrees: 0.27 the sun seen from the Earth, 0 a point (hard \
               shadows), up to 10 for an overcast look; its penumbrae are the share of the disc \
               in view",
        |s| Some(s.sun_radius.to_string()),
        |s, v| {
            s.sun_radius = number(v)?;
            Ok(())
        },
    ),
    Flag::value(
        "haze",
        "KM",
        "Visibility through the haze in kilometres: aerial perspective, a graded sky and a \
               sun warmer when low (0: none)",
        |s| Some(s.haze.to_string()),
        |s, v| {
            s.haze = number(v)?;
            Ok(())
        },
    ),
    Flag::value(
        "sky-light",
        "W",
        "The share of the ambient light that is the sky each point sees, by its sky-view \
               factor (0: the constant ambient, 1: all of it)",
        |s| Some(s.sky_light.to_string()),
        |s, v| {
            let w = number(v)?;
            if !(0.0..=1.0).contains(&w) {
                return Err(format!("{v:?} is not from 0 to 1"));
            }
            s.sky_light = w;
            Ok(())
        },
    ),
    Flag::value(
        "water-level",
        "H",
        "Below H metres the surface is shaded as flat water reflecting the sky (none: no water)",
        |s| s.water_level.map(|h| h.to_string()),
        |s, v| {
            s.water_level = if v.trim() == "none" {
                None
            } else {
                Some(number(v)?)
            };
            Ok(())
        },
    ),
    Flag::value(
        "samples",
        "N",
        "N x N samples per pixel (1 to 16): the frame rendered N^2 times, jittered within each \
         pixel (stratified), and averaged, for smooth edges and the relief as the eye sees it",
        |s| Some(s.samples.to_string()),
        |s, v| {
            s.samples = v
                .trim()
                .parse()
                .map_err(|_| format!("{v:?} is not a whole number of samples"))?;
            Ok(())
        },
    ),
    Flag::list(
        "overlay",
        "FILE[:KEY=VALUE,...]",
        "A vector file drawn over the terrain, given once a file: a GeoJSON or GPX (longitude \
         and latitude) or an ESRI shapefile (in the CRS of its .prj, or without one the \
         DEM's), reprojected to the DEM's CRS; lines draped and hidden behind the terrain, \
         polygons filled, points marked and labelled. Keys: line=#rrggbb[aa] (lines, outlines, \
         markers), width=PX (lines), fill=#rrggbbaa (polygons; default the line colour at a \
         quarter), marker=PX (points' radius), shaded=true (lines darken with the light on \
         the slope), label=ATTRIBUTE (points' label; default name), shown=false (kept in \
         the scene, not drawn). none: no overlays",
        |s| s.overlays.iter().map(|o| o.to_string()).collect(),
        |s, v| {
            if v.trim() == "none" {
                s.overlays.clear();
                return Ok(());
            }
            let mut overlay: Overlay = v.parse()?;
            overlay.path = file_path(&overlay.path.display().to_string())?;
            s.overlays.push(overlay);
            Ok(())
        },
    ),
    Flag::value(
        "contours",
        "INTERVAL[:KEY=VALUE,...]",
        "Contour lines drawn over the terrain every INTERVAL metres. Keys: index=K (every \
         K-th line twice as wide and labelled with its height; default 5), line=#rrggbb[aa], \
         width=PX. none: no contours",
        |s| s.contours.as_ref().map(|c| c.to_string()),
        |s, v| {
            s.contours = if v.trim() == "none" {
                None
            } else {
                Some(v.parse()?)
            };
            Ok(())
        },
    ),
    Flag::value(
        "labels",
        "BOOL",
        "Label the overlays' points with their names and index contours with their heights",
        |s| Some(s.labels.to_string()),
        |s, v| {
            s.labels = boolean(v)?;
            Ok(())
        },
    )
    .choosing(&["true", "false"]),
    Flag::value(
        "world-offset",
        "X,Y,Z",
        "World position of the DEM's centre, the frame eye, target and light are given in",
        |s| Some(join(&s.world_offset)),
        |s, v| {
            s.world_offset = numbers(v, ',', "x,y,z")?;
            Ok(())
        },
    ),
    Flag::value(
        "title",
        "TEXT",
        "A title across the top of the still (an empty text: none)",
        |s| s.plate.title.clone(),
        |s, v| {
            s.plate.title = (!v.is_empty()).then(|| v.to_owned());
            Ok(())
        },
    ),
    Flag::switch(
        "scale-bar",
        "BOOL",
        "A scale bar at the bottom left: a round length in metres or kilometres on the \
         ground at the target (on the map, at its cell size)",
        |s| s.plate.scale_bar.then(|| "true".to_owned()),
        |s, v| {
            s.plate.scale_bar = boolean(v)?;
            Ok(())
        },
    ),
    Flag::switch(
        "north-arrow",
        "BOOL",
        "A north arrow at the top right, pointing where north lies in the image at the \
         target (left out when north is along the line of sight)",
        |s| s.plate.north_arrow.then(|| "true".to_owned()),
        |s, v| {
            s.plate.north_arrow = boolean(v)?;
            Ok(())
        },
    ),
    Flag::switch(
        "legend",
        "BOOL",
        "The colour ramp's legend at the bottom right, labelled with the heights it spans \
         in metres (with the elevation texture)",
        |s| s.plate.legend.then(|| "true".to_owned()),
        |s, v| {
            s.plate.legend = boolean(v)?;
            Ok(())
        },
    ),
    Flag::value(
        "base",
        "DEPTH_M",
        "The terrain as a solid block: walls straight down from its edges to a base DEPTH_M \
         metres below its lowest point (times the exaggeration), lit and shadowed like the \
         terrain (none: no base)",
        |s| s.base.depth.map(|d| d.to_string()),
        |s, v| {
            s.base.depth = if v.trim() == "none" {
                None
            } else {
                let depth = number(v)?;
                if depth < 0.0 {
                    return Err(format!("{v:?}: the depth must be 0 or more metres"));
                }
                Some(depth)
            };
            Ok(())
        },
    ),
    Flag::value(
        "base-colour",
        "R,G,B",
        "The solid base's colour, 0 to 1 per channel (a soil's brown)",
        |s| Some(join_f32(&s.base.colour)),
        |s, v| {
            s.base.colour = rgb(v)?;
            Ok(())
        },
    ),
    Flag::switch(
        "base-around-voids",
        "BOOL",
        "With --base: holes through the block where the DEM has voids, walled down to its \
         bottom (rather than the voids' filled heights)",
        |s| s.base.around_voids.then(|| "true".to_owned()),
        |s, v| {
            s.base.around_voids = boolean(v)?;
            Ok(())
        },
    ),
];

/// The flag named `name` (without dashes).
pub fn flag(name: &str) -> Option<&'static Flag> {
    FLAGS.iter().find(|f| f.name == name)
}

/// Every flag that applies to `scene`, as `--name=value` words.
pub fn words(scene: &Scene) -> Vec<String> {
    FLAGS.iter().flat_map(|f| f.words(scene)).collect()
}

/// Applies `--name=value` words (as [`words`] writes them) to `scene`.
pub fn apply_words(scene: &mut Scene, words: &[String]) -> Result<(), String> {
    for word in words {
        let body = word
            .strip_prefix("--")
            .ok_or_else(|| format!("{word:?} is not a flag"))?;
        let (name, value) = body.split_once('=').unwrap_or((body, "true"));
        let flag = flag(name).ok_or_else(|| format!("--{name} is not a scene setting"))?;
        flag.apply(scene, value)
            .map_err(|e| format!("--{name}: {e}"))?;
    }
    Ok(())
}

/// The `demray render` command that renders `scene` of `dem` into `output`.
pub fn command_line(dem: &DemSource, scene: &Scene, output: &Path) -> String {
    let mut line = vec!["demray".to_owned(), "render".to_owned()];
    line.extend(
        dem.paths
            .iter()
            .map(|p| shell_quote(&p.display().to_string())),
    );
    line.push("-o".to_owned());
    line.push(shell_quote(&output.display().to_string()));
    line.extend(words(scene).iter().map(|w| shell_quote(w)));
    if let Some(h) = dem.heightmap {
        line.push(format!("--png-vertical-scale={}", h.metres_per_unit));
        line.push(format!("--png-cell-size={}", h.metres_per_sample));
    }
    line.join(" ")
}

/// `s` as one POSIX shell word.
fn shell_quote(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+,:=@%".contains(c));
    if plain {
        s.to_owned()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

fn join(values: &[f64]) -> String {
    values
        .iter()
        .map(f64::to_string)
        .collect::<Vec<_>>()
        .join(",")
}

fn join_f32(values: &[f32]) -> String {
    values
        .iter()
        .map(f32::to_string)
        .collect::<Vec<_>>()
        .join(",")
}

/// `N` finite numbers separated by `sep`; `what` names them in messages.
pub fn numbers<const N: usize>(s: &str, sep: char, what: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = s.split(sep).map(str::trim).collect();
    if parts.len() != N {
        return Err(format!("expected {what}, got {s:?}"));
    }
    let mut out = [0.0; N];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = number(p).map_err(|e| format!("{e} (expected {what})"))?;
    }
    Ok(out)
}

fn boolean(s: &str) -> Result<bool, String> {
    s.trim()
        .parse()
        .map_err(|_| format!("{s:?} is neither true nor false"))
}

fn number(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{s:?} is not a finite number"))
    }
}

/// A file named on the command line, made absolute so that a scene written with it renders
/// the same from any folder.
fn file_path(s: &str) -> Result<PathBuf, String> {
    if s.is_empty() {
        return Err("no file given".into());
    }
    std::path::absolute(s).map_err(|e| format!("{s:?}: {e}"))
}

fn rgb(s: &str) -> Result<[f32; 3], String> {
    Ok(numbers::<3>(s, ',', "r,g,b")?.map(|v| v as f32))
}

/// The name serde gives a plain enum value: its name in files and on the command line.
fn name_of(value: &impl Serialize) -> String {
    serde_json::to_value(value)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default()
}

fn parse_name<T: DeserializeOwned>(s: &str, choices: &[&str]) -> Result<T, String> {
    serde_json::from_value(serde_json::Value::String(s.trim().to_owned()))
        .map_err(|_| format!("{s:?} is not one of {}", choices.join(", ")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::format::HeightmapScale;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn a_scene_survives_its_command_line(scene in crate::scene::arbitrary_scene()) {
            let mut back = Scene::default();
            apply_words(&mut back, &words(&scene)).unwrap();
            prop_assert_eq!(back, scene);
        }
    }

    #[test]
    fn every_choice_parses_and_every_enum_value_is_a_choice() {
        for method in ShadowMethod::ALL {
            assert!(SHADOW_CHOICES.contains(&name_of(&method).as_str()));
        }
        for (choices, flag) in [
            (SHADOW_CHOICES, "shadows"),
            (NORMAL_CHOICES, "normals"),
            (TEXTURE_CHOICES, "texture"),
            (LIGHT_SPACE_CHOICES, "light-space"),
        ] {
            for choice in choices {
                let mut scene = Scene::default();
                flag_named(flag).apply(&mut scene, choice).unwrap();
                assert_eq!(
                    flag_named(flag).word(&scene).unwrap(),
                    format!("--{flag}={choice}")
                );
            }
        }
    }

    fn flag_named(name: &str) -> &'static Flag {
        flag(name).unwrap()
    }

    #[test]
    fn the_command_line_names_the_dem_its_scale_and_every_setting() {
        let scene = Scene {
            show_voids: true,
            ..Scene::default()
        };
        let dem = DemSource::file(
            "my dem's.png",
            Some(HeightmapScale {
                metres_per_unit: 0.1,
                metres_per_sample: 160.0,
            }),
        );
        let line = command_line(&dem, &scene, Path::new("out.png"));
        assert!(
            line.starts_with(
                r"demray render 'my dem'\''s.png' -o out.png --size=1280x720 --eye=0,-10000,8000"
            ),
            "{line}"
        );
        for flag in [
            "--sun=315,25",
            "--light-colour=1,0.97,0.92",
            "--light-intensity=1",
            "--lod-error=0.5",
            "--shadows=horizon",
            "--texture=elevation",
            "--normals=smooth",
            "--show-voids",
            "--world-offset=0,0,0",
            "--png-vertical-scale=0.1",
            "--png-cell-size=160",
        ] {
            assert!(line.contains(flag), "{flag} missing from {line}");
        }
        assert!(
            !line.contains("--light="),
            "a sun has no point light: {line}"
        );
    }

    #[test]
    fn bad_values_say_what_was_expected() {
        let mut scene = Scene::default();
        let err = |words: &[&str], scene: &mut Scene| {
            let words: Vec<String> = words.iter().map(|w| w.to_string()).collect();
            apply_words(scene, &words).unwrap_err()
        };
        assert!(err(&["--eye=1,2"], &mut scene).contains("expected x,y,z"));
        assert!(err(&["--size=0x10"], &mut scene).contains("whole numbers from 1"));
        assert!(err(&["--f=inf"], &mut scene).contains("not a finite number"));
        assert!(err(&["--shadows=soft"], &mut scene).contains("not one of horizon, hybrid"));
        assert!(err(&["--glos=3"], &mut scene).contains("--glos is not a scene setting"));
        assert_eq!(scene, Scene::default(), "a refused value changes nothing");
    }
}
