//! The motion graph a capture asks for: which motion may follow which (and transitions given by
//! hand), and the parametric nodes, resolved to motion indices. `graph` builds it.

use surfcast_protocol::manifest::Transition;

/// The user's graph, resolved to motion indices.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GraphSpec {
    pub edges: Vec<EdgeSpec>,
    pub parametric: Vec<ParametricSpec>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct EdgeSpec {
    pub from: usize,
    pub to: usize,
    /// Transitions given by hand (graph.xml): kept as they are. Empty: bake finds them.
    pub fixed: Vec<Transition>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ParametricSpec {
    pub name: String,
    pub parameter: String,
    pub motions: Vec<usize>,
    pub values: Vec<f32>,
}

impl GraphSpec {
    /// Every motion may follow every other.
    pub fn all_pairs(motions: usize) -> Self {
        let edges = (0..motions)
            .flat_map(|a| (0..motions).filter(move |&b| b != a).map(move |b| EdgeSpec { from: a, to: b, fixed: vec![] }))
            .collect();
        Self { edges, parametric: vec![] }
    }

    /// From names (`*` stands for every motion), checking that each names a motion.
    pub fn from_names(
        edges: &[(String, String)],
        parametric: &[(String, String, Vec<String>, Vec<f32>)],
        names: &[&str],
    ) -> Result<Self, String> {
        let find = |n: &str, what: &str| {
            names
                .iter()
                .position(|m| *m == n)
                .ok_or_else(|| format!("{what} names motion '{n}', which does not exist (motions: {})", names.join(", ")))
        };
        let mut spec = GraphSpec::default();
        let mut seen = std::collections::HashSet::new();
        for (from, to) in edges {
            let froms: Vec<usize> = if from == "*" { (0..names.len()).collect() } else { vec![find(from, "an edge")?] };
            let tos: Vec<usize> = if to == "*" { (0..names.len()).collect() } else { vec![find(to, "an edge")?] };
            for &a in &froms {
                for &b in &tos {
                    if (a != b || (from != "*" && to != "*")) && seen.insert((a, b)) {
                        spec.edges.push(EdgeSpec { from: a, to: b, fixed: vec![] });
                    }
                }
            }
        }
        for (name, parameter, motions, values) in parametric {
            if motions.len() < 2 || motions.len() != values.len() {
                return Err(format!("parametric node '{name}' needs two or more motions, each with a value"));
            }
            let mut members: Vec<(usize, f32)> = motions
                .iter()
                .map(|m| find(m, "a parametric node"))
                .collect::<Result<Vec<_>, _>>()?
                .into_iter()
                .zip(values.iter().copied())
                .collect();
            if members.iter().any(|(_, v)| !v.is_finite()) {
                return Err(format!("parametric node '{name}': values must be finite"));
            }
            members.sort_by(|a, b| a.1.total_cmp(&b.1));
            if members.windows(2).any(|w| w[0].1 == w[1].1 || w[0].0 == w[1].0) {
                return Err(format!("parametric node '{name}': two members share a motion or a value"));
            }
            spec.parametric.push(ParametricSpec {
                name: name.clone(),
                parameter: parameter.clone(),
                motions: members.iter().map(|m| m.0).collect(),
                values: members.iter().map(|m| m.1).collect(),
            });
        }
        Ok(spec)
    }
}
