// Exact rays over the DEM's own samples through the maximum mipmap, in f32: toward the sun
// (`trace`: the walk of `MaxMipmap::walk` and the crossings of `SampleGrid::blocked_toward`)
// and from the eye (`meet`: the same walk to the nearest front face of the samples'
// triangles, as `SampleGrid::meet` without a footprint). Every position is taken relative to the ray's origin (whole samples first, then the
// origin's fraction), and the heights are stored less the highest sample, so that rounding
// stays far below a cell, and below a millimetre where the relief is a few hundred metres.

struct Grid {
    // Samples along a row and down a column.
    width: u32,
    height: u32,
    // Levels of the pyramid above the samples (nodes of 2 x 2 cells first), and rays.
    levels: u32,
    rays: u32,
    // The exaggeration the heights are read at (never negative here).
    scale: f32,
    // A ray passing within this many metres of the surface clears it.
    graze: f32,
    // Directions sampling the sun.
    directions: u32,
    // Padding of a node's box, in cells, as `BOX_PAD` of the CPU's walk, widened to f32.
    pad: f32,
    // Rays a row of the dispatch: invocations beyond the first row's take the next rows.
    row: u32,
    // Where the heights are: 0 in `heights`, else 1 + the first layer of their tiles.
    heights_at: u32,
    // 1 for rays from the eye (`meet`), 0 for rays toward the sun (`trace`).
    from_eye: u32,
    unused: u32,
}

// A level of the pyramid: its nodes across and down, and where its maxima are: from
// `offset` in `maxima` where `tiled` is 0, else in the tiles from layer `offset`.
struct Level {
    width: u32,
    height: u32,
    offset: u32,
    tiled: u32,
}

// A direction toward the sun per metre of ground: samples east (du), samples south (dv),
// metres up (rise).
struct Direction {
    du: f32,
    dv: f32,
    rise: f32,
    // `across`'s bisections (the first direction's only).
    bisections: f32,
}

// Where coarser cells may stand in for the samples along a ray from the eye, as
// `Footprint` of `SampleGrid::meet` has it: a pixel spans near + per_depth d metres at depth
// d, cells of 2^k samples may stand in from depth `depth_from[k]` on (k below `levels`),
// and `forward` is the line of sight per unit of a ray's (du, dv, rise).
struct Footprint {
    near: f32,
    per_depth: f32,
    max_error_px: f32,
    levels: u32,
    forward: vec4<f32>,
    depth_from: array<vec4<f32>, 8>,
}

// Where a ray first meets the surface: the distance along it (metres), the cell's column and
// row, and which of its triangles (0 for (i, j), (i, j + 1), (i + 1, j + 1), 1 for (i, j),
// (i + 1, j + 1), (i + 1, j), as the mesh numbers them), or `COARSE` where it met coarser
// cells (the distance alone counts); `i` is `MISSED` where none is met. A ray toward the
// sun reports only whether one is.
struct Hit {
    t: f32,
    i: u32,
    j: u32,
    half: u32,
}

// A ray's origin toward the sun: the sample (i, j) below it and its fraction (fu, fv) from
// there; for `trace` one bit per direction that leaves the face it starts on (the others are
// blocked by the face), for `across` the slope of the lowest ray that does.
struct Start {
    i: u32,
    j: u32,
    fu: f32,
    fv: f32,
    facing: u32,
    floor: f32,
}

@group(0) @binding(0) var<uniform> grid: Grid;
@group(0) @binding(1) var<uniform> levels: array<Level, 32>;
@group(0) @binding(2) var<uniform> directions: array<Direction, 16>;
@group(0) @binding(3) var<storage, read> heights: array<f32>;
@group(0) @binding(4) var<storage, read> maxima: array<f32>;
@group(0) @binding(5) var<storage, read> starts: array<Start>;
@group(0) @binding(6) var<storage, read_write> clear: array<u32>;
// Grids too large for one storage binding, cut into TILE x TILE layers, row by row.
@group(0) @binding(7) var tiles: texture_2d_array<f32>;
@group(0) @binding(8) var<storage, read> eye_rays: array<Ray>;
@group(0) @binding(9) var<storage, read_write> hits: array<Hit>;
@group(0) @binding(10) var<uniform> footprint: Footprint;
// `across`'s answers: the horizon's slope in the sun's vertical plane, and the rays traced.
@group(0) @binding(11) var<storage, read_write> horizons: array<vec2<f32>>;

// A tile's side (`TILE` of `shadow_rays.rs`).
const TILE: u32 = 2048u;

const INFINITY: f32 = 3.4e38;
const MISSED: u32 = 0xffffffffu;
// A hit's `half` where a ray from the eye met coarser cells, and where a block's cells
// are too coarse for the ray's pixel (`Visit::Finer`).
const COARSE: u32 = 2u;
const FINER: u32 = 3u;
// How far outside a triangle (in its barycentric coordinates) a ray from the eye still
// meets it, for each sample it has come from its origin: f32's rounding there, so that no
// ray slips between two triangles (the CPU then finds the point in f64).
const EDGE_PER_SAMPLE: f32 = 1e-6;
// Deep enough for a walk through 17 levels (`MOST_LEVELS` of `shadow_rays.rs`): a node's
// children the ray passes are at most three, the nearest walked at once, so a walk keeps at
// most two siblings a level waiting, and the root.
const STACK: u32 = 36u;

// One ray: its origin's sample (i, j) and its fraction (fu, fv) from there, its height (less
// the highest sample), its direction per metre along it (toward the sun, per metre of
// ground) in samples east, samples south and metres up, and the farthest parameter that
// matters. A ray from the eye comes as it is (`eye_rays`).
struct Ray {
    i: i32,
    j: i32,
    fu: f32,
    fv: f32,
    z0: f32,
    du: f32,
    dv: f32,
    rise: f32,
    reach: f32,
}

struct Node {
    level: u32,
    i: u32,
    j: u32,
    s_in: f32,
    s_out: f32,
}

// Sample (x, y) of a grid `width` wide kept in the tiles from layer `first`.
fn tiled(first: u32, width: u32, x: u32, y: u32) -> f32 {
    let across = (width + TILE - 1u) / TILE;
    let layer = first + (y / TILE) * across + x / TILE;
    return textureLoad(tiles, vec2(x % TILE, y % TILE), layer, 0).r;
}

fn at(c: i32, r: i32) -> f32 {
    if grid.heights_at != 0u {
        return tiled(grid.heights_at - 1u, grid.width, u32(c), u32(r)) * grid.scale;
    }
    return heights[u32(r) * grid.width + u32(c)] * grid.scale;
}

fn node_max(level: Level, i: u32, j: u32) -> f32 {
    if level.tiled != 0u {
        return tiled(level.offset, level.width, i, j);
    }
    return maxima[level.offset + j * level.width + i];
}

// Sample line k along u, less the ray's origin.
fn from_u(ray: Ray, k: i32) -> f32 {
    return f32(k - ray.i) - ray.fu;
}

fn from_v(ray: Ray, k: i32) -> f32 {
    return f32(k - ray.j) - ray.fv;
}

// The height of the two triangles between sample columns `cols` and rows `rows` at fraction
// (fu, fv) of the cell, split along its diagonal from the first corner to the last
// (`cell_height`).
fn cell_height(cols: vec2<i32>, rows: vec2<i32>, fu: f32, fv: f32) -> f32 {
    let a = at(cols.x, rows.x);
    let c = at(cols.y, rows.y);
    if fv >= fu {
        let d = at(cols.x, rows.y);
        return a + fv * (d - a) + fu * (c - d);
    }
    let b = at(cols.y, rows.x);
    return a + fu * (b - a) + fv * (c - b);
}

// The parameter at which a track from 0 moving `rate` a unit reaches `to` (`beyond`).
fn beyond(lo: f32, hi: f32, rate: f32) -> f32 {
    if rate > 0.0 {
        return hi / rate;
    }
    if rate < 0.0 {
        return lo / rate;
    }
    return INFINITY;
}

// The ray's parameters inside the padded slab [lo, hi] (relative to the origin) along an
// axis it moves `d` along; empty (x > y) where it misses.
fn slab(lo: f32, hi: f32, d: f32) -> vec2<f32> {
    let l = lo - grid.pad;
    let h = hi + grid.pad;
    if d == 0.0 {
        if l <= 0.0 && 0.0 <= h {
            return vec2(-INFINITY, INFINITY);
        }
        return vec2(INFINITY, -INFINITY);
    }
    let a = l / d;
    let b = h / d;
    return vec2(min(a, b), max(a, b));
}

// Samples `cols` x `rows` a node spans (inclusive).
fn spans(level: u32, i: u32, j: u32) -> vec4<u32> {
    let span = 2u << level;
    return vec4(
        i * span,
        min((i + 1u) * span, grid.width - 1u),
        j * span,
        min((j + 1u) * span, grid.height - 1u),
    );
}

fn interval(ray: Ray, box: vec4<u32>) -> vec2<f32> {
    let a = slab(from_u(ray, i32(box.x)), from_u(ray, i32(box.y)), ray.du);
    let b = slab(from_v(ray, i32(box.z)), from_v(ray, i32(box.w)), ray.dv);
    return vec2(max(max(a.x, b.x), 0.0), min(min(a.y, b.y), ray.reach));
}

// Along one axis, the ranges of the parameter over a node's lower and upper halves either
// side of `mid` (relative to the origin), padded as a box is (`halves`); the upper is
// empty where the grid ends at the midline, the lower then taking the whole node.
fn halves(mid: f32, d: f32, upper: bool) -> vec4<f32> {
    let empty = vec2(INFINITY, -INFINITY);
    let whole = vec2(-INFINITY, INFINITY);
    if !upper {
        return vec4(whole, empty);
    }
    let below = mid + grid.pad;
    let above = mid - grid.pad;
    if d == 0.0 {
        return vec4(select(empty, whole, 0.0 <= below), select(empty, whole, 0.0 >= above));
    }
    let to_below = below / d;
    let to_above = above / d;
    if d > 0.0 {
        return vec4(-INFINITY, to_below, to_above, INFINITY);
    }
    return vec4(to_below, INFINITY, -INFINITY, to_above);
}

fn counts(ray: Ray, s: f32, s_in: f32, s_out: f32) -> bool {
    return s > 0.0 && s <= ray.reach && s >= s_in && s <= s_out;
}

fn above(ray: Ray, s: f32, z: f32) -> bool {
    return z > ray.z0 + s * ray.rise + grid.graze;
}

// The first sample of the cell `f` samples on from sample `origin`, clamped to `lo..=hi`.
fn cell_from(origin: i32, f: f32, lo: i32, hi: i32) -> i32 {
    return clamp(origin + i32(floor(f)), lo, hi);
}

// From `a` to `b` by the fraction `t`, clamped to the segment between them.
fn between(a: f32, b: f32, t: f32) -> f32 {
    return a + clamp(t, 0.0, 1.0) * (b - a);
}

// Whether the ray meets the surface at a line crossing inside a finest block (`blocked_in`).
fn blocked_in(ray: Ray, box: vec4<u32>, s_in: f32, s_out: f32) -> bool {
    if ray.du != 0.0 {
        for (var k = i32(box.x); k <= i32(box.y); k++) {
            let s = from_u(ray, k) / ray.du;
            if counts(ray, s, s_in, s_out) {
                let f = ray.fv + s * ray.dv;
                let j = cell_from(ray.j, f, 0, i32(grid.height) - 2);
                if above(ray, s, between(at(k, j), at(k, j + 1), f - f32(j - ray.j))) {
                    return true;
                }
            }
        }
    }
    if ray.dv != 0.0 {
        for (var k = i32(box.z); k <= i32(box.w); k++) {
            let s = from_v(ray, k) / ray.dv;
            if counts(ray, s, s_in, s_out) {
                let f = ray.fu + s * ray.du;
                let i = cell_from(ray.i, f, 0, i32(grid.width) - 2);
                if above(ray, s, between(at(i, k), at(i + 1, k), f - f32(i - ray.i))) {
                    return true;
                }
            }
        }
    }
    let rate = ray.du - ray.dv;
    if rate != 0.0 {
        let w = i32(grid.width);
        let h = i32(grid.height);
        for (var k = i32(box.x) - i32(box.w); k <= i32(box.y) - i32(box.z); k++) {
            // The diagonal u - v = k, less the origin's u - v.
            let s = (f32(k - (ray.i - ray.j)) - (ray.fu - ray.fv)) / rate;
            let lo = max(k, 0);
            let hi = min(w - 2, h - 2 + k);
            if counts(ray, s, s_in, s_out) && lo <= hi {
                let f = ray.fu + s * ray.du;
                let i = cell_from(ray.i, f, lo, hi);
                let z = between(at(i, i - k), at(i + 1, i - k + 1), f - f32(i - ray.i));
                if above(ray, s, z) {
                    return true;
                }
            }
        }
    }
    return false;
}

// Where triangle (a, b, c), counter-clockwise seen from above with v down (each relative
// to the ray's origin), is met from its front by the ray, within `edge` outside it; INFINITY
// where it is not (Moller and Trumbore, as `ray_triangle`).
fn triangle(ray: Ray, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>, edge: f32) -> f32 {
    let dir = vec3(ray.du, ray.dv, ray.rise);
    let e1 = b - a;
    let e2 = c - a;
    let p = cross(dir, e2);
    let det = dot(e1, p);
    if !(det > 0.0) {
        return INFINITY;
    }
    let s = -a;
    let u = dot(s, p) / det;
    let q = cross(s, e1);
    let v = dot(dir, q) / det;
    if u < -edge || v < -edge || u + v > 1.0 + edge {
        return INFINITY;
    }
    let t = dot(e2, q) / det;
    return select(INFINITY, t, t > 0.0);
}

// Sample (c, r) relative to the ray's origin: samples east and south, metres up.
fn corner(ray: Ray, c: i32, r: i32) -> vec3<f32> {
    return vec3(from_u(ray, c), from_v(ray, r), at(c, r) - ray.z0);
}

// The sample lines across `lo..=hi` every `step`-th, the last cut short, and how many (in
// w): a block spans at most two steps (`block_lines`).
fn block_lines(lo: u32, hi: u32, step: u32) -> vec4<i32> {
    let mid = lo + step;
    if mid < hi {
        return vec4(i32(lo), i32(mid), i32(hi), 3);
    }
    return vec4(i32(lo), i32(hi), i32(hi), 2);
}

// The first and last lines of the cell of `lines` that position `f` (samples from the
// ray's origin `origin` + `fraction`) falls in, clamped to the block (`block_height`).
fn cell_of(lines: vec4<i32>, origin: i32, fraction: f32, f: f32) -> vec2<i32> {
    let along = f32(origin - lines.x) + fraction + f;
    let second = lines.w == 3 && along >= f32(lines.y - lines.x);
    return select(vec2(lines.x, lines.y), vec2(lines.y, lines.z), second);
}

// The height at parameter `s` of the ray of the cells of a block cut along `cols` and
// `rows`, each split along its diagonal (`SampleGrid::block_height`).
fn block_height(ray: Ray, cols: vec4<i32>, rows: vec4<i32>, s: f32) -> f32 {
    let cu = cell_of(cols, ray.i, ray.fu, s * ray.du);
    let cv = cell_of(rows, ray.j, ray.fv, s * ray.dv);
    let fu = clamp((s * ray.du - from_u(ray, cu.x)) / f32(max(cu.y - cu.x, 1)), 0.0, 1.0);
    let fv = clamp((s * ray.dv - from_v(ray, cv.x)) / f32(max(cv.y - cv.x, 1)), 0.0, 1.0);
    return cell_height(cu, cv, fu, fv);
}

// The metres along the line of sight per metre along the ray (none behind the eye).
fn cosine(ray: Ray) -> f32 {
    return dot(vec3(ray.du, ray.dv, ray.rise), footprint.forward.xyz);
}

// The metres the error allowed spans at distance `t` along the ray: how far coarser cells
// may cut a peak off (`Footprint::allowance`).
fn allowance(ray: Ray, t: f32) -> f32 {
    return (footprint.near + footprint.per_depth * t * max(cosine(ray), 0.0)) * footprint.max_error_px;
}

// Whether a node of `level` the ray enters at `s_in` is handed whole, its cells 2^level
// samples a side, rather than walked into: where the ray's pixel covers them (the
// footprint's `along`); always on the finest level.
fn handed(ray: Ray, level: u32, s_in: f32) -> bool {
    if level == 0u {
        return true;
    }
    let c = cosine(ray);
    return grid.from_eye != 0u && level < footprint.levels && c > 0.0
        && s_in * c >= footprint.depth_from[level / 4u][level % 4u];
}

// What a block handed to a ray from the eye holds (`SampleGrid::meet`'s visitor): the
// nearest front face of its cells, on the samples' own triangles (half 0 or 1) or on
// coarser cells (`COARSE`); `FINER` where a sample between its corners stands out of the
// error allowed; none. `last_step` is the step of the last block that was met.
fn visit(ray: Ray, box: vec4<u32>, step: u32, highest: f32, s_in: f32, last_step: ptr<function, u32>) -> Hit {
    let missed = Hit(INFINITY, MISSED, 0u, 0u);
    let cols = block_lines(box.x, box.y, step);
    let rows = block_lines(box.z, box.w, step);
    if step > 1u {
        var corners = -INFINITY;
        for (var r = 0; r < rows.w; r++) {
            for (var c = 0; c < cols.w; c++) {
                corners = max(corners, at(cols[c], rows[r]));
            }
        }
        if highest - corners > allowance(ray, s_in) {
            return Hit(INFINITY, MISSED, 0u, FINER);
        }
    }
    // A ray that leaves cells of one size above them and enters cells of another below
    // their surface has met the step between the two, a skirt, so that no ray slips
    // through.
    if *last_step != 0u && *last_step != step && ray.z0 + s_in * ray.rise < block_height(ray, cols, rows, s_in) {
        return Hit(s_in, 0u, 0u, COARSE);
    }
    *last_step = step;
    var nearest = missed;
    let travelled = s_in * max(abs(ray.du), abs(ray.dv)) + 2.0;
    let edge = EDGE_PER_SAMPLE * travelled;
    let kind = select(COARSE, 0u, step == 1u);
    for (var r = 0; r + 1 < rows.w; r++) {
        for (var c = 0; c + 1 < cols.w; c++) {
            let a = corner(ray, cols[c], rows[r]);
            let b = corner(ray, cols[c + 1], rows[r]);
            let cc = corner(ray, cols[c + 1], rows[r + 1]);
            let d = corner(ray, cols[c], rows[r + 1]);
            // v runs south: each triangle's corners in the opposite order to the mesh's.
            let lower = triangle(ray, a, cc, d, edge);
            if lower < nearest.t {
                nearest = Hit(lower, u32(cols[c]), u32(rows[r]), kind);
            }
            let upper = triangle(ray, a, b, cc, edge);
            if upper < nearest.t {
                nearest = Hit(upper, u32(cols[c]), u32(rows[r]), select(COARSE, 1u, step == 1u));
            }
        }
    }
    return nearest;
}

// The pyramid's walk: nodes nearest the origin first, each skipped where the ray clears its
// highest sample, up to the first block handed whole that holds a hit (toward the sun,
// `blocked_in`; from the eye, `visit`): nearest first, it holds the nearest.
fn walk(ray: Ray) -> Hit {
    let missed = Hit(INFINITY, MISSED, 0u, 0u);
    var stack: array<Node, STACK>;
    let top = grid.levels - 1u;
    let first = interval(ray, spans(top, 0u, 0u));
    if first.x > first.y {
        return missed;
    }
    stack[0] = Node(top, 0u, 0u, first.x, first.y);
    var depth = 1u;
    var last_step = 0u;
    while depth > 0u {
        depth -= 1u;
        let node = stack[depth];
        let level = levels[node.level];
        let highest = node_max(level, node.i, node.j) * grid.scale;
        let lowest = ray.z0 + min(node.s_in * ray.rise, node.s_out * ray.rise);
        if highest <= lowest + grid.graze {
            continue;
        }
        let box = spans(node.level, node.i, node.j);
        if handed(ray, node.level, node.s_in) {
            if grid.from_eye == 0u {
                if blocked_in(ray, box, node.s_in, node.s_out) {
                    return Hit(0.0, 0u, 0u, 0u);
                }
                continue;
            }
            let hit = visit(ray, box, 1u << node.level, highest, node.s_in, &last_step);
            if hit.i != MISSED {
                return hit;
            }
            if hit.half != FINER || node.level == 0u {
                continue;
            }
        }
        // The children the ray passes, the farthest pushed first so that the nearest is
        // walked first.
        let below = levels[node.level - 1u];
        let half = 1u << node.level;
        let along_u = halves(
            from_u(ray, i32(box.x + half)),
            ray.du,
            2u * node.i + 1u < below.width,
        );
        let along_v = halves(
            from_v(ray, i32(box.z + half)),
            ray.dv,
            2u * node.j + 1u < below.height,
        );
        // The half nearest the origin along an axis: the upper where the ray moves down it.
        let near_u = select(0u, 1u, ray.du < 0.0);
        let near_v = select(0u, 1u, ray.dv < 0.0);
        for (var b = 0u; b < 2u; b++) {
            // The farther half along v first.
            let dj = select(near_v, 1u - near_v, b == 0u);
            let v_range = select(along_v.xy, along_v.zw, dj == 1u);
            for (var a = 0u; a < 2u; a++) {
                let di = select(near_u, 1u - near_u, a == 0u);
                let u_range = select(along_u.xy, along_u.zw, di == 1u);
                let c_in = max(max(node.s_in, u_range.x), v_range.x);
                let c_out = min(min(node.s_out, u_range.y), v_range.y);
                let clears = highest <= ray.z0 + min(c_in * ray.rise, c_out * ray.rise) + grid.graze;
                if c_in <= c_out && !clears && depth < STACK {
                    stack[depth] = Node(node.level - 1u, 2u * node.i + di, 2u * node.j + dj, c_in, c_out);
                    depth += 1u;
                }
            }
        }
    }
    return missed;
}

// The ray from `start`, on the surface at height `z0`, toward a direction per metre of
// ground (du, dv, rise), up to where it leaves the grid or climbs above every sample.
fn toward(start: Start, z0: f32, du: f32, dv: f32, rise: f32) -> Ray {
    let i = i32(start.i);
    let j = i32(start.j);
    // How far the grid reaches from the origin along each axis.
    let to_west = -(f32(i) + start.fu);
    let to_east = f32(i32(grid.width) - 1 - i) - start.fu;
    let to_north = -(f32(j) + start.fv);
    let to_south = f32(i32(grid.height) - 1 - j) - start.fv;
    var reach = min(beyond(to_west, to_east, du), beyond(to_north, to_south, dv));
    // Above the highest sample, stored as 0, nothing is met.
    if rise > 0.0 {
        reach = min(reach, -z0 / rise);
    }
    return Ray(i, j, start.fu, start.fv, z0, du, dv, rise, reach);
}

// The surface's height under a ray's origin.
fn start_height(start: Start) -> f32 {
    let i = i32(start.i);
    let j = i32(start.j);
    return cell_height(vec2(i, i + 1), vec2(j, j + 1), clamp(start.fu, 0.0, 1.0), clamp(start.fv, 0.0, 1.0));
}

@compute @workgroup_size(64)
fn trace(@builtin(global_invocation_id) id: vec3<u32>) {
    let index = id.y * grid.row + id.x;
    if index >= grid.rays {
        return;
    }
    let start = starts[index];
    let z0 = start_height(start);
    var seen = 0u;
    for (var d = 0u; d < grid.directions; d++) {
        if (start.facing & (1u << d)) == 0u {
            continue;
        }
        let dir = directions[d];
        if walk(toward(start, z0, dir.du, dir.dv, dir.rise)).i == MISSED {
            seen |= 1u << d;
        }
    }
    clear[index] = seen;
}

// The horizon across the sun's disc in its vertical plane, by bisection between the lowest
// ray that leaves the face (`floor`) and the disc's highest (`Decision::across_samples`):
// `directions[0]` holds the plane's direction per metre of ground (du, dv), the highest
// ray's slope and the bisections.
@compute @workgroup_size(64)
fn across(@builtin(global_invocation_id) id: vec3<u32>) {
    let index = id.y * grid.row + id.x;
    if index >= grid.rays {
        return;
    }
    let start = starts[index];
    let z0 = start_height(start);
    let plane = directions[0];
    let top = plane.rise;
    let blocked = walk(toward(start, z0, plane.du, plane.dv, start.floor)).i != MISSED;
    if !blocked {
        horizons[index] = vec2(start.floor, 1.0);
        return;
    }
    if walk(toward(start, z0, plane.du, plane.dv, top)).i != MISSED {
        horizons[index] = vec2(top, 2.0);
        return;
    }
    var lo = start.floor;
    var hi = top;
    let bisections = u32(plane.bisections);
    for (var k = 0u; k < bisections; k++) {
        let mid = 0.5 * (lo + hi);
        if walk(toward(start, z0, plane.du, plane.dv, mid)).i != MISSED {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    horizons[index] = vec2(0.5 * (lo + hi), f32(2u + bisections));
}

@compute @workgroup_size(64)
fn meet(@builtin(global_invocation_id) id: vec3<u32>) {
    let index = id.y * grid.row + id.x;
    if index >= grid.rays {
        return;
    }
    hits[index] = walk(eye_rays[index]);
}
