//! Calibrated cameras: intrinsics (focal lengths, principal point, radial and tangential
//! distortion) and extrinsics (world to camera), read from COLMAP's text format
//! (`cameras.txt` + `images.txt`) or from our own `cameras.toml`, and written as the latter.
//!
//! Conventions (COLMAP's, also ours): a world point X maps to the camera as `x = R X + t`
//! (R from the unit quaternion `qw qx qy qz`); the camera looks along +z, x to the right, y down
//! the image; the pixel of the normalised point (a, b) = (x/z, y/z), after distortion, is
//! `(fx a' + cx, fy b' + cy)` with the centre of the top-left pixel at (0.5, 0.5).

use std::path::{Path, PathBuf};

use glam::{DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};

use crate::error::{BakeError, Result, io};

/// One calibrated camera and the name of its image (relative to the camera folder).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Radial (k1, k2) and tangential (p1, p2) distortion, OpenCV's model.
    #[serde(default)]
    pub k1: f64,
    #[serde(default)]
    pub k2: f64,
    #[serde(default)]
    pub p1: f64,
    #[serde(default)]
    pub p2: f64,
    /// World-to-camera rotation as a unit quaternion [w, x, y, z].
    pub rotation: [f64; 4],
    /// World-to-camera translation (metres).
    pub translation: [f64; 3],
}

/// `cameras.toml`: `[[camera]]` tables with the fields of `Camera`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraFile {
    #[serde(rename = "camera")]
    pub cameras: Vec<Camera>,
}

impl Camera {
    fn rot(&self) -> DMat3 {
        let [w, x, y, z] = self.rotation;
        DMat3::from_quat(DQuat::from_xyzw(x, y, z, w).normalize())
    }

    /// The camera's centre in world coordinates.
    pub fn centre(&self) -> DVec3 {
        -(self.rot().transpose() * DVec3::from(self.translation))
    }

    /// A point in camera coordinates.
    pub fn to_camera(&self, p: DVec3) -> DVec3 {
        self.rot() * p + DVec3::from(self.translation)
    }

    /// The pixel position (x, y) and depth z of a world point, or None behind the camera.
    pub fn project(&self, p: DVec3) -> Option<(f64, f64, f64)> {
        let c = self.to_camera(p);
        if c.z <= 1e-9 {
            return None;
        }
        let (a, b) = (c.x / c.z, c.y / c.z);
        let r2 = a * a + b * b;
        let radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        let ad = a * radial + 2.0 * self.p1 * a * b + self.p2 * (r2 + 2.0 * a * a);
        let bd = b * radial + self.p1 * (r2 + 2.0 * b * b) + 2.0 * self.p2 * a * b;
        Some((self.fx * ad + self.cx, self.fy * bd + self.cy, c.z))
    }

    /// An image for this camera must have its calibrated size.
    pub fn check_image_size(&self, (w, h): (u32, u32)) -> std::result::Result<(), String> {
        if (w, h) == (self.width, self.height) {
            return Ok(());
        }
        Err(format!("{w}x{h} pixels, but camera '{}' is calibrated for {}x{}", self.name, self.width, self.height))
    }

    /// A camera at `eye` looking at `target` with `up` roughly up, a pinhole of horizontal
    /// field of view `fov_x` (radians) and no distortion.
    pub fn look_at(name: &str, eye: DVec3, target: DVec3, up: DVec3, width: u32, height: u32, fov_x: f64) -> Camera {
        let z = (target - eye).normalize();
        let x = z.cross(up).normalize();
        let y = z.cross(x);
        // Rows of R are the camera axes in world coordinates.
        let r = DMat3::from_cols(x, y, z).transpose();
        let q = DQuat::from_mat3(&r).normalize();
        let t = -(r * eye);
        let f = f64::from(width) / 2.0 / (fov_x / 2.0).tan();
        Camera {
            name: name.into(),
            width,
            height,
            fx: f,
            fy: f,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
            k1: 0.0,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
            rotation: [q.w, q.x, q.y, q.z],
            translation: t.into(),
        }
    }
}

fn bad(path: &Path, line: usize, message: impl Into<String>) -> BakeError {
    BakeError::Calibration { path: path.to_path_buf(), line, message: message.into() }
}

/// Reads the cameras of a folder: `cameras.toml`, or COLMAP's `cameras.txt` and `images.txt`.
pub fn load(dir: &Path) -> Result<Vec<Camera>> {
    let toml_path = dir.join("cameras.toml");
    if toml_path.is_file() {
        return from_toml(&std::fs::read_to_string(&toml_path).map_err(io(&toml_path))?, &toml_path);
    }
    let (c, i) = (dir.join("cameras.txt"), dir.join("images.txt"));
    if c.is_file() && i.is_file() {
        let ct = std::fs::read_to_string(&c).map_err(io(&c))?;
        let it = std::fs::read_to_string(&i).map_err(io(&i))?;
        return from_colmap(&ct, &c, &it, &i);
    }
    Err(bad(dir, 0, "no calibration: expected cameras.toml, or COLMAP's cameras.txt and images.txt"))
}

/// Parses `cameras.toml` (`path` names it in errors).
pub fn from_toml(text: &str, path: &Path) -> Result<Vec<Camera>> {
    let f: CameraFile = toml::from_str(text).map_err(|e| {
        let line = e.span().map_or(0, |s| text[..s.start.min(text.len())].lines().count().max(1));
        bad(path, line, e.message().to_string())
    })?;
    for (i, c) in f.cameras.iter().enumerate() {
        check(c).map_err(|m| bad(path, 0, format!("camera {} ({}): {m}", i + 1, c.name)))?;
    }
    if f.cameras.is_empty() {
        return Err(bad(path, 0, "no [[camera]] tables"));
    }
    Ok(f.cameras)
}

/// Writes cameras as `cameras.toml`.
pub fn to_toml(cameras: &[Camera]) -> String {
    toml::to_string(&CameraFile { cameras: cameras.to_vec() }).unwrap_or_default()
}

fn check(c: &Camera) -> std::result::Result<(), String> {
    if c.width == 0 || c.height == 0 || c.width > 16384 || c.height > 16384 {
        return Err(format!("image size {}x{} out of range", c.width, c.height));
    }
    if !(c.fx > 0.0 && c.fy > 0.0 && c.fx.is_finite() && c.fy.is_finite()) {
        return Err("focal lengths must be positive".into());
    }
    let n = c.rotation.iter().map(|x| x * x).sum::<f64>();
    let finite =
        n.is_finite() && n > 1e-12 && c.translation.iter().chain([&c.cx, &c.cy, &c.k1, &c.k2, &c.p1, &c.p2]).all(|x| x.is_finite());
    if !finite {
        return Err("rotation, translation and intrinsics must be finite (and the rotation non-zero)".into());
    }
    Ok(())
}

fn numbers(fields: &[&str], path: &Path, line: usize) -> Result<Vec<f64>> {
    fields.iter().map(|f| f.parse::<f64>().map_err(|_| bad(path, line, format!("{f:?} is not a number")))).collect()
}

/// Parses COLMAP's `cameras.txt` and `images.txt` (text export). Camera models: SIMPLE_PINHOLE,
/// PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV. Each image becomes a camera named after its file.
pub fn from_colmap(cameras_txt: &str, cameras_path: &Path, images_txt: &str, images_path: &Path) -> Result<Vec<Camera>> {
    // CAMERA_ID MODEL WIDTH HEIGHT PARAMS...
    let mut intrinsics = std::collections::HashMap::new();
    for (n, line) in cameras_txt.lines().enumerate().map(|(n, l)| (n + 1, l.trim())) {
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 4 {
            return Err(bad(cameras_path, n, "expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS..."));
        }
        let id: u64 = f[0].parse().map_err(|_| bad(cameras_path, n, format!("camera id {:?} is not a number", f[0])))?;
        let (w, h): (u32, u32) =
            (f[2].parse().map_err(|_| bad(cameras_path, n, "bad width"))?, f[3].parse().map_err(|_| bad(cameras_path, n, "bad height"))?);
        let p = numbers(&f[4..], cameras_path, n)?;
        let want = |k: usize| {
            if p.len() == k { Ok(()) } else { Err(bad(cameras_path, n, format!("{} takes {k} parameters, found {}", f[1], p.len()))) }
        };
        // (fx, fy, cx, cy, k1, k2, p1, p2)
        let k = match f[1] {
            "SIMPLE_PINHOLE" => want(3).map(|_| [p[0], p[0], p[1], p[2], 0.0, 0.0, 0.0, 0.0])?,
            "PINHOLE" => want(4).map(|_| [p[0], p[1], p[2], p[3], 0.0, 0.0, 0.0, 0.0])?,
            "SIMPLE_RADIAL" => want(4).map(|_| [p[0], p[0], p[1], p[2], p[3], 0.0, 0.0, 0.0])?,
            "RADIAL" => want(5).map(|_| [p[0], p[0], p[1], p[2], p[3], p[4], 0.0, 0.0])?,
            "OPENCV" => want(8).map(|_| [p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]])?,
            other => {
                return Err(bad(
                    cameras_path,
                    n,
                    format!("camera model {other} is not supported (SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV are)"),
                ));
            }
        };
        intrinsics.insert(id, (w, h, k));
    }
    // IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, then a line of 2D points.
    let mut out = Vec::new();
    let mut expect_points = false;
    for (n, raw) in images_txt.lines().enumerate().map(|(n, l)| (n + 1, l)) {
        let line = raw.trim();
        if line.starts_with('#') {
            continue;
        }
        if expect_points {
            expect_points = false;
            continue;
        }
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 10 {
            return Err(bad(images_path, n, "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME"));
        }
        let v = numbers(&f[1..8], images_path, n)?;
        let cam: u64 = f[8].parse().map_err(|_| bad(images_path, n, format!("camera id {:?} is not a number", f[8])))?;
        let &(width, height, k) =
            intrinsics.get(&cam).ok_or_else(|| bad(images_path, n, format!("camera {cam} is not in {}", cameras_path.display())))?;
        let c = Camera {
            name: f[9..].join(" "),
            width,
            height,
            fx: k[0],
            fy: k[1],
            cx: k[2],
            cy: k[3],
            k1: k[4],
            k2: k[5],
            p1: k[6],
            p2: k[7],
            rotation: [v[0], v[1], v[2], v[3]],
            translation: [v[4], v[5], v[6]],
        };
        check(&c).map_err(|m| bad(images_path, n, m))?;
        out.push(c);
        expect_points = true;
    }
    if out.is_empty() {
        return Err(bad(images_path, 0, "no images"));
    }
    Ok(out)
}

/// Writes cameras in COLMAP's text format: (`cameras.txt`, `images.txt`), one OPENCV camera per
/// image.
pub fn to_colmap(cameras: &[Camera]) -> (String, String) {
    let mut c = String::from("# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n");
    let mut i = String::from(
        "# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n",
    );
    for (n, cam) in cameras.iter().enumerate() {
        let id = n + 1;
        c.push_str(&format!(
            "{id} OPENCV {} {} {} {} {} {} {} {} {} {}\n",
            cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, cam.k1, cam.k2, cam.p1, cam.p2
        ));
        let [w, x, y, z] = cam.rotation;
        let [tx, ty, tz] = cam.translation;
        i.push_str(&format!("{id} {w} {x} {y} {z} {tx} {ty} {tz} {id} {}\n\n", cam.name));
    }
    (c, i)
}

/// The image file of a camera in a frame's folder.
pub fn image_path(frame_dir: &Path, camera: &Camera) -> PathBuf {
    frame_dir.join(&camera.name)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring() -> Vec<Camera> {
        (0..3)
            .map(|i| {
                let a = f64::from(i) * 2.1;
                let mut c = Camera::look_at(
                    &format!("cam{i}.png"),
                    DVec3::new(3.0 * a.cos(), 1.2, 3.0 * a.sin()),
                    DVec3::new(0.0, 0.9, 0.0),
                    DVec3::Y,
                    640,
                    480,
                    0.8,
                );
                c.k1 = -0.01 * f64::from(i);
                c.p2 = 0.001;
                c
            })
            .collect()
    }

    #[test]
    fn look_at_puts_the_target_in_the_middle_and_up_at_the_top() {
        let c = Camera::look_at("c", DVec3::new(0.0, 1.0, 4.0), DVec3::new(0.0, 1.0, 0.0), DVec3::Y, 800, 600, 1.0);
        let (x, y, z) = c.project(DVec3::new(0.0, 1.0, 0.0)).expect("in front");
        assert!((x - 400.0).abs() < 1e-6 && (y - 300.0).abs() < 1e-6 && (z - 4.0).abs() < 1e-9, "{x} {y} {z}");
        let (_, y_up, _) = c.project(DVec3::new(0.0, 1.5, 0.0)).expect("in front");
        assert!(y_up < 300.0, "a higher point is higher in the image (y down): {y_up}");
        assert!((c.centre() - DVec3::new(0.0, 1.0, 4.0)).length() < 1e-9);
        assert!(c.project(DVec3::new(0.0, 1.0, 8.0)).is_none(), "behind the camera");
    }

    #[test]
    fn toml_and_colmap_round_trip() {
        let cams = ring();
        let text = to_toml(&cams);
        assert_eq!(from_toml(&text, Path::new("cameras.toml")).expect("toml"), cams);
        let (c, i) = to_colmap(&cams);
        let back = from_colmap(&c, Path::new("cameras.txt"), &i, Path::new("images.txt")).expect("colmap");
        assert_eq!(back.len(), 3);
        for (a, b) in cams.iter().zip(&back) {
            let p = DVec3::new(0.1, 1.0, -0.2);
            let (pa, pb) = (a.project(p).expect("a"), b.project(p).expect("b"));
            assert!((pa.0 - pb.0).abs() < 1e-6 && (pa.1 - pb.1).abs() < 1e-6, "{pa:?} {pb:?}");
            assert_eq!(a.name, b.name);
        }
    }

    #[test]
    fn malformed_calibration_names_the_file_and_line() {
        let cams = "# c\n1 PINHOLE 640 480 500 500 320\n";
        let e = from_colmap(cams, Path::new("cameras.txt"), "", Path::new("images.txt")).unwrap_err().to_string();
        assert!(e.contains("cameras.txt:2") && e.contains("4 parameters"), "{e}");
        let cams = "1 FISHEYE 640 480 500 320 240 0\n";
        let e = from_colmap(cams, Path::new("cameras.txt"), "", Path::new("images.txt")).unwrap_err().to_string();
        assert!(e.contains("FISHEYE") && e.contains("cameras.txt:1"), "{e}");
        let cams = "1 PINHOLE 640 480 500 500 320 240\n";
        let images = "# i\n1 1 0 0 0 0 0 x 1 a.png\n\n";
        let e = from_colmap(cams, Path::new("cameras.txt"), images, Path::new("images.txt")).unwrap_err().to_string();
        assert!(e.contains("images.txt:2") && e.contains("\"x\""), "{e}");
        let images = "1 1 0 0 0 0 0 4 7 a.png\n\n";
        let e = from_colmap(cams, Path::new("cameras.txt"), images, Path::new("images.txt")).unwrap_err().to_string();
        assert!(e.contains("camera 7"), "{e}");
        let e = from_toml("[[camera]]\nname = \"a\"\nwidth = 0\n", Path::new("cameras.toml")).unwrap_err().to_string();
        assert!(e.contains("cameras.toml"), "{e}");
        let mut bad_cam = ring().remove(0);
        bad_cam.fx = -1.0;
        let e = from_toml(&to_toml(&[bad_cam]), Path::new("cameras.toml")).unwrap_err().to_string();
        assert!(e.contains("focal"), "{e}");
    }
}
