// Shading pixel by pixel: the lighting model of `shade.rs` (`Working::point`, `water`,
// `Incidence`, `widened_lobe`, `neighbours_cast_light`), in f32 as the CPU's is, so that the
// two back ends give the same colours to rounding; and the air of `atmosphere.rs` (its sky
// and `through_air`), which the CPU works in f64.

// `Atmosphere`'s terms and constants.
struct Air {
    // Sea-level aerosol extinction per metre; w the height of the ground looked at.
    mie: vec4<f32>,
    // Unit vector toward the sun; w the aerosols' asymmetry.
    sun: vec4<f32>,
    // The sunlight above the atmosphere, linear; w the sky's brightness.
    sunlight: vec4<f32>,
    // Sea-level Rayleigh extinction per metre; w its scale height.
    rayleigh: vec4<f32>,
    // The ozone layer's vertical depths; w its height.
    ozone: vec4<f32>,
    // The air's eye less the pixels' (whose points `Pixel::offset` gives); w its height.
    eye: vec4<f32>,
    // x the aerosols' scale height, y the earth's radius.
    heights: vec4<f32>,
}

struct Lighting {
    // Toward a sun (w = 0), or a point light's position less the eye's (w = 1).
    light: vec4<f32>,
    // The light's colour times its intensity, in the working space; w the gloss.
    light_colour: vec4<f32>,
    // The material's coefficients; w of `ambient` water's reflectance head-on, of
    // `diffuse` the glint's exponent.
    ambient: vec4<f32>,
    diffuse: vec4<f32>,
    specular: vec4<f32>,
    // Water's body, in the working space.
    water_body: vec4<f32>,
    // The plain sky's horizon and zenith, display values.
    sky_horizon: vec4<f32>,
    sky_zenith: vec4<f32>,
    air: Air,
    // Pixels a row, and the rows of `pixels`.
    width: u32,
    rows: u32,
    // The first row of `pixels` this dispatch shades, and how many.
    first: u32,
    shaded: u32,
    // 1 where the working space is linear light (the sky's colours decoded from sRGB).
    linear: u32,
    // Where the light's share comes from: 0 the shadow mask; 1 the mask, a face turned away
    // taking its neighbours' cast light; 2 the footprint's share (`Pixel::share`).
    sunlit_from: u32,
    // 1 under haze: the sky is the air's, and the terrain is seen through it.
    hazy: u32,
    // The image row of `pixels`' first.
    image_row: u32,
}

// What the footprints are read with where the shader reads them (`MeanNormals::under_pixels`):
// the eye's view and the normals' pyramid's layout.
struct Reading {
    // The eye's frame: the image's right and up, and the line of sight.
    right: vec4<f32>,
    up: vec4<f32>,
    forward: vec4<f32>,
    // Pixels per unit of x / z and y / z; the image's width and height in pixels.
    scale_and_size: vec4<f32>,
    // The line of sight's point right of and below the image's centre, in pixels; z the
    // footprint's width in pixels; w the smaller of a cell's sides, metres.
    offset: vec4<f32>,
    // The eye in sample coordinates (u east, v south); z, w metres a sample east and north.
    eye: vec4<f32>,
    // x the finest texel's side in samples; y the most samples a footprint spans.
    table: vec4<f32>,
    level_count: u32,
    most_probes: u32,
    unused: vec2<u32>,
    // Each level's first value in `table`, its columns and rows, finest first.
    levels: array<vec4<u32>, 32>,
}

// A pixel as the CPU hands it over.
struct Pixel {
    // The point less the eye, metres; at the sky under haze, the eye's ray.
    offset: vec3<f32>,
    // Bit 0: a texel (terrain or a wall of the base); 1: faces away from the light (the
    // mask's); 2: under water; 3: the footprint's normals are read here, `mean` the
    // surface's normal at the point.
    flags: u32,
    // The normals under the pixel: their mean (not normalised) and the mean of n n^T.
    mean: vec3<f32>,
    // The mask's share of the light.
    sunlit: f32,
    squares: vec3<f32>,
    // The footprint's share of the light (`sunlit_from` 2).
    share: f32,
    // xy, xz, yz.
    products: vec3<f32>,
    // The share of the ambient light that reaches the point.
    ambient_share: f32,
    // The surface's colour (the sky's at the sky), in the working space.
    colour: vec3<f32>,
    unused: f32,
}

@group(0) @binding(0) var<uniform> lighting: Lighting;
@group(0) @binding(1) var<storage, read> pixels: array<Pixel>;
@group(0) @binding(2) var<storage, read_write> radiance: array<vec4<f32>>;
@group(0) @binding(3) var<uniform> reading: Reading;
// The normals' pyramid: each texel's nine moments (n, then xx, yy, zz, xy, xz, yz).
@group(0) @binding(4) var<storage, read> table: array<f32>;

const TEXEL: u32 = 1u;
const FACES_AWAY: u32 = 2u;
const UNDER_WATER: u32 = 4u;
const FOOTPRINT: u32 = 8u;

fn unit_or_up(v: vec3<f32>) -> vec3<f32> {
    let len = length(v);
    if len > 0.0 && len < 3.4e38 {
        return v / len;
    }
    return vec3<f32>(0.0, 0.0, 1.0);
}

fn decode_srgb(c: vec3<f32>) -> vec3<f32> {
    let v = max(c, vec3<f32>(0.0));
    return select(pow((v + 0.055) / 1.055, vec3<f32>(2.4)), v / 12.92, v <= vec3<f32>(0.04045));
}

fn encode_srgb(c: vec3<f32>) -> vec3<f32> {
    let v = max(c, vec3<f32>(0.0));
    return select(1.055 * pow(v, vec3<f32>(1.0 / 2.4)) - 0.055, v * 12.92, v <= vec3<f32>(0.0031308));
}

// Optical depths, Rayleigh and Mie.
struct Depths {
    r: vec3<f32>,
    m: vec3<f32>,
}

// `Atmosphere::depth_to_space`: from height `z` toward space at elevation sine `s`.
fn air_column(height: f32, z: f32, s: f32) -> f32 {
    let horizon_mass = sqrt(3.14159265 * lighting.air.heights.y / (2.0 * height));
    let mass = 1.0 / (max(s, 0.0) + 1.0 / horizon_mass);
    return height * exp(-max(z, 0.0) / height) * mass;
}

fn depth_to_space(z: f32, s: f32) -> Depths {
    let air = lighting.air;
    return Depths(
        air.rayleigh.xyz * air_column(air.rayleigh.w, z, s),
        air.mie.xyz * air_column(air.heights.x, z, s),
    );
}

// `Atmosphere::depth_between`: along a straight segment `length` long from height `a` to `b`.
fn mean_density(height: f32, z1: f32, z2: f32) -> f32 {
    let dz = z2 - z1;
    if abs(dz) < 1e-3 * height {
        return exp(-(z1 + z2) / (2.0 * height));
    }
    return height * (exp(-z1 / height) - exp(-z2 / height)) / dz;
}

fn depth_between(a: f32, b: f32, length: f32) -> Depths {
    let air = lighting.air;
    let z1 = max(a, 0.0);
    let z2 = max(b, 0.0);
    return Depths(
        air.rayleigh.xyz * (mean_density(air.rayleigh.w, z1, z2) * length),
        air.mie.xyz * (mean_density(air.heights.x, z1, z2) * length),
    );
}

fn transmittance_from_space(z: f32, s: f32) -> vec3<f32> {
    let air = lighting.air;
    let d = depth_to_space(z, s);
    let ozone_mass = 1.0 / sqrt(max(s, 0.0) * max(s, 0.0) + 2.0 * air.ozone.w / air.heights.y);
    return exp(-(d.r + d.m + air.ozone.xyz * ozone_mass));
}

// `Atmosphere::in_scattered`, the scatterers a scale height above the ground looked at.
fn in_scattered(view: vec3<f32>, d: Depths) -> vec3<f32> {
    let air = lighting.air;
    let cos_theta = clamp(dot(view, air.sun.xyz), -1.0, 1.0);
    let rayleigh_phase = 0.75 * (1.0 + cos_theta * cos_theta);
    let g = air.sun.w;
    let mie_phase = (1.0 - g * g) / pow(1.0 + g * g - 2.0 * g * cos_theta, 1.5);
    let total = d.r + d.m;
    let ground = air.mie.w;
    let scattered = d.r * rayleigh_phase * transmittance_from_space(ground + air.rayleigh.w, air.sun.z)
        + d.m * mie_phase * transmittance_from_space(ground + air.heights.x, air.sun.z);
    let weighted = scattered / max(total, vec3<f32>(1e-12));
    return air.sunlight.w * air.sunlight.xyz * weighted * (vec3<f32>(1.0) - exp(-total));
}

// A linear colour in the working space's values.
fn hand_out(linear: vec3<f32>) -> vec3<f32> {
    if lighting.linear == 1u {
        return linear;
    }
    return encode_srgb(linear);
}

// The air's sky along `view` (unit, from the eye).
fn air_sky(view: vec3<f32>) -> vec3<f32> {
    return hand_out(in_scattered(view, depth_to_space(lighting.air.mie.w, view.z)));
}

// `Atmosphere::through_air`: terrain of colour `surface` at `offset` from the pixels' eye.
fn through_air(surface: vec3<f32>, offset: vec3<f32>) -> vec3<f32> {
    let air = lighting.air;
    let from_eye = offset - air.eye.xyz;
    let d = depth_between(air.eye.w, air.eye.w + from_eye.z, length(from_eye));
    let kept = exp(-(d.r + d.m));
    let added = in_scattered(unit_or_up(from_eye), d);
    var linear = surface;
    if lighting.linear == 0u {
        linear = decode_srgb(surface);
    }
    return hand_out(linear * kept + added);
}

// The sky along `dir`, in the working space: the air's, or the plain one.
fn sky(dir: vec3<f32>) -> vec3<f32> {
    if lighting.hazy == 1u {
        return air_sky(dir);
    }
    let up = clamp(dir.z, 0.0, 1.0);
    let c = mix(lighting.sky_horizon.xyz, lighting.sky_zenith.xyz, sqrt(up));
    if lighting.linear == 1u {
        return decode_srgb(c);
    }
    return c;
}

// Abramowitz and Stegun 7.1.26, as `normal_cdf`: `gaussian` is exp(-x^2 / 2).
fn normal_cdf(x: f32, gaussian: f32) -> f32 {
    let z = abs(x) / 1.4142135;
    let t = 1.0 / (1.0 + 0.3275911 * z);
    let poly = t * (0.2548296 + t * (-0.28449674 + t * (1.4214137 + t * (-1.4531521 + t * 1.0614054))));
    let erf = 1.0 - poly * gaussian;
    if x >= 0.0 {
        return 0.5 * (1.0 + erf);
    }
    return 0.5 * (1.0 - erf);
}

// `Incidence`: n . l over the pixel's normals, its mean and standard deviation, the share
// facing the light and the density at 0, from one exponential.
struct Incidence {
    mu: f32,
    sigma: f32,
    facing: f32,
    density: f32,
}

fn incidence(p: Pixel, l: vec3<f32>) -> Incidence {
    let mu = dot(p.mean, l);
    let second = p.squares.x * l.x * l.x + p.squares.y * l.y * l.y + p.squares.z * l.z * l.z
        + 2.0 * (p.products.x * l.x * l.y + p.products.y * l.x * l.z + p.products.z * l.y * l.z);
    let sigma = sqrt(max(second - mu * mu, 0.0));
    if sigma < 1e-4 {
        return Incidence(mu, 0.0, select(0.0, 1.0, mu > 0.0), 0.0);
    }
    let x = mu / sigma;
    let gaussian = exp(-0.5 * x * x);
    return Incidence(mu, sigma, normal_cdf(x, gaussian), gaussian / sqrt(2.0 * 3.14159265));
}

fn clamped_cosine(i: Incidence) -> f32 {
    return max(i.mu * i.facing + i.sigma * i.density, 0.0);
}

// The mean light cast on the eight neighbours that face the light (none: in shadow).
fn neighbours_cast_light(x: u32, y: u32) -> f32 {
    var sum = 0.0;
    var n = 0u;
    for (var ny = max(y, 1u) - 1u; ny < min(y + 2u, lighting.rows); ny++) {
        for (var nx = max(x, 1u) - 1u; nx < min(x + 2u, lighting.width); nx++) {
            let q = pixels[ny * lighting.width + nx];
            if (q.flags & FACES_AWAY) == 0u && (q.flags & TEXEL) != 0u {
                sum += q.sunlit;
                n += 1u;
            }
        }
    }
    if n == 0u {
        return 0.0;
    }
    return sum / f32(n);
}

fn water(to_eye: vec3<f32>, l: vec3<f32>, sunlit: f32) -> vec3<f32> {
    let f0 = lighting.ambient.w;
    let cos_view = clamp(to_eye.z, 0.0, 1.0);
    let away = 1.0 - cos_view;
    let fresnel = f0 + (1.0 - f0) * (away * away * away * away * away);
    let reflected = vec3<f32>(-to_eye.x, -to_eye.y, to_eye.z);
    let body_colour = lighting.water_body.xyz;
    var body = lighting.ambient.xyz * body_colour;
    var glint = vec3<f32>(0.0);
    if sunlit > 0.0 {
        let light = lighting.light_colour.xyz * sunlit;
        body += lighting.diffuse.xyz * body_colour * light * max(l.z, 0.0);
        let r_dot_l = dot(reflected, l);
        if r_dot_l > 0.0 && l.z > 0.0 {
            glint = light * fresnel * pow(r_dot_l, lighting.diffuse.w);
        }
    }
    return body * (1.0 - fresnel) + sky(reflected) * fresnel + glint;
}

@compute @workgroup_size(64)
fn shade(@builtin(global_invocation_id) at: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = at.y * groups.x * 64u + at.x;
    if k >= lighting.shaded * lighting.width {
        return;
    }
    let x = k % lighting.width;
    let y = lighting.first + k / lighting.width;
    let p = pixels[y * lighting.width + x];
    if (p.flags & TEXEL) == 0u {
        if lighting.hazy == 1u {
            radiance[k] = vec4<f32>(air_sky(p.offset), 1.0);
        } else {
            radiance[k] = vec4<f32>(p.colour, 1.0);
        }
        return;
    }
    var q = p;
    if (p.flags & FOOTPRINT) != 0u {
        let pixel = vec2<f32>(f32(x) + 0.5, f32(lighting.image_row + y) + 0.5);
        let m = over_footprint(pixel, p.offset, p.mean);
        q.mean = m.mean;
        q.squares = m.squares;
        q.products = m.products;
    }
    radiance[k] = vec4<f32>(seen(q, x, y), 1.0);
}

// The normals' moments: their mean, and the means of their squares and products (xy, xz, yz).
struct Moments {
    mean: vec3<f32>,
    squares: vec3<f32>,
    products: vec3<f32>,
}

fn moments_of(n: vec3<f32>) -> Moments {
    return Moments(n, n * n, vec3<f32>(n.x * n.y, n.x * n.z, n.y * n.z));
}

// `View::ray`'s direction through image point `s` (pixels) of the eye's view.
fn eye_ray(s: vec2<f32>) -> vec3<f32> {
    let size = reading.scale_and_size;
    let dx = (s.x - 0.5 * size.z - reading.offset.x) / size.x;
    let dy = (0.5 * size.w + reading.offset.y - s.y) / size.y;
    return normalize(reading.right.xyz * dx + reading.up.xyz * dy + reading.forward.xyz);
}

// `View::footprint_on_plane`'s side along `step` pixels, in samples (v south): from the
// point at `offset` from the eye on the plane of normal `n`; edge-on, or behind, the
// terrain's whole length.
fn side_in_samples(pixel: vec2<f32>, step: vec2<f32>, offset: vec3<f32>, n: vec3<f32>) -> vec2<f32> {
    let most = reading.table.y;
    let dir = eye_ray(pixel + step * reading.offset.z);
    let along = dot(n, dir);
    let t = dot(n, offset) / along;
    let d = dir * t - offset;
    if !(abs(along) >= 1e-9 && t > 0.0 && all(abs(d) < vec3<f32>(3.4e38))) {
        return vec2<f32>(most, 0.0);
    }
    return clamp(vec2<f32>(d.x / reading.eye.z, -d.y / reading.eye.w), vec2<f32>(-most), vec2<f32>(most));
}

// `MeanNormals::footprint_boxes`, then `read_boxes`: the normals over the footprint of the
// pixel centred at `pixel`, on the plane through the point at `offset` from the eye of the
// surface's own normal `exact` there.
fn over_footprint(pixel: vec2<f32>, offset: vec3<f32>, exact: vec3<f32>) -> Moments {
    let exact_moments = moments_of(exact);
    // `FootprintReach::at`: within a sample for certain, the rays need not be traced.
    let distance = length(offset);
    let angle = reading.offset.z / min(reading.scale_and_size.x, reading.scale_and_size.y);
    let sin_b = min(abs(dot(exact, offset)) / distance, 1.0);
    let sin_b_less_d = sin_b * cos(angle) - sqrt(1.0 - sin_b * sin_b) * sin(angle);
    if sin_b_less_d > 0.0 && distance > 0.0 {
        let reach = distance * sin(angle) / sin_b_less_d * (1.0 + 1e-4);
        if reach < reading.offset.w {
            return exact_moments;
        }
    }
    let a = side_in_samples(pixel, vec2<f32>(1.0, 0.0), offset, exact);
    let b = side_in_samples(pixel, vec2<f32>(0.0, 1.0), offset, exact);
    let la = length(a);
    let lb = length(b);
    var major = a;
    var minor = b;
    var major_len = la;
    if lb > la {
        major = b;
        minor = a;
        major_len = lb;
    }
    if major_len <= 1.0 {
        return exact_moments;
    }
    let at = vec2<f32>(reading.eye.x + offset.x / reading.eye.z, reading.eye.y - offset.y / reading.eye.w);
    let probes = u32(clamp(ceil(major_len / max(min(la, lb), 1e-9)), 1.0, f32(reading.most_probes)));
    let n = f32(probes);
    let half = (abs(major) / n + abs(minor)) / 2.0;
    var sum = Moments(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
    for (var k = 0u; k < probes; k++) {
        let t = (f32(k) + 0.5) / n - 0.5;
        add_box_mean(&sum, at + major * t, half, 1.0 / n);
    }
    // From the exact normal at a sample's width to the filtered one at two.
    let w = min(major_len - 1.0, 1.0);
    return Moments(
        mix(exact_moments.mean, sum.mean, w),
        mix(exact_moments.squares, sum.squares, w),
        mix(exact_moments.products, sum.products, w),
    );
}

// `MeanNormals::add_box_mean`: `weight` times the mean over the box centred on `at` (sample
// coordinates) with half-sides `half`, from the two levels nearest its shorter half-side.
fn add_box_mean(sum: ptr<function, Moments>, at: vec2<f32>, half: vec2<f32>, weight: f32) {
    let finest = reading.table.x;
    let top = f32(reading.level_count - 1u);
    let lod = min(log2(max(min(half.x, half.y) / finest, 1.0)), top);
    let level = u32(lod);
    let t = lod - f32(level);
    add_bilinear(sum, level, finest * exp2(f32(level)), at, (1.0 - t) * weight);
    if t > 0.0 {
        add_bilinear(sum, level + 1u, finest * exp2(f32(level + 1u)), at, t * weight);
    }
}

// `MeanNormals::bilinear`: `weight` times the bilinear read at `at` of `level`, whose texels
// are `size` samples wide, the edge's texels held beyond it.
fn add_bilinear(sum: ptr<function, Moments>, level: u32, size: f32, at: vec2<f32>, weight: f32) {
    let info = reading.levels[level];
    let cols = info.y;
    let rows = info.z;
    let x = clamp(at.x / size - 0.5, 0.0, f32(cols - 1u));
    let y = clamp(at.y / size - 0.5, 0.0, f32(rows - 1u));
    let i0 = min(u32(x), max(cols, 2u) - 2u);
    let j0 = min(u32(y), max(rows, 2u) - 2u);
    let i1 = min(i0 + 1u, cols - 1u);
    let j1 = min(j0 + 1u, rows - 1u);
    let fx = x - f32(i0);
    let fy = y - f32(j0);
    add_texel(sum, info.x + 9u * (j0 * cols + i0), (1.0 - fx) * (1.0 - fy) * weight);
    add_texel(sum, info.x + 9u * (j0 * cols + i1), fx * (1.0 - fy) * weight);
    add_texel(sum, info.x + 9u * (j1 * cols + i0), (1.0 - fx) * fy * weight);
    add_texel(sum, info.x + 9u * (j1 * cols + i1), fx * fy * weight);
}

fn add_texel(sum: ptr<function, Moments>, first: u32, weight: f32) {
    (*sum).mean += weight * vec3<f32>(table[first], table[first + 1u], table[first + 2u]);
    (*sum).squares += weight * vec3<f32>(table[first + 3u], table[first + 4u], table[first + 5u]);
    (*sum).products += weight * vec3<f32>(table[first + 6u], table[first + 7u], table[first + 8u]);
}

// The terrain's colour at pixel `p` (at `x`, `y`), through the air under haze.
fn seen(p: Pixel, x: u32, y: u32) -> vec3<f32> {
    let c = lit(p, x, y);
    if lighting.hazy == 1u {
        return through_air(c, p.offset);
    }
    return c;
}

// The terrain's colour at pixel `p` (at `x`, `y`) as lit.
fn lit(p: Pixel, x: u32, y: u32) -> vec3<f32> {
    let to_eye = unit_or_up(-p.offset);
    var l = lighting.light.xyz;
    if lighting.light.w == 1.0 {
        l = unit_or_up(lighting.light.xyz - p.offset);
    }
    let incident = incidence(p, l);
    var sunlit = p.sunlit;
    if lighting.sunlit_from == 2u {
        // The clamped cosine leaves out the faces turned away already.
        let facing = incident.facing;
        sunlit = select(p.share, min(p.share / facing, 1.0), facing > 1e-3);
    } else if lighting.sunlit_from == 1u && (p.flags & FACES_AWAY) != 0u {
        sunlit = neighbours_cast_light(x, y);
    }
    if (p.flags & UNDER_WATER) != 0u {
        return water(to_eye, l, sunlit);
    }
    let albedo = p.colour;
    var c = lighting.ambient.xyz * albedo * p.ambient_share;
    if sunlit > 0.0 {
        let light = lighting.light_colour.xyz * sunlit;
        let n_dot_l = clamped_cosine(incident);
        c += lighting.diffuse.xyz * albedo * light * n_dot_l;
        let ks = lighting.specular.xyz;
        if any(ks != vec3<f32>(0.0)) && n_dot_l > 0.0 {
            // Toksvig's factor: a mean normal shorter than 1 widens the lobe.
            var normal = p.mean;
            var gloss = lighting.light_colour.w;
            var gain = 1.0;
            let len = length(p.mean);
            if len < 0.9999 && len > 0.0 {
                let toksvig = len / (len + gloss * (1.0 - len));
                let widened = toksvig * gloss;
                normal = p.mean / len;
                gain = (1.0 + widened) / (1.0 + gloss);
                gloss = widened;
            }
            let r = 2.0 * dot(normal, l) * normal - l;
            let r_dot_v = dot(r, to_eye);
            if r_dot_v > 0.0 {
                c += ks * light * gain * pow(r_dot_v, gloss);
            }
        }
    }
    return c;
}
