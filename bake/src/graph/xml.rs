//! `graph.xml`: the motion graph as a user reads and edits it (schema in protocol/SPEC.md).
//! `write` exports a baked graph; `read` takes one back for `surfcast bake --graph`: edges with
//! `<transition>` children keep them as given, edges without get them computed.

use std::path::Path;

use quick_xml::events::{BytesStart, Event};
use surfcast_protocol::manifest::{Graph, Motion, Transition};

use super::{EdgeSpec, GraphSpec, ParametricSpec};
use crate::error::{BakeError, Result};

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

pub fn write(character: &str, graph: &Graph, motions: &[Motion]) -> String {
    let name = |i: u16| esc(&motions[usize::from(i)].name);
    let mut s = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    s.push_str(&format!(
        "<graph version=\"1\" character=\"{}\" default=\"{}\" similarity=\"{}\">\n",
        esc(character),
        name(graph.default_motion),
        esc(&graph.similarity)
    ));
    for m in motions {
        s.push_str(&format!("  <motion name=\"{}\" frames=\"{}\" fps=\"{}\" loop=\"{}\"/>\n", esc(&m.name), m.frames, m.fps, m.looping));
    }
    for e in &graph.edges {
        s.push_str(&format!("  <edge from=\"{}\" to=\"{}\">\n", name(e.from), name(e.to)));
        for t in &e.transitions {
            s.push_str(&format!(
                "    <transition from-frame=\"{}\" to-frame=\"{}\" half-window=\"{}\" cost=\"{}\" yaw=\"{}\" dx=\"{}\" dz=\"{}\"/>\n",
                t.from_frame, t.to_frame, t.half_window, t.cost, t.yaw, t.offset[0], t.offset[1]
            ));
        }
        s.push_str("  </edge>\n");
    }
    for p in &graph.parametric {
        s.push_str(&format!("  <parametric name=\"{}\" parameter=\"{}\">\n", esc(&p.name), esc(&p.parameter)));
        for (&m, v) in p.motions.iter().zip(&p.values) {
            s.push_str(&format!("    <member motion=\"{}\" value=\"{v}\"/>\n", name(m)));
        }
        s.push_str("  </parametric>\n");
    }
    s.push_str("</graph>\n");
    s
}

/// What `read` found besides the edges: the default motion, if the file names one.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadGraph {
    pub spec: GraphSpec,
    pub default_motion: Option<usize>,
}

pub fn read(text: &str, path: &Path, motions: &[&str]) -> Result<ReadGraph> {
    let mut reader = quick_xml::Reader::from_str(text);
    let err = |pos: u64, message: String| BakeError::Config { path: path.into(), message: format!("byte {pos}: {message}") };
    let find = |name: &str, pos: u64| {
        motions
            .iter()
            .position(|m| *m == name)
            .ok_or_else(|| err(pos, format!("names motion '{name}', which does not exist (motions: {})", motions.join(", "))))
    };
    let mut out = ReadGraph { spec: GraphSpec::default(), default_motion: None };
    let mut in_edge: Option<usize> = None;
    let mut in_param: Option<(String, String, Vec<(usize, f32)>)> = None;
    let mut saw_graph = false;
    loop {
        let pos = reader.buffer_position();
        let event = reader.read_event().map_err(|e| err(pos, format!("not well-formed XML: {e}")))?;
        match event {
            Event::Start(ref e) | Event::Empty(ref e) => {
                let empty = matches!(event, Event::Empty(_));
                let tag = String::from_utf8_lossy(e.name().as_ref()).into_owned();
                let attr = |key: &str| attribute(e, key, pos, path);
                match tag.as_str() {
                    "graph" => {
                        saw_graph = true;
                        if let Some(v) = attr("version")?
                            && v != "1"
                        {
                            return Err(err(pos, format!("graph version {v} (this build reads 1)")));
                        }
                        if let Some(d) = attr("default")? {
                            out.default_motion = Some(find(&d, pos)?);
                        }
                    }
                    "motion" => {}
                    "edge" => {
                        let from = find(&need(attr("from")?, "edge", "from", pos, path)?, pos)?;
                        let to = find(&need(attr("to")?, "edge", "to", pos, path)?, pos)?;
                        if out.spec.edges.iter().any(|e| e.from == from && e.to == to) {
                            return Err(err(pos, format!("edge {} -> {} is listed twice", motions[from], motions[to])));
                        }
                        out.spec.edges.push(EdgeSpec { from, to, fixed: vec![] });
                        if !empty {
                            in_edge = Some(out.spec.edges.len() - 1);
                        }
                    }
                    "transition" => {
                        let Some(ei) = in_edge else { return Err(err(pos, "<transition> outside an <edge>".into())) };
                        let num = |k: &str| -> Result<f64> {
                            let v = need(attr(k)?, "transition", k, pos, path)?;
                            v.parse::<f64>()
                                .ok()
                                .filter(|x| x.is_finite())
                                .ok_or_else(|| err(pos, format!("transition {k}=\"{v}\" is not a number")))
                        };
                        let int = |k: &str, max: f64| -> Result<f64> {
                            let x = num(k)?;
                            if x < 0.0 || x.fract() != 0.0 || x > max {
                                return Err(err(pos, format!("transition {k} must be a whole number in 0..={max}")));
                            }
                            Ok(x)
                        };
                        let opt = |k: &str| -> Result<f64> { if attr(k)?.is_some() { num(k) } else { Ok(0.0) } };
                        out.spec.edges[ei].fixed.push(Transition {
                            from_frame: int("from-frame", f64::from(u32::MAX))? as u32,
                            to_frame: int("to-frame", f64::from(u32::MAX))? as u32,
                            half_window: int("half-window", f64::from(u16::MAX))? as u16,
                            cost: opt("cost")? as f32,
                            yaw: opt("yaw")? as f32,
                            offset: [opt("dx")? as f32, opt("dz")? as f32],
                        });
                    }
                    "parametric" => {
                        let name = need(attr("name")?, "parametric", "name", pos, path)?;
                        let parameter = need(attr("parameter")?, "parametric", "parameter", pos, path)?;
                        in_param = Some((name, parameter, Vec::new()));
                    }
                    "member" => {
                        let Some(p) = in_param.as_mut() else { return Err(err(pos, "<member> outside a <parametric>".into())) };
                        let m = find(&need(attr("motion")?, "member", "motion", pos, path)?, pos)?;
                        let v = need(attr("value")?, "member", "value", pos, path)?;
                        let v: f32 = v
                            .parse()
                            .ok()
                            .filter(|x: &f32| x.is_finite())
                            .ok_or_else(|| err(pos, format!("member value \"{v}\" is not a number")))?;
                        p.2.push((m, v));
                    }
                    other => return Err(err(pos, format!("unknown element <{other}>"))),
                }
            }
            Event::End(ref e) => match e.name().as_ref() {
                b"edge" => in_edge = None,
                b"parametric" => {
                    if let Some((name, parameter, mut members)) = in_param.take() {
                        members.sort_by(|a, b| a.1.total_cmp(&b.1));
                        if members.len() < 2 || members.windows(2).any(|w| w[0].1 == w[1].1 || w[0].0 == w[1].0) {
                            return Err(err(
                                pos,
                                format!("parametric node '{name}' needs two or more distinct members with distinct values"),
                            ));
                        }
                        out.spec.parametric.push(ParametricSpec {
                            name,
                            parameter,
                            motions: members.iter().map(|m| m.0).collect(),
                            values: members.iter().map(|m| m.1).collect(),
                        });
                    }
                }
                _ => {}
            },
            Event::Eof => break,
            _ => {}
        }
    }
    if !saw_graph {
        return Err(err(0, "no <graph> element".into()));
    }
    Ok(out)
}

fn attribute(e: &BytesStart, key: &str, pos: u64, path: &Path) -> Result<Option<String>> {
    for a in e.attributes() {
        let a = a.map_err(|x| BakeError::Config { path: path.into(), message: format!("byte {pos}: bad attribute: {x}") })?;
        if a.key.as_ref() == key.as_bytes() {
            let v = a
                .unescape_value()
                .map_err(|x| BakeError::Config { path: path.into(), message: format!("byte {pos}: bad attribute value: {x}") })?;
            return Ok(Some(v.into_owned()));
        }
    }
    Ok(None)
}

fn need(v: Option<String>, element: &str, key: &str, pos: u64, path: &Path) -> Result<String> {
    v.ok_or_else(|| BakeError::Config { path: path.into(), message: format!("byte {pos}: <{element}> needs a {key}=\"...\" attribute") })
}
