// The paper's z-buffers: every triangle drawn with its id (plus one: zero is "nothing"), the
// nearest kept by the depth test.

struct Camera {
    // Local-frame point minus `origin` to clip space, as the CPU's `View::clip` maps it.
    to_clip: mat4x4<f32>,
    origin: vec4<f32>,
    // The mesh's vertices along a row.
    cols: u32,
};

@group(0) @binding(0) var<uniform> camera: Camera;
// The mesh's vertices, three floats each, relative to the DEM's centre.
@group(0) @binding(1) var<storage, read> positions: array<f32>;

struct Corner {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) id: u32,
};

// Corner `k % 3` of triangle `k / 3`, as `Mesh::cell_triangles` numbers them: the two
// triangles of a cell, counter-clockwise seen from above.
@vertex
fn corner(@builtin(vertex_index) k: u32) -> Corner {
    let t = k / 3u;
    let cell = t / 2u;
    let a = (cell / (camera.cols - 1u)) * camera.cols + cell % (camera.cols - 1u);
    var cell_corners = array<u32, 6>(a, a + camera.cols, a + 1u + camera.cols, a, a + 1u + camera.cols, a + 1u);
    let v = cell_corners[(t % 2u) * 3u + k % 3u];
    // Subtracted before the matrix: both are metres from the DEM's centre, so the difference
    // keeps the f32 precision a distant eye would otherwise take from it.
    let p = vec3<f32>(positions[3u * v], positions[3u * v + 1u], positions[3u * v + 2u])
        - camera.origin.xyz;
    return Corner(camera.to_clip * vec4<f32>(p, 1.0), t + 1u);
}

// The id and the depth kept: the depth again as a colour, which (unlike a depth target) can
// be read back from part of a larger target.
struct Nearest {
    @location(0) id: u32,
    @location(1) depth: f32,
};

@fragment
fn id(corner: Corner) -> Nearest {
    return Nearest(corner.id, corner.clip.z);
}
