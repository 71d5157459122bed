//! The smooth path that the eye and the target each follow through their keyframes: a
//! centripetal Catmull-Rom curve gives its shape, and a monotone cubic walks it in time.
//!
//! **Shape.** A Catmull-Rom curve passes through every keyframe, and each piece depends on the
//! four keyframes around it only, so moving one keyframe changes the path near it and nowhere
//! else. Its knots are spaced by the square root of the distance between keyframes (the
//! *centripetal* parameterisation; Yuksel, Schaefer and Keyser, "Parameterization and
//! applications of Catmull-Rom curves", 2011): that is the one spacing under which no piece
//! forms a cusp or a loop, and each piece stays close to the straight line between its
//! keyframes, where uniform knots overshoot and loop when keyframes are unevenly spaced.
//! Evaluation is Barry and Goldman's pyramid of linear interpolations.
//!
//! **Timing.** The curve's parameter runs with the square root of distance, not with time.
//! Mapping each piece linearly from its keyframes' times onto its knots would change the
//! speed at every keyframe whose two pieces have different ratios of knot span to duration:
//! a jerk. Instead the keyframes' knots are interpolated against their times by a monotone
//! cubic (Fritsch and Carlson's conditions, with the weighted harmonic slopes of Fritsch and
//! Butland): it reaches each keyframe's knot at that keyframe's time with one slope shared by
//! both pieces, and its slope is positive, so the path never stops or runs backwards. The
//! curve is C1 in its parameter and the map C1 in time, so the motion's velocity is
//! continuous through every keyframe (its acceleration may change there).
//!
//! **Ends.** The first and last pieces need a point beyond the first and last keyframe; each
//! is the mirror of the neighbouring keyframe through the end (2 P0 - P1), so the path leaves
//! the first keyframe heading straight for the second and reaches the last from the one
//! before, bending no more than its neighbours ask. The time map's end slopes are the rates
//! of its end pieces. Nothing comes before the first frame or after the last, so there is no
//! velocity to match there.
//!
//! Keyframes at the same place (a target held still while the eye moves) get a tiny knot
//! span instead of none, so that no division is by zero: the path then rests on that point
//! between the two keyframes, easing into and out of the rest.

use glam::DVec3;

/// A smooth path through points reached at increasing times.
#[derive(Clone, Debug)]
pub struct SmoothPath {
    /// The keyframes' points with a mirrored point before the first and after the last.
    points: Vec<DVec3>,
    /// The centripetal knot of each of `points`.
    knots: Vec<f64>,
    /// The keyframes' times.
    times: Vec<f64>,
    /// From a time to the curve's parameter.
    timing: MonotoneCubic,
}

/// The knot span given to two keyframes at the same place, relative to the largest span.
const COINCIDENT_SPAN: f64 = 1e-9;

impl SmoothPath {
    /// The path through `points[i]` at `times[i]`. Needs two or more points, as many times,
    /// every value finite and the times strictly increasing.
    pub fn new(times: &[f64], points: &[DVec3]) -> SmoothPath {
        debug_assert!(points.len() >= 2 && times.len() == points.len());
        debug_assert!(times.windows(2).all(|t| t[0] < t[1]));
        let n = points.len();
        let mut padded = Vec::with_capacity(n + 2);
        padded.push(2.0 * points[0] - points[1]);
        padded.extend_from_slice(points);
        padded.push(2.0 * points[n - 1] - points[n - 2]);

        let spans: Vec<f64> = padded
            .windows(2)
            .map(|p| p[0].distance(p[1]).sqrt())
            .collect();
        let largest = spans.iter().copied().fold(0.0, f64::max);
        let least = if largest > 0.0 {
            largest * COINCIDENT_SPAN
        } else {
            1.0
        };
        let mut knots = Vec::with_capacity(n + 2);
        knots.push(0.0);
        for span in spans {
            knots.push(knots[knots.len() - 1] + span.max(least));
        }
        let timing = MonotoneCubic::new(times, &knots[1..=n]);
        SmoothPath {
            points: padded,
            knots,
            times: times.to_vec(),
            timing,
        }
    }

    /// The point at `time`, held at the ends outside the keyframes' times. A keyframe's
    /// time gives exactly its point.
    pub fn at(&self, time: f64) -> DVec3 {
        let piece = piece_index(&self.times, time);
        let (p, k) = (
            &self.points[piece..piece + 4],
            &self.knots[piece..piece + 4],
        );
        let u = self.timing.at(time).clamp(k[1], k[2]);
        if u == k[1] {
            return p[1];
        }
        if u == k[2] {
            return p[2];
        }
        // Barry and Goldman: three linear interpolations, two, then one. Each is written as
        // a + (b - a) w, which is exact when a and b are the same point.
        let lerp = |a: DVec3, b: DVec3, ka: f64, kb: f64| a + (b - a) * ((u - ka) / (kb - ka));
        let a1 = lerp(p[0], p[1], k[0], k[1]);
        let a2 = lerp(p[1], p[2], k[1], k[2]);
        let a3 = lerp(p[2], p[3], k[2], k[3]);
        let b1 = lerp(a1, a2, k[0], k[2]);
        let b2 = lerp(a2, a3, k[1], k[3]);
        lerp(b1, b2, k[1], k[2])
    }
}

/// The piece of `times` that `time` falls in: i where times[i] <= time < times[i + 1], the
/// first or last piece outside them.
pub(super) fn piece_index(times: &[f64], time: f64) -> usize {
    times
        .partition_point(|&t| t <= time)
        .saturating_sub(1)
        .min(times.len() - 2)
}

/// A monotone piecewise-cubic Hermite interpolant of increasing values at increasing points.
#[derive(Clone, Debug)]
struct MonotoneCubic {
    xs: Vec<f64>,
    ys: Vec<f64>,
    slopes: Vec<f64>,
}

impl MonotoneCubic {
    fn new(xs: &[f64], ys: &[f64]) -> MonotoneCubic {
        let n = xs.len();
        let widths: Vec<f64> = xs.windows(2).map(|x| x[1] - x[0]).collect();
        let secants: Vec<f64> = ys
            .windows(2)
            .zip(&widths)
            .map(|(y, h)| (y[1] - y[0]) / h)
            .collect();
        let mut slopes = Vec::with_capacity(n);
        slopes.push(secants[0]);
        for i in 1..n - 1 {
            // The weighted harmonic mean of the two secants: never more than three times the
            // smaller one, which keeps every piece inside Fritsch and Carlson's region of
            // monotonicity, and positive since both secants are.
            let (h0, h1) = (widths[i - 1], widths[i]);
            let (w0, w1) = (2.0 * h1 + h0, h1 + 2.0 * h0);
            slopes.push((w0 + w1) / (w0 / secants[i - 1] + w1 / secants[i]));
        }
        slopes.push(secants[n - 2]);
        MonotoneCubic {
            xs: xs.to_vec(),
            ys: ys.to_vec(),
            slopes,
        }
    }

    fn at(&self, x: f64) -> f64 {
        let i = piece_index(&self.xs, x);
        let h = self.xs[i + 1] - self.xs[i];
        let s = ((x - self.xs[i]) / h).clamp(0.0, 1.0);
        let (s2, s3) = (s * s, s * s * s);
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        h00 * self.ys[i]
            + h10 * h * self.slopes[i]
            + h01 * self.ys[i + 1]
            + h11 * h * self.slopes[i + 1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn zigzag() -> (Vec<f64>, Vec<DVec3>) {
        // Unevenly spaced in space and in time, as hand-placed keyframes are.
        let times = vec![0.0, 1.0, 1.5, 4.0, 5.0];
        let points = vec![
            DVec3::new(0.0, 0.0, 100.0),
            DVec3::new(1000.0, 0.0, 120.0),
            DVec3::new(1100.0, 300.0, 150.0),
            DVec3::new(-2000.0, 5000.0, 900.0),
            DVec3::new(-2100.0, 5050.0, 900.0),
        ];
        (times, points)
    }

    fn velocity(path: &SmoothPath, t: f64, dt: f64) -> DVec3 {
        (path.at(t + dt) - path.at(t)) / dt
    }

    #[test]
    fn passes_through_every_keyframe_at_its_time() {
        let (times, points) = zigzag();
        let path = SmoothPath::new(&times, &points);
        for (t, p) in times.iter().zip(&points) {
            assert_eq!(path.at(*t), *p);
        }
        assert_eq!(path.at(-3.0), points[0], "held before the first keyframe");
        assert_eq!(path.at(9.0), points[4], "held after the last");
    }

    #[test]
    fn the_velocity_does_not_jump_at_a_keyframe() {
        let (times, points) = zigzag();
        let path = SmoothPath::new(&times, &points);
        let dt = 1e-6;
        for &t in &times[1..times.len() - 1] {
            let before = velocity(&path, t - dt, dt);
            let after = velocity(&path, t, dt);
            let speed = before.length().max(after.length());
            assert!(speed > 1.0, "the path does not stop at {t}");
            assert!(
                (before - after).length() < 1e-3 * speed,
                "at {t}: {before} then {after}"
            );
        }
    }

    #[test]
    fn two_keyframes_give_a_straight_line_at_constant_speed() {
        let a = DVec3::new(0.0, 0.0, 0.0);
        let b = DVec3::new(300.0, 400.0, 0.0);
        let path = SmoothPath::new(&[2.0, 4.0], &[a, b]);
        for i in 0..=10 {
            let t = 2.0 + 0.2 * i as f64;
            let want = a + (b - a) * (0.1 * i as f64);
            assert!((path.at(t) - want).length() < 1e-9, "{t}");
        }
    }

    #[test]
    fn the_path_never_runs_backwards_along_a_line() {
        // Keyframes on one line at very uneven times: a uniform timing would overshoot.
        let times = [0.0, 0.1, 5.0, 5.2];
        let points = [0.0, 10.0, 20.0, 1000.0].map(|x| DVec3::new(x, 0.0, 0.0));
        let path = SmoothPath::new(&times, &points);
        let mut last = path.at(0.0).x;
        for i in 1..=5200 {
            let x = path.at(i as f64 * 0.001).x;
            assert!(x >= last - 1e-9, "{x} after {last} at {}", i as f64 * 0.001);
            last = x;
        }
    }

    #[test]
    fn keyframes_at_one_place_hold_the_point_without_nan() {
        let p = DVec3::new(5.0, -7.0, 300.0);
        let still = SmoothPath::new(&[0.0, 1.0, 2.0], &[p, p, p]);
        for i in 0..=20 {
            assert_eq!(still.at(i as f64 * 0.1), p);
        }
        let q = DVec3::new(500.0, 0.0, 300.0);
        let rest = SmoothPath::new(&[0.0, 1.0, 2.0, 3.0], &[p, q, q, p]);
        for i in 0..=30 {
            let at = rest.at(i as f64 * 0.1);
            assert!(at.is_finite(), "{at}");
        }
        assert!(
            (rest.at(1.5) - q).length() < 1e-3,
            "rests at q: {}",
            rest.at(1.5)
        );
    }

    #[test]
    fn centripetal_knots_keep_a_sharp_turn_free_of_loops() {
        // A long leg then a short one at a right angle. Uniform knots give the corner the
        // long leg's speed, and the 100 m piece swings 740 m past the corner (a loop);
        // centripetal knots keep the path within 2 % of the long leg of its polygon.
        let times = [0.0, 1.0, 2.0, 3.0];
        let points = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(10_000.0, 0.0, 0.0),
            DVec3::new(10_000.0, 100.0, 0.0),
            DVec3::new(10_000.0, 200.0, 0.0),
        ];
        let path = SmoothPath::new(&times, &points);
        let (mut most_x, mut least_y) = (f64::MIN, f64::MAX);
        for i in 0..=300 {
            let p = path.at(i as f64 * 0.01);
            (most_x, least_y) = (most_x.max(p.x), least_y.min(p.y));
        }
        assert!(
            most_x <= 10_000.0 + 100.0 && least_y >= -200.0,
            "{most_x} {least_y}"
        );
    }
}
