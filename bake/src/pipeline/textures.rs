//! The texture stage: every source image decoded once and made into every level (each padded
//! over the texels the mesh samples), the video levels' settings searched on sampled chunks, every
//! chunk coded at every level (the AV1 ladder, then the H.264 one, then the JPEG levels: the
//! whole ladder of a JPEG bake, the fallback of a video one), and each level's displayed PSNR.

use rayon::prelude::*;
use surfcast_protocol::manifest::TextureCodec;
use surfcast_protocol::texture;

use super::{BakeOptions, VideoSetting};
use crate::atlas::Coverage;
use crate::capture::{Capture, Image, TextureSource};
use crate::error::{BakeError, Result};
use crate::graph;
use crate::progress::Progress;
use crate::{av1, h264, levels};

/// What the texture stage made.
pub(super) struct Textures {
    /// Every level's size: the video levels (AV1's, then H.264's), then the JPEG levels.
    pub(super) sizes: Vec<(u32, u32)>,
    /// How each video level is coded (the first `video.len()` of `sizes`).
    pub(super) video: Vec<VideoSetting>,
    /// The JPEG quality of each JPEG level.
    pub(super) qualities: Vec<u8>,
    /// Each level's PSNR as displayed, dB.
    pub(super) displayed_psnr: Vec<f32>,
    /// Per texture job (a chunk of frames; one job for a shared texture), its chunk per level.
    pub(super) chunks: Vec<Vec<Vec<u8>>>,
    pub(super) per_frame: bool,
    /// Per motion and frame, each triangle's colour (for the histogram similarity).
    pub(super) colours: Option<Vec<Vec<Vec<[u8; 3]>>>>,
    pub(super) av1: Vec<av1::Av1Choice>,
    pub(super) h264: Vec<h264::H264Choice>,
}

/// The levels a bake makes, by codec.
struct Ladder {
    av1: Vec<(u32, u32)>,
    h264: Vec<(u32, u32)>,
    jpeg: Vec<(u32, u32)>,
}

impl Ladder {
    fn of(source: (u32, u32), per_frame: bool, options: &BakeOptions) -> Ladder {
        // Video levels are for per-frame textures only: a shared texture is one image.
        let video = per_frame && options.texture_codec == TextureCodec::Av1;
        let av1 = if video { levels::level_sizes(source, &options.texture_levels) } else { Vec::new() };
        let requested = options.h264_levels.as_ref().unwrap_or(&options.texture_levels);
        let h264 = if video && !requested.is_empty() {
            levels::level_sizes(source, requested).into_iter().filter(|&(w, h)| h264::codable(w, h)).collect()
        } else {
            Vec::new()
        };
        let jpeg = levels::level_sizes(source, if video { &options.fallback_levels } else { &options.texture_levels });
        Ladder { av1, h264, jpeg }
    }

    fn video_count(&self) -> usize {
        self.av1.len() + self.h264.len()
    }

    fn sizes(&self) -> Vec<(u32, u32)> {
        self.av1.iter().chain(&self.h264).chain(&self.jpeg).copied().collect()
    }
}

/// The capture's source images, and each one loaded (checked to have the first one's size).
struct Sources<'a> {
    capture: &'a Capture,
    size: (u32, u32),
}

impl Sources<'_> {
    fn load(&self, m: usize, f: usize) -> Result<image::RgbImage> {
        let img = self.capture.textures.image(m, f);
        let src = img.load()?;
        if src.dimensions() != self.size {
            return Err(BakeError::Texture { path: img.describe(), message: "size differs from the first texture".into() });
        }
        Ok(src)
    }
}

/// The texture stage over the chunks `jobs` ((motion, frames), in pack order).
pub(super) fn code(capture: &Capture, options: &BakeOptions, jobs: Vec<(usize, std::ops::Range<usize>)>) -> Result<Textures> {
    let sources = Sources { capture, size: capture.textures.first().dimensions()? };
    let per_frame = matches!(capture.textures, TextureSource::PerFrame(_));
    let ladder = Ladder::of(sources.size, per_frame, options);
    let sizes = ladder.sizes();
    let images = capture.textures.all();
    // The texels the mesh samples, at the source's size and at each level's: every level is
    // padded before it is coded and measured over them.
    let coverage: Vec<Coverage> = std::iter::once(sources.size)
        .chain(sizes.iter().copied())
        .collect::<Vec<_>>()
        .par_iter()
        .map(|&(w, h)| Coverage::of(&capture.topology, w, h))
        .collect();
    // The JPEG levels are chosen and measured on the images they are coded from: built with the
    // whole ladder, as the chunks are.
    let jpeg_levels = ladder.video_count()..sizes.len();
    let qualities = match options.jpeg_quality {
        Some(q) => vec![q; ladder.jpeg.len()],
        // A video bake's JPEG levels are its fallback, drawn scaled up: chosen as displayed.
        None => choose_qualities(&images, &sizes, &coverage, jpeg_levels.clone(), options.texture_psnr_db, ladder.video_count() > 0)?,
    };
    let jpeg_psnr = displayed_quality(&images, &sizes, &coverage, jpeg_levels, &qualities)?;
    // Texture jobs: one per chunk of frames (a shared texture is one job of one image).
    let texture_jobs: Vec<(usize, std::ops::Range<usize>)> = if per_frame { jobs } else { vec![(0, 0..1)] };
    let sample_jobs: Vec<usize> = {
        let n = texture_jobs.len().min(2);
        (0..n).map(|i| i * texture_jobs.len() / n).collect()
    };
    let (video, av1_choices, h264_choices) = choose_video(&sources, &ladder, &sizes, &coverage, &texture_jobs, &sample_jobs, options)?;
    // The histogram similarity needs each triangle's colour per frame: sampled here, from the
    // images this stage decodes anyway.
    let histogram = options.graph.similarity == graph::Similarity::Histogram;
    let uvs = if histogram { graph::histogram::triangle_uvs(&capture.topology) } else { Vec::new() };
    let job = JobSpec {
        sources: &sources,
        sizes: &sizes,
        coverage: &coverage,
        video: &video,
        qualities: &qualities,
        uvs: histogram.then_some(uvs.as_slice()),
    };
    let bar = Progress::new(options.progress, "textures", images.len() as u64);
    let coded: Vec<TextureJob> = texture_jobs
        .par_iter()
        .enumerate()
        .map(|(j, (m, frames))| {
            let r = job.code(*m, frames.clone(), sample_jobs.contains(&j));
            bar.inc_by(frames.len() as u64);
            r
        })
        .collect::<Result<_>>()?;
    bar.finish();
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
    Ok(Textures {
        sizes,
        video,
        qualities,
        displayed_psnr,
        chunks: coded.into_iter().map(|c| c.chunks).collect(),
        per_frame,
        colours,
        av1: av1_choices,
        h264: h264_choices,
    })
}

/// The video levels' settings, searched on the sampled chunks (`samples[chunk][level]` over the
/// video levels, AV1's then H.264's).
fn choose_video(
    sources: &Sources,
    ladder: &Ladder,
    sizes: &[(u32, u32)],
    coverage: &[Coverage],
    texture_jobs: &[(usize, std::ops::Range<usize>)],
    sample_jobs: &[usize],
    options: &BakeOptions,
) -> Result<(Vec<VideoSetting>, Vec<av1::Av1Choice>, Vec<h264::H264Choice>)> {
    let video_count = ladder.video_count();
    if video_count == 0 {
        return Ok((Vec::new(), Vec::new(), Vec::new()));
    }
    let samples: Vec<Vec<Vec<image::RgbImage>>> = sample_jobs
        .par_iter()
        .map(|&j| {
            let (m, frames) = &texture_jobs[j];
            let per_image: Vec<Vec<image::RgbImage>> = frames
                .clone()
                .map(|f| Ok(levels::padded_levels(&sources.load(*m, f)?, &sizes[..video_count], coverage)))
                .collect::<Result<_>>()?;
            Ok((0..video_count).map(|l| per_image.iter().map(|lv| lv[l].clone()).collect()).collect())
        })
        .collect::<Result<_>>()?;
    let target = f64::from(options.texture_psnr_db);
    let av1_choices = if ladder.av1.is_empty() {
        Vec::new()
    } else {
        let search = av1::Search { target, speed: options.av1_speed, chromas: &options.av1_chromas };
        av1::choose(&samples, &coverage[1..], 0..ladder.av1.len(), search)?
    };
    let h264_choices =
        if ladder.h264.is_empty() { Vec::new() } else { h264::choose(&samples, &coverage[1..], ladder.av1.len()..video_count, target)? };
    let video = av1_choices
        .iter()
        .map(|c| VideoSetting::Av1(c.settings))
        .chain(h264_choices.iter().map(|c| VideoSetting::H264 { qp: c.qp }))
        .collect();
    Ok((video, av1_choices, h264_choices))
}

/// What coding one texture job needs.
struct JobSpec<'a> {
    sources: &'a Sources<'a>,
    sizes: &'a [(u32, u32)],
    coverage: &'a [Coverage],
    video: &'a [VideoSetting],
    qualities: &'a [u8],
    /// The triangles' UVs, where each frame's triangle colours are wanted.
    uvs: Option<&'a [[f32; 2]]>,
}

impl JobSpec<'_> {
    /// Codes frames `frames` of motion `m` at every level; `measured`: a sampled chunk, whose
    /// displayed error is measured per video level.
    fn code(&self, m: usize, frames: std::ops::Range<usize>, measured: bool) -> Result<TextureJob> {
        let sources: Vec<image::RgbImage> = frames.clone().map(|f| self.sources.load(m, f)).collect::<Result<_>>()?;
        let colours = sources.iter().map(|src| self.uvs.map_or_else(Vec::new, |uvs| graph::histogram::sample_colours(src, uvs))).collect();
        let per_image: Vec<Vec<image::RgbImage>> =
            sources.iter().map(|src| levels::padded_levels(src, self.sizes, self.coverage)).collect();
        let mut chunks = Vec::with_capacity(self.sizes.len());
        let mut displayed = Vec::new();
        for (l, setting) in self.video.iter().enumerate() {
            let (w, h) = self.sizes[l];
            let level: Vec<&image::RgbImage> = per_image.iter().map(|lv| &lv[l]).collect();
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
                        .map(|(s, r)| levels::displayed_error(s, r, &self.coverage[0]))
                        .fold((0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1)),
                );
            }
            chunks.push(match setting {
                VideoSetting::Av1(_) => texture::encode_av1(w as u16, h as u16, &c.frames)?,
                VideoSetting::H264 { .. } => texture::encode_h264(w as u16, h as u16, &c.frames)?,
            });
        }
        for (k, &q) in self.qualities.iter().enumerate() {
            let l = self.video.len() + k;
            let (w, h) = self.sizes[l];
            let imgs: Vec<Vec<u8>> = per_image.iter().map(|lv| levels::encode_jpeg(&lv[l], q)).collect::<Result<_>>()?;
            chunks.push(texture::encode(w as u16, h as u16, &imgs)?);
        }
        Ok(TextureJob { chunks, colours, displayed })
    }
}

/// What one texture job (a chunk of frames) produced: its chunk per level, each frame's
/// triangle colours (histogram similarity), and for sampled chunks the displayed squared error
/// per AV1 level.
struct TextureJob {
    chunks: Vec<Vec<u8>>,
    colours: Vec<Vec<[u8; 3]>>,
    displayed: Vec<(f64, u64)>,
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
/// mesh samples, found by bisection over 40..=98. With `displayed` (the fallback levels of a
/// video bake, drawn scaled up) the PSNR is the displayed one, against the source, and each
/// level's target is capped `CEILING_MARGIN_DB` under its ceiling, the displayed PSNR of the
/// level uncoded: a small level scaled up loses more than its coding does, and bytes spent
/// past that ceiling show nothing.
fn choose_qualities(
    images: &[&Image],
    sizes: &[(u32, u32)],
    coverage: &[Coverage],
    jpeg: std::ops::Range<usize>,
    target: f32,
    displayed: bool,
) -> Result<Vec<u8>> {
    let picked = sampled(images);
    let samples: Vec<(image::RgbImage, Vec<image::RgbImage>)> = picked
        .par_iter()
        .map(|img| {
            let src = img.load()?;
            let lv = levels::padded_levels(&src, sizes, coverage);
            Ok((src, lv))
        })
        .collect::<Result<_>>()?;
    // The PSNR of level `l` shown as `shown` (the level's image, or one decoded from it).
    let measure = |src: &image::RgbImage, level: &image::RgbImage, shown: &image::RgbImage, l: usize| {
        let (sse, n) = if displayed {
            levels::displayed_error(src, shown, &coverage[0])
        } else {
            coverage[1 + l].squared_error(level.as_raw(), shown.as_raw())
        };
        levels::psnr(sse, n)
    };
    let worst = |v: Vec<f64>| v.into_iter().fold(f64::INFINITY, f64::min);
    let mut out = Vec::with_capacity(jpeg.len());
    for l in jpeg {
        let goal = if displayed {
            let ceiling = worst(samples.par_iter().map(|(src, lv)| measure(src, &lv[l], &lv[l], l)).collect());
            f64::from(target).min(ceiling - crate::quality::CEILING_MARGIN_DB)
        } else {
            f64::from(target)
        };
        let meets = |q: u8| -> Result<bool> {
            let psnrs = samples
                .par_iter()
                .map(|(src, lv)| {
                    let back = levels::decode_jpeg(&levels::encode_jpeg(&lv[l], q)?)?;
                    Ok(measure(src, &lv[l], &back, l))
                })
                .collect::<Result<Vec<f64>>>()?;
            Ok(worst(psnrs) >= goal)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fallback_is_chosen_as_displayed_and_spends_nothing_past_its_ceiling() {
        // No triangles: every texel counts. A detailed source, whose small level scaled back
        // up loses far more than JPEG's coding of it.
        let topology =
            surfcast_protocol::topology::Topology { positions: 0, position_of: vec![], uvs: vec![], triangles: vec![], rest_pose: None };
        let src = image::RgbImage::from_fn(256, 256, |x, y| {
            let v = ((x * 7 + y * 13) ^ (x * y)) as u8;
            image::Rgb([v, v.wrapping_mul(3), 255 - v])
        });
        let img = Image::Memory { name: "t".into(), image: src };
        let images = [&img];
        let sizes = [(64, 64)];
        let coverage: Vec<Coverage> = [(256, 256), (64, 64)].iter().map(|&(w, h)| Coverage::of(&topology, w, h)).collect();
        let own = choose_qualities(&images, &sizes, &coverage, 0..1, 38.5, false).expect("chosen")[0];
        let shown = choose_qualities(&images, &sizes, &coverage, 0..1, 38.5, true).expect("chosen")[0];
        assert!(shown < own, "as displayed {shown}, at its own size {own}");
        let at = |q: u8| displayed_quality(&images, &sizes, &coverage, 0..1, &[q]).expect("measured")[0];
        let (got, best) = (f64::from(at(shown)), f64::from(at(98)));
        assert!(got >= best - crate::quality::CEILING_MARGIN_DB - 0.2, "{got} dB at quality {shown}, {best} dB at best");
        assert!(got < best, "it stops short of the ceiling: {got} against {best}");
    }
}
