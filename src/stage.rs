//! The stage graph: which stages there are, in what order a render runs them, and how each
//! stage's result is cached under a key made from what it consumed.
//!
//! Rules of use:
//! - A stage is a plain `fn` (it cannot capture anything) that gets exactly the
//!   [`Product`]s it consumes and its own settings. The graph derives the result's [`Key`]
//!   from the keys of those products and the settings' whole value, so no key can leave out
//!   an input: whatever the stage could read is in its key.
//! - A product is reused while its key holds. A stage whose settings say so
//!   ([`Settings::serves`]) may also reuse a result made for other settings that serve the
//!   new ones (the light pass drawn for a window that holds the one now needed); downstream
//!   keys then follow the result actually used.
//! - Stage names and their order live in [`Stage::ALL`] alone: the progress bar, `--stats`
//!   and the status bar read them from there.
//!
//! Adding a stage: its module with the function, one line in `stages!` below, and one
//! `run` call in the group of `render/pass.rs` that [`crate::render::Renderer::render`] runs
//! it in.

use std::any::Any;
use std::collections::HashMap;
use std::fmt::Debug;
use std::hash::{DefaultHasher, Hash, Hasher};
use std::ops::Deref;
use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use crate::support::cancel::Cancel;

macro_rules! stages {
    ($($(#[doc = $doc:literal])* $variant:ident => $name:literal,)*) => {
        /// The pipeline's stages.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
        #[serde(rename_all = "snake_case")]
        pub enum Stage {
            $($(#[doc = $doc])* $variant,)*
        }

        impl Stage {
            /// Every stage, in the order a render runs them.
            pub const ALL: &[Stage] = &[$(Stage::$variant,)*];

            /// The stage's name in `--stats`, the status bar and the progress bar.
            pub fn name(self) -> &'static str {
                match self {
                    $(Stage::$variant => $name,)*
                }
            }
        }
    };
}

stages! {
    /// The bicubic B-spline through every sample: depends on the DEM alone.
    Surface => "surface",
    /// The maximum mipmap over the DEM's heights that rays against the samples walk: depends
    /// on the DEM alone (built upside down for a negative exaggeration), made with the
    /// surface at load.
    Pyramid => "pyramid",
    /// A draped image, read and placed on the DEM: depends on the DEM and the file alone.
    Drape => "drape",
    /// Triangles at the scene's precision and exaggeration.
    Mesh => "mesh",
    /// The mesh's vertices copied to the GPU (the GPU back end only).
    GpuMesh => "gpu_mesh",
    /// The exact ray tracer's hierarchy over the mesh.
    Bvh => "bvh",
    /// The z-buffer of triangle ids from the eye.
    EyePass => "eye_pass",
    /// The DEM's heights and the pyramid's maxima copied to the GPU, which the exact
    /// method's rays walk there (the GPU back end only).
    GpuHeights => "gpu_heights",
    /// The exact method's rays from the eye traced by the GPU, what each pixel's meets (the
    /// GPU back end only).
    GpuEyeRays => "gpu_eye_rays",
    /// The exact hit point and normal per pixel.
    GBuffer => "gbuffer",
    /// The G-buffer with the solid base's faces where they are nearer than the terrain.
    Base => "base",
    /// The surface's colour under every pixel (ramp, drape, voids): neither a light nor a
    /// material change reruns it.
    Colours => "colours",
    /// The mesh's heights in a sun sweep's line order: depends on the mesh, and on the sun
    /// only through whether the lines are columns or rows.
    SweepGrid => "sweep_grid",
    /// A sun's sweep: each vertex's clearance above the shadow cast on it.
    Horizon => "horizon",
    /// The windows of the light's views that the seen points fall on.
    LightFocus => "light_focus",
    /// The z-buffer from the light and the paper's lit flags.
    LightPass => "light_pass",
    /// The exact method's shadow rays traced by the GPU, the share of the sun each pixel
    /// sees (the GPU back end under a sun only).
    GpuShadowRays => "gpu_shadow_rays",
    /// The shadow decision per pixel.
    Shadows => "shadows",
    /// The pyramid of the terrain's normals that shading reads at each pixel's footprint:
    /// depends on the DEM and the exaggeration alone.
    NormalTable => "normal_table",
    /// The mean normal under every pixel's footprint: neither a light nor a material change
    /// reruns it. Not on the GPU back end where the pyramid fits it: shading reads them there.
    FootprintNormals => "footprint_normals",
    /// The normals' pyramid copied to the GPU, which shading reads each pixel's footprint
    /// from there (the GPU back end only).
    GpuNormalTable => "gpu_normal_table",
    /// The share of every pixel's footprint the sun reaches, where a cast shadow's edge may
    /// cross it (the default method under a sun): neither a material change nor the normals
    /// rerun it.
    FootprintShadows => "footprint_shadows",
    /// The sky-view factor of every DEM sample: the ambient light's share (only with sky
    /// light).
    SkyLight => "sky_light",
    /// Ambient + diffuse + specular, water, and the sky.
    Shading => "shading",
    /// Aerial perspective: the air between the eye and the terrain (only with haze).
    Haze => "haze",
    /// The terrain's outline against the sky, each pixel on it covered by its share of
    /// terrain (not for the exact method and the reference).
    Outline => "outline",
    /// The mean of a pixel's samples, the exposure and the encoding into 8-bit pixels.
    Resolve => "resolve",
    /// The overlays' files read and carried into the DEM's local frame, their polygons'
    /// coverage of the grid and the contour lines: the DEM and the files alone.
    Overlays => "overlays",
    /// The overlays drawn over the resolved frame, hidden where terrain stands in front.
    DrawOverlays => "draw_overlays",
}

impl Stage {
    /// A rough share of a render done once this stage starts, for progress bars.
    pub fn fraction(self) -> f32 {
        let index = Stage::ALL.iter().position(|s| *s == self).unwrap_or(0);
        (index as f32 + 0.5) / Stage::ALL.len() as f32
    }
}

/// What a product was made from: its stage, its inputs' keys and its settings, hashed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Key(u64);

impl Key {
    /// The key of a value that comes from outside the graph (a loaded DEM): unique within
    /// the process.
    pub fn unique() -> Key {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
        Key(NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed))
    }

    fn derive(stage: Stage, inputs: &[Key], settings: &impl Debug) -> Key {
        let mut h = DefaultHasher::new();
        stage.hash(&mut h);
        inputs.hash(&mut h);
        // The derived Debug form names every field and prints every float exactly (the
        // shortest text that parses back to the same bits), so equal text is equal settings.
        format!("{settings:?}").hash(&mut h);
        Key(h.finish())
    }
}

/// A stage's result with the key of what it was made from.
pub struct Product<T> {
    key: Key,
    value: Arc<T>,
}

impl<T> Clone for Product<T> {
    fn clone(&self) -> Self {
        Product {
            key: self.key,
            value: self.value.clone(),
        }
    }
}

impl<T> Deref for Product<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.value
    }
}

impl<T> Product<T> {
    /// A value from outside the graph, under a key of its own.
    pub fn source(value: Arc<T>) -> Product<T> {
        Product {
            key: Key::unique(),
            value,
        }
    }

    pub fn key(&self) -> Key {
        self.key
    }

    pub fn arc(&self) -> &Arc<T> {
        &self.value
    }
}

/// What a stage consumes: products, or products that only some scenes need.
pub trait Inputs {
    fn keys(&self, out: &mut Vec<Key>);
}

impl Inputs for () {
    fn keys(&self, _: &mut Vec<Key>) {}
}

impl<T> Inputs for Product<T> {
    fn keys(&self, out: &mut Vec<Key>) {
        out.push(self.key);
    }
}

impl<T: Inputs + ?Sized> Inputs for &T {
    fn keys(&self, out: &mut Vec<Key>) {
        (**self).keys(out);
    }
}

impl<T: Inputs> Inputs for Option<T> {
    fn keys(&self, out: &mut Vec<Key>) {
        // The marker keeps (None, Some(x)) apart from (Some(x), None).
        match self {
            Some(inputs) => {
                out.push(Key(1));
                inputs.keys(out);
            }
            None => out.push(Key(0)),
        }
    }
}

macro_rules! tuple_inputs {
    ($($name:ident)+) => {
        impl<$($name: Inputs),+> Inputs for ($($name,)+) {
            #[allow(non_snake_case)]
            fn keys(&self, out: &mut Vec<Key>) {
                let ($($name,)+) = self;
                $($name.keys(out);)+
            }
        }
    };
}
tuple_inputs!(A);
tuple_inputs!(A B);
tuple_inputs!(A B C);
tuple_inputs!(A B C D);
tuple_inputs!(A B C D E);

/// What a stage's product holds in memory: counted against the memory budget that `--stats`
/// and the status bar show.
pub trait Bytes {
    fn bytes(&self) -> usize;
}

/// A plain buffer (the surface's colours under each pixel).
impl<T> Bytes for Vec<T> {
    fn bytes(&self) -> usize {
        bytes_of(self)
    }
}

/// The bytes of a slice's elements.
pub fn bytes_of<T>(values: &[T]) -> usize {
    std::mem::size_of_val(values)
}

/// A stage's own settings: part of its key.
pub trait Settings: Debug + Clone + PartialEq + Send + 'static {
    /// Whether a result made with `self` is also the result for `wanted`. Default: only for
    /// equal settings.
    fn serves(&self, wanted: &Self) -> bool {
        self == wanted
    }
}

/// A stage with no settings of its own.
impl Settings for () {}

/// How long a stage took in one render, or that it was reused.
#[derive(Clone, Debug, Serialize)]
pub struct StageTime {
    pub stage: Stage,
    pub ms: f64,
    /// False when the stage's cached result was reused.
    pub ran: bool,
}

/// A stage function: its inputs, its settings, an old result whose buffers it may reuse
/// (when nothing else holds it), and the flag to poll.
pub type StageFn<I, S, T, E> = fn(&I, &S, Option<T>, &Cancel) -> Result<T, E>;

/// One stage's cached result, with what it was made from.
struct Slot<S, T> {
    made: Option<(Vec<Key>, S, Product<T>)>,
    /// A result no longer valid, kept to lend its buffers to the next one.
    spare: Option<Arc<T>>,
}

/// A slot whatever its types, so that the cache can hold every stage's in one map.
trait AnySlot: Send {
    fn as_any(&self) -> &dyn Any;
    fn as_any_mut(&mut self) -> &mut dyn Any;
    /// Invalidates the result, keeping its buffers as the spare.
    fn forget(&mut self);
    /// Bytes held by the result and the spare.
    fn bytes(&self) -> usize;
    /// A slot holding the same result (shared, not copied) and no spare.
    fn sharing(&self) -> Box<dyn AnySlot>;
    /// Bytes held beside `other`'s slot: a result both hold (shared) is `other`'s.
    fn bytes_beside(&self, other: &dyn AnySlot) -> usize;
    /// Where the result lies in memory, if there is one.
    fn result_at(&self) -> Option<*const ()>;
}

impl<S: Settings, T: Bytes + Send + Sync + 'static> AnySlot for Slot<S, T> {
    fn as_any(&self) -> &dyn Any {
        self
    }

    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }

    fn forget(&mut self) {
        if let Some((_, _, product)) = self.made.take() {
            self.spare = Some(product.value);
        }
    }

    fn bytes(&self) -> usize {
        let made = self.made.as_ref().map_or(0, |(_, _, p)| p.value.bytes());
        made + self.spare.as_ref().map_or(0, |s| s.bytes())
    }

    fn sharing(&self) -> Box<dyn AnySlot> {
        Box::new(Slot {
            made: self.made.clone(),
            spare: None,
        })
    }

    fn bytes_beside(&self, other: &dyn AnySlot) -> usize {
        match &self.made {
            Some((_, _, product)) if other.result_at() == self.result_at() => {
                self.bytes() - product.value.bytes()
            }
            _ => self.bytes(),
        }
    }

    fn result_at(&self) -> Option<*const ()> {
        let (_, _, product) = self.made.as_ref()?;
        Some(Arc::as_ptr(&product.value).cast())
    }
}

/// The cached results of every stage, one slot per stage.
#[derive(Default)]
pub struct Cache {
    slots: HashMap<Stage, Box<dyn AnySlot>>,
}

impl Cache {
    /// The slot of `stage`, made empty the first time (or if a stage's types changed).
    fn slot<S: Settings, T: Bytes + Send + Sync + 'static>(
        &mut self,
        stage: Stage,
    ) -> &mut Slot<S, T> {
        let fits = self
            .slots
            .get_mut(&stage)
            .is_some_and(|b| b.as_any_mut().is::<Slot<S, T>>());
        if !fits {
            let empty: Slot<S, T> = Slot {
                made: None,
                spare: None,
            };
            self.slots.insert(stage, Box::new(empty));
        }
        match self
            .slots
            .get_mut(&stage)
            .and_then(|b| b.as_any_mut().downcast_mut())
        {
            Some(slot) => slot,
            None => unreachable!("the slot was just made with these types"),
        }
    }

    /// The current result of `stage`, if it has one.
    pub fn current<S: Settings, T: Send + Sync + 'static>(
        &self,
        stage: Stage,
    ) -> Option<Product<T>> {
        let slot = self
            .slots
            .get(&stage)?
            .as_any()
            .downcast_ref::<Slot<S, T>>()?;
        slot.made.as_ref().map(|(_, _, p)| p.clone())
    }

    /// Bytes held by each stage's results and spare buffers, in the stages' order.
    pub fn bytes(&self) -> Vec<(Stage, usize)> {
        Stage::ALL
            .iter()
            .filter_map(|stage| Some((*stage, self.slots.get(stage)?.bytes())))
            .collect()
    }

    /// Bytes held by each stage's results and spare buffers, here and in `other` together: a
    /// result both hold (shared from one load) counted once.
    pub fn bytes_with(&self, other: &Cache) -> Vec<(Stage, usize)> {
        Stage::ALL
            .iter()
            .filter_map(|stage| {
                let bytes = match (self.slots.get(stage), other.slots.get(stage)) {
                    (None, None) => return None,
                    (Some(mine), None) => mine.bytes(),
                    (None, Some(theirs)) => theirs.bytes(),
                    (Some(mine), Some(theirs)) => mine.bytes() + theirs.bytes_beside(&**mine),
                };
                Some((*stage, bytes))
            })
            .collect()
    }

    /// A cache holding the results of `stages` this one holds, shared, and nothing else.
    pub fn sharing(&self, stages: &[Stage]) -> Cache {
        Cache {
            slots: stages
                .iter()
                .filter_map(|stage| Some((*stage, self.slots.get(stage)?.sharing())))
                .collect(),
        }
    }

    /// Marks the results of `stages` invalid; their buffers stay to be reused.
    pub fn forget(&mut self, stages: &[Stage]) {
        for stage in stages {
            if let Some(slot) = self.slots.get_mut(stage) {
                slot.forget();
            }
        }
    }
}

/// One render's pass through the graph: the cache, the flag to poll, who hears of progress,
/// and the time each stage took.
pub struct Run<'a> {
    pub cache: &'a mut Cache,
    pub cancel: &'a Cancel,
    progress: &'a mut dyn FnMut(Stage),
    pub times: Vec<StageTime>,
}

impl<'a> Run<'a> {
    pub fn new(
        cache: &'a mut Cache,
        cancel: &'a Cancel,
        progress: &'a mut dyn FnMut(Stage),
    ) -> Self {
        Run {
            cache,
            cancel,
            progress,
            times: Vec::new(),
        }
    }

    /// The product of `stage` for `inputs` and `settings`: cached, or made by `make`.
    pub fn run<I: Inputs, S: Settings, T: Bytes + Send + Sync + 'static, E>(
        &mut self,
        stage: Stage,
        inputs: I,
        settings: S,
        make: StageFn<I, S, T, E>,
    ) -> Result<Product<T>, E> {
        let mut keys = Vec::new();
        inputs.keys(&mut keys);
        let slot = self.cache.slot::<S, T>(stage);
        if let Some((made_keys, made_settings, product)) = &slot.made
            && *made_keys == keys
            && made_settings.serves(&settings)
        {
            let product = product.clone();
            self.record(stage, 0.0, false);
            return Ok(product);
        }
        (self.progress)(stage);
        let old = slot
            .made
            .take()
            .map(|(_, _, p)| p.value)
            .or(slot.spare.take());
        let old = old.and_then(|v| Arc::try_unwrap(v).ok());
        let start = Instant::now();
        let value = make(&inputs, &settings, old, self.cancel)?;
        let ms = start.elapsed().as_secs_f64() * 1e3;
        let product = Product {
            key: Key::derive(stage, &keys, &settings),
            value: Arc::new(value),
        };
        self.cache.slot::<S, T>(stage).made = Some((keys, settings, product.clone()));
        self.record(stage, ms, true);
        Ok(product)
    }

    /// Runs work that is not cached (it is cheap, and its result is handed out), timed.
    pub fn always<T>(&mut self, stage: Stage, make: impl FnOnce() -> T) -> T {
        (self.progress)(stage);
        let start = Instant::now();
        let value = make();
        self.record(stage, start.elapsed().as_secs_f64() * 1e3, true);
        value
    }

    /// Records a stage's time once per render: asking again for a product already made in
    /// this render (a second consumer) adds nothing.
    pub fn record(&mut self, stage: Stage, ms: f64, ran: bool) {
        if !self.times.iter().any(|t| t.stage == stage) {
            self.times.push(StageTime { stage, ms, ran });
        }
    }
}
