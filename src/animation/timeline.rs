//! What an animation shows on each frame: keyframed scenes, an orbit of the eye and a moving
//! sun combined into one [`Scene`] per frame.
//!
//! Rules:
//! - Keyframes are scenes at increasing times (seconds). The eye and the target each follow
//!   a [`SmoothPath`] through them; the sun between two sun keyframes turns along the shorter
//!   arc of azimuth; every other setting goes through [`blend`] (numbers linearly, choices
//!   held until the next keyframe). All keyframes share one image size.
//! - An orbit turns the eye round the target's vertical, clockwise seen from above (as
//!   azimuths turn), at constant height and distance, at a constant rate over the animation.
//! - A sun motion replaces the keyframes' light: azimuth and altitude each linearly, or the
//!   sun's position by NOAA's formulas ([`crate::map::sun`]) at times evenly spread between
//!   two instants.
//! - Frames are spread evenly over the animation, the first at its start and the last at its
//!   end. An animation whose end looks like its start (an orbit by whole turns, nothing else
//!   moving) is a loop and leaves its end out: frame k then stands k / N of the way, so that
//!   playing it round repeats no frame.

use glam::DVec3;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::blend::{blend, lerp};
use super::spline::{SmoothPath, piece_index};
use crate::map::sun::solar_position;
use crate::scene::{Light, Scene};

/// A scene at a time in seconds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Keyframe {
    pub time: f64,
    pub scene: Scene,
}

/// How the sun moves over the animation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SunMotion {
    /// Azimuth and altitude in degrees, each linearly from `from` to `to` ([azimuth,
    /// altitude]); give the azimuths so that the way between them is the one meant (90 to
    /// 270 passes south, 90 to -90 north).
    Angles { from: [f64; 2], to: [f64; 2] },
    /// Where the sun stands, seen from `latitude`, `longitude` (degrees, east positive), at
    /// times evenly spread from Julian day `from` to `to` (UTC).
    Times {
        from: f64,
        to: f64,
        latitude: f64,
        longitude: f64,
    },
}

#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AnimationError {
    #[error("an animation needs at least two keyframes, got {0}")]
    TooFewKeyframes(usize),
    #[error(
        "keyframe {index}'s time {time} s does not come after the previous keyframe's {previous} s"
    )]
    TimesNotIncreasing {
        index: usize,
        time: f64,
        previous: f64,
    },
    #[error("keyframe {index}'s time is not a finite number")]
    TimeNotFinite { index: usize },
    #[error(
        "keyframe {index} is {size:?} pixels but keyframe 0 is {first:?}: all frames share one size"
    )]
    SizesDiffer {
        index: usize,
        size: [u32; 2],
        first: [u32; 2],
    },
    #[error("keyframe {index}'s eye or target is not finite")]
    PositionNotFinite { index: usize },
    #[error("the orbit's angle must be a finite number of degrees")]
    OrbitNotFinite,
    #[error("the sun's motion must be given by finite numbers")]
    SunNotFinite,
    #[error("the sun's time range runs backwards: it ends before it starts")]
    SunTimesBackwards,
    #[error("an animation needs at least one frame")]
    NoFrames,
}

/// A scene for every frame of an animation.
#[derive(Clone, Debug)]
pub struct Animation {
    keyframes: Vec<Keyframe>,
    /// The keyframes' times.
    times: Vec<f64>,
    /// Each keyframe's scene as JSON, for [`blend`].
    settings: Vec<Value>,
    /// The eye's and the target's paths (None for a single scene).
    paths: Option<(SmoothPath, SmoothPath)>,
    orbit_degrees: f64,
    sun: Option<SunMotion>,
    frames: usize,
}

impl Animation {
    /// `frames` frames of one scene, for an orbit or a sun motion to move.
    pub fn of_scene(scene: Scene, frames: usize) -> Result<Animation, AnimationError> {
        Animation::new(vec![Keyframe { time: 0.0, scene }], frames)
    }

    /// `frames` frames through two or more keyframes, from the first's time to the last's.
    pub fn through(keyframes: Vec<Keyframe>, frames: usize) -> Result<Animation, AnimationError> {
        if keyframes.len() < 2 {
            return Err(AnimationError::TooFewKeyframes(keyframes.len()));
        }
        Animation::new(keyframes, frames)
    }

    fn new(keyframes: Vec<Keyframe>, frames: usize) -> Result<Animation, AnimationError> {
        if frames == 0 {
            return Err(AnimationError::NoFrames);
        }
        let first_size = keyframes[0].scene.size;
        for (index, key) in keyframes.iter().enumerate() {
            if !key.time.is_finite() {
                return Err(AnimationError::TimeNotFinite { index });
            }
            if index > 0 && key.time <= keyframes[index - 1].time {
                return Err(AnimationError::TimesNotIncreasing {
                    index,
                    time: key.time,
                    previous: keyframes[index - 1].time,
                });
            }
            if key.scene.size != first_size {
                return Err(AnimationError::SizesDiffer {
                    index,
                    size: key.scene.size,
                    first: first_size,
                });
            }
            if !(key.scene.local_eye().is_finite() && key.scene.local_target().is_finite()) {
                return Err(AnimationError::PositionNotFinite { index });
            }
        }
        let settings = keyframes
            .iter()
            .map(|k| serde_json::to_value(&k.scene).expect("a scene is plain data"))
            .collect();
        let times: Vec<f64> = keyframes.iter().map(|k| k.time).collect();
        let paths = (keyframes.len() >= 2).then(|| {
            let path = |point: fn(&Scene) -> [f64; 3]| {
                let points: Vec<DVec3> = keyframes
                    .iter()
                    .map(|k| DVec3::from(point(&k.scene)))
                    .collect();
                SmoothPath::new(&times, &points)
            };
            (path(|s| s.eye), path(|s| s.target))
        });
        Ok(Animation {
            keyframes,
            times,
            settings,
            paths,
            orbit_degrees: 0.0,
            sun: None,
            frames,
        })
    }

    /// Turns the eye round the target by `degrees` over the animation (clockwise seen from
    /// above for positive degrees).
    pub fn with_orbit(mut self, degrees: f64) -> Result<Animation, AnimationError> {
        if !degrees.is_finite() {
            return Err(AnimationError::OrbitNotFinite);
        }
        self.orbit_degrees = degrees;
        Ok(self)
    }

    /// Moves the sun so, in place of the keyframes' light.
    pub fn with_sun(mut self, motion: SunMotion) -> Result<Animation, AnimationError> {
        let finite = match motion {
            SunMotion::Angles { from, to } => from.iter().chain(&to).all(|v| v.is_finite()),
            SunMotion::Times {
                from,
                to,
                latitude,
                longitude,
            } => [from, to, latitude, longitude]
                .iter()
                .all(|v| v.is_finite()),
        };
        if !finite {
            return Err(AnimationError::SunNotFinite);
        }
        if let SunMotion::Times { from, to, .. } = motion
            && to < from
        {
            return Err(AnimationError::SunTimesBackwards);
        }
        self.sun = Some(motion);
        Ok(self)
    }

    pub fn frame_count(&self) -> usize {
        self.frames
    }

    /// The image size every frame shares.
    pub fn size(&self) -> [u32; 2] {
        self.keyframes[0].scene.size
    }

    pub fn keyframes(&self) -> &[Keyframe] {
        &self.keyframes
    }

    /// True when the end looks like the start (an orbit by whole turns, nothing else
    /// moving), so that the frames leave the end out and play round without a repeat.
    pub fn is_loop(&self) -> bool {
        let sun_moves = match self.sun {
            None => false,
            Some(SunMotion::Angles { from, to }) => from != to,
            Some(SunMotion::Times { from, to, .. }) => from != to,
        };
        self.keyframes.len() == 1
            && !sun_moves
            && self.orbit_degrees != 0.0
            && self.orbit_degrees % 360.0 == 0.0
    }

    /// How far through the animation frame `k` stands, 0 to 1.
    pub fn fraction_at_frame(&self, k: usize) -> f64 {
        let n = self.frames;
        if self.is_loop() {
            k as f64 / n as f64
        } else if n == 1 {
            0.0
        } else {
            k as f64 / (n - 1) as f64
        }
    }

    /// The scene of frame `k` (0 to `frame_count() - 1`).
    pub fn scene_at_frame(&self, k: usize) -> Scene {
        self.scene_at(self.fraction_at_frame(k))
    }

    /// The scene `fraction` (0 to 1) of the way through the animation.
    pub fn scene_at(&self, fraction: f64) -> Scene {
        let fraction = fraction.clamp(0.0, 1.0);
        let mut scene = self.keyframed_scene(fraction);
        if let Some(sun) = self.sun {
            scene.light = sun_at(sun, fraction);
        }
        if self.orbit_degrees != 0.0 {
            let target = DVec3::from(scene.target);
            let offset = DVec3::from(scene.eye) - target;
            let (sin, cos) = (self.orbit_degrees * fraction).to_radians().sin_cos();
            // Clockwise seen from above: north turns toward east.
            let turned = DVec3::new(
                offset.x * cos + offset.y * sin,
                offset.y * cos - offset.x * sin,
                offset.z,
            );
            scene.eye = (target + turned).to_array();
        }
        scene
    }

    /// The keyframes' scene at `fraction` of the way from the first keyframe to the last.
    fn keyframed_scene(&self, fraction: f64) -> Scene {
        let Some((eye, target)) = &self.paths else {
            return self.keyframes[0].scene.clone();
        };
        let times = &self.times;
        let (first, last) = (times[0], times[times.len() - 1]);
        let time = lerp(first, last, fraction);
        let i = piece_index(times, time);
        let s = ((time - times[i]) / (times[i + 1] - times[i])).clamp(0.0, 1.0);
        let (a, b) = (&self.keyframes[i].scene, &self.keyframes[i + 1].scene);
        // Every setting's blend deserialises as a scene, since it keeps each value's type and
        // rounds whole numbers; the earlier keyframe stands in should a setting ever not.
        let mut scene: Scene =
            serde_json::from_value(blend(&self.settings[i], &self.settings[i + 1], s))
                .unwrap_or_else(|_| a.clone());
        scene.eye = eye.at(time).to_array();
        scene.target = target.at(time).to_array();
        if let (
            Light::Sun {
                azimuth: az0,
                altitude: alt0,
            },
            Light::Sun {
                azimuth: az1,
                altitude: alt1,
            },
        ) = (a.light, b.light)
        {
            scene.light = Light::Sun {
                azimuth: shorter_arc(az0, az1, s),
                altitude: lerp(alt0, alt1, s),
            };
        }
        scene
    }
}

/// From azimuth `a` at `s` = 0 to `b` at 1 the shorter way round (300 to 60 through north).
fn shorter_arc(a: f64, b: f64, s: f64) -> f64 {
    if s >= 1.0 {
        return b;
    }
    let turn = (b - a + 180.0).rem_euclid(360.0) - 180.0;
    if turn == 0.0 { a } else { a + turn * s }
}

fn sun_at(motion: SunMotion, fraction: f64) -> Light {
    match motion {
        SunMotion::Angles { from, to } => Light::Sun {
            azimuth: lerp(from[0], to[0], fraction),
            altitude: lerp(from[1], to[1], fraction),
        },
        SunMotion::Times {
            from,
            to,
            latitude,
            longitude,
        } => {
            let position = solar_position(lerp(from, to, fraction), latitude, longitude);
            Light::Sun {
                azimuth: position.azimuth,
                altitude: position.altitude,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::sun::julian_day;

    fn scene(eye: [f64; 3], azimuth: f64) -> Scene {
        Scene {
            size: [160, 90],
            eye,
            target: [0.0, 0.0, 100.0],
            light: Light::Sun {
                azimuth,
                altitude: 30.0,
            },
            ..Scene::default()
        }
    }

    fn keyframe(time: f64, scene: Scene) -> Keyframe {
        Keyframe { time, scene }
    }

    #[test]
    fn the_first_and_last_frames_are_the_first_and_last_keyframes() {
        let a = scene([0.0, -5000.0, 3000.0], 300.0);
        let mut b = scene([5000.0, 0.0, 3000.0], 60.0);
        b.f = 2.0;
        b.material.gloss = 40.0;
        let animation =
            Animation::through(vec![keyframe(0.0, a.clone()), keyframe(2.0, b.clone())], 9)
                .unwrap();
        assert_eq!(animation.scene_at_frame(0), a);
        let last = animation.scene_at_frame(8);
        assert_eq!((last.eye, last.f, last.material), (b.eye, b.f, b.material));
        let mid = animation.scene_at_frame(4);
        assert_eq!(mid.f, 1.5);
        assert_eq!(mid.material.gloss, 32.0);
        // 300 to 60 degrees turns through north, not through south.
        let Light::Sun { azimuth, .. } = mid.light else {
            panic!("a sun")
        };
        assert_eq!(azimuth, 360.0);
        assert_eq!(animation.scene_at_frame(8).light, b.light);
    }

    #[test]
    fn an_orbit_keeps_height_and_distance_and_loops_without_a_repeat() {
        let start = scene([0.0, -5000.0, 3000.0], 315.0);
        let animation = Animation::of_scene(start.clone(), 8)
            .unwrap()
            .with_orbit(360.0)
            .unwrap();
        assert!(animation.is_loop());
        let target = DVec3::from(start.target);
        let horizontal = |s: &Scene| (DVec3::from(s.eye) - target).truncate().length();
        for k in 0..8 {
            let s = animation.scene_at_frame(k);
            assert!((horizontal(&s) - 5000.0).abs() < 1e-9);
            assert_eq!(s.eye[2], 3000.0);
        }
        // A quarter of the way round, clockwise from the south: the eye stands to the west.
        let quarter = animation.scene_at_frame(2);
        assert!(
            (quarter.eye[0] + 5000.0).abs() < 1e-9 && quarter.eye[1].abs() < 1e-9,
            "{:?}",
            quarter.eye
        );
        assert_eq!(animation.scene_at_frame(0), start);
        let half_turn = Animation::of_scene(start, 8)
            .unwrap()
            .with_orbit(180.0)
            .unwrap();
        assert!(!half_turn.is_loop());
        assert!((half_turn.scene_at_frame(7).eye[1] - 5000.0).abs() < 1e-9);
    }

    #[test]
    fn a_day_moves_the_sun_from_east_to_west() {
        let day = SunMotion::Times {
            from: julian_day("2026-06-21T07:00+02:00").unwrap(),
            to: julian_day("2026-06-21T20:00+02:00").unwrap(),
            latitude: 42.5,
            longitude: 1.5,
        };
        let animation = Animation::of_scene(scene([0.0, -5000.0, 3000.0], 0.0), 14)
            .unwrap()
            .with_sun(day)
            .unwrap();
        let azimuths: Vec<f64> = (0..14)
            .map(|k| match animation.scene_at_frame(k).light {
                Light::Sun { azimuth, .. } => azimuth,
                Light::Point { .. } => panic!("a sun"),
            })
            .collect();
        assert!(azimuths[0] < 90.0 && azimuths[13] > 270.0, "{azimuths:?}");
        assert!(azimuths.windows(2).all(|a| a[0] < a[1]), "{azimuths:?}");
    }

    #[test]
    fn bad_keyframes_are_refused() {
        let s = scene([0.0, -5000.0, 3000.0], 0.0);
        assert_eq!(
            Animation::through(vec![keyframe(0.0, s.clone())], 4).unwrap_err(),
            AnimationError::TooFewKeyframes(1)
        );
        let backwards = vec![keyframe(1.0, s.clone()), keyframe(1.0, s.clone())];
        assert!(matches!(
            Animation::through(backwards, 4),
            Err(AnimationError::TimesNotIncreasing { index: 1, .. })
        ));
        let mut big = s.clone();
        big.size = [320, 180];
        assert!(matches!(
            Animation::through(vec![keyframe(0.0, s.clone()), keyframe(1.0, big)], 4),
            Err(AnimationError::SizesDiffer { index: 1, .. })
        ));
        let night_first = SunMotion::Times {
            from: 2.0,
            to: 1.0,
            latitude: 0.0,
            longitude: 0.0,
        };
        assert_eq!(
            Animation::of_scene(s, 4)
                .unwrap()
                .with_sun(night_first)
                .unwrap_err(),
            AnimationError::SunTimesBackwards
        );
    }
}
