//! The bake: capture in, baked character folder out, stage by stage (reading happens before,
//! in `Capture::load`): geometry, textures, writing.

use std::path::Path;
use std::time::{Duration, Instant};

use rayon::prelude::*;
use surfcast_protocol::geometry::{self, Frames, Quantizer, Traversal};
use surfcast_protocol::manifest::{ChunkRef, FileRef, GeometryInfo, Manifest, Motion, PackRef, TextureInfo, TextureLevel};
use surfcast_protocol::{bytes::crc32, texture};

use crate::capture::{Capture, Image, TextureSource};
use crate::error::{BakeError, Result};
use crate::graph::{self, GraphOptions};
use crate::levels;
use crate::output::Staging;
use crate::progress::Progress;

#[derive(Debug, Clone)]
pub struct BakeOptions {
    /// Largest distance between a baked position and the captured one, in millimetres.
    pub max_error_mm: f32,
    /// Frames per chunk.
    pub chunk_frames: u16,
    /// Longest side of each texture level, capped at the source size.
    pub texture_levels: Vec<u32>,
    /// JPEG quality, 1..=100; `None` picks, per level, the lowest quality whose PSNR on sampled
    /// frames reaches `texture_psnr_db`.
    pub jpeg_quality: Option<u8>,
    /// Target PSNR of the automatic quality choice, in dB.
    pub texture_psnr_db: f32,
    /// How the motion graph is built.
    pub graph: GraphOptions,
    pub progress: bool,
}

impl Default for BakeOptions {
    fn default() -> Self {
        Self {
            max_error_mm: 0.5,
            chunk_frames: 16,
            texture_levels: vec![1024, 512, 256],
            jpeg_quality: None,
            texture_psnr_db: 40.0,
            graph: GraphOptions::default(),
            progress: false,
        }
    }
}

/// File name of the exported motion graph in a baked character.
pub const GRAPH_XML: &str = "graph.xml";

/// What a bake did and how long each stage took.
#[derive(Debug, Clone)]
pub struct BakeReport {
    pub manifest: Manifest,
    pub stages: Vec<(&'static str, Duration)>,
    /// JPEG quality used for each texture level.
    pub jpeg_qualities: Vec<u8>,
}

fn check_options(o: &BakeOptions) -> Result<()> {
    if !(o.max_error_mm > 0.0 && o.max_error_mm.is_finite()) {
        return Err(BakeError::Invalid(format!("--max-error-mm {} must be positive", o.max_error_mm)));
    }
    if o.chunk_frames == 0 || o.chunk_frames > 1024 {
        return Err(BakeError::Invalid(format!("--chunk-frames {} must be in 1..=1024", o.chunk_frames)));
    }
    if o.texture_levels.is_empty() || o.texture_levels.iter().any(|&l| l == 0 || l > 8192) {
        return Err(BakeError::Invalid("--texture-levels needs sizes in 1..=8192".into()));
    }
    if let Some(q) = o.jpeg_quality
        && !(1..=100).contains(&q)
    {
        return Err(BakeError::Invalid(format!("--jpeg-quality {q} must be in 1..=100")));
    }
    let s = &o.graph.search;
    if s.per_edge == 0 || s.per_edge > 64 {
        return Err(BakeError::Invalid(format!("--transitions-per-edge {} must be in 1..=64", s.per_edge)));
    }
    if s.min_half_window > s.max_half_window || s.max_half_window > 1000 {
        return Err(BakeError::Invalid(format!("--half-window {},{} needs MIN <= MAX <= 1000", s.min_half_window, s.max_half_window)));
    }
    if !(o.texture_psnr_db > 10.0 && o.texture_psnr_db < 99.0) {
        return Err(BakeError::Invalid(format!("--texture-psnr-db {} must be in 10..99", o.texture_psnr_db)));
    }
    Ok(())
}

/// One pack being assembled.
struct PackBuilder {
    bytes: Vec<u8>,
    index: u16,
}

impl PackBuilder {
    fn push(&mut self, chunk: &[u8]) -> ChunkRef {
        let r = ChunkRef { pack: self.index, offset: self.bytes.len() as u64, length: chunk.len() as u32, crc32: crc32(chunk) };
        self.bytes.extend_from_slice(chunk);
        r
    }
}

/// A content-addressed file name: `stem.<16 hex digits of BLAKE3>.ext`.
fn hashed_name(stem: &str, ext: &str, bytes: &[u8]) -> String {
    let h = blake3::hash(bytes);
    let hex: String = h.as_bytes()[..8].iter().map(|b| format!("{b:02x}")).collect();
    format!("{stem}.{hex}.{ext}")
}

pub fn bake(capture: &Capture, out: &Path, options: &BakeOptions) -> Result<BakeReport> {
    check_options(options)?;
    let mut stages = Vec::new();
    let cf = usize::from(options.chunk_frames);

    // Geometry.
    let t0 = Instant::now();
    let (min, max) = capture.bounds();
    let quant = Quantizer::for_bounds(min, max, options.max_error_mm / 1000.0)?;
    let traversal = Traversal::new(&capture.topology);
    let jobs: Vec<(usize, usize)> =
        capture.motions.iter().enumerate().flat_map(|(m, mo)| (0..mo.frames.len().div_ceil(cf)).map(move |c| (m, c))).collect();
    let bar = Progress::new(options.progress, "geometry", jobs.len() as u64);
    let geometry_chunks: Vec<Vec<u8>> = jobs
        .par_iter()
        .map(|&(m, c)| {
            let frames = &capture.motions[m].frames[c * cf..((c + 1) * cf).min(capture.motions[m].frames.len())];
            let positions = capture.topology.positions as usize;
            let mut data = Vec::with_capacity(frames.len() * positions * 3);
            for f in frames {
                for &p in f {
                    data.extend_from_slice(&quant.quantize(p));
                }
            }
            let r = geometry::encode(&Frames { frames: frames.len(), positions, data }, &traversal, quant.grid_max);
            bar.inc();
            r
        })
        .collect::<Result<_, _>>()?;
    bar.finish();
    stages.push(("geometry", t0.elapsed()));

    // Textures: every source image is decoded once and gives every level.
    let t0 = Instant::now();
    let source_size = capture.textures.first().dimensions()?;
    let sizes = levels::level_sizes(source_size, &options.texture_levels);
    let per_frame = matches!(capture.textures, TextureSource::PerFrame(_));
    let images: Vec<&Image> = match &capture.textures {
        TextureSource::Shared(i) => vec![i],
        TextureSource::PerFrame(per) => per.iter().flatten().collect(),
    };
    let qualities = match options.jpeg_quality {
        Some(q) => vec![q; sizes.len()],
        None => choose_qualities(&images, &sizes, options.texture_psnr_db)?,
    };
    let displayed_psnr = displayed_quality(&images, &sizes, &qualities)?;
    // The histogram similarity needs each triangle's colour per frame: sampled here, from the
    // images this stage decodes anyway.
    let histogram = options.graph.similarity == graph::Similarity::Histogram;
    let uvs = if histogram { graph::histogram::triangle_uvs(&capture.topology) } else { Vec::new() };
    let bar = Progress::new(options.progress, "textures", images.len() as u64);
    let encoded: Vec<(Vec<Vec<u8>>, Vec<[u8; 3]>)> = images
        .par_iter()
        .map(|img| {
            let src = img.load()?;
            if src.dimensions() != source_size {
                return Err(BakeError::Texture { path: img.describe(), message: "size differs from the first texture".into() });
            }
            let colours = if histogram { graph::histogram::sample_colours(&src, &uvs) } else { Vec::new() };
            let lv = levels::build_levels(&src, &sizes);
            let r = lv.iter().zip(&qualities).map(|(l, &q)| levels::encode_jpeg(l, q)).collect::<Result<Vec<_>>>()?;
            bar.inc();
            Ok((r, colours))
        })
        .collect::<Result<_>>()?;
    bar.finish();
    stages.push(("textures", t0.elapsed()));
    // Per motion and frame; a shared texture gives every frame its one list.
    let colours: Option<Vec<Vec<Vec<[u8; 3]>>>> = histogram.then(|| {
        let mut each = encoded.iter().map(|(_, c)| c);
        capture
            .motions
            .iter()
            .map(|m| {
                (0..m.frames.len())
                    .map(|_| if per_frame { each.next().cloned().unwrap_or_default() } else { encoded[0].1.clone() })
                    .collect()
            })
            .collect()
    });
    let encoded: Vec<Vec<Vec<u8>>> = encoded.into_iter().map(|(e, _)| e).collect();
    // Motion graph.
    let t0 = Instant::now();
    let graph = graph::build_with(capture, &options.graph, colours.as_deref())?;
    stages.push(("graph", t0.elapsed()));

    // Writing: packs laid out motion by motion, then topology and manifest.
    let t0 = Instant::now();
    let staging = Staging::new(out)?;
    let mut geo_pack = PackBuilder { bytes: Vec::new(), index: 0 };
    let mut tex_packs: Vec<PackBuilder> = (0..sizes.len()).map(|i| PackBuilder { bytes: Vec::new(), index: (i + 1) as u16 }).collect();
    let mut shared = Vec::new();
    if !per_frame {
        for (l, pack) in tex_packs.iter_mut().enumerate() {
            let (w, h) = sizes[l];
            shared.push(pack.push(&texture::encode(w as u16, h as u16, std::slice::from_ref(&encoded[0][l]))?));
        }
    }
    let mut motions = Vec::new();
    let mut job = 0;
    let mut frame_base = 0;
    for mo in &capture.motions {
        let chunks = mo.frames.len().div_ceil(cf);
        let geometry: Vec<ChunkRef> = (0..chunks).map(|c| geo_pack.push(&geometry_chunks[job + c])).collect();
        job += chunks;
        let mut textures = Vec::new();
        if per_frame {
            for (l, pack) in tex_packs.iter_mut().enumerate() {
                let (w, h) = sizes[l];
                let mut refs = Vec::with_capacity(chunks);
                for c in 0..chunks {
                    let frames = c * cf..((c + 1) * cf).min(mo.frames.len());
                    let imgs: Vec<Vec<u8>> = frames.map(|f| encoded[frame_base + f][l].clone()).collect();
                    refs.push(pack.push(&texture::encode(w as u16, h as u16, &imgs)?));
                }
                textures.push(refs);
            }
            frame_base += mo.frames.len();
        }
        motions.push(Motion {
            name: mo.name.clone(),
            fps: mo.fps,
            frames: mo.frames.len() as u32,
            looping: mo.looping,
            geometry,
            textures,
        });
    }
    // Each level's bitrate at the character's rate (a shared texture has none).
    let frames: usize = capture.motions.iter().map(|m| m.frames.len()).sum();
    let fps = f64::from(capture.motions.first().map_or(25.0, |m| m.fps));
    let level_bits_per_s: Vec<u32> = (0..sizes.len())
        .map(|l| {
            let bytes: u64 = motions.iter().flat_map(|m| m.textures.get(l).into_iter().flatten()).map(|c| u64::from(c.length)).sum();
            (bytes as f64 * 8.0 * fps / frames.max(1) as f64).round().min(f64::from(u32::MAX)) as u32
        })
        .collect();
    let mut packs = Vec::new();
    let geo_name = hashed_name("geometry", "pack", &geo_pack.bytes);
    staging.write(&geo_name, &geo_pack.bytes)?;
    packs.push(PackRef { path: geo_name, length: geo_pack.bytes.len() as u64 });
    for (l, p) in tex_packs.iter().enumerate() {
        let name = hashed_name(&format!("texture-{}", sizes[l].0.max(sizes[l].1)), "pack", &p.bytes);
        staging.write(&name, &p.bytes)?;
        packs.push(PackRef { path: name, length: p.bytes.len() as u64 });
    }
    let topo_bytes = capture.topology.encode()?;
    let topo_name = hashed_name("topology", "bin", &topo_bytes);
    staging.write(&topo_name, &topo_bytes)?;
    let manifest = Manifest {
        name: capture.name.clone(),
        chunk_frames: options.chunk_frames,
        topology: FileRef { path: topo_name, length: topo_bytes.len() as u32, crc32: crc32(&topo_bytes) },
        geometry: GeometryInfo {
            codec_version: geometry::GEOMETRY_VERSION,
            positions: capture.topology.positions,
            vertices: capture.topology.vertices() as u32,
            triangles: capture.topology.triangles.len() as u32,
            origin: quant.origin,
            step: quant.step,
            grid_max: quant.grid_max,
            max_error_mm: options.max_error_mm,
        },
        textures: TextureInfo {
            codec_version: texture::TEXTURE_VERSION,
            levels: sizes
                .iter()
                .zip(&displayed_psnr)
                .zip(level_bits_per_s)
                .map(|((&(w, h), &psnr_db), bits_per_s)| TextureLevel { width: w as u16, height: h as u16, psnr_db, bits_per_s })
                .collect(),
            per_frame,
            shared,
        },
        packs,
        motions,
        graph,
    };
    let manifest_bytes = manifest.encode()?;
    staging.write(GRAPH_XML, graph::xml::write(&manifest.name, &manifest.graph, &manifest.motions).as_bytes())?;
    staging.write(surfcast_protocol::manifest::MANIFEST_FILE, &manifest_bytes)?;
    staging.publish()?;
    stages.push(("writing", t0.elapsed()));
    Ok(BakeReport { manifest, stages, jpeg_qualities: qualities })
}

/// The sampled frames of a capture (up to five, spread over it) that the quality choice and
/// measurement look at.
fn sampled<'a>(images: &[&'a Image]) -> Vec<&'a Image> {
    let samples = images.len().min(5);
    (0..samples).map(|i| images[i * images.len() / samples]).collect()
}

/// Per level, the PSNR (dB) of its images as displayed (decoded, scaled up to the source size)
/// against the source, over the sampled frames.
fn displayed_quality(images: &[&Image], sizes: &[(u32, u32)], qualities: &[u8]) -> Result<Vec<f32>> {
    let per_sample: Vec<Vec<(f64, u64)>> = sampled(images)
        .par_iter()
        .map(|img| {
            let src = img.load()?;
            levels::build_levels(&src, sizes)
                .iter()
                .zip(qualities)
                .map(|(l, &q)| Ok(levels::displayed_error(&src, &levels::decode_jpeg(&levels::encode_jpeg(l, q)?)?)))
                .collect()
        })
        .collect::<Result<_>>()?;
    Ok((0..sizes.len())
        .map(|l| {
            let (sse, n) = per_sample.iter().map(|s| s[l]).fold((0.0, 0), |(a, b), (c, d)| (a + c, b + d));
            levels::psnr(sse, n).min(99.0) as f32
        })
        .collect())
}

/// Per level, the lowest JPEG quality whose PSNR reaches `target` on every sampled frame (up to
/// five, spread over the capture), found by bisection over 40..=98.
fn choose_qualities(images: &[&Image], sizes: &[(u32, u32)], target: f32) -> Result<Vec<u8>> {
    let picked = sampled(images);
    let sample_levels: Vec<Vec<image::RgbImage>> =
        picked.par_iter().map(|img| Ok(levels::build_levels(&img.load()?, sizes))).collect::<Result<_>>()?;
    let mut out = Vec::with_capacity(sizes.len());
    for l in 0..sizes.len() {
        let meets = |q: u8| -> Result<bool> {
            let worst = sample_levels
                .par_iter()
                .map(|lv| {
                    let back = levels::decode_jpeg(&levels::encode_jpeg(&lv[l], q)?)?;
                    let (sse, n) = levels::squared_error(&lv[l], &back);
                    Ok(levels::psnr(sse, n))
                })
                .collect::<Result<Vec<f64>>>()?
                .into_iter()
                .fold(f64::INFINITY, f64::min);
            Ok(worst >= f64::from(target))
        };
        let (mut lo, mut hi) = (40u8, 98u8);
        if !meets(hi)? {
            out.push(hi);
            continue;
        }
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if meets(mid)? { hi = mid } else { lo = mid + 1 }
        }
        out.push(hi);
    }
    Ok(out)
}
