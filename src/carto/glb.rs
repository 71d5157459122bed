//! The block as glTF 2.0 binary (`.glb`) to share: the terrain's surface with its normals
//! and texture coordinates, textured by the terrain's hillshade with cast shadows (the map
//! view's, [`crate::map::render_map`], as an embedded PNG), and the walls and bottom as a
//! second primitive in a plain soil colour. The JSON chunk is written by `gltf-json`.
//!
//! glTF counts in metres with y up, so the model is the STL's, millimetres become
//! thousandths: x east, y up, z south, centred on the terrain with the bottom at y = 0. The
//! surface's normals are the DEM's slope at each vertex (central differences, exaggerated),
//! so the shading is smooth across the triangles; the walls' are flat.

use std::io::Write;
use std::path::{Path, PathBuf};

use gltf_json as json;
use json::validation::Checked::Valid;
use json::validation::USize64;

use super::solid::Solid;
use super::stl::unit_normal;
use crate::dem::Dem;
use crate::map::{MapError, MapSettings, MapShadows, render_map};
use crate::support::cancel::Cancel;
use crate::support::output::{WriteError, write_atomically};

/// The texture's longer side at most, in pixels: what every glTF viewer's GPU takes.
pub const MAX_TEXTURE: usize = 4096;

/// The walls' and bottom's colour, linear RGBA: a dry soil.
const SOIL: [f32; 4] = [0.30, 0.21, 0.13, 1.0];

#[derive(Debug, thiserror::Error)]
pub enum GlbError {
    #[error("cannot shade {dem} for the texture of {path}: {source}")]
    Texture {
        dem: String,
        path: PathBuf,
        source: MapError,
    },
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// Writes `solid`, made of `dem` with vertical `exaggeration`, to `path` as a glb,
/// replacing it only once the new file is whole.
pub fn write_glb(path: &Path, solid: &Solid, dem: &Dem, exaggeration: f64) -> Result<(), GlbError> {
    let texture = Texture::shade(dem, exaggeration).map_err(|source| GlbError::Texture {
        dem: dem.source.clone(),
        path: path.to_owned(),
        source,
    })?;
    let png = texture.png().map_err(|e| WriteError::new(path, e))?;
    let mut glb = Builder::default();
    let surface = surface(solid, dem, exaggeration, &texture);
    let base = base(solid);
    let image = glb.view(&png, None);
    let material = terrain_material(&mut glb.root, image);
    let terrain = glb.root.push(material);
    let soil = glb.root.push(json::Material {
        pbr_metallic_roughness: json::material::PbrMetallicRoughness {
            base_color_factor: json::material::PbrBaseColorFactor(SOIL),
            metallic_factor: json::material::StrengthFactor(0.0),
            roughness_factor: json::material::StrengthFactor(1.0),
            ..Default::default()
        },
        ..Default::default()
    });
    let primitives = vec![glb.primitive(&surface, terrain), glb.primitive(&base, soil)];
    let mesh = glb.root.push(json::Mesh {
        extensions: None,
        extras: Default::default(),
        primitives,
        weights: None,
    });
    let node = glb.root.push(json::Node {
        mesh: Some(mesh),
        ..Default::default()
    });
    let scene = glb.root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        nodes: vec![node],
    });
    glb.root.scene = Some(scene);
    let bytes = glb.finish().map_err(|e| WriteError::new(path, e))?;
    write_atomically(path, |out| out.write_all(&bytes).map_err(|e| e.to_string()))?;
    Ok(())
}

/// The hillshade the surface is textured with.
struct Texture {
    shade: Vec<u8>,
    width: u32,
    height: u32,
    pixels_per_cell: f64,
}

impl Texture {
    /// The map view's hillshade with the sun's sweep for shadows, one pixel a sample or, for
    /// DEMs of more than [`MAX_TEXTURE`] samples a side, fewer.
    fn shade(dem: &Dem, exaggeration: f64) -> Result<Texture, MapError> {
        let longer = dem.width.max(dem.height);
        let settings = MapSettings {
            shadows: MapShadows::Sweep,
            exaggeration,
            pixels_per_cell: (MAX_TEXTURE as f64 / longer as f64).min(1.0),
            ..MapSettings::default()
        };
        let map = render_map(dem, &settings, &Cancel::never())?;
        Ok(Texture {
            width: map.width(),
            height: map.height(),
            pixels_per_cell: settings.pixels_per_cell,
            shade: map.shade,
        })
    }

    fn png(&self) -> Result<Vec<u8>, String> {
        use image::ImageEncoder;
        let mut png = Vec::new();
        image::codecs::png::PngEncoder::new(&mut png)
            .write_image(
                &self.shade,
                self.width,
                self.height,
                image::ExtendedColorType::L8,
            )
            .map_err(|e| e.to_string())?;
        Ok(png)
    }

    /// The texture coordinates of sample (col, row): pixel-is-area, as the map draws it.
    fn at(&self, col: u32, row: u32) -> [f32; 2] {
        let s = self.pixels_per_cell;
        [
            ((f64::from(col) + 0.5) * s / f64::from(self.width)) as f32,
            ((f64::from(row) + 0.5) * s / f64::from(self.height)) as f32,
        ]
    }
}

/// One primitive's vertices and triangles, in glTF's frame.
struct Part {
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    texture: Option<Vec<[f32; 2]>>,
    triangles: Vec<[u32; 3]>,
}

/// Millimetres x east, y north, z up, to glTF's metres x east, y up, z south about the
/// block's centre: a rotation, so the triangles still face out.
fn to_gltf(solid: &Solid, [x, y, z]: [f64; 3]) -> [f32; 3] {
    let [across, down, _] = solid.extent_mm;
    [
        ((x - across / 2.0) / 1000.0) as f32,
        (z / 1000.0) as f32,
        (-(y - down / 2.0) / 1000.0) as f32,
    ]
}

/// A direction x east, y north, z up in glTF's frame.
fn direction_to_gltf([x, y, z]: [f32; 3]) -> [f32; 3] {
    [x, z, -y]
}

fn surface(solid: &Solid, dem: &Dem, exaggeration: f64, texture: &Texture) -> Part {
    let tin = &solid.tin;
    Part {
        positions: solid.top.iter().map(|p| to_gltf(solid, *p)).collect(),
        normals: tin
            .vertices
            .iter()
            .map(|&[c, r]| {
                direction_to_gltf(slope_normal(dem, c as usize, r as usize, exaggeration))
            })
            .collect(),
        texture: Some(
            tin.vertices
                .iter()
                .map(|&[c, r]| texture.at(c, r))
                .collect(),
        ),
        triangles: tin.triangles.clone(),
    }
}

/// The unit normal of the DEM at sample (col, row), x east, y north, z up, with heights
/// scaled by `exaggeration`: central differences inside, one-sided at the border.
fn slope_normal(dem: &Dem, col: usize, row: usize, exaggeration: f64) -> [f32; 3] {
    let h = |c: usize, r: usize| f64::from(dem.at(c, r));
    let (west, east) = (col.saturating_sub(1), (col + 1).min(dem.width - 1));
    let (north, south) = (row.saturating_sub(1), (row + 1).min(dem.height - 1));
    let east_slope = (h(east, row) - h(west, row)) / ((east - west) as f64 * dem.cell_size[0]);
    let north_slope = (h(col, north) - h(col, south)) / ((south - north) as f64 * dem.cell_size[1]);
    let n = [-east_slope * exaggeration, -north_slope * exaggeration, 1.0];
    let length = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    n.map(|x| (x / length) as f32)
}

/// The walls, four vertices each for their flat normals, and the bottom's fan.
fn base(solid: &Solid) -> Part {
    let mut part = Part {
        positions: Vec::new(),
        normals: Vec::new(),
        texture: None,
        triangles: Vec::new(),
    };
    for corners in solid.walls() {
        let first = part.positions.len() as u32;
        let normal = direction_to_gltf(unit_normal([corners[0], corners[1], corners[2]]));
        part.positions.extend(corners.map(|p| to_gltf(solid, p)));
        part.normals.extend([normal; 4]);
        part.triangles.push([first, first + 1, first + 2]);
        part.triangles.push([first, first + 2, first + 3]);
    }
    let feet = part.positions.len() as u32;
    for corners in solid.walls() {
        part.positions.push(to_gltf(solid, corners[2]));
    }
    let hub = part.positions.len() as u32;
    part.positions.push(to_gltf(solid, solid.bottom_centre()));
    let n = hub - feet;
    part.normals
        .extend(std::iter::repeat_n([0.0, -1.0, 0.0], n as usize + 1));
    for k in 0..n {
        // Foot k is side k's start; seen from below the bottom runs each side's end to start.
        part.triangles.push([hub, feet + (k + 1) % n, feet + k]);
    }
    part
}

fn terrain_material(
    root: &mut json::Root,
    image: json::Index<json::buffer::View>,
) -> json::Material {
    let image = root.push(json::Image {
        buffer_view: Some(image),
        mime_type: Some(json::image::MimeType("image/png".into())),
        uri: None,
        extensions: None,
        extras: Default::default(),
    });
    let sampler = root.push(json::texture::Sampler {
        mag_filter: Some(Valid(json::texture::MagFilter::Linear)),
        min_filter: Some(Valid(json::texture::MinFilter::LinearMipmapLinear)),
        wrap_s: Valid(json::texture::WrappingMode::ClampToEdge),
        wrap_t: Valid(json::texture::WrappingMode::ClampToEdge),
        ..Default::default()
    });
    let texture = root.push(json::Texture {
        sampler: Some(sampler),
        source: image,
        extensions: None,
        extras: Default::default(),
    });
    json::Material {
        pbr_metallic_roughness: json::material::PbrMetallicRoughness {
            base_color_texture: Some(json::texture::Info {
                index: texture,
                tex_coord: 0,
                extensions: None,
                extras: Default::default(),
            }),
            metallic_factor: json::material::StrengthFactor(0.0),
            roughness_factor: json::material::StrengthFactor(1.0),
            ..Default::default()
        },
        ..Default::default()
    }
}

/// The glTF document and its binary chunk as they grow.
#[derive(Default)]
struct Builder {
    root: json::Root,
    bin: Vec<u8>,
}

impl Builder {
    /// A view of `bytes` appended to the binary chunk, at a multiple of 4 bytes as every
    /// accessor's component must be.
    fn view(
        &mut self,
        bytes: &[u8],
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::buffer::View> {
        self.bin.resize(self.bin.len().next_multiple_of(4), 0);
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64::from(bytes.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            target: target.map(Valid),
            extensions: None,
            extras: Default::default(),
        })
    }

    /// An accessor of `count` items of `kind` over floats or indices.
    fn accessor(
        &mut self,
        bytes: &[u8],
        count: usize,
        kind: json::accessor::Type,
        component: json::accessor::ComponentType,
        bounds: Option<([f32; 3], [f32; 3])>,
    ) -> json::Index<json::Accessor> {
        let target = if component == json::accessor::ComponentType::U32 {
            json::buffer::Target::ElementArrayBuffer
        } else {
            json::buffer::Target::ArrayBuffer
        };
        let view = self.view(bytes, Some(target));
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(kind),
            min: bounds.map(|b| json::Value::from(b.0.to_vec())),
            max: bounds.map(|b| json::Value::from(b.1.to_vec())),
            normalized: false,
            sparse: None,
        })
    }

    fn primitive(
        &mut self,
        part: &Part,
        material: json::Index<json::Material>,
    ) -> json::mesh::Primitive {
        use json::accessor::{ComponentType::*, Type::*};
        use json::mesh::Semantic;
        let floats = |v: &[[f32; 3]]| {
            v.iter()
                .flatten()
                .flat_map(|x| x.to_le_bytes())
                .collect::<Vec<u8>>()
        };
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for p in &part.positions {
            for k in 0..3 {
                (lo[k], hi[k]) = (lo[k].min(p[k]), hi[k].max(p[k]));
            }
        }
        let count = part.positions.len();
        let mut attributes = std::collections::BTreeMap::new();
        let positions = self.accessor(&floats(&part.positions), count, Vec3, F32, Some((lo, hi)));
        attributes.insert(Valid(Semantic::Positions), positions);
        let normals = self.accessor(&floats(&part.normals), count, Vec3, F32, None);
        attributes.insert(Valid(Semantic::Normals), normals);
        if let Some(uv) = &part.texture {
            let bytes: Vec<u8> = uv.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
            let uv = self.accessor(&bytes, count, Vec2, F32, None);
            attributes.insert(Valid(Semantic::TexCoords(0)), uv);
        }
        let indices: Vec<u8> = part
            .triangles
            .iter()
            .flatten()
            .flat_map(|i| i.to_le_bytes())
            .collect();
        let indices = self.accessor(&indices, part.triangles.len() * 3, Scalar, U32, None);
        json::mesh::Primitive {
            attributes,
            extensions: None,
            extras: Default::default(),
            indices: Some(indices),
            material: Some(material),
            mode: Valid(json::mesh::Mode::Triangles),
            targets: None,
        }
    }

    /// The glb: its 12-byte header, the JSON chunk padded with spaces and the binary chunk
    /// padded with zeros, each to a multiple of 4 bytes.
    fn finish(mut self) -> Result<Vec<u8>, String> {
        self.bin.resize(self.bin.len().next_multiple_of(4), 0);
        self.root.buffers.push(json::Buffer {
            byte_length: USize64::from(self.bin.len()),
            uri: None,
            extensions: None,
            extras: Default::default(),
        });
        self.root.asset = json::Asset {
            generator: Some(format!("demray {}", env!("CARGO_PKG_VERSION"))),
            version: "2.0".into(),
            ..Default::default()
        };
        let mut text = json::serialize::to_vec(&self.root).map_err(|e| e.to_string())?;
        text.resize(text.len().next_multiple_of(4), b' ');
        let total = 12 + 8 + text.len() + 8 + self.bin.len();
        let total =
            u32::try_from(total).map_err(|_| format!("{total} bytes is more than a glb holds"))?;
        let mut glb = Vec::with_capacity(total as usize);
        glb.extend_from_slice(b"glTF");
        glb.extend_from_slice(&2u32.to_le_bytes());
        glb.extend_from_slice(&total.to_le_bytes());
        glb.extend_from_slice(&(text.len() as u32).to_le_bytes());
        glb.extend_from_slice(b"JSON");
        glb.extend_from_slice(&text);
        glb.extend_from_slice(&(self.bin.len() as u32).to_le_bytes());
        glb.extend_from_slice(b"BIN\0");
        glb.extend_from_slice(&self.bin);
        Ok(glb)
    }
}
