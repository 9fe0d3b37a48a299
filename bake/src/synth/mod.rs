//! Deterministic synthetic characters at the scales of the paper's Table 1, written as capture
//! folders so that they go through the same bake path as real captures.
//!
//! A skinned humanoid of closed tubes (see [`body`]) plays procedural motions ([`motion`]) whose
//! poses meet near the neutral stance, with a per-frame texture ([`texture`]). Locomotion is in
//! place (as on a treadmill); jumps that travel and turns end displaced, as captured motions do.

pub mod body;
pub mod motion;
pub mod texture;

use std::fmt::Write as _;
use std::path::Path;

use rayon::prelude::*;
use surfcast_rng::Rng;

use crate::error::{BakeError, Result};
use crate::output::Staging;
use crate::progress::Progress;
use body::{Mesh, Pose, Shape, Skeleton};
use motion::Kind;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    Dan,
    Roxanne,
    Ballet,
}

impl std::str::FromStr for Preset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "dan" => Ok(Preset::Dan),
            "roxanne" => Ok(Preset::Roxanne),
            "ballet" => Ok(Preset::Ballet),
            _ => Err(format!("unknown preset '{s}' (dan, roxanne, ballet)")),
        }
    }
}

impl Preset {
    pub fn name(self) -> &'static str {
        match self {
            Preset::Dan => "dan",
            Preset::Roxanne => "roxanne",
            Preset::Ballet => "ballet",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// A few frames per motion, about a thousand triangles, 256x256 textures: for tests.
    Small,
    /// The paper's Table 1: motions, frames and triangles; 1024x1024 textures.
    Paper,
}

impl std::str::FromStr for Scale {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "small" => Ok(Scale::Small),
            "paper" => Ok(Scale::Paper),
            _ => Err(format!("unknown scale '{s}' (small, paper)")),
        }
    }
}

#[derive(Debug, Clone)]
pub struct SynthOptions {
    pub preset: Preset,
    pub scale: Scale,
    pub seed: u64,
    /// JPEG quality of the written textures.
    pub jpeg_quality: u8,
    /// The share of each motion's frames kept (0 < f <= 1; at least 6 frames): smaller captures
    /// of the same character, for measuring how bake time grows with frames.
    pub frame_fraction: f32,
    /// Virtual cameras around the character (0: none). With cameras, each frame is also
    /// rendered from every camera, lit as captured (its texture's colours), into
    /// `cameras/<motion>/<frame>/camN.jpg` with the calibration beside them, and the capture's
    /// `character.toml` names the camera folder: bake extracts the textures, and `textures/`
    /// keeps the true ones to measure the extraction against.
    pub cameras: u32,
    /// Side of each camera image in pixels (0: the texture's size).
    pub camera_size: u32,
    /// Sensor noise of the camera images: Gaussian, this standard deviation in 8-bit levels per
    /// channel, new every frame (0: clean images). With noise, each frame is also rendered with
    /// a small calibration error (the principal point off by a Gaussian
    /// [`CALIBRATION_JITTER_PX`] pixels, new every frame) while the calibration written is the
    /// nominal one, as a real rig's calibration is never exact: the extracted textures then
    /// change from frame to frame as real captures' do.
    pub camera_noise: f32,
    pub progress: bool,
}

/// Standard deviation, in pixels, of the per-frame calibration error of a noisy camera.
pub const CALIBRATION_JITTER_PX: f64 = 0.35;

impl SynthOptions {
    pub fn new(preset: Preset, scale: Scale) -> Self {
        Self {
            preset,
            scale,
            seed: 1,
            jpeg_quality: 90,
            frame_fraction: 1.0,
            cameras: 0,
            camera_size: 0,
            camera_noise: 0.0,
            progress: false,
        }
    }
}

#[derive(Debug, Clone)]
pub struct SynthReport {
    pub motions: usize,
    pub frames: usize,
    pub triangles: usize,
    pub positions: usize,
    pub texture_size: u32,
}

pub const FPS: f32 = 25.0;

/// Version of the generator's output: bumped whenever the same options write different files,
/// so that a stamp tells whether a capture folder is current.
pub const GENERATOR: u32 = 2;

/// File in a synthetic capture folder naming what made it.
pub const STAMP_FILE: &str = "synth.stamp";

/// What `synth` with these options writes into `STAMP_FILE`.
pub fn stamp(options: &SynthOptions) -> String {
    format!(
        "surfcast synth generator {GENERATOR} preset {} scale {} seed {} jpeg-quality {}{}{}{}\n",
        options.preset.name(),
        match options.scale {
            Scale::Small => "small",
            Scale::Paper => "paper",
        },
        options.seed,
        options.jpeg_quality,
        if options.frame_fraction < 1.0 { format!(" frame-fraction {}", options.frame_fraction) } else { String::new() },
        if options.cameras > 0 { format!(" cameras {} camera-size {}", options.cameras, options.camera_size) } else { String::new() },
        if options.cameras > 0 && options.camera_noise > 0.0 { format!(" camera-noise {}", options.camera_noise) } else { String::new() }
    )
}

/// True when `out` holds a capture written by this generator with these options.
pub fn is_current(options: &SynthOptions, out: &Path) -> bool {
    std::fs::read_to_string(out.join(STAMP_FILE)).is_ok_and(|s| s == stamp(options)) && out.join(crate::read::folder::CONFIG_FILE).is_file()
}

/// Edges and parametric nodes a preset ships in its character.toml.
struct GraphTemplate {
    edges: Vec<(&'static str, &'static str)>,
    /// (name, parameter, [(motion, value)]).
    parametric: Vec<(&'static str, &'static str, Vec<(&'static str, f32)>)>,
}

fn graph_template(preset: Preset) -> GraphTemplate {
    match preset {
        Preset::Dan => {
            let mut edges = vec![
                ("idle", "walk"),
                ("walk", "idle"),
                ("idle", "jog"),
                ("jog", "idle"),
                ("walk", "jog"),
                ("jog", "walk"),
                ("idle", "hit"),
                ("walk", "hit"),
                ("hit", "idle"),
            ];
            for j in ["jump_low", "jump_high", "jump_short", "jump_long"] {
                for m in ["idle", "walk", "jog"] {
                    edges.push((m, j));
                    edges.push((j, m));
                }
            }
            GraphTemplate {
                edges,
                parametric: vec![
                    ("locomotion", "speed", vec![("walk", 1.4), ("jog", 3.0)]),
                    ("vertical_jump", "height", vec![("jump_low", 0.2), ("jump_high", 0.45)]),
                    ("horizontal_jump", "length", vec![("jump_short", 0.5), ("jump_long", 1.1)]),
                ],
            }
        }
        Preset::Roxanne => {
            let mut edges = vec![("walk", "jog"), ("jog", "walk"), ("walk", "stagger"), ("walk", "hit"), ("jog", "stagger")];
            for m in ["walk", "jog", "stagger", "hit", "wave", "jump", "kick", "turn_left", "turn_right"] {
                edges.push(("idle", m));
                edges.push((m, "idle"));
            }
            GraphTemplate {
                edges,
                parametric: vec![
                    ("locomotion", "speed", vec![("walk", 1.3), ("jog", 2.8)]),
                    ("turn", "angle", vec![("turn_right", -90.0), ("turn_left", 90.0)]),
                ],
            }
        }
        // Every segment may follow every other, through their neutral start and end poses.
        Preset::Ballet => GraphTemplate { edges: vec![("*", "*")], parametric: vec![] },
    }
}

struct MotionSpec {
    name: String,
    frames: usize,
    looping: bool,
    kind: Kind,
}

fn spec(preset: Preset, seed: u64) -> (Shape, texture::Palette, Vec<MotionSpec>, u32) {
    let m = |name: &str, frames: usize, looping: bool, kind: Kind| MotionSpec { name: name.into(), frames, looping, kind };
    match preset {
        Preset::Dan => (
            Shape { height: 1.78, build: 1.08, hips: 0.95 },
            texture::Palette {
                shirt: [0.55, 0.12, 0.1],
                stripe: [0.15, 0.15, 0.35],
                trousers: [0.18, 0.25, 0.42],
                skin: [0.85, 0.66, 0.52],
                hair: [0.2, 0.13, 0.08],
                shoe: [0.25, 0.2, 0.18],
            },
            vec![
                m("idle", 40, true, Kind::Idle),
                m("walk", 28, true, Kind::Locomotion { vigour: 0.45 }),
                m("jog", 18, true, Kind::Locomotion { vigour: 1.0 }),
                m("jump_low", 30, false, Kind::Jump { h: 0.2, d: 0.0 }),
                m("jump_high", 34, false, Kind::Jump { h: 0.45, d: 0.0 }),
                m("jump_short", 32, false, Kind::Jump { h: 0.18, d: 0.5 }),
                m("jump_long", 36, false, Kind::Jump { h: 0.28, d: 1.1 }),
                m("hit", 36, false, Kind::Hit),
            ],
            5330,
        ),
        Preset::Roxanne => (
            Shape { height: 1.68, build: 0.92, hips: 1.12 },
            texture::Palette {
                shirt: [0.2, 0.45, 0.35],
                stripe: [0.85, 0.8, 0.55],
                trousers: [0.12, 0.12, 0.14],
                skin: [0.78, 0.58, 0.45],
                hair: [0.45, 0.22, 0.1],
                shoe: [0.5, 0.1, 0.12],
            },
            vec![
                m("idle", 50, true, Kind::Idle),
                m("walk", 30, true, Kind::Locomotion { vigour: 0.4 }),
                m("jog", 20, true, Kind::Locomotion { vigour: 0.95 }),
                m("stagger", 48, false, Kind::Stagger),
                m("hit", 40, false, Kind::Hit),
                m("wave", 50, false, Kind::Wave),
                m("jump", 38, false, Kind::Jump { h: 0.35, d: 0.3 }),
                m("kick", 44, false, Kind::Kick),
                m("turn_left", 56, false, Kind::Turn { angle: std::f32::consts::FRAC_PI_2 }),
                m("turn_right", 56, false, Kind::Turn { angle: -std::f32::consts::FRAC_PI_2 }),
            ],
            4950,
        ),
        Preset::Ballet => {
            let names = ["plie", "releve", "arabesque", "pirouette", "port_de_bras", "attitude", "glissade", "pas_de_bourree", "fouette"];
            let motions = names
                .iter()
                .enumerate()
                .map(|(i, n)| {
                    m(n, if i == 8 { 365 } else { 367 }, false, Kind::Dance { seed: seed.wrapping_mul(1000).wrapping_add(i as u64 + 1) })
                })
                .collect();
            (
                Shape { height: 1.65, build: 0.86, hips: 1.0 },
                texture::Palette {
                    shirt: [0.12, 0.1, 0.2],
                    stripe: [0.6, 0.5, 0.75],
                    trousers: [0.85, 0.72, 0.75],
                    skin: [0.86, 0.7, 0.6],
                    hair: [0.1, 0.07, 0.05],
                    shoe: [0.9, 0.75, 0.72],
                },
                motions,
                9996,
            )
        }
    }
}

/// Mesh resolution factors (around, along) whose triangle count is closest to `target`, with
/// the two kept within 20% of each other so that the tubes stay evenly tessellated.
fn resolution(parts: &[body::Part], target: u32) -> (f32, f32) {
    let mut best = (u32::MAX, (1.0, 1.0));
    for i in 20..300 {
        let ks = i as f32 / 100.0;
        for j in (i * 4 / 5)..=(i * 6 / 5) {
            let k = (ks, j as f32 / 100.0);
            let d = body::triangle_count(parts, k).abs_diff(target);
            if d < best.0 {
                best = (d, k);
            }
        }
    }
    best.1
}

/// The character of a preset: skeleton, mesh and motions, before anything is written.
pub struct Character {
    pub name: String,
    pub skeleton: Skeleton,
    pub mesh: Mesh,
    motions: Vec<MotionSpec>,
    atlas: texture::Atlas,
}

impl std::fmt::Debug for Character {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Character").field("name", &self.name).field("motions", &self.motions.len()).finish()
    }
}

impl Character {
    pub fn new(options: &SynthOptions) -> Self {
        let (shape, palette, mut motions, triangles) = spec(options.preset, options.seed);
        let (triangles, tex) = match options.scale {
            Scale::Paper => {
                if options.frame_fraction < 1.0 {
                    for m in &mut motions {
                        m.frames = ((m.frames as f32 * options.frame_fraction.max(0.0)).round() as usize).max(6);
                    }
                }
                (triangles, 1024)
            }
            Scale::Small => {
                for m in &mut motions {
                    m.frames = if options.preset == Preset::Ballet { 24 } else { (m.frames / 4).max(6) };
                }
                (triangles / 5, 256)
            }
        };
        let skeleton = Skeleton::new(&shape);
        let parts = body::parts(&skeleton, &shape);
        let mesh = body::build(&parts, resolution(&parts, triangles));
        let atlas = texture::atlas(tex, &mesh.parts, &palette, options.seed);
        Self { name: options.preset.name().into(), skeleton, mesh, motions, atlas }
    }

    /// (motions, frames over all motions).
    pub fn motion_counts(&self) -> (usize, usize) {
        (self.motions.len(), self.motions.iter().map(|m| m.frames).sum())
    }

    pub fn pose(&self, motion: usize, frame: usize) -> Pose {
        let m = &self.motions[motion];
        motion::pose(m.kind, frame as f32 / FPS, m.frames as f32 / FPS)
    }
}

/// A standard normal sample (Box-Muller).
fn gaussian(rng: &mut Rng) -> f64 {
    let u = ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let v = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// `n` cameras of `size` x `size` pixels on a ring around the character, alternately low and
/// high, all looking at its middle.
pub fn camera_ring(n: u32, size: u32) -> Vec<crate::cameras::Camera> {
    (0..n)
        .map(|i| {
            let a = f64::from(i) / f64::from(n) * std::f64::consts::TAU;
            let height = if i % 2 == 0 { 0.6 } else { 2.2 };
            let eye = glam::DVec3::new(3.3 * a.sin(), height, 0.4 + 3.3 * a.cos());
            crate::cameras::Camera::look_at(&format!("cam{i}.jpg"), eye, glam::DVec3::new(0.0, 1.0, 0.4), glam::DVec3::Y, size, size, 0.8)
        })
        .collect()
}

/// Writes a capture folder for a preset at `out` (via a temporary folder renamed at the end).
pub fn synth(options: &SynthOptions, out: &Path) -> Result<SynthReport> {
    let ch = Character::new(options);
    let staging = Staging::new(out)?;
    let dir = staging.path().to_path_buf();
    let mesh = &ch.mesh;
    staging.write("topology.obj", topology_obj(&ch).as_bytes())?;
    let camera_size = if options.camera_size == 0 { ch.atlas.size } else { options.camera_size };
    let rig = (options.cameras > 0).then(|| camera_ring(options.cameras, camera_size));
    if let Some(cams) = &rig {
        let cam_dir = dir.join("cameras");
        std::fs::create_dir_all(&cam_dir).map_err(crate::error::io(&cam_dir))?;
        staging.write("cameras/cameras.toml", crate::cameras::to_toml(cams).as_bytes())?;
        let (c, i) = crate::cameras::to_colmap(cams);
        staging.write("cameras/cameras.txt", c.as_bytes())?;
        staging.write("cameras/images.txt", i.as_bytes())?;
    }
    let mut jobs = Vec::new();
    for (mi, m) in ch.motions.iter().enumerate() {
        for d in [format!("motions/{}", m.name), format!("textures/{}", m.name)] {
            let p = dir.join(d);
            std::fs::create_dir_all(&p).map_err(crate::error::io(&p))?;
        }
        jobs.extend((0..m.frames).map(|f| (mi, f)));
    }
    staging.write("character.toml", character_toml(&ch, options, rig.is_some()).as_bytes())?;
    staging.write(STAMP_FILE, stamp(options).as_bytes())?;
    // The topology as bake will read it, for rendering the camera images.
    let topology = match &rig {
        Some(_) => {
            let path = dir.join("topology.obj");
            Some(crate::read::topology::topology_from_obj(&crate::read::obj::read(&path)?, &path)?)
        }
        None => None,
    };
    let cameras = rig.as_deref().zip(topology.as_ref());
    let bar = Progress::new(options.progress, "synth", jobs.len() as u64);
    jobs.par_iter().try_for_each(|&(mi, f)| -> Result<()> {
        write_frame(&ch, options, &dir, mi, f, cameras)?;
        bar.inc();
        Ok(())
    })?;
    bar.finish();
    staging.publish()?;
    if ch.motions.is_empty() {
        return Err(BakeError::Invalid("preset without motions".into()));
    }
    Ok(SynthReport {
        motions: ch.motions.len(),
        frames: ch.motions.iter().map(|m| m.frames).sum(),
        triangles: mesh.triangles.len(),
        positions: mesh.rest.len(),
        texture_size: ch.atlas.size,
    })
}

/// The shared topology (`v` of the rest pose, `vt`, `f`): every frame's OBJ holds only its `v`
/// lines.
fn topology_obj(ch: &Character) -> String {
    let mesh = &ch.mesh;
    let rest = body::skin(mesh, &ch.skeleton, &ch.pose(0, 0));
    let mut topo = String::from("# surfcast synthetic character: topology (vt, f) shared by every frame\n");
    for p in &rest {
        let _ = writeln!(topo, "v {:.4} {:.4} {:.4}", p.x, p.y, p.z);
    }
    for (_, uv) in &mesh.corners {
        let _ = writeln!(topo, "vt {:.6} {:.6}", uv[0], 1.0 - uv[1]);
    }
    for t in &mesh.triangles {
        let c = t.map(|i| (mesh.corners[i as usize].0 + 1, i + 1));
        let _ = writeln!(topo, "f {}/{} {}/{} {}/{}", c[0].0, c[0].1, c[1].0, c[1].1, c[2].0, c[2].1);
    }
    topo
}

/// `character.toml`: the motions, the graph template of the preset, and the cameras where the
/// textures are extracted from them.
fn character_toml(ch: &Character, options: &SynthOptions, cameras: bool) -> String {
    let mut toml = format!(
        "# Synthetic character '{}' (surfcast synth, seed {}).\nname = \"{}\"\nfps = {}\ntopology = \"topology.obj\"\n",
        ch.name, options.seed, ch.name, FPS
    );
    if ch.motions.iter().any(|m| m.name == "idle") {
        toml.push_str("default_motion = \"idle\"\n");
    }
    if cameras {
        let _ = write!(
            toml,
            "# Textures are extracted from the camera images; textures/ holds the true ones.\ncameras = \"cameras\"\ntexture_size = {}\n",
            ch.atlas.size
        );
    }
    for m in &ch.motions {
        let _ = write!(toml, "\n[[motion]]\nname = \"{}\"\nframes = \"motions/{}\"\nloop = {}\n", m.name, m.name, m.looping);
    }
    let template = graph_template(options.preset);
    toml.push_str("\n# The motion graph: which motion may lead to which; bake finds where and how.\n");
    for (from, to) in &template.edges {
        let _ = write!(toml, "[[edge]]\nfrom = \"{from}\"\nto = \"{to}\"\n");
    }
    for (name, parameter, members) in &template.parametric {
        let motions: Vec<String> = members.iter().map(|(m, _)| format!("\"{m}\"")).collect();
        let values: Vec<String> = members.iter().map(|(_, v)| format!("{v:?}")).collect();
        let _ = write!(
            toml,
            "\n[[parametric]]\nname = \"{name}\"\nparameter = \"{parameter}\"\nmotions = [{}]\nvalues = [{}]\n",
            motions.join(", "),
            values.join(", ")
        );
    }
    toml
}

/// Frame `f` of motion `mi`: its OBJ, its texture, and where there are cameras (with the
/// topology as bake reads it) each camera's image of it.
fn write_frame(
    ch: &Character,
    options: &SynthOptions,
    dir: &Path,
    mi: usize,
    f: usize,
    cameras: Option<(&[crate::cameras::Camera], &(surfcast_protocol::Topology, Vec<u32>))>,
) -> Result<()> {
    let mesh = &ch.mesh;
    let m = &ch.motions[mi];
    let positions = body::skin(mesh, &ch.skeleton, &ch.pose(mi, f));
    let mut obj = String::with_capacity(positions.len() * 26);
    for p in &positions {
        let _ = writeln!(obj, "v {:.4} {:.4} {:.4}", p.x, p.y, p.z);
    }
    let obj_path = dir.join(format!("motions/{}/{f:04}.obj", m.name));
    std::fs::write(&obj_path, obj).map_err(crate::error::io(&obj_path))?;
    let img = texture::frame(&ch.atlas, mesh, &positions, (mi * 1000 + f) as f32 / FPS);
    let jpeg = crate::levels::encode_jpeg(&img, options.jpeg_quality)?;
    let tex_path = dir.join(format!("textures/{}/{f:04}.jpg", m.name));
    std::fs::write(&tex_path, jpeg).map_err(crate::error::io(&tex_path))?;
    if let Some((cams, (topo, source))) = cameras {
        let frame: Vec<[f32; 3]> = source.iter().map(|&v| positions[v as usize].into()).collect();
        let folder = dir.join(format!("cameras/{}/{f:04}", m.name));
        std::fs::create_dir_all(&folder).map_err(crate::error::io(&folder))?;
        for (ci, cam) in cams.iter().enumerate() {
            let mut rng = Rng::new(options.seed ^ ((mi as u64) << 48) ^ ((f as u64) << 16) ^ ci as u64 ^ 0xC0FF_EE00_0000_0000);
            let mut cam = cam.clone();
            if options.camera_noise > 0.0 {
                cam.cx += CALIBRATION_JITTER_PX * gaussian(&mut rng);
                cam.cy += CALIBRATION_JITTER_PX * gaussian(&mut rng);
            }
            let mut view = crate::extract::render_view(topo, &frame, &img, &cam, [32, 160, 48]);
            if options.camera_noise > 0.0 {
                let sigma = f64::from(options.camera_noise);
                for v in view.as_mut() {
                    *v = (f64::from(*v) + sigma * gaussian(&mut rng)).round().clamp(0.0, 255.0) as u8;
                }
            }
            let cam = &cam;
            let path = crate::cameras::image_path(&folder, cam);
            std::fs::write(&path, crate::levels::encode_jpeg(&view, 95)?).map_err(crate::error::io(&path))?;
        }
    }
    Ok(())
}
