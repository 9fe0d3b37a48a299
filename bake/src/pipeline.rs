//! The bake: capture in, baked character folder out, stage by stage (reading happens before,
//! in `Capture::load`): geometry, textures, writing.

use std::path::Path;
use std::time::{Duration, Instant};

use rayon::prelude::*;
use surfcast_protocol::bytes::crc32;
use surfcast_protocol::geometry::{self, Quantizer, Traversal};
use surfcast_protocol::manifest::{ChunkRef, FileRef, GeometryInfo, Manifest, Motion, PackRef, TextureCodec, TextureInfo, TextureLevel};
use surfcast_protocol::texture::{self, ImageFormat};
use surfcast_video::Chroma;

use crate::atlas::Coverage;
use crate::capture::{Capture, Image, TextureSource};
use crate::error::{BakeError, Result};
use crate::graph::{self, GraphOptions};
use crate::output::Staging;
use crate::progress::Progress;
use crate::{av1, h264, levels};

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
    /// How per-frame textures are coded: AV1 levels plus a JPEG fallback, or JPEG only.
    /// (A shared texture is always JPEG.)
    pub texture_codec: TextureCodec,
    /// Longest side of each JPEG fallback level of an AV1 bake, for players without AV1.
    pub fallback_levels: Vec<u32>,
    /// rav1e speed preset, 0 (slowest, smallest) ..= 10.
    pub av1_speed: u8,
    /// The chroma formats the AV1 levels may take; of several, each level takes the one that
    /// reaches the target in fewer bytes. 4:2:0 (AV1 Main) is what every engine decodes.
    pub av1_chromas: Vec<Chroma>,
    /// Longest side of each H.264 level an AV1 bake adds beside its AV1 ladder, for browsers
    /// whose WebCodecs decodes H.264 but not AV1: `None` the AV1 ladder's sizes (every rung gets
    /// a variant), an empty list none. Sizes H.264 cannot code (odd sides) are left out.
    pub h264_levels: Option<Vec<u32>>,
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
            texture_psnr_db: 38.5,
            texture_codec: TextureCodec::Av1,
            fallback_levels: vec![256],
            av1_speed: 10,
            av1_chromas: vec![Chroma::Yuv420],
            h264_levels: None,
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
    /// JPEG quality used for each JPEG texture level.
    pub jpeg_qualities: Vec<u8>,
    /// The AV1 settings chosen for each AV1 level, with what the search measured.
    pub av1: Vec<av1::Av1Choice>,
    /// The QP chosen for each H.264 level, with what the search measured.
    pub h264: Vec<h264::H264Choice>,
}

/// How one video level is coded.
#[derive(Debug, Clone, Copy)]
enum VideoSetting {
    Av1(surfcast_video::EncodeSettings),
    H264 { qp: u8 },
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
    if o.texture_codec == TextureCodec::Av1 && (o.fallback_levels.is_empty() || o.fallback_levels.iter().any(|&l| l == 0 || l > 8192)) {
        return Err(BakeError::Invalid("--fallback-levels needs sizes in 1..=8192".into()));
    }
    if o.h264_levels.iter().flatten().any(|&l| l == 0 || l > 3840) {
        return Err(BakeError::Invalid("--h264-levels needs sizes in 1..=3840".into()));
    }
    if o.av1_chromas.is_empty() {
        return Err(BakeError::Invalid("--av1-chroma needs at least one of 420, 444".into()));
    }
    if o.av1_speed > 10 {
        return Err(BakeError::Invalid(format!("--av1-speed {} must be in 0..=10", o.av1_speed)));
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
    // Each position within the bound asked for; the nearest grid point reaches it exactly, so
    // a hair less leaves room for rounding in the measurement.
    let bound = f64::from(options.max_error_mm) / 1000.0 * (1.0 - 1e-5);
    let traversal = Traversal::new(&capture.topology);
    let jobs = chunk_ranges(capture, cf);
    let bar = Progress::new(options.progress, "geometry", jobs.len() as u64);
    let geometry_chunks: Vec<Vec<u8>> = jobs
        .par_iter()
        .map(|(m, range)| {
            let frames = &capture.motions[*m].frames[range.clone()];
            let positions: Vec<[f32; 3]> = frames.iter().flatten().copied().collect();
            let r = geometry::encode(&positions, frames.len(), &traversal, &quant, bound).map(|(chunk, _)| chunk);
            bar.inc();
            r
        })
        .collect::<Result<_, _>>()?;
    bar.finish();
    stages.push(("geometry", t0.elapsed()));

    // Textures: every source image is decoded once and gives every level.
    let t0 = Instant::now();
    let source_size = capture.textures.first().dimensions()?;
    let per_frame = matches!(capture.textures, TextureSource::PerFrame(_));
    // Video levels (per-frame textures only: a shared texture is one image) come first, the AV1
    // ladder and then the H.264 one, then the JPEG levels: the whole ladder for a JPEG bake, the
    // fallback for a video one.
    let av1 = per_frame && options.texture_codec == TextureCodec::Av1;
    let av1_sizes = if av1 { levels::level_sizes(source_size, &options.texture_levels) } else { Vec::new() };
    let h264_requested = options.h264_levels.as_ref().unwrap_or(&options.texture_levels);
    let h264_sizes: Vec<(u32, u32)> = if av1 && !h264_requested.is_empty() {
        levels::level_sizes(source_size, h264_requested).into_iter().filter(|&(w, h)| h264::codable(w, h)).collect()
    } else {
        Vec::new()
    };
    let video_count = av1_sizes.len() + h264_sizes.len();
    let jpeg_sizes = levels::level_sizes(source_size, if av1 { &options.fallback_levels } else { &options.texture_levels });
    let images: Vec<&Image> = match &capture.textures {
        TextureSource::Shared(i) => vec![i],
        TextureSource::PerFrame(per) => per.iter().flatten().collect(),
    };
    let all_sizes: Vec<(u32, u32)> = av1_sizes.iter().chain(&h264_sizes).chain(&jpeg_sizes).copied().collect();
    // The texels the mesh samples, at the source's size and at each level's: every level is
    // padded before it is coded and measured over them.
    let coverage: Vec<Coverage> = std::iter::once(source_size)
        .chain(all_sizes.iter().copied())
        .collect::<Vec<_>>()
        .par_iter()
        .map(|&(w, h)| Coverage::of(&capture.topology, w, h))
        .collect();
    // The JPEG levels are chosen and measured on the images they are coded from: built with the
    // whole ladder, as the chunks are.
    let jpeg_levels = video_count..all_sizes.len();
    let qualities = match options.jpeg_quality {
        Some(q) => vec![q; jpeg_sizes.len()],
        None => choose_qualities(&images, &all_sizes, &coverage, jpeg_levels.clone(), options.texture_psnr_db)?,
    };
    let jpeg_psnr = displayed_quality(&images, &all_sizes, &coverage, jpeg_levels, &qualities)?;
    // Texture jobs: one per chunk of frames (a shared texture is one job of one image).
    let texture_jobs: Vec<(usize, std::ops::Range<usize>)> = if per_frame { jobs } else { vec![(0, 0..1)] };
    let image_of = |m: usize, f: usize| -> &Image {
        match &capture.textures {
            TextureSource::Shared(i) => i,
            TextureSource::PerFrame(per) => &per[m][f],
        }
    };
    let load = |m: usize, f: usize| -> Result<image::RgbImage> {
        let img = image_of(m, f);
        let src = img.load()?;
        if src.dimensions() != source_size {
            return Err(BakeError::Texture { path: img.describe(), message: "size differs from the first texture".into() });
        }
        Ok(src)
    };
    let sample_jobs: Vec<usize> = {
        let n = texture_jobs.len().min(2);
        (0..n).map(|i| i * texture_jobs.len() / n).collect()
    };
    // The video settings per level, searched on the sampled chunks: `samples[chunk][level]`
    // over the video levels (AV1's, then H.264's).
    let samples: Vec<Vec<Vec<image::RgbImage>>> = if video_count > 0 {
        sample_jobs
            .par_iter()
            .map(|&j| {
                let (m, frames) = &texture_jobs[j];
                let per_image: Vec<Vec<image::RgbImage>> = frames
                    .clone()
                    .map(|f| Ok(levels::padded_levels(&load(*m, f)?, &all_sizes[..video_count], &coverage)))
                    .collect::<Result<_>>()?;
                Ok((0..video_count).map(|l| per_image.iter().map(|lv| lv[l].clone()).collect()).collect())
            })
            .collect::<Result<_>>()?
    } else {
        Vec::new()
    };
    let target = f64::from(options.texture_psnr_db);
    let av1_choices = if av1_sizes.is_empty() {
        Vec::new()
    } else {
        let search = av1::Search { target, speed: options.av1_speed, chromas: &options.av1_chromas };
        av1::choose(&samples, &coverage[1..], 0..av1_sizes.len(), search)?
    };
    let h264_choices =
        if h264_sizes.is_empty() { Vec::new() } else { h264::choose(&samples, &coverage[1..], av1_sizes.len()..video_count, target)? };
    let video: Vec<VideoSetting> = av1_choices
        .iter()
        .map(|c| VideoSetting::Av1(c.settings))
        .chain(h264_choices.iter().map(|c| VideoSetting::H264 { qp: c.qp }))
        .collect();
    drop(samples);
    // The histogram similarity needs each triangle's colour per frame: sampled here, from the
    // images this stage decodes anyway.
    let histogram = options.graph.similarity == graph::Similarity::Histogram;
    let uvs = if histogram { graph::histogram::triangle_uvs(&capture.topology) } else { Vec::new() };
    let bar = Progress::new(options.progress, "textures", images.len() as u64);
    let coded: Vec<TextureJob> = texture_jobs
        .par_iter()
        .enumerate()
        .map(|(j, (m, frames))| {
            let sources: Vec<image::RgbImage> = frames.clone().map(|f| load(*m, f)).collect::<Result<_>>()?;
            let colours =
                sources.iter().map(|src| if histogram { graph::histogram::sample_colours(src, &uvs) } else { Vec::new() }).collect();
            let per_image: Vec<Vec<image::RgbImage>> =
                sources.iter().map(|src| levels::padded_levels(src, &all_sizes, &coverage)).collect();
            let mut chunks = Vec::with_capacity(all_sizes.len());
            let mut displayed = Vec::new();
            for (l, setting) in video.iter().enumerate() {
                let (w, h) = all_sizes[l];
                let level: Vec<&image::RgbImage> = per_image.iter().map(|lv| &lv[l]).collect();
                let measured = sample_jobs.contains(&j);
                let c = match *setting {
                    VideoSetting::Av1(settings) => av1::encode(&level, settings, measured)?,
                    VideoSetting::H264 { qp } => h264::encode(&level, qp, measured)?,
                };
                if measured {
                    let rec = av1::reconstruction(&c, w, h)?;
                    displayed.push(
                        sources
                            .iter()
                            .zip(&rec)
                            .map(|(s, r)| levels::displayed_error(s, r, &coverage[0]))
                            .fold((0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1)),
                    );
                }
                chunks.push(match setting {
                    VideoSetting::Av1(_) => texture::encode_av1(w as u16, h as u16, &c.frames)?,
                    VideoSetting::H264 { .. } => texture::encode_h264(w as u16, h as u16, &c.frames)?,
                });
            }
            for (k, &q) in qualities.iter().enumerate() {
                let l = video.len() + k;
                let (w, h) = all_sizes[l];
                let imgs: Vec<Vec<u8>> = per_image.iter().map(|lv| levels::encode_jpeg(&lv[l], q)).collect::<Result<_>>()?;
                chunks.push(texture::encode(w as u16, h as u16, &imgs)?);
            }
            bar.inc_by(frames.len() as u64);
            Ok(TextureJob { chunks, colours, displayed })
        })
        .collect::<Result<_>>()?;
    bar.finish();
    stages.push(("textures", t0.elapsed()));
    // Displayed PSNR per level: video levels over the sampled chunks' frames, JPEG levels over
    // the sampled frames.
    let mut displayed_psnr: Vec<f32> = (0..video.len())
        .map(|l| {
            let (sse, n) = coded.iter().filter_map(|c| c.displayed.get(l)).fold((0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
            levels::psnr(sse, n).min(99.0) as f32
        })
        .collect();
    displayed_psnr.extend(jpeg_psnr);
    // Per motion and frame; a shared texture gives every frame its one list.
    let colours: Option<Vec<Vec<Vec<[u8; 3]>>>> = histogram.then(|| {
        if per_frame {
            let mut each = coded.iter().flat_map(|c| c.colours.iter());
            capture.motions.iter().map(|m| (0..m.frames.len()).map(|_| each.next().cloned().unwrap_or_default()).collect()).collect()
        } else {
            capture.motions.iter().map(|m| vec![coded[0].colours[0].clone(); m.frames.len()]).collect()
        }
    });
    // Motion graph.
    crate::progress::stage("graph", 0, 0);
    let t0 = Instant::now();
    let graph = graph::build_with(capture, &options.graph, colours.as_deref())?;
    stages.push(("graph", t0.elapsed()));

    // Writing: packs laid out motion by motion, then topology and manifest.
    crate::progress::stage("writing", 0, 0);
    let t0 = Instant::now();
    let staging = Staging::new(out)?;
    let mut geo_pack = PackBuilder { bytes: Vec::new(), index: 0 };
    let mut tex_packs: Vec<PackBuilder> = (0..all_sizes.len()).map(|i| PackBuilder { bytes: Vec::new(), index: (i + 1) as u16 }).collect();
    let mut shared = Vec::new();
    if !per_frame {
        for (l, pack) in tex_packs.iter_mut().enumerate() {
            shared.push(pack.push(&coded[0].chunks[l]));
        }
    }
    let mut motions = Vec::new();
    let mut job = 0;
    let mut texture_job = coded.iter();
    for mo in &capture.motions {
        let chunks = mo.frames.len().div_ceil(cf);
        let geometry: Vec<ChunkRef> = (0..chunks).map(|c| geo_pack.push(&geometry_chunks[job + c])).collect();
        job += chunks;
        let mut textures: Vec<Vec<ChunkRef>> = Vec::new();
        if per_frame {
            textures = vec![Vec::with_capacity(chunks); all_sizes.len()];
            for _ in 0..chunks {
                let Some(t) = texture_job.next() else { return Err(BakeError::Invalid("texture chunks out of step".into())) };
                for (l, pack) in tex_packs.iter_mut().enumerate() {
                    textures[l].push(pack.push(&t.chunks[l]));
                }
            }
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
    let level_bits_per_s: Vec<u32> = (0..all_sizes.len())
        .map(|l| {
            let bytes: u64 = motions.iter().flat_map(|m| m.textures.get(l).into_iter().flatten()).map(|c| u64::from(c.length)).sum();
            (bytes as f64 * 8.0 * fps / frames.max(1) as f64).round().min(f64::from(u32::MAX)) as u32
        })
        .collect();
    let texture_levels: Vec<TextureLevel> = all_sizes
        .iter()
        .enumerate()
        .map(|(l, &(w, h))| {
            let (w16, h16, psnr, bits) = (w as u16, h as u16, displayed_psnr[l], level_bits_per_s[l]);
            let video_level =
                |codec, codec_string| TextureLevel { width: w16, height: h16, psnr_db: psnr, bits_per_s: bits, codec, codec_string };
            Ok(match video.get(l) {
                Some(VideoSetting::Av1(settings)) => video_level(TextureCodec::Av1, surfcast_video::codec_string(settings.chroma, w, h)),
                Some(VideoSetting::H264 { .. }) => {
                    // The string names the stream's own parameter set (profile, level).
                    let chunk = texture::decode(&coded[0].chunks[l], &surfcast_protocol::Limits::default())
                        .map_err(|e| BakeError::Invalid(format!("H.264 chunk: {e}")))?;
                    let string = chunk.images.first().and_then(|u| surfcast_video::h264::codec_string(u));
                    video_level(
                        TextureCodec::H264,
                        string.ok_or_else(|| BakeError::Invalid("an H.264 chunk without its parameter set".into()))?,
                    )
                }
                None => TextureLevel::jpeg(w16, h16, psnr, bits),
            })
        })
        .collect::<Result<_>>()?;
    let mut packs = Vec::new();
    let geo_name = hashed_name("geometry", "pack", &geo_pack.bytes);
    staging.write(&geo_name, &geo_pack.bytes)?;
    packs.push(PackRef { path: geo_name, length: geo_pack.bytes.len() as u64 });
    for (l, p) in tex_packs.iter().enumerate() {
        let codec = match video.get(l) {
            Some(VideoSetting::Av1(_)) => "av1-",
            Some(VideoSetting::H264 { .. }) => "h264-",
            None => "",
        };
        let name = hashed_name(&format!("texture-{codec}{}", all_sizes[l].0.max(all_sizes[l].1)), "pack", &p.bytes);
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
            codec_version: texture_levels.iter().map(|l| l.codec.image_format().version()).max().unwrap_or(ImageFormat::Jpeg.version()),
            levels: texture_levels,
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
    Ok(BakeReport { manifest, stages, jpeg_qualities: qualities, av1: av1_choices, h264: h264_choices })
}

/// What one texture job (a chunk of frames) produced: its chunk per level, each frame's
/// triangle colours (histogram similarity), and for sampled chunks the displayed squared error
/// per AV1 level.
struct TextureJob {
    chunks: Vec<Vec<u8>>,
    colours: Vec<Vec<[u8; 3]>>,
    displayed: Vec<(f64, u64)>,
}

/// Every motion's chunks as (motion, frame range), in pack order.
fn chunk_ranges(capture: &Capture, cf: usize) -> Vec<(usize, std::ops::Range<usize>)> {
    capture
        .motions
        .iter()
        .enumerate()
        .flat_map(|(m, mo)| (0..mo.frames.len().div_ceil(cf)).map(move |c| (m, c * cf..((c + 1) * cf).min(mo.frames.len()))))
        .collect()
}

/// The sampled frames of a capture (up to five, spread over it) that the quality choice and
/// measurement look at.
fn sampled<'a>(images: &[&'a Image]) -> Vec<&'a Image> {
    let samples = images.len().min(5);
    (0..samples).map(|i| images[i * images.len() / samples]).collect()
}

/// Per JPEG level (`jpeg` of the bake's `sizes`, each coded at its `qualities`), the PSNR (dB)
/// of its images as displayed (decoded, scaled up to the source size) against the source, over
/// the sampled frames and the texels the mesh samples (`coverage`: the source's, then each
/// level's).
fn displayed_quality(
    images: &[&Image],
    sizes: &[(u32, u32)],
    coverage: &[Coverage],
    jpeg: std::ops::Range<usize>,
    qualities: &[u8],
) -> Result<Vec<f32>> {
    let per_sample: Vec<Vec<(f64, u64)>> = sampled(images)
        .par_iter()
        .map(|img| {
            let src = img.load()?;
            levels::padded_levels(&src, sizes, coverage)[jpeg.clone()]
                .iter()
                .zip(qualities)
                .map(|(l, &q)| Ok(levels::displayed_error(&src, &levels::decode_jpeg(&levels::encode_jpeg(l, q)?)?, &coverage[0])))
                .collect()
        })
        .collect::<Result<_>>()?;
    Ok((0..jpeg.len())
        .map(|l| {
            let (sse, n) = per_sample.iter().map(|s| s[l]).fold((0.0, 0), |(a, b), (c, d)| (a + c, b + d));
            levels::psnr(sse, n).min(99.0) as f32
        })
        .collect())
}

/// Per JPEG level (`jpeg` of the bake's `sizes`), the lowest JPEG quality whose PSNR reaches
/// `target` on every sampled frame (up to five, spread over the capture), over the texels the
/// mesh samples, found by bisection over 40..=98.
fn choose_qualities(
    images: &[&Image],
    sizes: &[(u32, u32)],
    coverage: &[Coverage],
    jpeg: std::ops::Range<usize>,
    target: f32,
) -> Result<Vec<u8>> {
    let picked = sampled(images);
    let sample_levels: Vec<Vec<image::RgbImage>> =
        picked.par_iter().map(|img| Ok(levels::padded_levels(&img.load()?, sizes, coverage))).collect::<Result<_>>()?;
    let mut out = Vec::with_capacity(jpeg.len());
    for l in jpeg {
        let meets = |q: u8| -> Result<bool> {
            let worst = sample_levels
                .par_iter()
                .map(|lv| {
                    let back = levels::decode_jpeg(&levels::encode_jpeg(&lv[l], q)?)?;
                    let (sse, n) = coverage[1 + l].squared_error(lv[l].as_raw(), back.as_raw());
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
