//! The writing stage: packs laid out motion by motion (geometry, then each texture level), the
//! topology and the manifest, all into a staging folder published at once.

use std::path::Path;

use surfcast_protocol::Topology;
use surfcast_protocol::bytes::crc32;
use surfcast_protocol::geometry;
use surfcast_protocol::manifest::{
    ChunkRef, FileRef, GeometryInfo, Graph, Manifest, Motion, PackRef, TextureCodec, TextureInfo, TextureLevel,
};
use surfcast_protocol::texture::{self, ImageFormat};

use super::textures::Textures;
use super::{BakeOptions, CodedGeometry, GRAPH_XML, VideoSetting};
use crate::capture::Capture;
use crate::error::{BakeError, Result};
use crate::graph;
use crate::output::Staging;

/// Writes the character into `out` (through a staging folder) and returns its manifest.
pub(super) fn write(
    capture: &Capture,
    out: &Path,
    options: &BakeOptions,
    geometry: &CodedGeometry,
    coded: &Textures,
    graph: Graph,
) -> Result<Manifest> {
    let staging = Staging::new(out)?;
    let quant = &geometry.quant;
    let (motions, shared, geo_pack, tex_packs) = lay_out(capture, usize::from(options.chunk_frames), &geometry.chunks, coded)?;
    let texture_levels = texture_levels(capture, coded, &motions)?;
    let mut packs = Vec::new();
    let geo_name = hashed_name("geometry", "pack", &geo_pack.bytes);
    staging.write(&geo_name, &geo_pack.bytes)?;
    packs.push(PackRef { path: geo_name, length: geo_pack.bytes.len() as u64 });
    for (l, p) in tex_packs.iter().enumerate() {
        let codec = match coded.video.get(l) {
            Some(VideoSetting::Av1(_)) => "av1-",
            Some(VideoSetting::H264 { .. }) => "h264-",
            None => "",
        };
        let name = hashed_name(&format!("texture-{codec}{}", coded.sizes[l].0.max(coded.sizes[l].1)), "pack", &p.bytes);
        staging.write(&name, &p.bytes)?;
        packs.push(PackRef { path: name, length: p.bytes.len() as u64 });
    }
    let topo_bytes = Topology { rest_pose: Some(geometry.rest_pose.clone()), ..capture.topology.clone() }.encode()?;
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
            per_frame: coded.per_frame,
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
    Ok(manifest)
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

/// The packs, motion by motion: the manifest's motions (their chunks' places), the shared
/// texture's chunk per level, the geometry pack and one pack per texture level.
fn lay_out(
    capture: &Capture,
    cf: usize,
    geometry_chunks: &[Vec<u8>],
    coded: &Textures,
) -> Result<(Vec<Motion>, Vec<ChunkRef>, PackBuilder, Vec<PackBuilder>)> {
    let mut geo_pack = PackBuilder { bytes: Vec::new(), index: 0 };
    let mut tex_packs: Vec<PackBuilder> =
        (0..coded.sizes.len()).map(|i| PackBuilder { bytes: Vec::new(), index: (i + 1) as u16 }).collect();
    let mut shared = Vec::new();
    if !coded.per_frame {
        for (l, pack) in tex_packs.iter_mut().enumerate() {
            shared.push(pack.push(&coded.chunks[0][l]));
        }
    }
    let mut motions = Vec::new();
    let mut job = 0;
    let mut texture_job = coded.chunks.iter();
    for mo in &capture.motions {
        let chunks = mo.frames.len().div_ceil(cf);
        let geometry: Vec<ChunkRef> = (0..chunks).map(|c| geo_pack.push(&geometry_chunks[job + c])).collect();
        job += chunks;
        let mut textures: Vec<Vec<ChunkRef>> = Vec::new();
        if coded.per_frame {
            textures = vec![Vec::with_capacity(chunks); coded.sizes.len()];
            for _ in 0..chunks {
                let Some(t) = texture_job.next() else { return Err(BakeError::Invalid("texture chunks out of step".into())) };
                for (l, pack) in tex_packs.iter_mut().enumerate() {
                    textures[l].push(pack.push(&t[l]));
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
    Ok((motions, shared, geo_pack, tex_packs))
}

/// Each level as the manifest gives it: size, displayed PSNR, bitrate at the character's rate (a
/// shared texture has none), codec and codec string.
fn texture_levels(capture: &Capture, coded: &Textures, motions: &[Motion]) -> Result<Vec<TextureLevel>> {
    let frames: usize = capture.motions.iter().map(|m| m.frames.len()).sum();
    let fps = f64::from(capture.motions.first().map_or(25.0, |m| m.fps));
    let level_bits_per_s: Vec<u32> = (0..coded.sizes.len())
        .map(|l| {
            let bytes: u64 = motions.iter().flat_map(|m| m.textures.get(l).into_iter().flatten()).map(|c| u64::from(c.length)).sum();
            (bytes as f64 * 8.0 * fps / frames.max(1) as f64).round().min(f64::from(u32::MAX)) as u32
        })
        .collect();
    coded
        .sizes
        .iter()
        .enumerate()
        .map(|(l, &(w, h))| {
            let (w16, h16, psnr, bits) = (w as u16, h as u16, coded.displayed_psnr[l], level_bits_per_s[l]);
            let video_level =
                |codec, codec_string| TextureLevel { width: w16, height: h16, psnr_db: psnr, bits_per_s: bits, codec, codec_string };
            Ok(match coded.video.get(l) {
                Some(VideoSetting::Av1(settings)) => video_level(TextureCodec::Av1, surfcast_video::codec_string(settings.chroma, w, h)),
                Some(VideoSetting::H264 { .. }) => {
                    // The string names the stream's own parameter set (profile, level).
                    let chunk = texture::decode(&coded.chunks[0][l], &surfcast_protocol::Limits::default())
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
        .collect()
}

/// A content-addressed file name: `stem.<16 hex digits of BLAKE3>.ext`.
fn hashed_name(stem: &str, ext: &str, bytes: &[u8]) -> String {
    let h = blake3::hash(bytes);
    let hex: String = h.as_bytes()[..8].iter().map(|b| format!("{b:02x}")).collect();
    format!("{stem}.{hex}.{ext}")
}
