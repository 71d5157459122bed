//! The scene's settings as command-line flags, made from the core's table
//! ([`demray::scene::flags::FLAGS`]). Each flag given is an override on the scene a command
//! starts from (a scene file's, or the DEM's default), so every default lives in the core.

use clap::builder::PossibleValuesParser;
use clap::{Arg, ArgAction, ArgMatches, Command, FromArgMatches};
use demray::Dem;
use demray::scene::Scene;
use demray::scene::flags::{FLAGS, Flag, MAP_FLAGS};

/// The scene flags given on the command line, in the table's order.
#[derive(Debug, Clone, Default)]
pub struct SceneArgs {
    given: Vec<(&'static str, String)>,
}

impl SceneArgs {
    /// Applies every flag given to `scene`.
    pub fn apply(&self, scene: &mut Scene) -> Result<(), String> {
        self.apply_where(scene, |_| true)
    }

    /// The scene for `dem` when no scene file is given: the DEM's default framing at the
    /// view distance and exaggeration asked for, then the eye and target if given.
    pub fn scene_for(&self, dem: &Dem) -> Result<Scene, String> {
        let mut scene = Scene::default();
        self.apply(&mut scene)?;
        scene.aim_at(dem);
        self.apply_where(&mut scene, |name| name == "eye" || name == "target")?;
        Ok(scene)
    }

    /// Those of `flags` given in `matches`.
    fn given(matches: &ArgMatches, flags: impl Iterator<Item = &'static Flag>) -> SceneArgs {
        let given = flags
            .flat_map(|f| {
                let values = matches.get_many::<String>(f.name).into_iter().flatten();
                values.map(|v| (f.name, v.clone()))
            })
            .collect();
        SceneArgs { given }
    }

    fn apply_where(&self, scene: &mut Scene, wanted: impl Fn(&str) -> bool) -> Result<(), String> {
        for (name, value) in self.given.iter().filter(|(name, _)| wanted(name)) {
            let flag = flag(name)?;
            flag.apply(scene, value)
                .map_err(|e| format!("--{name}: {e}"))?;
        }
        Ok(())
    }
}

fn flag(name: &str) -> Result<&'static Flag, String> {
    demray::scene::flags::flag(name).ok_or_else(|| format!("--{name} is not a scene setting"))
}

impl FromArgMatches for SceneArgs {
    fn from_arg_matches(matches: &ArgMatches) -> Result<Self, clap::Error> {
        Ok(SceneArgs::given(matches, FLAGS.iter()))
    }

    fn update_from_arg_matches(&mut self, matches: &ArgMatches) -> Result<(), clap::Error> {
        *self = SceneArgs::from_arg_matches(matches)?;
        Ok(())
    }
}

impl clap::Args for SceneArgs {
    fn augment_args(command: Command) -> Command {
        FLAGS.iter().fold(command, |command, flag| {
            command.arg(
                scene_arg(flag)
                    .help_heading("Scene (each overrides the scene file's or the DEM's default)"),
            )
        })
    }

    fn augment_args_for_update(command: Command) -> Command {
        SceneArgs::augment_args(command)
    }
}

/// The clap argument of a scene flag: its help, the scene's default, its checks.
fn scene_arg(flag: &'static Flag) -> Arg {
    // Defaults are the scene's, shown from it rather than written twice.
    let default = flag.value_in(&Scene::default());
    let help = match default {
        Some(value) if !flag.help.contains("default") => {
            format!("{} (default: {value})", flag.help)
        }
        _ => flag.help.to_owned(),
    };
    let mut arg = Arg::new(flag.name)
        .long(flag.name)
        .value_name(flag.value_name)
        .help(help)
        .allow_hyphen_values(true);
    arg = if flag.choices.is_empty() {
        // Checked as it is parsed, so a bad value is reported by clap with its flag.
        arg.value_parser(move |value: &str| {
            flag.apply(&mut Scene::default(), value)
                .map(|()| value.to_owned())
        })
    } else {
        arg.value_parser(PossibleValuesParser::new(flag.choices))
    };
    if flag.switch {
        arg = arg
            .num_args(0..=1)
            .require_equals(true)
            .default_missing_value("true");
    }
    if flag.repeated {
        arg = arg.action(ArgAction::Append);
    }
    if let Some(other) = flag.conflicts_with {
        arg = arg.conflicts_with(other);
    }
    arg
}

/// What `demray hillshade` draws over its map, from the same entries of the scene's table
/// ([`MAP_FLAGS`]) that `demray render` takes: the plate, the overlays, contours and labels.
#[derive(Debug, Clone, Default)]
pub struct MapArgs {
    scene: SceneArgs,
}

impl MapArgs {
    /// The default scene with the flags given: what it draws over a still.
    pub fn scene(&self) -> Result<Scene, String> {
        let mut scene = Scene::default();
        self.scene.apply(&mut scene)?;
        Ok(scene)
    }
}

fn map_flags() -> impl Iterator<Item = &'static Flag> {
    FLAGS.iter().filter(|f| MAP_FLAGS.contains(&f.name))
}

impl FromArgMatches for MapArgs {
    fn from_arg_matches(matches: &ArgMatches) -> Result<Self, clap::Error> {
        Ok(MapArgs {
            scene: SceneArgs::given(matches, map_flags()),
        })
    }

    fn update_from_arg_matches(&mut self, matches: &ArgMatches) -> Result<(), clap::Error> {
        *self = MapArgs::from_arg_matches(matches)?;
        Ok(())
    }
}

impl clap::Args for MapArgs {
    fn augment_args(command: Command) -> Command {
        map_flags().fold(command, |command, flag| {
            command.arg(scene_arg(flag).help_heading("Drawn over the map"))
        })
    }

    fn augment_args_for_update(command: Command) -> Command {
        MapArgs::augment_args(command)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use demray::pipeline::shade::{Normals, Texture};
    use demray::pipeline::shadow::ShadowMethod;
    use demray::scene::Light;
    use demray::scene::flags::words;

    #[derive(Parser)]
    struct Wrapper {
        #[command(flatten)]
        scene: SceneArgs,
    }

    fn parse(words: &[String]) -> Result<SceneArgs, clap::Error> {
        let argv = std::iter::once("demray".to_owned()).chain(words.iter().cloned());
        Wrapper::try_parse_from(argv).map(|w| w.scene)
    }

    /// The round trip through clap itself (the table's own is a property test in the core).
    #[test]
    fn scenes_survive_the_real_command_line() {
        let mut every = Scene {
            size: [640, 361],
            eye: [-1.5e-7, 2.0, -3e6],
            target: [0.1, 0.2, 0.30000000000000004],
            f: 2.5,
            light: Light::Point {
                position: [-1.0, 2.0, 3.0],
            },
            light_colour: [0.1, 0.2, 0.3],
            light_intensity: 1.7,
            precision: 0.25,
            lod_error_px: 0.0,
            light_resolution: 4096,
            shadows: ShadowMethod::ShadowMap,
            normals: Normals::Flat,
            exaggeration: -2.0,
            show_voids: true,
            world_offset: [500_000.0, 4_000_000.0, 0.0],
            ..Scene::default()
        };
        every.material.texture = Texture::None;
        every.material.gloss = 3.25;
        for scene in [Scene::default(), every] {
            let mut back = Scene::default();
            parse(&words(&scene)).unwrap().apply(&mut back).unwrap();
            assert_eq!(back, scene);
        }
    }

    #[test]
    fn clap_names_the_flag_of_a_bad_value_and_refuses_a_sun_and_a_light() {
        let err = parse(&["--eye=1,2".to_owned()]).unwrap_err().to_string();
        assert!(
            err.contains("--eye") && err.contains("expected x,y,z"),
            "{err}"
        );
        let err = parse(&["--shadows=soft".to_owned()])
            .unwrap_err()
            .to_string();
        assert!(err.contains("horizon"), "{err}");
        let both = ["--sun=1,2".to_owned(), "--light=1,2,3".to_owned()];
        assert!(parse(&both).is_err());
        // A switch alone means true, and can be turned off explicitly.
        let mut scene = Scene::default();
        parse(&["--show-voids".to_owned()])
            .unwrap()
            .apply(&mut scene)
            .unwrap();
        assert!(scene.show_voids);
        parse(&["--show-voids=false".to_owned()])
            .unwrap()
            .apply(&mut scene)
            .unwrap();
        assert!(!scene.show_voids);
    }
}
