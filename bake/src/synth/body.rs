//! The synthetic humanoid: a skeleton of 17 joints and a skin of closed tubes around its bones,
//! each tube with its own rectangle of the texture atlas, skinned with two bones per ring.

use glam::{EulerRot, Quat, Vec3};

pub const PELVIS: usize = 0;
pub const SPINE: usize = 1;
pub const CHEST: usize = 2;
pub const NECK: usize = 3;
pub const HEAD: usize = 4;
pub const L_SHOULDER: usize = 5;
pub const L_ELBOW: usize = 6;
pub const L_WRIST: usize = 7;
pub const R_SHOULDER: usize = 8;
pub const R_ELBOW: usize = 9;
pub const R_WRIST: usize = 10;
pub const L_HIP: usize = 11;
pub const L_KNEE: usize = 12;
pub const L_ANKLE: usize = 13;
pub const R_HIP: usize = 14;
pub const R_KNEE: usize = 15;
pub const R_ANKLE: usize = 16;
pub const JOINTS: usize = 17;

const PARENT: [usize; JOINTS] = [
    usize::MAX,
    PELVIS,
    SPINE,
    CHEST,
    NECK,
    CHEST,
    L_SHOULDER,
    L_ELBOW,
    CHEST,
    R_SHOULDER,
    R_ELBOW,
    PELVIS,
    L_HIP,
    L_KNEE,
    PELVIS,
    R_HIP,
    R_KNEE,
];

/// Body proportions of one character.
#[derive(Debug, Clone, Copy)]
pub struct Shape {
    pub height: f32,
    /// Girth relative to an average build.
    pub build: f32,
    /// Hip width relative to shoulder width.
    pub hips: f32,
}

/// A pose: root offset and rotation, and a local rotation per joint as (pitch about x, yaw
/// about y, roll about z) in radians. The character faces +z; y is up.
#[derive(Debug, Clone, Copy)]
pub struct Pose {
    pub root: Vec3,
    pub root_yaw: f32,
    pub joints: [[f32; 3]; JOINTS],
}

impl Pose {
    pub fn neutral() -> Self {
        let mut joints = [[0.0; 3]; JOINTS];
        joints[L_SHOULDER][2] = 0.12;
        joints[R_SHOULDER][2] = -0.12;
        joints[L_ELBOW][0] = -0.12;
        joints[R_ELBOW][0] = -0.12;
        Self { root: Vec3::ZERO, root_yaw: 0.0, joints }
    }

    /// `self + w * (other - self)`, joint by joint.
    pub fn lerp(&self, other: &Pose, w: f32) -> Pose {
        let mut out = *self;
        out.root = self.root + (other.root - self.root) * w;
        out.root_yaw = self.root_yaw + (other.root_yaw - self.root_yaw) * w;
        for j in 0..JOINTS {
            for a in 0..3 {
                out.joints[j][a] = self.joints[j][a] + (other.joints[j][a] - self.joints[j][a]) * w;
            }
        }
        out
    }
}

#[derive(Debug, Clone)]
pub struct Skeleton {
    /// Rest position of each joint, world space.
    pub rest: [Vec3; JOINTS],
}

impl Skeleton {
    pub fn new(shape: &Shape) -> Self {
        let s = shape.height / 1.75;
        let w = shape.build;
        let mut rest = [Vec3::ZERO; JOINTS];
        let hip_y = 0.92 * s;
        rest[PELVIS] = Vec3::new(0.0, 0.98 * s, 0.0);
        rest[SPINE] = Vec3::new(0.0, 1.12 * s, 0.0);
        rest[CHEST] = Vec3::new(0.0, 1.30 * s, 0.0);
        rest[NECK] = Vec3::new(0.0, 1.50 * s, 0.0);
        rest[HEAD] = Vec3::new(0.0, 1.60 * s, 0.0);
        let sh = 0.19 * s * w;
        for (side, (sj, ej, wj)) in [(1.0, (L_SHOULDER, L_ELBOW, L_WRIST)), (-1.0, (R_SHOULDER, R_ELBOW, R_WRIST))] {
            rest[sj] = Vec3::new(side * sh, 1.45 * s, 0.0);
            rest[ej] = Vec3::new(side * (sh + 0.02 * s), 1.17 * s, 0.0);
            rest[wj] = Vec3::new(side * (sh + 0.03 * s), 0.92 * s, 0.0);
        }
        let hx = 0.095 * s * w * shape.hips;
        for (side, (hj, kj, aj)) in [(1.0, (L_HIP, L_KNEE, L_ANKLE)), (-1.0, (R_HIP, R_KNEE, R_ANKLE))] {
            rest[hj] = Vec3::new(side * hx, hip_y, 0.0);
            rest[kj] = Vec3::new(side * hx * 0.95, 0.50 * s, 0.0);
            rest[aj] = Vec3::new(side * hx * 0.9, 0.08 * s, 0.0);
        }
        Self { rest }
    }

    /// World rotation and position of every joint in `pose`.
    pub fn solve(&self, pose: &Pose) -> ([Quat; JOINTS], [Vec3; JOINTS]) {
        let mut rot = [Quat::IDENTITY; JOINTS];
        let mut pos = [Vec3::ZERO; JOINTS];
        for j in 0..JOINTS {
            let [pitch, yaw, roll] = pose.joints[j];
            let local = Quat::from_euler(EulerRot::YXZ, yaw, pitch, roll);
            if j == PELVIS {
                rot[j] = Quat::from_rotation_y(pose.root_yaw) * local;
                pos[j] = self.rest[j] + pose.root;
            } else {
                let p = PARENT[j];
                rot[j] = rot[p] * local;
                pos[j] = pos[p] + rot[p] * (self.rest[j] - self.rest[p]);
            }
        }
        (rot, pos)
    }
}

/// A rectangle of the texture atlas, in 0..1 (x right, y down).
#[derive(Debug, Clone, Copy)]
pub struct Rect {
    pub x: f32,
    pub y: f32,
    pub w: f32,
    pub h: f32,
}

/// What a part of the body is made of, for the texture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Material {
    /// Shirt above `split` (fraction of the tube from its start), trousers below.
    Torso,
    Head,
    Sleeve,
    Arm,
    Trousers,
    Shoe,
}

/// One tube of skin along a polyline of the rest pose.
#[derive(Debug, Clone)]
pub struct Part {
    pub material: Material,
    pub rect: Rect,
    /// Start and end of the tube's axis (rest pose).
    pub from: Vec3,
    pub to: Vec3,
    /// Radius along the tube (x: across the body, z: front-back), as a function of s in 0..1.
    pub radius: fn(f32) -> (f32, f32),
    pub radius_scale: f32,
    /// Bones of the tube's start and end, and where along s the blend between them happens.
    pub bones: (usize, usize),
    pub blend: (f32, f32),
    pub segments: u32,
    pub rings: u32,
}

/// The skin: rest positions, skin weights, UVs, and triangles over render vertices.
#[derive(Debug, Clone)]
pub struct Mesh {
    pub rest: Vec<Vec3>,
    pub weights: Vec<[(usize, f32); 2]>,
    /// Per render vertex: position index and uv (v down).
    pub corners: Vec<(u32, [f32; 2])>,
    pub triangles: Vec<[u32; 3]>,
    /// Material of each position's tube, and its (u, v) in the part's own 0..1 space.
    pub parts: Vec<Part>,
}

fn torso_radius(s: f32) -> (f32, f32) {
    // Hips, waist, chest, shoulders, neck base.
    let x = 0.15 + 0.02 * (s * 6.0).sin() - 0.03 * (1.0 - (2.0 * s - 0.8).abs()).max(0.0) + if s > 0.8 { -0.35 * (s - 0.8) } else { 0.0 };
    let z = 0.105 + 0.02 * (s * 3.0).sin();
    (x.max(0.05), z)
}
fn head_radius(s: f32) -> (f32, f32) {
    let r = (s * std::f32::consts::PI).sin().max(0.0).powf(0.7);
    (0.04 + 0.055 * r, 0.045 + 0.065 * r)
}
fn limb_radius(s: f32) -> (f32, f32) {
    let r = 1.0 - 0.3 * s;
    (r, r)
}
fn thigh_radius(s: f32) -> (f32, f32) {
    let r = 1.0 - 0.35 * s;
    (r, r * 1.05)
}
fn foot_radius(s: f32) -> (f32, f32) {
    let r = 0.6 + 0.4 * (s * std::f32::consts::PI).sin();
    (r * 0.9, r * 0.6)
}
fn hand_radius(s: f32) -> (f32, f32) {
    let base = 1.0 - 0.35 * s;
    // The last fifth is the hand: flatter and a little wider.
    if s > 0.8 { (base * 1.1, base * 0.55) } else { (base, base) }
}

pub fn parts(skel: &Skeleton, shape: &Shape) -> Vec<Part> {
    let r = &skel.rest;
    let s = shape.height / 1.75;
    let b = shape.build;
    let mut v = vec![
        Part {
            material: Material::Torso,
            rect: Rect { x: 0.0, y: 0.0, w: 0.5, h: 0.45 },
            from: Vec3::new(0.0, r[L_HIP].y - 0.06 * s, 0.0),
            to: Vec3::new(0.0, r[NECK].y + 0.02 * s, 0.0),
            radius: torso_radius,
            radius_scale: s * b,
            bones: (PELVIS, CHEST),
            blend: (0.2, 0.7),
            segments: 26,
            rings: 20,
        },
        Part {
            material: Material::Head,
            rect: Rect { x: 0.5, y: 0.0, w: 0.3, h: 0.25 },
            from: Vec3::new(0.0, r[NECK].y - 0.01 * s, 0.0),
            to: Vec3::new(0.0, r[HEAD].y + 0.19 * s, 0.0),
            radius: head_radius,
            radius_scale: s,
            bones: (NECK, HEAD),
            blend: (0.1, 0.3),
            segments: 20,
            rings: 14,
        },
    ];
    let limb = |m, rect, from: Vec3, to: Vec3, radius: fn(f32) -> (f32, f32), scale, bones, blend, segs, rings| Part {
        material: m,
        rect,
        from,
        to,
        radius,
        radius_scale: scale,
        bones,
        blend,
        segments: segs,
        rings,
    };
    for (i, (sh, el, wr, hip, kn, an)) in
        [(L_SHOULDER, L_ELBOW, L_WRIST, L_HIP, L_KNEE, L_ANKLE), (R_SHOULDER, R_ELBOW, R_WRIST, R_HIP, R_KNEE, R_ANKLE)]
            .into_iter()
            .enumerate()
    {
        let off = i as f32 * 0.125;
        let hand_end = r[wr] + (r[wr] - r[el]).normalize() * 0.17 * s;
        v.push(limb(
            Material::Sleeve,
            Rect { x: 0.5 + off, y: 0.25, w: 0.125, h: 0.2 },
            r[sh] + Vec3::Y * 0.02 * s,
            r[el],
            limb_radius,
            0.055 * s * b,
            (sh, el),
            (0.8, 1.0),
            12,
            10,
        ));
        v.push(limb(
            Material::Arm,
            Rect { x: 0.75 + off, y: 0.25, w: 0.125, h: 0.2 },
            r[el],
            hand_end,
            hand_radius,
            0.045 * s * b,
            (el, wr),
            (0.72, 0.82),
            12,
            12,
        ));
        let off = i as f32 * 0.2;
        v.push(limb(
            Material::Trousers,
            Rect { x: off, y: 0.45, w: 0.2, h: 0.3 },
            r[hip] + Vec3::Y * 0.04 * s,
            r[kn],
            thigh_radius,
            0.085 * s * b,
            (hip, kn),
            (0.82, 1.0),
            14,
            12,
        ));
        let off = i as f32 * 0.15;
        v.push(limb(
            Material::Trousers,
            Rect { x: 0.4 + off, y: 0.45, w: 0.15, h: 0.3 },
            r[kn],
            r[an],
            limb_radius,
            0.06 * s * b,
            (kn, an),
            (0.9, 1.0),
            12,
            12,
        ));
        v.push(limb(
            Material::Shoe,
            Rect { x: 0.7 + off, y: 0.45, w: 0.15, h: 0.15 },
            r[an] + Vec3::new(0.0, -0.03 * s, -0.05 * s),
            r[an] + Vec3::new(0.0, -0.05 * s, 0.19 * s),
            foot_radius,
            0.05 * s,
            (an, an),
            (0.0, 1.0),
            10,
            6,
        ));
    }
    v
}

/// Builds the mesh with resolutions around (`k.0`) and along (`k.1`) each tube scaled.
pub fn build(parts_in: &[Part], k: (f32, f32)) -> Mesh {
    let mut mesh = Mesh { rest: Vec::new(), weights: Vec::new(), corners: Vec::new(), triangles: Vec::new(), parts: Vec::new() };
    for part in parts_in {
        let mut p = part.clone();
        (p.segments, p.rings) = resolution_of(part, k);
        add_tube(&mut mesh, &p);
        mesh.parts.push(p);
    }
    mesh
}

fn resolution_of(p: &Part, k: (f32, f32)) -> (u32, u32) {
    (((p.segments as f32 * k.0).round() as u32).max(4), ((p.rings as f32 * k.1).round() as u32).max(3))
}

/// Triangles of the mesh `build` makes with the same factors.
pub fn triangle_count(parts_in: &[Part], k: (f32, f32)) -> u32 {
    parts_in
        .iter()
        .map(|p| {
            let (s, r) = resolution_of(p, k);
            2 * s * r
        })
        .sum()
}

fn add_tube(mesh: &mut Mesh, p: &Part) {
    let axis = p.to - p.from;
    let dir = axis.normalize();
    // A frame around the axis: x across the body where possible, z front-back.
    let side = if dir.x.abs() > 0.9 { Vec3::Y } else { Vec3::X };
    let z_axis = dir.cross(side).normalize();
    let x_axis = z_axis.cross(dir).normalize();
    let (segs, rings) = (p.segments, p.rings);
    let uv = |u: f32, v: f32| [p.rect.x + 0.01 + u * (p.rect.w - 0.02), p.rect.y + 0.01 + v * (p.rect.h - 0.02)];
    let weight = |s: f32| {
        let (a, b) = p.blend;
        let t = if b > a {
            ((s - a) / (b - a)).clamp(0.0, 1.0)
        } else if s >= a {
            1.0
        } else {
            0.0
        };
        let t = t * t * (3.0 - 2.0 * t);
        [(p.bones.0, 1.0 - t), (p.bones.1, t)]
    };
    let base_pos = mesh.rest.len() as u32;
    let base_corner = mesh.corners.len() as u32;
    // Start pole, rings, end pole.
    let s_of = |r: u32| (r as f32 + 1.0) / (rings as f32 + 1.0);
    mesh.rest.push(p.from);
    mesh.weights.push(weight(0.0));
    for r in 0..rings {
        let s = s_of(r);
        let (rx, rz) = (p.radius)(s);
        let c = p.from + axis * s;
        for i in 0..segs {
            let th = i as f32 / segs as f32 * std::f32::consts::TAU;
            mesh.rest.push(c + x_axis * (th.cos() * rx * p.radius_scale) + z_axis * (th.sin() * rz * p.radius_scale));
            mesh.weights.push(weight(s));
        }
    }
    mesh.rest.push(p.to);
    mesh.weights.push(weight(1.0));
    let end_pole = base_pos + 1 + rings * segs;
    // Corners: one per pole, (segs + 1) per ring (the seam column repeats position 0).
    mesh.corners.push((base_pos, uv(0.5, 1.0)));
    for r in 0..rings {
        for i in 0..=segs {
            mesh.corners.push((base_pos + 1 + r * segs + i % segs, uv(i as f32 / segs as f32, 1.0 - s_of(r))));
        }
    }
    mesh.corners.push((end_pole, uv(0.5, 0.0)));
    let ring_corner = |r: u32, i: u32| base_corner + 1 + r * (segs + 1) + i;
    let start = base_corner;
    let end = base_corner + 1 + rings * (segs + 1);
    for i in 0..segs {
        mesh.triangles.push([start, ring_corner(0, i + 1), ring_corner(0, i)]);
    }
    for r in 0..rings - 1 {
        for i in 0..segs {
            let (a, b, c, d) = (ring_corner(r, i), ring_corner(r, i + 1), ring_corner(r + 1, i + 1), ring_corner(r + 1, i));
            mesh.triangles.push([a, b, c]);
            mesh.triangles.push([a, c, d]);
        }
    }
    for i in 0..segs {
        mesh.triangles.push([end, ring_corner(rings - 1, i), ring_corner(rings - 1, i + 1)]);
    }
}

/// Positions of the skin in `pose`, by linear blend skinning.
pub fn skin(mesh: &Mesh, skel: &Skeleton, pose: &Pose) -> Vec<Vec3> {
    let (rot, pos) = skel.solve(pose);
    mesh.rest
        .iter()
        .zip(&mesh.weights)
        .map(|(&v, w)| {
            let mut acc = Vec3::ZERO;
            for &(j, wt) in w {
                if wt > 0.0 {
                    acc += (pos[j] + rot[j] * (v - skel.rest[j])) * wt;
                }
            }
            acc
        })
        .collect()
}
