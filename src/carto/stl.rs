//! The block as a binary STL (by `stl_io`), in millimetres, as slicers for 3-D printers take
//! it, written atomically ([`crate::support::output`]).

use std::path::Path;

use super::solid::Solid;
use crate::support::output::{WriteError, write_atomically};

/// Writes `solid`, closed, to `path`, replacing it only once the new file is whole.
pub fn write_stl(path: &Path, solid: &Solid) -> Result<(), WriteError> {
    let mesh = solid.closed();
    let vertex = |v: u32| {
        let [x, y, z] = mesh.positions[v as usize];
        stl_io::Vertex::new([x as f32, y as f32, z as f32])
    };
    let triangles = mesh.triangles.iter().map(|t| stl_io::Triangle {
        normal: stl_io::Normal::new(unit_normal(t.map(|v| mesh.positions[v as usize]))),
        vertices: t.map(vertex),
    });
    write_atomically(path, |out| {
        stl_io::write_stl(out, triangles).map_err(|e| e.to_string())
    })
}

/// The unit normal of triangle a b c, counter-clockwise seen from the side it points to.
pub(crate) fn unit_normal([a, b, c]: [[f64; 3]; 3]) -> [f32; 3] {
    let (u, v) = (
        [b[0] - a[0], b[1] - a[1], b[2] - a[2]],
        [c[0] - a[0], c[1] - a[1], c[2] - a[2]],
    );
    let n = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    let length = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    n.map(|x| (x / length) as f32)
}
