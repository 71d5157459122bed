//! Shading on the GPU: `shade.wgsl`, the lighting model of [`crate::pipeline::shade`], one
//! invocation a pixel. The host hands over what the CPU's [`shade`](crate::pipeline::shade::shade)
//! reads at each pixel (its point less the eye in f32, its normals, the light's shares, its
//! colour) and takes the colours back as the same [`Radiance`], so the two back ends are
//! compared pixel by pixel. Under haze the shader also sees the sky and the terrain
//! through the air, as [`Atmosphere`]'s sky and `through_air` do.

use glam::{DVec3, Vec3};
use rayon::prelude::*;
use wgpu::util::DeviceExt;

use super::normal_table::{GpuNormalTable, Reading};
use super::zbuffers::Stopwatch;
use super::{Gpu, GpuError};
use crate::look::atmosphere::{
    Atmosphere, EARTH_RADIUS, MIE_ASYMMETRY, MIE_HEIGHT, OZONE, OZONE_HEIGHT, RAYLEIGH,
    RAYLEIGH_HEIGHT, SKY_BRIGHTNESS,
};
use crate::pipeline::light_pass::LightSource;
use crate::pipeline::shade::{
    Footprints, LightSpace, Lighting, Normals, PLAIN_SKY, Radiance, ShadeInputs, WATER_BODY,
    WATER_F0, WATER_GLOSS,
};

/// Invocations a workgroup (`shade.wgsl`).
const WORKGROUP: u32 = 64;

/// `Pixel` of `shade.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Pixel {
    offset: [f32; 3],
    flags: u32,
    mean: [f32; 3],
    sunlit: f32,
    squares: [f32; 3],
    share: f32,
    products: [f32; 3],
    ambient_share: f32,
    colour: [f32; 3],
    unused: f32,
}

const TEXEL: u32 = 1;
const FACES_AWAY: u32 = 2;
const UNDER_WATER: u32 = 4;
const FOOTPRINT: u32 = 8;

/// `Lighting` of `shade.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct LightingUniform {
    colours: [[f32; 4]; 8],
    air: [[f32; 4]; 7],
    width: u32,
    rows: u32,
    first: u32,
    shaded: u32,
    linear: u32,
    sunlit_from: u32,
    hazy: u32,
    image_row: u32,
}

/// The bytes a pixel takes in and out.
const PIXEL_BYTES: u64 = (std::mem::size_of::<Pixel>() + 16) as u64;

pub(super) fn shading_pipeline(device: &wgpu::Device) -> wgpu::ComputePipeline {
    super::compute_pipeline(
        device,
        wgpu::include_wgsl!("shade.wgsl"),
        "shading",
        "shade",
    )
}

impl Gpu {
    /// What [`shade`](crate::pipeline::shade::shade) makes of the same inputs, and under
    /// haze [`through_air`](crate::pipeline::shade::through_air) after it, shaded by the
    /// adapter; and the adapter's milliseconds where it times its compute passes. With
    /// `table`, the normals' pyramid on this device, and footprints `scale` pixels wide,
    /// the shader reads the normals under each pixel's footprint itself, as
    /// [`MeanNormals::under_pixels`](crate::accel::mean_normals::MeanNormals::under_pixels)
    /// does, where `inputs` has none.
    pub fn shade(
        &self,
        inputs: &ShadeInputs,
        table: Option<(&GpuNormalTable, f64)>,
    ) -> Result<(Radiance, Option<f64>), GpuError> {
        let ShadeInputs {
            gbuffer, lighting, ..
        } = *inputs;
        let (width, height) = (gbuffer.width as usize, gbuffer.height as usize);
        let reading = match (table, inputs.footprints) {
            (Some((table, scale)), Some(Footprints { normals: None, .. }))
                if lighting.normals == Normals::Smooth =>
            {
                let reading = table.reading(self, &gbuffer.view, gbuffer.eye, scale)?;
                Some((table, reading))
            }
            _ => None,
        };
        let pixels = pixels(inputs, reading.is_some());
        let sunlit_from = match inputs.footprints.map(|f| f.sunlit) {
            None => 0,
            Some(None) => 1,
            Some(Some(_)) => 2,
        };
        // Rows a dispatch, with the rows above and below whose faces' light a face turned
        // away may take.
        let row_bytes = PIXEL_BYTES * width.max(1) as u64;
        let rows_a_dispatch = (self.largest_binding() / row_bytes).saturating_sub(2) as usize;
        if rows_a_dispatch == 0 {
            return Err(GpuError::TooLarge {
                adapter: self.adapter.name.clone(),
                needed: 3 * row_bytes,
                allowed: self.largest_binding(),
            });
        }
        let mut shaded = Vec::with_capacity(width * height);
        let mut gpu_ms = None;
        for first in (0..height).step_by(rows_a_dispatch) {
            let last = (first + rows_a_dispatch).min(height);
            let (from, to) = (first.saturating_sub(1), (last + 1).min(height));
            let rows = [width, to - from, first - from, last - first];
            let uniform = uniform(lighting, gbuffer.eye, sunlit_from, rows, from);
            let (colours, ms) =
                self.shade_rows(&uniform, reading, &pixels[from * width..to * width])?;
            shaded.extend(colours.iter().map(|c| Vec3::new(c[0], c[1], c[2])));
            if let Some(ms) = ms {
                *gpu_ms.get_or_insert(0.0) += ms;
            }
        }
        Ok((
            Radiance {
                width: gbuffer.width,
                height: gbuffer.height,
                pixels: shaded,
            },
            gpu_ms,
        ))
    }

    /// One dispatch: the rows `uniform` names of `pixels`, shaded, their footprints' normals
    /// read from the pyramid where `reading` is given.
    fn shade_rows(
        &self,
        uniform: &LightingUniform,
        reading: Option<(&GpuNormalTable, Reading)>,
        pixels: &[Pixel],
    ) -> Result<(Vec<[f32; 4]>, Option<f64>), GpuError> {
        let count = (uniform.shaded * uniform.width) as usize;
        let out_bytes = (count.max(1) * 16) as u64;
        let groups = (count as u32).div_ceil(WORKGROUP).max(1);
        let across = groups.min(self.limits.max_compute_workgroups_per_dimension);
        let down = groups.div_ceil(across);
        let stopwatch = self.times_compute().then(|| Stopwatch::new(self));
        let out = self.checked(|| {
            let device = &self.device;
            let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("shading lighting"),
                contents: bytemuck::bytes_of(uniform),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let input = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("shading pixels"),
                contents: bytemuck::cast_slice(pixels),
                usage: wgpu::BufferUsages::STORAGE,
            });
            let out = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("shaded"),
                size: out_bytes,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let read_with = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("shading footprints"),
                contents: bytemuck::bytes_of(&reading.map_or(Reading::off(), |r| r.1)),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            // Bound whether read or not: a texel of zeros where the host read the normals.
            let unread;
            let table = match reading {
                Some((table, _)) => table.texels(),
                None => {
                    unread = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("no normals' pyramid"),
                        contents: &[0; 36],
                        usage: wgpu::BufferUsages::STORAGE,
                    });
                    &unread
                }
            };
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("shading"),
                layout: &self.shading.get_bind_group_layout(0),
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: uniform.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: input.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: out.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: read_with.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 4,
                        resource: table.as_entire_binding(),
                    },
                ],
            });
            self.submit_compute(
                "shading",
                &self.shading,
                &group,
                [across, down],
                stopwatch.as_ref(),
            );
            out
        })?;
        let bytes = self.read(&out, out_bytes)?;
        let ms = stopwatch.map(|s| s.read(self)).transpose()?;
        let mut colours: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&bytes);
        colours.truncate(count);
        Ok((colours, ms))
    }
}

/// What the shader reads at each pixel, chosen as [`shade`](crate::pipeline::shade::shade)
/// chooses it: at the terrain, where `read_here`, the surface's normal for the shader to
/// read the footprint's normals around.
fn pixels(inputs: &ShadeInputs, read_here: bool) -> Vec<Pixel> {
    let &ShadeInputs {
        gbuffer,
        mask,
        lighting,
        footprints,
        ..
    } = inputs;
    let shares = footprints.and_then(|f| f.sunlit);
    let hazy = lighting.atmosphere.is_some();
    gbuffer
        .texels
        .par_iter()
        .enumerate()
        .map(|(i, texel)| {
            let colour = inputs.colours[i].to_array();
            let Some(t) = texel else {
                // The sky: the air's along the pixel's ray, or the plain one's colour.
                let ray = if hazy {
                    (inputs.rays)(i).as_vec3()
                } else {
                    Vec3::ZERO
                };
                return Pixel {
                    offset: ray.to_array(),
                    colour,
                    ..Pixel::default()
                };
            };
            let point = gbuffer.point(t);
            let read_here = read_here && !t.wall;
            let normals = lighting.normals_at(footprints, t, i);
            let [xx, yy, zz, xy, xz, yz] = normals.second;
            let flags = TEXEL
                | if read_here { FOOTPRINT } else { 0 }
                | if mask.faces_away[i] { FACES_AWAY } else { 0 }
                | if lighting.under_water(t) {
                    UNDER_WATER
                } else {
                    0
                };
            Pixel {
                offset: (point - gbuffer.eye).as_vec3().to_array(),
                flags,
                mean: normals.mean.to_array(),
                sunlit: mask.sunlit[i],
                squares: [xx, yy, zz],
                share: shares.map_or(0.0, |s| s[i]),
                products: [xy, xz, yz],
                ambient_share: inputs.ambient_share.map_or(1.0, |share| share(point)),
                colour,
                unused: 0.0,
            }
        })
        .collect()
}

/// The shader's uniform for `lighting` seen from `eye`, the light's share from `sunlit_from`
/// (`Lighting::sunlit_from` of `shade.wgsl`), over `[width, rows, first, shaded]` rows from
/// the image's row `image_row`.
fn uniform(
    lighting: &Lighting,
    eye: DVec3,
    sunlit_from: u32,
    [width, rows, first, shaded]: [usize; 4],
    image_row: usize,
) -> LightingUniform {
    let with = |c: Vec3, w: f32| [c.x, c.y, c.z, w];
    let m = &lighting.material;
    let light = match lighting.light {
        LightSource::Sun { direction } => with(direction.as_vec3(), 0.0),
        LightSource::Point { position } => with(
            // Less the eye, as the pixels' points are: there f32 keeps millimetres.
            (position - eye).as_vec3(),
            1.0,
        ),
    };
    LightingUniform {
        air: lighting
            .atmosphere
            .as_ref()
            .map_or([[0.0; 4]; 7], |air| air_terms(air, eye)),
        colours: [
            light,
            with(lighting.working_light(), m.gloss.max(0.0)),
            with(Vec3::from(m.ambient), WATER_F0),
            with(Vec3::from(m.diffuse), WATER_GLOSS),
            with(Vec3::from(m.specular), 0.0),
            with(lighting.working_colour(WATER_BODY), 0.0),
            with(PLAIN_SKY[0], 0.0),
            with(PLAIN_SKY[1], 0.0),
        ],
        width: width as u32,
        rows: rows as u32,
        first: first as u32,
        shaded: shaded as u32,
        linear: (lighting.space == LightSpace::Linear) as u32,
        sunlit_from,
        hazy: lighting.atmosphere.is_some() as u32,
        image_row: image_row as u32,
    }
}

/// `Air` of `shade.wgsl`: `air`'s terms and the model's constants, the pixels' points
/// taken from `eye`.
fn air_terms(air: &Atmosphere, eye: DVec3) -> [[f32; 4]; 7] {
    let with = |v: DVec3, w: f64| [v.x as f32, v.y as f32, v.z as f32, w as f32];
    [
        with(air.mie, air.ground),
        with(air.sun, MIE_ASYMMETRY),
        with(air.sunlight, SKY_BRIGHTNESS),
        with(RAYLEIGH, RAYLEIGH_HEIGHT),
        with(OZONE, OZONE_HEIGHT),
        with(air.eye - eye, air.eye.z),
        [MIE_HEIGHT as f32, EARTH_RADIUS as f32, 0.0, 0.0],
    ]
}
