//! The browser player's bindings: the only code that touches wasm-bindgen and web-sys. The
//! playback loop, its rules and its figures are the [`Session`]'s (the same one `surfcast play`
//! drives); this side adds the GPU (the renderer on a canvas, with feature `render`) and turns
//! calls from JavaScript into session calls. Without `render` (the renderer-less build) the page
//! draws the mesh itself: the topology's triangles and UVs once (`mesh_indices`, `mesh_uvs`),
//! and after each frame played its samples' streams (`frame_stream`) and their blend. JavaScript (the page's modules) does what the browser does best: fetch() with
//! byte ranges, createImageBitmap off the main thread, requestAnimationFrame and the DOM; they
//! exchange small JSON messages and byte arrays.

use serde::Serialize;
use wasm_bindgen::prelude::*;

use crate::engine::Event;
use crate::mesh::frame_vertices;
#[cfg(feature = "render")]
use crate::render::{Camera, Renderer};
use crate::session::{ImageRef, Images, Report, Session, SessionConfig, Step};
use crate::stream::{Character, Policy, StreamConfig};
use surfcast_protocol::Limits;
use surfcast_protocol::manifest::TextureCodec;

fn js_err(e: impl std::fmt::Display) -> JsValue {
    JsValue::from_str(&e.to_string())
}

/// A message to the page (serde_json's serializer only: no `Value` in the build, which keeps it
/// small).
fn json(v: &impl Serialize) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

/// Seconds between a chunk's arrival and its first frame that a browser needs to decode its images.
const WEB_DECODE_LEAD_S: f64 = 0.2;

#[derive(Serialize)]
struct GraphMsg<'a> {
    name: &'a str,
    fps: f64,
    chunk_frames: u16,
    /// The texture ladder played: "av1" or "jpeg".
    texture_codec: &'static str,
    default: u16,
    motions: Vec<MotionMsg<'a>>,
    parametric: Vec<NodeMsg<'a>>,
    levels: &'a [surfcast_protocol::manifest::TextureLevel],
}

#[derive(Serialize)]
struct MotionMsg<'a> {
    name: &'a str,
    frames: u32,
    #[serde(rename = "loop")]
    looping: bool,
}

#[derive(Serialize)]
struct NodeMsg<'a> {
    name: &'a str,
    parameter: &'a str,
    min: f32,
    max: f32,
    motions: &'a [u16],
}

#[derive(Serialize)]
struct FetchMsg<'a> {
    id: u64,
    path: &'a str,
    start: u64,
    end: u64,
}

#[derive(Serialize)]
struct PlanMsg<'a> {
    start: Vec<FetchMsg<'a>>,
    cancel: Vec<u64>,
}

#[derive(Serialize)]
struct StatsMsg<'a> {
    #[serde(flatten)]
    report: Report,
    backend: &'a str,
    texture_level_drawn: Option<u8>,
    playback_log: Vec<String>,
}

/// The topology file a manifest names (the page fetches it before creating the player).
#[wasm_bindgen]
pub fn topology_path(manifest: &[u8]) -> Result<String, JsValue> {
    surfcast_protocol::Manifest::decode(manifest, &Limits::default()).map(|m| m.topology.path).map_err(js_err)
}

/// The codec strings of a manifest's video ladders, as JSON: `[[codec, [string, ...]], ...]` in
/// the manifest's order (AV1, then H.264, where baked): the page asks
/// `VideoDecoder.isConfigSupported` about each before it picks a ladder.
#[wasm_bindgen]
pub fn video_codec_strings(manifest: &[u8]) -> Result<String, JsValue> {
    let m = surfcast_protocol::Manifest::decode(manifest, &Limits::default()).map_err(js_err)?;
    let mut ladders: Vec<(&str, Vec<&str>)> = Vec::new();
    for l in m.textures.levels.iter().filter(|l| l.codec.is_video()) {
        match ladders.iter_mut().find(|(c, _)| *c == l.codec.name()) {
            Some((_, strings)) => strings.push(&l.codec_string),
            None => ladders.push((l.codec.name(), vec![&l.codec_string])),
        }
    }
    Ok(json(&ladders))
}

/// The geometry pack a manifest names (pack 0).
#[wasm_bindgen]
pub fn geometry_pack_path(manifest: &[u8]) -> Result<String, JsValue> {
    let m = surfcast_protocol::Manifest::decode(manifest, &Limits::default()).map_err(js_err)?;
    m.packs.first().map(|p| p.path.clone()).ok_or_else(|| js_err("the manifest names no packs"))
}

/// The paths of the packs a manifest names, in order, as JSON.
#[wasm_bindgen]
pub fn pack_paths(manifest: &[u8]) -> Result<String, JsValue> {
    let m = surfcast_protocol::Manifest::decode(manifest, &Limits::default()).map_err(js_err)?;
    Ok(json(&m.packs.iter().map(|p| p.path.as_str()).collect::<Vec<_>>()))
}

/// Geometry decoding speed here (frames/s): every geometry chunk of the character, verified,
/// decoded and dequantised, repeated until a run lasts 0.2 s; the median of 5 runs (as
/// `surfcast inspect --decode` measures natively, which skips the CRC check).
#[wasm_bindgen]
pub fn decode_rate(manifest: &[u8], topology: &[u8], pack: &[u8]) -> Result<f64, JsValue> {
    let c = Character::load(manifest, topology, Limits::default()).map_err(js_err)?;
    let mut chunks = Vec::new();
    for (m, motion) in c.manifest.motions.iter().enumerate() {
        for (k, r) in motion.geometry.iter().enumerate() {
            let bytes = usize::try_from(r.offset)
                .ok()
                .and_then(|o| pack.get(o..o + r.length as usize))
                .ok_or_else(|| js_err("the pack is shorter than the manifest says"))?;
            chunks.push((m, k, bytes));
        }
    }
    let now = || js_sys::Date::now() / 1000.0;
    let mut rates = Vec::new();
    for _ in 0..5 {
        let t = now();
        let mut frames = 0usize;
        while frames == 0 || now() - t < 0.2 {
            for &(m, k, bytes) in &chunks {
                frames += c.decode_geometry(m, k, bytes).map_err(js_err)?.positions.len();
            }
        }
        rates.push(frames as f64 / (now() - t));
    }
    rates.sort_by(f64::total_cmp);
    Ok(rates[2])
}

/// One frame of a character as the page's own renderer draws it, for comparing its picture with
/// `surfcast render`'s still of the same frame: `[stream, jpeg, level]`, the frame's stream
/// (placed as a motion's first frame is, per render vertex a position and its normal), the JPEG
/// of its texture at the largest JPEG level, and that level's index in the manifest (`surfcast
/// render --level`). `packs`: every pack the manifest names, in order.
#[cfg(not(feature = "render"))]
#[wasm_bindgen]
pub fn still(manifest: &[u8], topology: &[u8], packs: js_sys::Array, motion: &str, frame: u32) -> Result<js_sys::Array, JsValue> {
    let c = Character::load(manifest, topology, Limits::default()).map_err(js_err)?;
    let packs: Vec<Vec<u8>> = packs.iter().map(|p| js_sys::Uint8Array::new(&p).to_vec()).collect();
    let m = &c.manifest;
    let level = (0..m.textures.levels.len())
        .filter(|&i| m.textures.levels[i].codec == TextureCodec::Jpeg)
        .max_by_key(|&i| (m.textures.levels[i].width, std::cmp::Reverse(i)))
        .ok_or_else(|| js_err("the character has no JPEG level"))?;
    let place = c.frame_place(motion, frame, level).map_err(js_err)?;
    let bytes = |r| crate::stream::chunk_bytes(&packs, r).map_err(js_err);
    let geo = c.decode_geometry(place.motion, place.chunk, bytes(&place.geometry)?).map_err(js_err)?;
    let positions = geo.points(frame).ok_or_else(|| js_err("the frame is not in its chunk"))?;
    let stream = frame_vertices(&c.topology, &positions, crate::engine::Placement::default());
    let images = c.texture_images(&place.texture, level, bytes(&place.texture)?).map_err(js_err)?;
    let jpeg = images.get(place.image).or(images.last()).ok_or_else(|| js_err("no texture image"))?;
    let out = js_sys::Array::new();
    out.push(&js_sys::Float32Array::from(stream.as_slice()));
    out.push(&js_sys::Uint8Array::from(*jpeg));
    out.push(&JsValue::from(level as u32));
    Ok(out)
}

#[cfg(feature = "render")]
/// The browser's GPU: a device and the canvas's surface, made while the character's first chunks
/// download (`Gpu.create`), then handed to the player (`WebPlayer.attach`). The backend is the
/// browser's WebGPU (the `webgpu` build).
#[wasm_bindgen]
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    view_format: wgpu::TextureFormat,
    backend: String,
}

#[cfg(feature = "render")]
impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gpu").field("backend", &self.backend).finish()
    }
}

#[cfg(feature = "render")]
#[wasm_bindgen]
impl Gpu {
    pub async fn create(canvas: web_sys::HtmlCanvasElement) -> Result<Gpu, JsValue> {
        let (w, h) = (canvas.width().max(1), canvas.height().max(1));
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::BROWSER_WEBGPU;
        let instance = wgpu::Instance::new(desc);
        let surface = instance.create_surface(wgpu::SurfaceTarget::Canvas(canvas)).map_err(js_err)?;
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                force_fallback_adapter: false,
                compatible_surface: Some(&surface),
                apply_limit_buckets: false,
            })
            .await
            .map_err(js_err)?;
        let backend = format!("{:?}", adapter.get_info().backend);
        let limits = wgpu::Limits::downlevel_webgl2_defaults().using_resolution(adapter.limits());
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor { label: Some("surfcast"), required_limits: limits, ..Default::default() })
            .await
            .map_err(js_err)?;
        let caps = surface.get_capabilities(&adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(wgpu::TextureFormat::is_srgb)
            .or_else(|| caps.formats.first().copied())
            .ok_or_else(|| js_err("the canvas offers no format"))?;
        // WebGPU canvases are not sRGB: draw through an sRGB view of them.
        let view_format = format.add_srgb_suffix();
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            format,
            width: w,
            height: h,
            present_mode: wgpu::PresentMode::AutoVsync,
            desired_maximum_frame_latency: 2,
            alpha_mode: caps.alpha_modes.first().copied().unwrap_or(wgpu::CompositeAlphaMode::Auto),
            view_formats: if view_format == format { Vec::new() } else { vec![view_format] },
            color_space: wgpu::SurfaceColorSpace::Auto,
        };
        surface.configure(&device, &config);
        Ok(Gpu { device, queue, surface, config, view_format, backend })
    }
}

#[cfg(feature = "render")]
/// What draws: the renderer on the GPU it was made for.
struct Screen {
    renderer: Renderer,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    view_format: wgpu::TextureFormat,
}

#[wasm_bindgen]
pub struct WebPlayer {
    session: Session,
    /// None until `attach`: the session fetches meanwhile; frames step once it can draw them.
    #[cfg(feature = "render")]
    screen: Option<Screen>,
    #[cfg(feature = "render")]
    camera: Camera,
    /// The drawing backend ("core" in the renderer-less build).
    backend: String,
    /// The frame played last: each sample's stream (placed position and normal per render
    /// vertex) and weight.
    streams: Vec<(Vec<f32>, f32)>,
}

impl std::fmt::Debug for WebPlayer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WebPlayer").field("character", &self.session.character().manifest.name).field("backend", &self.backend).finish()
    }
}

fn images_json(v: &[ImageRef]) -> String {
    json(&v.iter().map(|i| (i.motion, i.frame, i.level)).collect::<Vec<_>>())
}

#[wasm_bindgen]
impl WebPlayer {
    /// A player from the bytes of a character's manifest and topology, started at `now_s`. It
    /// plans and takes data at once; it draws after `attach`.
    /// `download_all`: the paper's client (everything at the best level before the first frame,
    /// no memory budget), for comparisons.
    #[wasm_bindgen(constructor)]
    /// `texture_codecs`: what the page decodes, preferred first, comma-separated (`av1,h264,jpeg`
    /// where `VideoDecoder` takes both video ladders, `h264,jpeg` where it takes only H.264 in
    /// hardware, `jpeg` without WebCodecs).
    pub fn new(
        manifest: Vec<u8>,
        topology: Vec<u8>,
        memory_budget: f64,
        download_all: bool,
        texture_codecs: &str,
        now_s: f64,
    ) -> Result<WebPlayer, JsValue> {
        let texture_codecs: Vec<TextureCodec> = texture_codecs.split(',').filter_map(|c| TextureCodec::from_name(c.trim())).collect();
        // A browser decodes a chunk's JPEGs after it arrives (createImageBitmap, a few ms each at
        // 1024): a chunk is due that much before its first frame.
        let lead = StreamConfig { decode_lead_s: WEB_DECODE_LEAD_S, texture_codecs, ..StreamConfig::default() };
        let stream = if download_all {
            StreamConfig { policy: Policy::DownloadAll, memory_budget: u64::MAX, ..lead }
        } else {
            StreamConfig { memory_budget: memory_budget as u64, ..lead }
        };
        let session =
            Session::new(&manifest, &topology, SessionConfig { stream, images: Images::Decoded, ..SessionConfig::default() }, now_s)
                .map_err(js_err)?;
        #[cfg(feature = "render")]
        let (lo, hi) = session.character().bounds();
        Ok(WebPlayer {
            session,
            #[cfg(feature = "render")]
            screen: None,
            #[cfg(feature = "render")]
            camera: Camera::framing(lo, hi),
            backend: if cfg!(feature = "render") { String::new() } else { "core".into() },
            streams: Vec::new(),
        })
    }

    /// The topology's triangles as render-vertex indices (three per triangle), for a page that
    /// draws the mesh itself.
    #[cfg(not(feature = "render"))]
    pub fn mesh_indices(&self) -> js_sys::Uint32Array {
        let t = &self.session.character().topology;
        let flat: Vec<u32> = t.triangles.iter().flatten().copied().collect();
        js_sys::Uint32Array::from(flat.as_slice())
    }

    /// The topology's UVs per render vertex (u, v in 0..1, v down the image).
    #[cfg(not(feature = "render"))]
    pub fn mesh_uvs(&self) -> js_sys::Float32Array {
        js_sys::Float32Array::from(crate::mesh::uvs(&self.session.character().topology).as_slice())
    }

    /// The box the character's frames lie in: `[min x, y, z, max x, y, z]`, metres.
    #[cfg(not(feature = "render"))]
    pub fn bounds(&self) -> js_sys::Float32Array {
        let (lo, hi) = self.session.character().bounds();
        js_sys::Float32Array::from([lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]].as_slice())
    }

    /// Sample `slot`'s stream of the frame played last (per render vertex: placed position, then
    /// normal; six floats), or nothing (no frame yet, or a frame of one sample and slot 1).
    #[cfg(not(feature = "render"))]
    pub fn frame_stream(&self, slot: usize) -> Option<js_sys::Float32Array> {
        self.streams.get(slot).map(|(v, _)| js_sys::Float32Array::from(v.as_slice()))
    }

    /// The weight of sample 1 in the frame played last (0 when it has one sample).
    #[cfg(not(feature = "render"))]
    pub fn blend(&self) -> f32 {
        self.streams.get(1).map_or(0.0, |s| s.1)
    }

    /// Gives the player its GPU: the topology goes up once, and frames step from now on.
    #[cfg(feature = "render")]
    pub fn attach(&mut self, gpu: Gpu) {
        let c = self.session.character();
        let renderer = Renderer::new(&gpu.device, &gpu.queue, gpu.view_format, &c.topology, c.bounds());
        self.backend = gpu.backend;
        self.screen = Some(Screen { renderer, surface: gpu.surface, config: gpu.config, view_format: gpu.view_format });
    }

    /// The graph as JSON: motions (name, frames, loop), the default, parametric nodes, and the
    /// texture levels (size, displayed PSNR, bitrate).
    pub fn graph(&self) -> String {
        let g = self.session.graph();
        let m = &self.session.character().manifest;
        json(&GraphMsg {
            name: &m.name,
            fps: self.session.fps(),
            chunk_frames: m.chunk_frames,
            texture_codec: self.session.character().texture_codec().name(),
            default: g.default_motion,
            motions: g.motions.iter().map(|m| MotionMsg { name: &m.name, frames: m.frames, looping: m.looping }).collect(),
            parametric: g
                .parametric
                .iter()
                .map(|p| NodeMsg {
                    name: &p.name,
                    parameter: &p.parameter,
                    min: p.values[0],
                    max: p.values[p.values.len() - 1],
                    motions: &p.motions,
                })
                .collect(),
            levels: &m.textures.levels,
        })
    }

    /// Motions reachable now (a path exists from the current motion), as JSON indices.
    pub fn reachable(&self) -> String {
        let here = self.session.engine().current_motion();
        let g = self.session.graph();
        json(&(0..g.motions.len() as u16).filter(|&m| m != here && g.path(here, m).is_some()).collect::<Vec<u16>>())
    }

    /// The fetches to start and cancel now: `{"start":[{id,path,start,end}], "cancel":[id]}`.
    pub fn plan(&mut self, now_s: f64) -> String {
        let plan = self.session.plan(now_s);
        json(&PlanMsg {
            start: plan
                .start
                .iter()
                .map(|r| FetchMsg { id: r.id, path: self.session.pack_path(r.pack), start: r.start, end: r.end })
                .collect(),
            cancel: plan.cancel,
        })
    }

    /// Bytes of fetch `id`, in order; each chunk is handed to the session when it is whole.
    pub fn data(&mut self, id: f64, bytes: &[u8]) {
        self.session.on_data(id as u64, bytes);
    }

    /// Fetch `id` ended: whole (`ok`, after `first_byte_s` waiting for its first byte) or failed
    /// (retried later with backoff).
    pub fn done(&mut self, id: f64, ok: bool, now_s: f64, first_byte_s: f64) {
        self.session.on_done(id as u64, if ok { Ok(first_byte_s) } else { Err(()) }, now_s);
    }

    /// The texture images to decode now, as JSON `[[motion, frame, level, certain], ...]`,
    /// soonest first (certain: 1 for the frames ahead, 0 for what a click would show); each is taken as being decoded until `image_decoded` or `image_failed`.
    pub fn images_to_decode(&mut self, ahead: u32) -> String {
        let marked = self.session.images_to_decode_marked(ahead);
        json(&marked.iter().map(|(i, certain)| (i.motion, i.frame, i.level, u8::from(*certain))).collect::<Vec<_>>())
    }

    /// One frame in how many whose images `images_to_decode` asks for (the page's pace): a
    /// video decoder that gives out every frame of a chunk need make images of those only.
    pub fn image_stride(&self) -> u32 {
        self.session.image_stride()
    }

    /// The JPEG of a frame's texture at the level held (for createImageBitmap).
    pub fn texture_jpeg(&self, motion: u16, frame: u32) -> Option<Vec<u8>> {
        self.session.encoded_image(motion, frame).map(|(_, j)| j.to_vec())
    }

    /// Every temporal unit of the AV1 chunk holding a frame (at the level held), from its key
    /// frame: a `VideoDecoder` is fed them in order. Empty when the chunk is not held.
    pub fn texture_units(&self, motion: u16, frame: u32) -> js_sys::Array {
        let out = js_sys::Array::new();
        if let Some((_, _, units)) = self.session.encoded_chunk(motion, frame) {
            for u in units {
                out.push(&js_sys::Uint8Array::from(u));
            }
        }
        out
    }

    /// The texture level held for a frame (-1: none).
    pub fn texture_level(&self, motion: u16, frame: u32) -> i32 {
        self.session.stream().texture_level(self.session.character(), motion, frame).map_or(-1, i32::from)
    }

    /// The page decoded an image; false: the session keeps a better one (close this one).
    pub fn image_decoded(&mut self, motion: u16, frame: u32, level: u8) -> bool {
        self.session.image_decoded(ImageRef { motion, frame, level })
    }

    /// The image did not decode: its chunk is fetched again.
    pub fn image_failed(&mut self, motion: u16, frame: u32) {
        self.session.image_failed(motion, frame);
    }

    /// The page gave up decoding the image (its decoder was closed): it is asked for again.
    pub fn image_cancelled(&mut self, motion: u16, frame: u32) {
        self.session.image_cancelled(motion, frame);
    }

    /// Decoded images to free, as JSON `[[motion, frame], ...]`.
    pub fn images_to_drop(&mut self, keep: usize) -> String {
        json(&self.session.images_to_drop(keep))
    }

    /// Plays the frames due at `now_s` (catching up when the page draws slower than the
    /// character): 0 nothing due, 1 a frame was played (its geometry is on the GPU; bind the
    /// images `current_images` names), 2 a stall.
    pub fn step(&mut self, now_s: f64) -> u8 {
        #[cfg(feature = "render")]
        if self.screen.is_none() {
            return 0;
        }
        match self.session.step(now_s) {
            Step::Idle | Step::Drew(0) => 0,
            Step::Drew(_) => {
                self.make_streams();
                #[cfg(feature = "render")]
                self.upload_geometry();
                1
            }
            Step::Stalled => 2,
        }
    }

    /// The streams of the frame played last, from its samples.
    fn make_streams(&mut self) {
        let Some(tick) = self.session.current().map(|f| f.tick.clone()) else { return };
        self.streams.clear();
        for s in &tick.samples {
            if let Some(p) = self.session.positions(s.motion, s.frame) {
                let p: Vec<[f32; 3]> = p.chunks_exact(3).map(|v| [v[0], v[1], v[2]]).collect();
                self.streams.push((frame_vertices(&self.session.character().topology, &p, s.placement), s.weight));
            }
        }
    }

    #[cfg(feature = "render")]
    fn upload_geometry(&mut self) {
        let Some(screen) = &mut self.screen else { return };
        match self.streams.as_slice() {
            [(a, _)] => screen.renderer.set_frames(a, None),
            [(a, _), (b, w)] => screen.renderer.set_frames(a, Some((b, *w))),
            _ => {}
        }
    }

    /// The images to bind for the frame played last, one per sample, as JSON
    /// `[[motion, frame, level], ...]`; `null` to keep the images on the GPU (the same images,
    /// or an earlier frame's while this one's decode).
    pub fn current_images(&self) -> String {
        self.session.current().filter(|f| f.rebind).and_then(|f| f.images.as_deref()).map_or_else(|| "null".to_string(), images_json)
    }

    /// Engine frames played so far.
    pub fn frames_played(&self) -> f64 {
        self.session.frames_played() as f64
    }

    /// Whether a frame has been played (the canvas shows the character).
    pub fn playing(&self) -> bool {
        self.session.current().is_some()
    }

    /// Copies a decoded image into texture slot 0 (frame a) or 1 (frame b).
    #[cfg(feature = "render")]
    pub fn set_texture(&mut self, slot: usize, bitmap: web_sys::ImageBitmap) {
        let Some(screen) = &mut self.screen else { return };
        let (w, h) = (bitmap.width(), bitmap.height());
        let queue = screen.renderer.queue().clone();
        let texture = screen.renderer.texture_slot(slot, w, h);
        queue.copy_external_image_to_texture(
            &wgpu::CopyExternalImageSourceInfo {
                source: wgpu::ExternalImageSource::ImageBitmap(bitmap),
                origin: wgpu::Origin2d::ZERO,
                flip_y: false,
            },
            wgpu::CopyExternalImageDestInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
                color_space: wgpu::PredefinedColorSpace::Srgb,
                premultiplied_alpha: false,
            },
            wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        );
    }

    /// Draws the current frame to the canvas.
    #[cfg(feature = "render")]
    pub fn draw(&mut self) -> Result<(), JsValue> {
        let Some(s) = &mut self.screen else { return Ok(()) };
        let frame = match s.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(f) | wgpu::CurrentSurfaceTexture::Suboptimal(f) => f,
            other => {
                s.surface.configure(s.renderer.device(), &s.config);
                return Err(js_err(format!("canvas frame unavailable: {other:?}")));
            }
        };
        let view = frame.texture.create_view(&wgpu::TextureViewDescriptor { format: Some(s.view_format), ..Default::default() });
        s.renderer.draw(&view, (s.config.width, s.config.height), &self.camera);
        s.renderer.queue().present(frame);
        Ok(())
    }

    #[cfg(feature = "render")]
    pub fn resize(&mut self, width: u32, height: u32) {
        let Some(s) = &mut self.screen else { return };
        if width > 0 && height > 0 && (width, height) != (s.config.width, s.config.height) {
            s.config.width = width;
            s.config.height = height;
            s.surface.configure(s.renderer.device(), &s.config);
        }
    }

    #[cfg(feature = "render")]
    pub fn orbit(&mut self, dyaw: f32, dpitch: f32) {
        self.camera.orbit(dyaw, dpitch);
    }

    #[cfg(feature = "render")]
    pub fn zoom(&mut self, factor: f32) {
        self.camera.zoom(factor);
    }

    /// Asks for a motion at `now_s` (the page's clock, for the latency figures).
    pub fn request(&mut self, motion: u16, now_s: f64) {
        self.session.request(motion, now_s);
    }

    pub fn set_parameter(&mut self, node: usize, value: f32) {
        self.session.set_parameter(node, value);
    }

    pub fn sequence(&mut self, motions: Vec<u16>, now_s: f64) {
        self.session.sequence(&motions, now_s);
    }

    /// The current parameter of the node playing, or NaN.
    pub fn parameter(&self) -> f32 {
        self.session.current().and_then(|f| f.tick.parameter).unwrap_or(f32::NAN)
    }

    pub fn current_motion(&self) -> u16 {
        self.session.engine().current_motion()
    }

    /// Per motion, per chunk: the texture level held (-1: nothing), as JSON, for the buffer bars.
    pub fn buffer(&self) -> String {
        json(&self.session.buffer().iter().map(|row| row.iter().map(|l| l.map_or(-1, i32::from)).collect::<Vec<i32>>()).collect::<Vec<_>>())
    }

    /// The session's report at `now_s` (the fields of `surfcast play --json`; the page adds
    /// its own ttff_ms, fps and fetch log), with the backend, the level drawn now and the
    /// playback log.
    pub fn stats(&self, now_s: f64) -> String {
        let playback_log = self
            .session
            .events()
            .iter()
            .map(|(t, _, e)| {
                let what = match e {
                    Event::Requested { motion } => format!("requested {motion}"),
                    Event::TransitionStart { from, to, from_frame, to_frame, half_window } => {
                        format!("transition {from}->{to} {from_frame}->{to_frame} L={half_window}")
                    }
                    Event::Arrived { motion } => format!("arrived {motion}"),
                    other => format!("{other:?}"),
                };
                // Milliseconds as "s.mmm", in integers: no fixed-precision float formatting in
                // the build for one log line.
                let ms = (t.max(0.0) * 1000.0).round() as u64;
                format!("{}.{:03} {what}", ms / 1000, ms % 1000)
            })
            .collect();
        let texture_level_drawn = self.session.current().and_then(|f| f.levels.first().copied());
        json(&StatsMsg { report: self.session.report(now_s), backend: &self.backend, texture_level_drawn, playback_log })
    }
}
