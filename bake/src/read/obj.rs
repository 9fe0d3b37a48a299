//! A small Wavefront OBJ reader for mesh sequences: `v`, `vt` and `f` (polygons are fanned into
//! triangles); normals, groups, materials and smoothing are ignored. Errors name file and line.

use std::path::Path;

use crate::error::{BakeError, Result};

/// One OBJ file as written: 0-based indices, faces as (position, uv) index pairs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ObjMesh {
    pub positions: Vec<[f32; 3]>,
    pub uvs: Vec<[f32; 2]>,
    /// Triangles of (position index, uv index) corners.
    pub faces: Vec<[(u32, u32); 3]>,
}

pub fn read(path: &Path) -> Result<ObjMesh> {
    let text = std::fs::read(path).map_err(crate::error::io(path))?;
    let text =
        std::str::from_utf8(&text).map_err(|e| BakeError::Obj { path: path.into(), line: 0, message: format!("not UTF-8 text: {e}") })?;
    parse(text, path)
}

pub fn parse(text: &str, path: &Path) -> Result<ObjMesh> {
    let mut mesh = ObjMesh::default();
    let err = |line: usize, message: String| BakeError::Obj { path: path.into(), line, message };
    for (n, raw) in text.lines().enumerate() {
        let line_no = n + 1;
        let line = raw.trim();
        let mut it = line.split_ascii_whitespace();
        let Some(tag) = it.next() else { continue };
        match tag {
            "v" => mesh.positions.push(floats(&mut it, "vertex", "coordinate").map_err(|m| err(line_no, m))?),
            "vt" => mesh.uvs.push(floats(&mut it, "texture coordinate", "texture coordinate").map_err(|m| err(line_no, m))?),
            "f" => {
                let mut corners = Vec::with_capacity(4);
                for s in it {
                    let mut parts = s.split('/');
                    let v = parse_index(parts.next().unwrap_or(""), mesh.positions.len())
                        .ok_or_else(|| err(line_no, format!("bad vertex index in '{s}' ({} vertices so far)", mesh.positions.len())))?;
                    let t = match parts.next() {
                        Some(t) if !t.is_empty() => parse_index(t, mesh.uvs.len()).ok_or_else(|| {
                            err(line_no, format!("bad texture index in '{s}' ({} texture coordinates so far)", mesh.uvs.len()))
                        })?,
                        _ => return Err(err(line_no, format!("face corner '{s}' has no texture coordinate (v/vt needed)"))),
                    };
                    corners.push((v, t));
                }
                if corners.len() < 3 {
                    return Err(err(line_no, "face needs at least 3 corners".into()));
                }
                for k in 1..corners.len() - 1 {
                    mesh.faces.push([corners[0], corners[k], corners[k + 1]]);
                }
            }
            _ => {} // vn, o, g, s, usemtl, mtllib, comments
        }
    }
    Ok(mesh)
}

/// The next N finite numbers of a line (extra values, such as a w, are ignored).
fn floats<'a, const N: usize>(it: &mut impl Iterator<Item = &'a str>, element: &str, what: &str) -> Result<[f32; N], String> {
    let mut out = [0f32; N];
    for c in &mut out {
        let s = it.next().ok_or_else(|| format!("{element} needs {N} values"))?;
        *c = s.parse().map_err(|_| format!("bad {what} '{s}'"))?;
        if !c.is_finite() {
            return Err(format!("{what} '{s}' is not finite"));
        }
    }
    Ok(out)
}

/// 1-based (or negative, relative) OBJ index to 0-based, checked against the count so far.
fn parse_index(s: &str, count: usize) -> Option<u32> {
    let i: i64 = s.parse().ok()?;
    let idx = if i > 0 {
        i - 1
    } else if i < 0 {
        count as i64 + i
    } else {
        return None;
    };
    (0..count as i64).contains(&idx).then_some(idx as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_quads_negative_indices_and_ignores_normals() {
        let m = parse("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 1\nvn 0 0 1\nf 1/1/1 2/2/1 3/2/1 -1/1/1\n", Path::new("q.obj"))
            .unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.faces, vec![[(0, 0), (1, 1), (2, 1)], [(0, 0), (2, 1), (3, 0)]]);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse("v 0 0 0\nv 1 nan 0\n", Path::new("a.obj")).unwrap_err().to_string();
        assert!(e.contains("a.obj:2"), "{e}");
        let e = parse("v 0 0 0\nvt 0 0\nf 1/1 2/1 3/1\n", Path::new("b.obj")).unwrap_err().to_string();
        assert!(e.contains("b.obj:3") && e.contains("vertex index"), "{e}");
        let e = parse("v 0 0 0\nv 1 x 0\n", Path::new("c.obj")).unwrap_err().to_string();
        assert!(e.contains("c.obj:2") && e.contains("'x'"), "{e}");
    }
}
