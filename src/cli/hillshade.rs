//! `demray hillshade`: the map view to a georeferenced GeoTIFF (or a PNG), with cast shadows,
//! and optionally the shadow mask beside it and the map plate over it (which makes it RGB).

use std::path::PathBuf;

use clap::Args;
use demray::carto::overlay::map_view::draw_on_map;
use demray::carto::plate::draw_map_plate;
use demray::look::ramp::Ramp;
use demray::map::{self, MapSettings, MapShadows, export, sun};

use super::scene_args::MapArgs;
use super::{CliResult, DemArgs};

#[derive(Args, Debug, Clone)]
pub struct HillshadeArgs {
    #[command(flatten)]
    pub input: DemArgs,
    /// The map to write: .tif (GeoTIFF with the DEM's CRS and transform) or .png.
    #[arg(short, long)]
    pub output: PathBuf,
    /// The sun at AZIMUTH,ALTITUDE in degrees (clockwise from north; above the horizon).
    #[arg(long, value_parser = parse_sun, allow_hyphen_values = true, conflicts_with = "when")]
    pub sun: Option<[f64; 2]>,
    /// The sun for a date and time, like 2026-06-21T09:00Z, seen from the DEM's centre.
    #[arg(long)]
    pub when: Option<String>,
    /// The place for --when as LATITUDE,LONGITUDE in degrees, where the DEM has no location.
    #[arg(long, value_parser = parse_place, allow_hyphen_values = true, requires = "when")]
    pub at: Option<[f64; 2]>,
    /// How cast shadows are decided.
    #[arg(long, default_value = "sweep", value_parser = super::choice::<MapShadows>(&MapShadows::ALL))]
    pub shadows: MapShadows,
    /// Vertical exaggeration (gdaldem's -z).
    #[arg(long, default_value_t = 1.0)]
    pub exaggeration: f64,
    /// Also write the shadow mask (1 in shadow, 0 lit) to this .tif or .png.
    #[arg(long)]
    pub mask: Option<PathBuf>,
    /// Output pixels per DEM cell.
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    /// Light-buffer samples per DEM cell for the indirect method.
    #[arg(long, default_value_t = map::DEFAULT_LIGHT_SAMPLES_PER_CELL)]
    pub light_samples: f64,
    /// Share of the hillshade kept in cast shadows (0: black, 1: no darkening).
    #[arg(long, default_value_t = MapSettings::default().shadow_brightness)]
    pub shadow_brightness: f64,
    /// Shade as `gdaldem hillshade -multidirectional`: suns at 225, 270, 315 and 360 degrees
    /// at the --sun's altitude, weighted by each slope's aspect, each casting shadows.
    #[arg(long, conflicts_with = "when")]
    pub multidirectional: bool,
    /// Share of the shading from the sky-view factor (0: the sun alone, 1: the sky alone).
    #[arg(long, default_value_t = 0.0)]
    pub sky_light: f64,
    /// Colour the map by a ramp (elevation, atlas, greys, viridis) or a gdaldem color-relief
    /// file, times the shading: the output becomes RGB.
    #[arg(long)]
    pub ramp: Option<String>,
    /// Print one JSON object with the sun, the timings and the share in shadow.
    #[arg(long)]
    pub stats: bool,
    /// The plate, overlays, contours and labels over the map (the output becomes RGB).
    #[command(flatten)]
    pub drawn_over: MapArgs,
}

pub fn run(args: HillshadeArgs) -> CliResult {
    let start = std::time::Instant::now();
    // A bad ramp is reported before any work.
    let ramp = args.ramp.as_deref().map(Ramp::preset_or_file).transpose()?;
    let dem = args.input.load()?;
    let loaded_ms = start.elapsed().as_secs_f64() * 1e3;
    let [azimuth, altitude] = match (&args.when, args.sun) {
        (Some(when), _) => {
            let jd = sun::julian_day(when)?;
            let (lat, lon) = match args.at {
                Some([lat, lon]) => (lat, lon),
                None => sun::dem_location(&dem).ok_or(sun::SunError::NoPlace)?,
            };
            let position = sun::solar_position(jd, lat, lon);
            if position.altitude <= 0.0 {
                return Err(format!(
                    "the sun is below the horizon at {when} at {lat:.4}, {lon:.4} (altitude {:.2} degrees)",
                    position.altitude
                )
                .into());
            }
            [position.azimuth, position.altitude]
        }
        (None, Some(sun)) => sun,
        (None, None) => {
            let d = MapSettings::default();
            [d.azimuth, d.altitude]
        }
    };
    let settings = MapSettings {
        azimuth,
        altitude,
        shadows: args.shadows,
        exaggeration: args.exaggeration,
        pixels_per_cell: args.scale,
        light_samples_per_cell: args.light_samples,
        shadow_brightness: args.shadow_brightness,
        multidirectional: args.multidirectional,
        sky_light: args.sky_light,
    };
    // One bar from here to the written file, after the reading's own.
    let bar = super::progress::Progress::new("hillshade");
    let image = map::render_map_reporting(
        &dem,
        &settings,
        None,
        &demray::Cancel::never(),
        &|fraction, step| bar.set(0.8 * fraction, step),
    )?;
    bar.set(0.8, "writing");
    let rendered_ms = start.elapsed().as_secs_f64() * 1e3 - loaded_ms;
    let drawn_over = args.drawn_over.scene()?;
    let (overlays, plate) = (drawn_over.overlay_settings(), &drawn_over.plate);
    match (&ramp, overlays.is_empty() && plate.is_empty()) {
        (None, true) => export::write_hillshade(&args.output, &image, dem.georef.as_ref())?,
        _ => {
            let mut still = map::picture(&dem, &image, ramp.as_ref());
            draw_on_map(&dem, image.camera, &overlays, drawn_over.labels, &mut still)?;
            if !plate.is_empty() {
                let drawn = draw_map_plate(&mut still, plate, &dem, &image.camera, ramp.as_ref());
                super::say_left_out(&drawn, plate);
            }
            let rgb: Vec<u8> = still
                .pixels
                .iter()
                .flat_map(|p| [p[0], p[1], p[2]])
                .collect();
            export::write_colour(&args.output, &image, &rgb, dem.georef.as_ref())?;
        }
    }
    if let Some(mask) = &args.mask {
        export::write_shadow_mask(mask, &image, dem.georef.as_ref())?;
    }
    drop(bar);
    let total_ms = start.elapsed().as_secs_f64() * 1e3;
    if args.stats {
        let stats = serde_json::json!({
            "sun": { "azimuth": azimuth, "altitude": altitude },
            "shadows": settings.shadows,
            "size": [image.width(), image.height()],
            "shadow_share": image.shadow_share(),
            "ms": {
                "load": loaded_ms,
                "shadows": image.shadow_ms,
                "render": rendered_ms,
                "write": total_ms - loaded_ms - rendered_ms,
                "total": total_ms,
            },
        });
        println!("{stats}");
    } else {
        eprintln!(
            "demray: wrote {} ({} x {}, sun {azimuth:.2}/{altitude:.2}, {:.1} % in shadow)",
            args.output.display(),
            image.width(),
            image.height(),
            100.0 * image.shadow_share()
        );
    }
    Ok(())
}

fn parse_sun(s: &str) -> Result<[f64; 2], String> {
    super::parse_pair(s, "azimuth,altitude")
}

pub(super) fn parse_place(s: &str) -> Result<[f64; 2], String> {
    let [lat, lon] = super::parse_pair(s, "latitude,longitude")
        .map_err(|_| format!("expected latitude,longitude, got {s:?}"))?;
    if !(-90.0..=90.0).contains(&lat) || !(-180.0..=360.0).contains(&lon) {
        return Err(format!(
            "{s:?}: latitude must be from -90 to 90 and longitude from -180 to 360"
        ));
    }
    Ok([lat, lon])
}
