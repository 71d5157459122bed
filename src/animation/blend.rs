//! Every setting of a scene between two keyframes, through the scene's JSON form, so that a
//! setting added to the scene later interpolates without a line here: numbers linearly
//! (whole numbers rounded), arrays and objects member by member, and anything else (a
//! choice, a flag, a text, or two values of different shapes) holds the earlier keyframe's
//! value until the later keyframe's time.
//!
//! A setting equal in both keyframes is kept bit for bit, so that the renderer's caches see
//! an unchanged input and reuse the stages that depend on it.

use serde_json::Value;

/// `a` at `s` = 0 to `b` at `s` = 1.
pub fn blend(a: &Value, b: &Value, s: f64) -> Value {
    if a == b {
        return a.clone();
    }
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            blend_numbers(x, y, s).unwrap_or_else(|| step(a, b, s))
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            Value::Array(x.iter().zip(y).map(|(x, y)| blend(x, y, s)).collect())
        }
        (Value::Object(x), Value::Object(y)) if x.keys().eq(y.keys()) => Value::Object(
            x.iter()
                .zip(y.values())
                .map(|((key, x), y)| (key.clone(), blend(x, y, s)))
                .collect(),
        ),
        _ => step(a, b, s),
    }
}

/// The linear interpolation of two numbers, exact at both ends and for equal values.
pub fn lerp(a: f64, b: f64, s: f64) -> f64 {
    if a == b { a } else { (1.0 - s) * a + s * b }
}

fn blend_numbers(x: &serde_json::Number, y: &serde_json::Number, s: f64) -> Option<Value> {
    if let (Some(x), Some(y)) = (x.as_u64(), y.as_u64()) {
        return Some(Value::from(lerp(x as f64, y as f64, s).round() as u64));
    }
    if let (Some(x), Some(y)) = (x.as_i64(), y.as_i64()) {
        return Some(Value::from(lerp(x as f64, y as f64, s).round() as i64));
    }
    serde_json::Number::from_f64(lerp(x.as_f64()?, y.as_f64()?, s)).map(Value::Number)
}

fn step(a: &Value, b: &Value, s: f64) -> Value {
    if s < 1.0 { a.clone() } else { b.clone() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn numbers_interpolate_and_whole_numbers_stay_whole() {
        let a = json!({ "f": 1.0, "n": 2, "m": -4, "rgb": [0.0, 0.5, 1.0] });
        let b = json!({ "f": 3.0, "n": 5, "m": 4, "rgb": [1.0, 0.5, 0.0] });
        let mid = blend(&a, &b, 0.5);
        assert_eq!(
            mid,
            json!({ "f": 2.0, "n": 4, "m": 0, "rgb": [0.5, 0.5, 0.5] })
        );
        assert_eq!(blend(&a, &b, 0.0), a);
        assert_eq!(blend(&a, &b, 1.0), b);
    }

    #[test]
    fn choices_and_mismatched_shapes_step_at_the_later_keyframe() {
        let a = json!({ "shadows": "horizon", "light": { "sun": { "azimuth": 10.0 } } });
        let b = json!({ "shadows": "reference", "light": { "point": { "position": [0, 0, 0] } } });
        assert_eq!(blend(&a, &b, 0.99), a);
        assert_eq!(blend(&a, &b, 1.0), b);
        assert_eq!(blend(&json!([1, 2]), &json!([1, 2, 3]), 0.5), json!([1, 2]));
    }

    #[test]
    fn an_unchanged_number_is_kept_bit_for_bit() {
        let v = 0.1 + 0.2;
        for s in [0.1, 0.3, 0.7] {
            assert_eq!(lerp(v, v, s).to_bits(), v.to_bits());
        }
    }
}
