//! The topology file: the part of a character that every frame shares (triangles, UVs, and which
//! 3D position each render vertex uses, so that UV-seam duplicates share one position), and from
//! version 2 a rest pose that geometry chunks of version 3 predict their first frame from.

use crate::bytes::{Reader, check_limit, crc32, put_svarint, put_u16, put_u32};
use crate::error::{DecodeError, EncodeError};
use crate::limits::Limits;

pub const TOPOLOGY_MAGIC: [u8; 4] = *b"SCTP";
/// The version a topology with a rest pose is written in; one without is written as version 1.
pub const TOPOLOGY_VERSION: u16 = 2;

/// UVs are stored as u16 in units of 1/65535; (0, 0) is the top-left corner of the image.
pub const UV_SCALE: f32 = 65535.0;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topology {
    /// Number of distinct 3D positions (what geometry chunks code).
    pub positions: u32,
    /// For each render vertex, the index of its position.
    pub position_of: Vec<u32>,
    /// For each render vertex, (u, v) in 1/65535 units, v pointing down the image.
    pub uvs: Vec<[u16; 2]>,
    /// Triangles as render-vertex indices, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// The rest pose (version 2): a one-frame geometry chunk of version 2, decoded with the
    /// manifest's grid by [`crate::geometry::Traversal::with_rest_pose`].
    pub rest_pose: Option<Vec<u8>>,
}

impl Topology {
    pub fn vertices(&self) -> usize {
        self.position_of.len()
    }

    /// Triangles as position indices (what the geometry predictor walks).
    pub fn position_triangles(&self) -> impl Iterator<Item = [u32; 3]> + '_ {
        self.triangles.iter().map(|t| t.map(|i| self.position_of[i as usize]))
    }

    /// Encodes version 2 with a rest pose, version 1 without. Checks what the decoder would reject.
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        if self.uvs.len() != self.position_of.len() {
            return Err(EncodeError::Invalid(format!("{} UVs for {} vertices", self.uvs.len(), self.position_of.len())));
        }
        if let Some(rest) = &self.rest_pose {
            check_rest_pose(rest, self.positions).map_err(|e| EncodeError::Invalid(format!("rest pose: {e}")))?;
        }
        let v = self.position_of.len();
        let rest_len = self.rest_pose.as_ref().map_or(0, |r| r.len() + 4);
        let mut out = Vec::with_capacity(20 + v * 5 + self.triangles.len() * 3 + rest_len);
        out.extend_from_slice(&TOPOLOGY_MAGIC);
        put_u16(&mut out, if self.rest_pose.is_some() { 2 } else { 1 });
        put_u16(&mut out, 0);
        put_u32(&mut out, self.positions);
        put_u32(&mut out, v as u32);
        put_u32(&mut out, self.triangles.len() as u32);
        let mut next_new = 0i64;
        for &p in &self.position_of {
            if i64::from(p) >= i64::from(self.positions) {
                return Err(EncodeError::Invalid(format!("position index {p} >= {}", self.positions)));
            }
            if i64::from(p) > next_new {
                return Err(EncodeError::Invalid(format!(
                    "position {p} used before position {next_new}: positions must be numbered in order of first use"
                )));
            }
            put_svarint(&mut out, (i64::from(p) - next_new) as i32);
            next_new = next_new.max(i64::from(p) + 1);
        }
        if next_new != i64::from(self.positions) {
            return Err(EncodeError::Invalid(format!(
                "{} positions, but the vertices use {next_new}: every position must belong to a vertex",
                self.positions
            )));
        }
        let mut prev = [0i32; 2];
        for uv in &self.uvs {
            for a in 0..2 {
                let c = i32::from(uv[a]);
                put_svarint(&mut out, c - prev[a]);
                prev[a] = c;
            }
        }
        let mut next_new = 0i64;
        for t in &self.triangles {
            for &i in t {
                if i as usize >= v {
                    return Err(EncodeError::Invalid(format!("vertex index {i} >= {v}")));
                }
                if i64::from(i) > next_new {
                    return Err(EncodeError::Invalid(format!(
                        "vertex {i} used before vertex {next_new}: vertices must be numbered in order of first use"
                    )));
                }
                put_svarint(&mut out, (next_new - i64::from(i)) as i32);
                next_new = next_new.max(i64::from(i) + 1);
            }
        }
        if let Some(rest) = &self.rest_pose {
            put_u32(&mut out, rest.len() as u32);
            out.extend_from_slice(rest);
        }
        let crc = crc32(&out);
        put_u32(&mut out, crc);
        Ok(out)
    }

    pub fn decode(data: &[u8], limits: &Limits) -> Result<Self, DecodeError> {
        let mut r = Reader::new(data);
        let version = r.header(TOPOLOGY_MAGIC, "topology header")?;
        if !(1..=TOPOLOGY_VERSION).contains(&version) {
            return Err(DecodeError::UnsupportedVersion { what: "topology", found: version, supported: "1, 2" });
        }
        if data.len() < 24 {
            return Err(DecodeError::Truncated { offset: data.len(), needed: 24 - data.len(), what: "topology" });
        }
        let body_end = data.len() - 4;
        let expected = u32::from_le_bytes([data[body_end], data[body_end + 1], data[body_end + 2], data[body_end + 3]]);
        let computed = crc32(&data[..body_end]);
        if expected != computed {
            return Err(DecodeError::Checksum { what: "topology", expected, computed });
        }
        let mut r = Reader::new(&data[..body_end]);
        r.take(6, "topology header")?;
        if r.u16("topology header")? != 0 {
            return Err(DecodeError::Invalid { what: "topology reserved field", offset: 6 });
        }
        let positions = r.u32("position count")?;
        let vertices = r.u32("vertex count")?;
        let triangles = r.u32("triangle count")?;
        check_limit("position count", positions.into(), limits.max_positions)?;
        check_limit("vertex count", vertices.into(), limits.max_vertices)?;
        check_limit("triangle count", triangles.into(), limits.max_triangles)?;
        // Every varint takes at least one byte: reject counts the body cannot hold before allocating.
        let min_bytes = u64::from(vertices) * 3 + u64::from(triangles) * 3;
        if min_bytes > r.remaining() as u64 {
            return Err(DecodeError::Truncated {
                offset: data.len(),
                needed: (min_bytes - r.remaining() as u64) as usize,
                what: "topology body",
            });
        }
        let mut position_of = Vec::with_capacity(vertices as usize);
        let mut next_new = 0i64;
        for _ in 0..vertices {
            let off = r.offset();
            let p = next_new + i64::from(r.svarint("position index")?);
            if p < 0 || p >= i64::from(positions) || p > next_new {
                return Err(DecodeError::Invalid { what: "position index", offset: off });
            }
            next_new = next_new.max(p + 1);
            position_of.push(p as u32);
        }
        // In order of first use, the vertices use positions 0..next_new: a count beyond that
        // claims positions no vertex has (and would size every structure built on it).
        if next_new != i64::from(positions) {
            return Err(DecodeError::Invalid { what: "position count (positions no vertex uses)", offset: 8 });
        }
        let mut uvs = Vec::with_capacity(vertices as usize);
        let mut prev = [0i64; 2];
        for _ in 0..vertices {
            let mut uv = [0u16; 2];
            for a in 0..2 {
                let off = r.offset();
                let c = prev[a] + i64::from(r.svarint("uv")?);
                if !(0..=65535).contains(&c) {
                    return Err(DecodeError::Invalid { what: "uv", offset: off });
                }
                prev[a] = c;
                uv[a] = c as u16;
            }
            uvs.push(uv);
        }
        let mut tris = Vec::with_capacity(triangles as usize);
        let mut next_new = 0i64;
        for _ in 0..triangles {
            let mut t = [0u32; 3];
            for slot in &mut t {
                let off = r.offset();
                let i = next_new - i64::from(r.svarint("triangle index")?);
                if i < 0 || i >= i64::from(vertices) || i > next_new {
                    return Err(DecodeError::Invalid { what: "triangle index", offset: off });
                }
                next_new = next_new.max(i + 1);
                *slot = i as u32;
            }
            tris.push(t);
        }
        let rest_pose = if version >= 2 {
            let off = r.offset();
            let len = r.u32("rest pose length")?;
            check_limit("rest pose bytes", len.into(), limits.max_chunk_bytes)?;
            let rest = r.take(len as usize, "rest pose")?;
            check_rest_pose(rest, positions).map_err(|what| DecodeError::Invalid { what, offset: off })?;
            Some(rest.to_vec())
        } else {
            None
        };
        r.finish("topology")?;
        Ok(Self { positions, position_of, uvs, triangles: tris, rest_pose })
    }
}

/// What a topology checks of its rest pose before the grid is known: a chunk of version 2, one
/// frame of the topology's positions (the payload is checked where it is decoded).
pub(crate) fn check_rest_pose(chunk: &[u8], positions: u32) -> Result<(), &'static str> {
    let h = crate::geometry::read_header(chunk).map_err(|_| "rest pose header")?;
    if h.version != 2 || h.frames != 1 || h.positions != positions {
        return Err("rest pose (a one-frame geometry chunk of version 2 of every position)");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> Topology {
        Topology {
            positions: 4,
            position_of: vec![0, 1, 2, 3, 2],
            uvs: vec![[0, 0], [65535, 0], [65535, 65535], [0, 65535], [100, 200]],
            triangles: vec![[0, 1, 2], [0, 2, 3], [3, 4, 0]],
            rest_pose: None,
        }
    }

    #[test]
    fn round_trips() {
        let t = quad();
        let bytes = t.encode().unwrap();
        assert_eq!(Topology::decode(&bytes, &Limits::default()).unwrap(), t);
    }

    #[test]
    fn a_rest_pose_makes_version_2() {
        let t = quad();
        assert_eq!(&t.encode().unwrap()[4..6], &[1, 0]);
        let chunk = crate::geometry::v1::encode(
            &crate::geometry::Frames { frames: 1, positions: 4, data: vec![1; 12] },
            &crate::geometry::Traversal::new(&t),
            [8; 3],
        )
        .unwrap();
        // Any one-frame version 2 chunk of 4 positions, as far as the topology can tell.
        let mut rest = chunk.clone();
        rest[4] = 2;
        let with = Topology { rest_pose: Some(rest), ..quad() };
        let bytes = with.encode().unwrap();
        assert_eq!(&bytes[4..6], &[2, 0]);
        assert_eq!(Topology::decode(&bytes, &Limits::default()).unwrap(), with);
        // A version 1 chunk is no rest pose.
        let bad = Topology { rest_pose: Some(chunk), ..quad() };
        assert!(bad.encode().is_err());
    }

    #[test]
    fn rejects_bad_checksum_and_trailing_bytes() {
        let mut bytes = quad().encode().unwrap();
        bytes[22] ^= 1;
        assert!(matches!(Topology::decode(&bytes, &Limits::default()), Err(DecodeError::Checksum { .. })));
        let mut bytes = quad().encode().unwrap();
        bytes.push(0);
        assert!(Topology::decode(&bytes, &Limits::default()).is_err());
    }

    #[test]
    fn rejects_counts_over_limit() {
        let bytes = quad().encode().unwrap();
        let limits = Limits { max_triangles: 2, ..Limits::default() };
        assert!(matches!(Topology::decode(&bytes, &limits), Err(DecodeError::LimitExceeded { what: "triangle count", .. })));
    }
}
