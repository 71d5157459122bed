//! Where labels go so that none covers another: greedy placement in priority order. Each
//! label tries its positions in turn (beside its marker: right, upper right, lower right,
//! left, ..., as cartographers rank them; along a line: each place in turn) and takes the
//! first that stays on the image and clear of every label and marker already placed; a
//! label that fits nowhere is dropped.

/// An axis-aligned box on the image, in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    pub min: [f32; 2],
    pub max: [f32; 2],
}

impl Rect {
    /// The box of `size` whose top-left corner is `at`.
    pub fn at(at: [f32; 2], size: [f32; 2]) -> Rect {
        Rect {
            min: at,
            max: [at[0] + size[0], at[1] + size[1]],
        }
    }

    /// The box around a disc.
    pub fn around(centre: [f32; 2], radius: f32) -> Rect {
        Rect {
            min: [centre[0] - radius, centre[1] - radius],
            max: [centre[0] + radius, centre[1] + radius],
        }
    }

    /// The box bounding a `size` box centred on `centre` and turned by `angle` radians.
    pub fn turned(centre: [f32; 2], size: [f32; 2], angle: f32) -> Rect {
        let (s, c) = angle.sin_cos();
        let half = [
            0.5 * (size[0] * c.abs() + size[1] * s.abs()),
            0.5 * (size[0] * s.abs() + size[1] * c.abs()),
        ];
        Rect {
            min: [centre[0] - half[0], centre[1] - half[1]],
            max: [centre[0] + half[0], centre[1] + half[1]],
        }
    }

    pub fn overlaps(&self, other: &Rect) -> bool {
        self.min[0] < other.max[0]
            && other.min[0] < self.max[0]
            && self.min[1] < other.max[1]
            && other.min[1] < self.max[1]
    }
}

/// The labels and markers placed so far on an image.
pub struct Placement {
    size: [f32; 2],
    taken: Vec<Rect>,
}

/// The gap in pixels between a marker and its label.
const GAP: f32 = 3.0;

impl Placement {
    pub fn new(width: u32, height: u32) -> Placement {
        Placement {
            size: [width as f32, height as f32],
            taken: Vec::new(),
        }
    }

    /// Keeps `rect` clear of labels (a marker).
    pub fn reserve(&mut self, rect: Rect) {
        self.taken.push(rect);
    }

    /// Takes `rect` if it lies on the image and clear of everything taken.
    pub fn take(&mut self, rect: Rect) -> bool {
        let on_image = rect.min[0] >= 0.0
            && rect.min[1] >= 0.0
            && rect.max[0] <= self.size[0]
            && rect.max[1] <= self.size[1];
        let free = on_image && !self.taken.iter().any(|t| t.overlaps(&rect));
        if free {
            self.taken.push(rect);
        }
        free
    }

    /// The box a label of `size` takes beside a marker of `radius` at `anchor`: the first
    /// free one of its positions in order of preference, or None.
    pub fn beside(&mut self, anchor: [f32; 2], radius: f32, size: [f32; 2]) -> Option<Rect> {
        let [x, y] = anchor;
        let [w, h] = size;
        let r = radius + GAP;
        let diagonal = r * std::f32::consts::FRAC_1_SQRT_2;
        let corners = [
            [x + r, y - h / 2.0],
            [x + diagonal, y - diagonal - h],
            [x + diagonal, y + diagonal],
            [x - r - w, y - h / 2.0],
            [x - diagonal - w, y - diagonal - h],
            [x - diagonal - w, y + diagonal],
            [x - w / 2.0, y - r - h],
            [x - w / 2.0, y + r],
        ];
        corners
            .into_iter()
            .map(|corner| Rect::at(corner, size))
            .find(|rect| self.take(*rect))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crowded_labels_move_aside_or_are_dropped_but_never_overlap() {
        let mut placement = Placement::new(200, 100);
        // Twenty markers in a tight cluster, each with a label 40 x 12 pixels.
        let anchors: Vec<[f32; 2]> = (0..20)
            .map(|k| [60.0 + 7.0 * (k % 5) as f32, 35.0 + 8.0 * (k / 5) as f32])
            .collect();
        for a in &anchors {
            placement.reserve(Rect::around(*a, 2.0));
        }
        let placed: Vec<Rect> = anchors
            .iter()
            .filter_map(|a| placement.beside(*a, 2.0, [40.0, 12.0]))
            .collect();
        assert!(placed.len() >= 4, "{} placed", placed.len());
        assert!(
            placed.len() < 20,
            "all twenty placed in a cluster too tight for them"
        );
        for (i, a) in placed.iter().enumerate() {
            assert!(a.min[0] >= 0.0 && a.max[0] <= 200.0 && a.min[1] >= 0.0 && a.max[1] <= 100.0);
            for b in &placed[i + 1..] {
                assert!(!a.overlaps(b), "{a:?} covers {b:?}");
            }
            for m in &anchors {
                assert!(!a.overlaps(&Rect::around(*m, 2.0)), "{a:?} covers a marker");
            }
        }
    }

    #[test]
    fn a_lone_label_goes_to_the_right_of_its_marker() {
        let mut placement = Placement::new(200, 100);
        let rect = placement.beside([50.0, 50.0], 4.0, [30.0, 10.0]).unwrap();
        assert_eq!(rect.min, [57.0, 45.0]);
    }
}
