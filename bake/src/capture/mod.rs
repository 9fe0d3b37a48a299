//! A capture in memory: one topology, and per motion a sequence of frames of positions, plus
//! where each frame's texture comes from, and the graph it asks for ([`spec`]). The readers
//! (`crate::read`) produce it; bake, inspect and the graph consume it. It depends on no reader.

mod spec;

use std::path::PathBuf;
use std::sync::Arc;

use rayon::prelude::*;
use surfcast_protocol::topology::Topology;

use crate::error::{BakeError, Result};
pub use spec::{EdgeSpec, GraphSpec, ParametricSpec};

#[derive(Debug, Clone)]
pub struct Capture {
    pub name: String,
    pub topology: Topology,
    pub motions: Vec<CaptureMotion>,
    pub textures: TextureSource,
    /// Name of the motion a player starts with.
    pub default_motion: usize,
    /// Which motion may follow which, and the parametric nodes.
    pub graph: GraphSpec,
}

#[derive(Debug, Clone)]
pub struct CaptureMotion {
    pub name: String,
    pub fps: f32,
    pub looping: bool,
    /// `frames[f][p]`: position `p` of frame `f`, metres, y up, in topology order.
    pub frames: Vec<Vec<[f32; 3]>>,
    /// Where each frame came from, for error messages.
    pub sources: Vec<PathBuf>,
}

/// An image in memory or on disk, or a texture to extract from camera images when loaded.
#[derive(Debug, Clone)]
pub enum Image {
    File(PathBuf),
    Memory { name: String, image: image::RgbImage },
    Extract(Arc<Extraction>),
}

/// A frame's texture to extract (`crate::extract`) from the images of calibrated cameras.
#[derive(Debug)]
pub struct Extraction {
    pub rig: Arc<Rig>,
    /// The folder of this frame's camera images (one per camera, named as the camera).
    pub frame_dir: PathBuf,
    pub positions: Vec<[f32; 3]>,
    /// The true texture, where the capture has one (synthetic captures do), to measure the
    /// extraction against.
    pub reference: Option<PathBuf>,
}

/// What every frame's extraction shares: the cameras, the topology, the options.
#[derive(Debug)]
pub struct Rig {
    pub cameras: Vec<crate::cameras::Camera>,
    pub topology: Topology,
    pub options: crate::extract::Options,
}

impl Extraction {
    /// The frame's camera images, each checked against its camera's size.
    pub fn views(&self) -> Result<Vec<image::RgbImage>> {
        self.rig
            .cameras
            .par_iter()
            .map(|c| {
                let path = crate::cameras::image_path(&self.frame_dir, c);
                let img = image::open(&path)
                    .map_err(|e| BakeError::Texture { path: path.clone(), message: format!("cannot read camera image: {e}") })?
                    .to_rgb8();
                c.check_image_size(img.dimensions()).map_err(|message| BakeError::Texture { path, message })?;
                Ok(img)
            })
            .collect()
    }

    pub fn run(&self) -> Result<crate::extract::Extracted> {
        let images = self.views()?;
        let views: Vec<crate::extract::View<'_>> =
            self.rig.cameras.iter().zip(&images).map(|(camera, image)| crate::extract::View { camera, image }).collect();
        Ok(crate::extract::extract(&self.rig.topology, &self.positions, &views, &self.rig.options))
    }
}

impl Image {
    pub fn describe(&self) -> PathBuf {
        match self {
            Image::File(p) => p.clone(),
            Image::Memory { name, .. } => PathBuf::from(name),
            Image::Extract(e) => e.frame_dir.clone(),
        }
    }

    pub fn load(&self) -> Result<image::RgbImage> {
        match self {
            Image::Memory { image, .. } => Ok(image.clone()),
            Image::File(p) => {
                let img = image::open(p).map_err(|e| BakeError::Texture { path: p.clone(), message: format!("cannot read image: {e}") })?;
                Ok(img.to_rgb8())
            }
            Image::Extract(e) => Ok(e.run()?.texture),
        }
    }

    pub fn dimensions(&self) -> Result<(u32, u32)> {
        match self {
            Image::Memory { image, .. } => Ok(image.dimensions()),
            Image::File(p) => {
                image::image_dimensions(p).map_err(|e| BakeError::Texture { path: p.clone(), message: format!("cannot read image: {e}") })
            }
            Image::Extract(e) => Ok((e.rig.options.size, e.rig.options.size)),
        }
    }
}

#[derive(Debug, Clone)]
pub enum TextureSource {
    /// One texture for every frame.
    Shared(Image),
    /// `per_frame[motion][frame]`.
    PerFrame(Vec<Vec<Image>>),
}

impl TextureSource {
    pub fn first(&self) -> &Image {
        self.image(0, 0)
    }

    /// The texture of frame `frame` of motion `motion` (a shared texture, whichever frame asks).
    pub fn image(&self, motion: usize, frame: usize) -> &Image {
        match self {
            TextureSource::Shared(i) => i,
            TextureSource::PerFrame(per) => &per[motion][frame],
        }
    }

    /// Every image, motion by motion (a shared texture once).
    pub fn all(&self) -> Vec<&Image> {
        match self {
            TextureSource::Shared(i) => vec![i],
            TextureSource::PerFrame(per) => per.iter().flatten().collect(),
        }
    }
}

/// How to read a capture.
#[derive(Debug, Clone)]
pub struct LoadOptions {
    /// Rate at which glTF clips are sampled into frames (capture folders give their own).
    pub gltf_fps: f32,
    /// A progress bar while frames are read.
    pub progress: bool,
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self { gltf_fps: 25.0, progress: false }
    }
}

impl Capture {
    pub fn total_frames(&self) -> usize {
        self.motions.iter().map(|m| m.frames.len()).sum()
    }

    /// Smallest box holding every position of every frame.
    pub fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let mut min = [f32::INFINITY; 3];
        let mut max = [f32::NEG_INFINITY; 3];
        for p in self.motions.iter().flat_map(|m| m.frames.iter().flatten()) {
            for a in 0..3 {
                min[a] = min[a].min(p[a]);
                max[a] = max[a].max(p[a]);
            }
        }
        (min, max)
    }
}

/// Every texture must have the size of the first.
pub fn check_texture_sizes(textures: &TextureSource) -> Result<()> {
    let first = textures.first();
    let (w, h) = first.dimensions()?;
    if w == 0 || h == 0 || w > 8192 || h > 8192 {
        return Err(BakeError::Texture { path: first.describe(), message: format!("size {w}x{h} is outside 1..=8192") });
    }
    if let TextureSource::PerFrame(per) = textures {
        per.par_iter().flatten().try_for_each(|img| {
            let d = img.dimensions()?;
            if d != (w, h) {
                return Err(BakeError::Texture {
                    path: img.describe(),
                    message: format!("size {}x{} differs from the first texture's {w}x{h}", d.0, d.1),
                });
            }
            Ok(())
        })?;
    }
    Ok(())
}
