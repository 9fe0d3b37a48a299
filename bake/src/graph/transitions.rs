//! Transitions (eq. 2 of the paper): for a pair of motions, the (m, n, L) minimising the
//! blend-weighted cost `sum_{k=-L..L} a(k) c(m+k, n+k) / sum a(k)` with
//! `a(k) = min(1 - (k+L)/2L, (k+L)/2L)`, over windows that fit both motions; the best k at source
//! frames far enough apart, so that a player can take the soonest one.

/// A transition before alignment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    pub m: usize,
    pub n: usize,
    pub l: usize,
    /// Eq. 2: the blend-weighted mean of the similarity matrix over the window.
    pub cost: f32,
    /// What the search minimises: the cost, raised for short blends (`cost * (1 + 2 / L)`),
    /// since a blend over 2L+1 frames spreads the remaining difference over that many steps.
    pub score: f32,
}

fn score(cost: f32, l: usize) -> f32 {
    if l == 0 { cost * 2.0 } else { cost * (1.0 + 2.0 / l as f32) }
}

/// How to search.
#[derive(Debug, Clone, Copy)]
pub struct Search {
    pub min_half_window: usize,
    pub max_half_window: usize,
    pub per_edge: usize,
}

/// The paper's blend weights for a half window `l >= 1`.
pub fn weights(l: usize) -> Vec<f32> {
    let two_l = 2.0 * l as f32;
    (0..=2 * l).map(|i| (1.0 - i as f32 / two_l).min(i as f32 / two_l)).collect()
}

/// Eq. 2 at (m, n) with half window l and its weights `w`: the weighted mean of the matrix
/// `c` (rows of `nb`) along the diagonal through (m, n).
pub fn window_cost(c: &[f32], nb: usize, m: usize, n: usize, l: usize, w: &[f32]) -> f32 {
    let mut s = 0.0;
    for (i, &wk) in w.iter().enumerate() {
        s += wk * c[(m + i - l) * nb + (n + i - l)];
    }
    s / w.iter().sum::<f32>()
}

/// Best transitions from motion A (`na` frames) to B (`nb`), given the similarity matrix
/// `c[i * nb + j]`. `loop_closure`: A == B, a loop motion: jumps back by at least half the
/// motion, plus the natural wrap from the last frame to the first as a cut.
pub fn best(c: &[f32], na: usize, nb: usize, search: &Search, loop_closure: bool) -> Vec<Candidate> {
    let mut best: Vec<Option<Candidate>> = vec![None; na * nb];
    let longest = (na.min(nb).saturating_sub(1)) / 2;
    let lmax = search.max_half_window.min(longest);
    let lmin = search.min_half_window.clamp(1, lmax.max(1));
    for l in lmin..=lmax {
        let w = weights(l);
        for m in l..na - l {
            for n in l..nb - l {
                if loop_closure && m < n + na / 2 {
                    continue;
                }
                let cost = window_cost(c, nb, m, n, l, &w);
                let sc = score(cost, l);
                let slot = &mut best[m * nb + n];
                // Ties go to the longer, smoother blend.
                if slot.is_none_or(|b| sc <= b.score) {
                    *slot = Some(Candidate { m, n, l, cost, score: sc });
                }
            }
        }
    }
    let mut all: Vec<Candidate> = best.into_iter().flatten().collect();
    if all.is_empty() && !loop_closure {
        // Motions too short for a blend window: cuts, after source frame m comes target frame
        // n, costing how unlike frame n-1 of the target (the one a cut skips) is to frame m.
        for m in 0..na {
            for n in 1..nb {
                let cost = c[m * nb + n - 1];
                all.push(Candidate { m, n, l: 0, cost, score: score(cost, 0) });
            }
        }
        if nb == 1 {
            all.extend((0..na).map(|m| Candidate { m, n: 0, l: 0, cost: c[m * nb], score: score(c[m * nb], 0) }));
        }
    }
    if loop_closure {
        // The natural wrap: how much more the last -> first step jumps than a usual step.
        let steps: Vec<f32> = (0..na.saturating_sub(1)).map(|i| c[i * nb + i + 1]).collect();
        let wrap = (c[(na - 1) * nb] - super::metrics::median(steps)).max(0.0);
        all.push(Candidate { m: na - 1, n: 0, l: 0, cost: wrap, score: wrap });
    }
    select(all, na, search)
}

/// The best candidate, then the next best at least `sep` source frames from every chosen one,
/// as long as it scores at most 1.5 times the best (plus 1 cm): a soon but poor transition is
/// worse than waiting for a good one.
fn select(mut all: Vec<Candidate>, na: usize, search: &Search) -> Vec<Candidate> {
    all.sort_by(|a, b| a.score.total_cmp(&b.score).then(b.l.cmp(&a.l)).then(a.m.cmp(&b.m)).then(a.n.cmp(&b.n)));
    let sep = (search.max_half_window + 1).max(na / (2 * search.per_edge.max(1)));
    let mut chosen: Vec<Candidate> = Vec::new();
    for c in all {
        if chosen.len() >= search.per_edge.max(1) {
            break;
        }
        if let Some(first) = chosen.first()
            && c.score > 1.5 * first.score + 0.01
        {
            break;
        }
        if chosen.iter().all(|s| s.m.abs_diff(c.m) >= sep) {
            chosen.push(c);
        }
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_are_the_papers_triangle() {
        assert_eq!(weights(2), vec![0.0, 0.25, 0.5, 0.25, 0.0]);
    }

    #[test]
    fn a_shifted_copy_gives_the_shift() {
        // c(i, j) = |i - (j + 7)|: motion B is A shifted by 7 frames.
        let (na, nb) = (40, 30);
        let c: Vec<f32> = (0..na * nb).map(|x| ((x / nb) as f32 - (x % nb + 7) as f32).abs()).collect();
        let s = Search { min_half_window: 2, max_half_window: 5, per_edge: 3 };
        let t = best(&c, na, nb, &s, false);
        assert_eq!(t.len(), 3);
        assert!(t.iter().all(|c| c.m == c.n + 7 && c.cost == 0.0), "{t:?}");
        assert!(t.iter().all(|c| c.l == 5), "ties go to the longest window: {t:?}");
        // Far enough apart to be useful.
        for a in &t {
            for b in &t {
                assert!(a == b || a.m.abs_diff(b.m) >= 6);
            }
        }
    }
}
