//! The browser player: the only code that touches wasm-bindgen and web-sys. JavaScript (the
//! page's `surfcast.js`) does what the browser does best: fetch() with byte ranges,
//! createImageBitmap off the main thread, requestAnimationFrame and the DOM. This side holds the
//! character, the engine, the stream and the renderer, and exchanges small JSON messages and
//! byte arrays with it.

use std::sync::Arc;

use wasm_bindgen::prelude::*;

use crate::engine::latency::{Latency, latencies};
use crate::engine::{Engine, Event, MotionGraph, Tick};
use crate::render::{Camera, Renderer, frame_vertices};
use crate::stream::{Character, Policy, Stream, StreamConfig};
use surfcast_protocol::Limits;

fn js_err(e: impl std::fmt::Display) -> JsValue {
    JsValue::from_str(&e.to_string())
}

fn json(v: &serde_json_lite::Value) -> String {
    v.to_string()
}

/// A tiny JSON writer (the player sends few, small messages; no serde in the wasm build).
mod serde_json_lite {
    #[derive(Debug, Clone)]
    pub enum Value {
        Null,
        Bool(bool),
        Num(f64),
        Str(String),
        Arr(Vec<Value>),
        Obj(Vec<(&'static str, Value)>),
    }

    impl std::fmt::Display for Value {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            match self {
                Value::Null => f.write_str("null"),
                Value::Bool(b) => write!(f, "{b}"),
                Value::Num(n) if n.is_finite() => write!(f, "{n}"),
                Value::Num(_) => f.write_str("null"),
                Value::Str(s) => {
                    f.write_str("\"")?;
                    for c in s.chars() {
                        match c {
                            '"' => f.write_str("\\\"")?,
                            '\\' => f.write_str("\\\\")?,
                            c if (c as u32) < 0x20 => write!(f, "\\u{:04x}", c as u32)?,
                            c => write!(f, "{c}")?,
                        }
                    }
                    f.write_str("\"")
                }
                Value::Arr(v) => {
                    f.write_str("[")?;
                    for (i, x) in v.iter().enumerate() {
                        if i > 0 {
                            f.write_str(",")?;
                        }
                        write!(f, "{x}")?;
                    }
                    f.write_str("]")
                }
                Value::Obj(v) => {
                    f.write_str("{")?;
                    for (i, (k, x)) in v.iter().enumerate() {
                        if i > 0 {
                            f.write_str(",")?;
                        }
                        write!(f, "\"{k}\":{x}")?;
                    }
                    f.write_str("}")
                }
            }
        }
    }
}

use serde_json_lite::Value;

fn num(x: impl Into<f64>) -> Value {
    Value::Num(x.into())
}

fn latency_json(l: &Latency) -> Value {
    Value::Obj(vec![("count", num(l.count as f64)), ("mean", num(l.mean)), ("p95", num(l.p95)), ("max", num(l.max))])
}

/// The topology file a manifest names (the page fetches it before creating the player).
#[wasm_bindgen]
pub fn topology_path(manifest: &[u8]) -> Result<String, JsValue> {
    surfcast_protocol::Manifest::decode(manifest, &Limits::default()).map(|m| m.topology.path).map_err(js_err)
}

/// The geometry pack a manifest names (pack 0).
#[wasm_bindgen]
pub fn geometry_pack_path(manifest: &[u8]) -> Result<String, JsValue> {
    let m = surfcast_protocol::Manifest::decode(manifest, &Limits::default()).map_err(js_err)?;
    m.packs.first().map(|p| p.path.clone()).ok_or_else(|| js_err("the manifest names no packs"))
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
            let bytes = usize::try_from(r.offset).ok().and_then(|o| pack.get(o..o + r.length as usize)).ok_or_else(|| js_err("the pack is shorter than the manifest says"))?;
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

/// The browser's GPU: a device and the canvas's surface, made while the character's first chunks
/// download (`Gpu.create`), then handed to the player (`WebPlayer.attach`). The backend is the
/// build's: WebGPU in the `webgpu` build, WebGL2 in the `webgl` one.
#[wasm_bindgen]
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    view_format: wgpu::TextureFormat,
    backend: String,
}

impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gpu").field("backend", &self.backend).finish()
    }
}

#[wasm_bindgen]
impl Gpu {
    pub async fn create(canvas: web_sys::HtmlCanvasElement) -> Result<Gpu, JsValue> {
        let (w, h) = (canvas.width().max(1), canvas.height().max(1));
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = if cfg!(feature = "webgpu") { wgpu::Backends::BROWSER_WEBGPU } else { wgpu::Backends::GL };
        let instance = wgpu::Instance::new(desc);
        let surface = instance.create_surface(wgpu::SurfaceTarget::Canvas(canvas)).map_err(js_err)?;
        let adapter = instance.request_adapter(&wgpu::RequestAdapterOptions { power_preference: wgpu::PowerPreference::HighPerformance, force_fallback_adapter: false, compatible_surface: Some(&surface), apply_limit_buckets: false }).await.map_err(js_err)?;
        let backend = format!("{:?}", adapter.get_info().backend);
        let limits = wgpu::Limits::downlevel_webgl2_defaults().using_resolution(adapter.limits());
        let (device, queue) = adapter.request_device(&wgpu::DeviceDescriptor { label: Some("surfcast"), required_limits: limits, ..Default::default() }).await.map_err(js_err)?;
        let caps = surface.get_capabilities(&adapter);
        let format = caps.formats.iter().copied().find(wgpu::TextureFormat::is_srgb).or_else(|| caps.formats.first().copied()).ok_or_else(|| js_err("the canvas offers no format"))?;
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

/// What draws: the renderer on the GPU it was made for.
struct Screen {
    renderer: Renderer,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    view_format: wgpu::TextureFormat,
}

#[wasm_bindgen]
pub struct WebPlayer {
    character: Character,
    engine: Engine,
    stream: Stream,
    /// None until `attach`: the stream fetches meanwhile; frames step once it can draw them.
    screen: Option<Screen>,
    camera: Camera,
    decoded: Vec<((u16, u32), Vec<Vec<f32>>, u32)>,
    current: Option<Tick>,
    backend: String,
    frames_played: u64,
    stalls: u64,
    stall_s: f64,
    in_stall: bool,
    last_step: Option<f64>,
    log: Vec<String>,
    logged: usize,
    /// (time s, engine tick) of each request, and the engine's events with the time of the
    /// frame they happened at: the transition latency, as `surfcast play` measures it.
    requests: Vec<(f64, u64)>,
    events: Vec<(f64, u64, Event)>,
    /// Bytes of the manifest and the topology (the page fetched them).
    start_bytes: (u64, u64),
}

impl std::fmt::Debug for WebPlayer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WebPlayer").field("character", &self.character.manifest.name).field("backend", &self.backend).field("frames_played", &self.frames_played).finish()
    }
}

#[wasm_bindgen]
impl WebPlayer {
    /// A player from the bytes of a character's manifest and topology. It plans and takes data
    /// at once; it draws after `attach`.
    /// `download_all`: the paper's client (everything at the best level before the first frame,
    /// no memory budget), for comparisons.
    #[wasm_bindgen(constructor)]
    pub fn new(manifest: Vec<u8>, topology: Vec<u8>, memory_budget: f64, download_all: bool) -> Result<WebPlayer, JsValue> {
        let character = Character::load(&manifest, &topology, Limits::default()).map_err(js_err)?;
        let graph = Arc::new(MotionGraph::from_manifest(&character.manifest));
        let engine = Engine::new(graph, None);
        let config = if download_all { StreamConfig { policy: Policy::DownloadAll, memory_budget: u64::MAX, ..StreamConfig::default() } } else { StreamConfig { memory_budget: memory_budget as u64, ..StreamConfig::default() } };
        let stream = Stream::new(&character, config);
        let (lo, hi) = character.bounds();
        let camera = Camera::framing(lo, hi);
        Ok(WebPlayer { character, engine, stream, screen: None, camera, decoded: Vec::new(), current: None, backend: String::new(), frames_played: 0, stalls: 0, stall_s: 0.0, in_stall: false, last_step: None, log: Vec::new(), logged: 0, requests: Vec::new(), events: Vec::new(), start_bytes: (manifest.len() as u64, topology.len() as u64) })
    }

    /// Gives the player its GPU: the topology goes up once, and frames step from now on.
    pub fn attach(&mut self, gpu: Gpu) {
        let renderer = Renderer::new(&gpu.device, &gpu.queue, gpu.view_format, &self.character.topology, self.character.bounds());
        self.backend = gpu.backend;
        self.screen = Some(Screen { renderer, surface: gpu.surface, config: gpu.config, view_format: gpu.view_format });
    }

    /// The graph as JSON: motions (name, frames, loop), the default, parametric nodes.
    pub fn graph(&self) -> String {
        let g = self.engine.graph();
        let motions = g.motions.iter().map(|m| Value::Obj(vec![("name", Value::Str(m.name.clone())), ("frames", num(m.frames)), ("loop", Value::Bool(m.looping))])).collect();
        let nodes = g.parametric.iter().map(|p| Value::Obj(vec![("name", Value::Str(p.name.clone())), ("parameter", Value::Str(p.parameter.clone())), ("min", num(p.values[0])), ("max", num(p.values[p.values.len() - 1])), ("motions", Value::Arr(p.motions.iter().map(|&m| num(m)).collect()))])).collect();
        json(&Value::Obj(vec![("name", Value::Str(self.character.manifest.name.clone())), ("fps", num(g.motions.first().map_or(25.0, |m| m.fps))), ("default", num(g.default_motion)), ("motions", Value::Arr(motions)), ("parametric", Value::Arr(nodes))]))
    }

    /// Motions reachable now (a path exists from the current motion), as JSON indices.
    pub fn reachable(&self) -> String {
        let here = self.engine.current_motion();
        let g = self.engine.graph();
        json(&Value::Arr((0..g.motions.len() as u16).filter(|&m| m != here && g.path(here, m).is_some()).map(num).collect()))
    }

    /// The fetches to start and cancel now: `{"start":[{id,pack,path,start,end}], "cancel":[id]}`.
    pub fn plan(&mut self, now_s: f64) -> String {
        let plan = self.stream.plan(&self.character, &self.engine, now_s);
        let mut start = Vec::new();
        for r in plan.start {
            let path = self.character.manifest.packs.get(usize::from(r.pack)).map(|p| p.path.clone()).unwrap_or_default();
            start.push(Value::Obj(vec![("id", num(r.id as f64)), ("path", Value::Str(path)), ("start", num(r.start as f64)), ("end", num(r.end as f64))]));
        }
        json(&Value::Obj(vec![("start", Value::Arr(start)), ("cancel", Value::Arr(plan.cancel.iter().map(|&i| num(i as f64)).collect()))]))
    }

    /// Bytes of fetch `id`, in order; each chunk is handed to the stream when it is whole.
    pub fn data(&mut self, id: f64, bytes: &[u8]) {
        self.stream.on_data(&self.character, id as u64, bytes, &self.engine);
    }

    /// Fetch `id` ended: whole (`ok`, after `first_byte_s` waiting for its first byte) or failed
    /// (retried later with backoff).
    pub fn done(&mut self, id: f64, ok: bool, now_s: f64, first_byte_s: f64) {
        self.stream.on_done(id as u64, if ok { Ok(first_byte_s) } else { Err(()) }, now_s);
    }

    /// The texture images the next frames need, as JSON `[[motion, frame, level], ...]` (the
    /// current frame's first): the page decodes them with createImageBitmap ahead of time.
    pub fn wanted_textures(&mut self, ahead: u32) -> String {
        let mut out: Vec<(u16, u32, u8)> = Vec::new();
        let mut alternatives: Vec<(u32, u16, u32)> = Vec::new();
        for need in self.engine.plan(ahead * 4, 3) {
            if need.likelihood >= 1.0 && need.ticks_ahead > ahead {
                continue;
            }
            let Some(level) = self.stream.texture_level(&self.character, need.motion, need.frame) else { continue };
            if need.likelihood >= 1.0 {
                out.push((need.motion, need.frame, level));
            } else {
                alternatives.push((need.ticks_ahead, need.motion, need.frame));
            }
        }
        // What a click would show first, soonest first, after the certain frames.
        alternatives.sort_unstable();
        for (_, m, f) in alternatives {
            if out.len() >= 48 {
                break;
            }
            if let Some(level) = self.stream.texture_level(&self.character, m, f) {
                out.push((m, f, level));
            }
        }
        out.dedup();
        json(&Value::Arr(out.into_iter().map(|(m, f, l)| Value::Arr(vec![num(m), num(f), num(l)])).collect()))
    }

    /// The JPEG of a frame's texture at the level held (for createImageBitmap).
    pub fn texture_jpeg(&self, motion: u16, frame: u32) -> Option<Vec<u8>> {
        let (_, level, bytes) = self.stream.texture_chunk(&self.character, motion, frame)?;
        let m = &self.character.manifest;
        let cf = u32::from(m.chunk_frames.max(1));
        let r = if m.textures.per_frame { *m.motions.get(usize::from(motion))?.textures.get(usize::from(level))?.get((frame / cf) as usize)? } else { *m.textures.shared.get(usize::from(level))? };
        let images = self.character.texture_images(&r, usize::from(level), bytes).ok()?;
        let i = if m.textures.per_frame { (frame % cf) as usize } else { 0 };
        images.get(i.min(images.len().saturating_sub(1))).map(|j| j.to_vec())
    }

    /// What the engine would draw now: `[[motion, frame, weight], ...]` and whether its chunks
    /// are in.
    pub fn peek(&mut self) -> String {
        let t = self.engine.peek();
        let ready = t.samples.iter().all(|s| self.stream.ready(&self.character, s.motion, s.frame));
        json(&Value::Obj(vec![("ready", Value::Bool(ready)), ("samples", Value::Arr(t.samples.iter().map(|s| Value::Arr(vec![num(s.motion), num(s.frame), num(s.weight)])).collect()))]))
    }

    /// Moves the engine on a frame when one is due at `now_s` (at the character's rate) and its
    /// chunks are in: 0 nothing due, 1 stepped, 2 a stall. A page drawing slower than the
    /// character's rate calls it again while it returns 1 and `behind` is true, so that the
    /// character keeps real time.
    pub fn step(&mut self, now_s: f64, textures_ready: bool) -> u8 {
        if self.screen.is_none() || (self.current.is_none() && self.stream.config.policy == Policy::DownloadAll && !self.stream.complete(&self.character)) {
            return 0;
        }
        let fps = f64::from(self.engine.graph().motions.first().map_or(25.0, |m| m.fps)).max(1.0);
        if let Some(last) = self.last_step {
            if now_s - last < 1.0 / fps - 1e-4 {
                return 0;
            }
        }
        let t = self.engine.peek();
        let ready = textures_ready && t.samples.iter().all(|s| self.stream.ready(&self.character, s.motion, s.frame));
        if !ready {
            if self.current.is_some() {
                if !self.in_stall {
                    self.stalls += 1;
                    self.in_stall = true;
                }
                self.stall_s += self.last_step.map_or(0.0, |l| (now_s - l).min(1.0 / fps));
                self.last_step = Some(now_s);
            }
            return 2;
        }
        let tick = self.engine.step();
        for l in &self.engine.log()[self.logged..] {
            let what = match &l.event {
                Event::Requested { motion } => format!("requested {motion}"),
                Event::TransitionStart { from, to, from_frame, to_frame, half_window } => format!("transition {from}->{to} {from_frame}->{to_frame} L={half_window}"),
                Event::Arrived { motion } => format!("arrived {motion}"),
                other => format!("{other:?}"),
            };
            self.log.push(format!("{now_s:.3} {what}"));
            self.events.push((now_s, l.tick, l.event.clone()));
        }
        self.logged = self.engine.log().len();
        self.in_stall = false;
        self.frames_played += 1;
        self.last_step = Some(self.last_step.map_or(now_s, |l| if now_s - l > 0.5 { now_s } else { l + 1.0 / fps }));
        self.upload_geometry(&tick);
        self.current = Some(tick);
        1
    }

    /// Whether another frame is already due at `now_s` (the page draws slower than the
    /// character plays).
    pub fn behind(&self, now_s: f64) -> bool {
        let fps = f64::from(self.engine.graph().motions.first().map_or(25.0, |m| m.fps)).max(1.0);
        self.last_step.is_some_and(|l| now_s - l >= 1.0 / fps - 1e-4)
    }

    fn positions(&mut self, motion: u16, frame: u32) -> Option<Vec<[f32; 3]>> {
        let cf = u32::from(self.character.manifest.chunk_frames.max(1));
        let chunk = frame / cf;
        if !self.decoded.iter().any(|(k, _, _)| *k == (motion, chunk)) {
            let (_, bytes) = self.stream.geometry_chunk(&self.character, motion, frame)?;
            let d = self.character.decode_geometry(usize::from(motion), chunk as usize, bytes).ok()?;
            if self.decoded.len() >= 8 {
                self.decoded.remove(0);
            }
            self.decoded.push(((motion, chunk), d.positions, d.first_frame));
        }
        let (_, frames, first) = self.decoded.iter().find(|(k, _, _)| *k == (motion, chunk))?;
        let p = frames.get(frame.checked_sub(*first)? as usize)?;
        Some(p.chunks_exact(3).map(|v| [v[0], v[1], v[2]]).collect())
    }

    fn upload_geometry(&mut self, tick: &Tick) {
        let mut streams = Vec::new();
        for s in &tick.samples {
            if let Some(p) = self.positions(s.motion, s.frame) {
                streams.push((frame_vertices(&self.character.topology, &p, s.placement), s.weight));
            }
        }
        let Some(screen) = &mut self.screen else { return };
        match streams.as_slice() {
            [(a, _)] => screen.renderer.set_frames(a, None),
            [(a, _), (b, w)] => screen.renderer.set_frames(a, Some((b, *w))),
            _ => {}
        }
    }

    /// The current frame's samples as `[[motion, frame, weight], ...]` (for texture uploads).
    pub fn current(&self) -> String {
        let samples = self.current.as_ref().map(|t| t.samples.iter().map(|s| Value::Arr(vec![num(s.motion), num(s.frame), num(s.weight)])).collect()).unwrap_or_default();
        json(&Value::Arr(samples))
    }

    /// Copies a decoded image into texture slot 0 (frame a) or 1 (frame b).
    pub fn set_texture(&mut self, slot: usize, bitmap: web_sys::ImageBitmap) {
        let Some(screen) = &mut self.screen else { return };
        let (w, h) = (bitmap.width(), bitmap.height());
        let queue = screen.renderer.queue().clone();
        let texture = screen.renderer.texture_slot(slot, w, h);
        queue.copy_external_image_to_texture(
            &wgpu::CopyExternalImageSourceInfo { source: wgpu::ExternalImageSource::ImageBitmap(bitmap), origin: wgpu::Origin2d::ZERO, flip_y: false },
            wgpu::CopyExternalImageDestInfo { texture, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All, color_space: wgpu::PredefinedColorSpace::Srgb, premultiplied_alpha: false },
            wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        );
    }

    /// Draws the current frame to the canvas.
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

    pub fn resize(&mut self, width: u32, height: u32) {
        let Some(s) = &mut self.screen else { return };
        if width > 0 && height > 0 && (width, height) != (s.config.width, s.config.height) {
            s.config.width = width;
            s.config.height = height;
            s.surface.configure(s.renderer.device(), &s.config);
        }
    }

    pub fn orbit(&mut self, dyaw: f32, dpitch: f32) {
        self.camera.orbit(dyaw, dpitch);
    }

    pub fn zoom(&mut self, factor: f32) {
        self.camera.zoom(factor);
    }

    /// Asks for a motion at `now_s` (the page's clock, for the latency figures).
    pub fn request(&mut self, motion: u16, now_s: f64) {
        self.requests.push((now_s, self.engine.tick()));
        self.engine.request(motion);
    }

    pub fn set_parameter(&mut self, node: usize, value: f32) {
        self.engine.set_parameter(node, value);
    }

    pub fn sequence(&mut self, motions: Vec<u16>) {
        self.engine.sequence(&motions);
    }

    /// The current parameter of the node playing, or NaN.
    pub fn parameter(&self) -> f32 {
        self.current.as_ref().and_then(|t| t.parameter).unwrap_or(f32::NAN)
    }

    pub fn current_motion(&self) -> u16 {
        self.engine.current_motion()
    }

    /// Per motion, per chunk: the texture level held (-1: nothing), as JSON, for the buffer bars.
    pub fn buffer(&self) -> String {
        let m = &self.character.manifest;
        let cf = u32::from(m.chunk_frames.max(1));
        let rows = m.motions.iter().enumerate().map(|(i, x)| Value::Arr((0..x.chunk_count(m.chunk_frames)).map(|c| {
            let frame = c as u32 * cf;
            let level = if self.stream.ready(&self.character, i as u16, frame) { self.stream.texture_level(&self.character, i as u16, frame).map_or(-1.0, f64::from) } else { -1.0 };
            num(level)
        }).collect())).collect();
        json(&Value::Arr(rows))
    }

    /// The same fields as `surfcast play --json` where the page can know them (the page adds
    /// ttff_ms, fps and its fetch log).
    /// `transition_latency_ms` is measured on the page's clock; `ideal_transition_latency_ms`
    /// counts engine frames at the character's rate (what the same requests would wait with
    /// every chunk in place).
    pub fn stats(&self) -> String {
        let st = &self.stream.stats;
        let (m, t) = self.start_bytes;
        let fps = f64::from(self.engine.graph().motions.first().map_or(25.0, |m| m.fps)).max(1.0);
        let ideal_events: Vec<(f64, u64, Event)> = self.events.iter().map(|(_, k, e)| (*k as f64 / fps, *k, e.clone())).collect();
        let ideal_requests: Vec<(f64, u64)> = self.requests.iter().map(|&(_, k)| (k as f64 / fps, k)).collect();
        json(&Value::Obj(vec![
            ("character", Value::Str(self.character.manifest.name.clone())),
            ("backend", Value::Str(self.backend.clone())),
            ("frames_played", num(self.frames_played as f64)),
            ("stalls", num(self.stalls as f64)),
            ("stall_ms", num(self.stall_s * 1000.0)),
            ("requests", num(st.requests as f64)),
            ("policy", Value::Str(if self.stream.config.policy == Policy::DownloadAll { "download-all" } else { "stream" }.into())),
            ("bytes", Value::Obj(vec![("manifest", num(m as f64)), ("topology", num(t as f64)), ("geometry", num(st.geometry_bytes as f64)), ("texture", num(st.texture_bytes as f64)), ("total", num((m + t + st.geometry_bytes + st.texture_bytes) as f64))])),
            ("transition_latency_ms", latency_json(&Latency::of(latencies(&self.events, &self.requests)))),
            ("ideal_transition_latency_ms", latency_json(&Latency::of(latencies(&ideal_events, &ideal_requests)))),
            ("peak_cache_bytes", num(st.peak_cache_bytes as f64)),
            ("cache_bytes", num(self.stream.cached_bytes() as f64)),
            ("buffered_s", num(self.stream.buffered_s(&self.character, &self.engine))),
            ("refetches", num(st.refetches as f64)),
            ("failures", num(st.failures as f64)),
            ("evicted", num(st.evicted as f64)),
            ("estimated_bytes_per_s", num(self.stream.estimate.bytes_per_s)),
            ("texture_level_histogram", Value::Arr(st.texture_levels.iter().map(|&x| num(x as f64)).collect())),
            ("current_motion", num(self.engine.current_motion())),
            ("parameter", self.current.as_ref().and_then(|t| t.parameter).map_or(Value::Null, num)),
            ("playback_log", Value::Arr(self.log.iter().map(|l| Value::Str(l.clone())).collect())),
        ]))
    }
}
