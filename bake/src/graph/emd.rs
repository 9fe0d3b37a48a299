//! The Earth Mover's Distance between two distributions of equal total mass: the cheapest way to
//! move one onto the other, a transportation problem solved exactly by the transportation
//! simplex (an initial plan by least cost, then MODI pivots until no move pays).

/// EMD of `a` (n masses) onto `b` (m masses) with ground distances `cost[i * m + j]`. The masses
/// are normalised to total 1 each. Returns the cost of the optimal plan.
pub fn emd(a: &[f64], b: &[f64], cost: &[f64]) -> f64 {
    let (n, m) = (a.len(), b.len());
    assert_eq!(cost.len(), n * m, "cost matrix size");
    let (sa, sb): (f64, f64) = (a.iter().sum(), b.iter().sum());
    if n == 0 || m == 0 || sa <= 0.0 || sb <= 0.0 {
        return 0.0;
    }
    let supply: Vec<f64> = a.iter().map(|x| x / sa).collect();
    let demand: Vec<f64> = b.iter().map(|x| x / sb).collect();
    let mut t = Transport::least_cost(supply, demand, cost, n, m);
    let max_iter = 50 * (n + m) + 100;
    let mut start_row = 0;
    for _ in 0..max_iter {
        t.potentials();
        let Some(enter) = t.entering(&mut start_row) else { break };
        if !t.pivot(enter) {
            break;
        }
    }
    t.flow.iter().zip(cost).map(|(f, c)| f * c).sum()
}

/// The transportation simplex's state: the plan (`flow`, its `basic` cells, a spanning tree of
/// the rows and columns), the potentials `u` and `v`, and the tree's adjacency.
struct Transport<'a> {
    n: usize,
    m: usize,
    cost: &'a [f64],
    flow: Vec<f64>,
    basic: Vec<bool>,
    u: Vec<f64>,
    v: Vec<f64>,
    adj: Vec<Vec<usize>>,
}

impl<'a> Transport<'a> {
    /// The initial basic plan by least cost: n + m - 1 basic cells (some may carry 0).
    fn least_cost(mut supply: Vec<f64>, mut demand: Vec<f64>, cost: &'a [f64], n: usize, m: usize) -> Transport<'a> {
        let mut order: Vec<usize> = (0..n * m).collect();
        order.sort_by(|&x, &y| cost[x].total_cmp(&cost[y]));
        let mut row_open = vec![true; n];
        let mut col_open = vec![true; m];
        let (mut rows_left, mut cols_left) = (n, m);
        let mut flow = vec![0f64; n * m];
        let mut basic = vec![false; n * m];
        let mut basics = 0;
        for &cell in &order {
            if basics == n + m - 1 {
                break;
            }
            let (i, j) = (cell / m, cell % m);
            if !row_open[i] || !col_open[j] {
                continue;
            }
            let f = supply[i].min(demand[j]);
            flow[cell] = f;
            basic[cell] = true;
            basics += 1;
            supply[i] -= f;
            demand[j] -= f;
            // Close one line per allocation (the row when both run out, unless it is the last row),
            // so that the plan keeps exactly n + m - 1 basic cells.
            if (supply[i] <= demand[j] && rows_left > 1) || cols_left == 1 {
                row_open[i] = false;
                rows_left -= 1;
            } else {
                col_open[j] = false;
                cols_left -= 1;
            }
        }
        Transport { n, m, cost, flow, basic, u: vec![0.0; n], v: vec![0.0; m], adj: vec![Vec::new(); n + m] }
    }

    /// Potentials over the basis tree: u_i + v_j = cost for basic cells.
    fn potentials(&mut self) {
        let (n, m, cost) = (self.n, self.m, self.cost);
        let (adj, basic, u, v) = (&mut self.adj, &self.basic, &mut self.u, &mut self.v);
        let nodes = n + m;
        for a in adj.iter_mut() {
            a.clear();
        }
        for (cell, &b) in basic.iter().enumerate() {
            if b {
                let (i, j) = (cell / m, cell % m);
                adj[i].push(n + j);
                adj[n + j].push(i);
            }
        }
        let mut seen = vec![false; nodes];
        let mut stack = Vec::with_capacity(nodes);
        for root in 0..nodes {
            if seen[root] {
                continue;
            }
            seen[root] = true;
            if root < n {
                u[root] = 0.0
            } else {
                v[root - n] = 0.0
            }
            stack.push(root);
            while let Some(x) = stack.pop() {
                for &y in &adj[x] {
                    if seen[y] {
                        continue;
                    }
                    seen[y] = true;
                    if x < n {
                        v[y - n] = cost[x * m + (y - n)] - u[x];
                    } else {
                        u[y] = cost[y * m + (x - n)] - v[x - n];
                    }
                    stack.push(y);
                }
            }
        }
    }

    /// The entering cell by partial pricing: rows are scanned from where the last scan stopped
    /// (`start_row`), and the most negative reduced cost among the first few rows that have one
    /// enters. None: the plan is optimal.
    fn entering(&self, start_row: &mut usize) -> Option<usize> {
        let (n, m, cost, basic, u, v) = (self.n, self.m, self.cost, &self.basic, &self.u, &self.v);
        let mut enter = None;
        let mut best = -1e-12;
        let mut rows_with_candidates = 0;
        for step in 0..n {
            let i = (*start_row + step) % n;
            let mut found = false;
            for (j, &vj) in v.iter().enumerate().take(m) {
                let cell = i * m + j;
                if !basic[cell] {
                    let r = cost[cell] - u[i] - vj;
                    if r < -1e-12 {
                        found = true;
                        if r < best {
                            best = r;
                            enter = Some(cell);
                        }
                    }
                }
            }
            if found {
                rows_with_candidates += 1;
                if rows_with_candidates >= 4 {
                    *start_row = (i + 1) % n;
                    break;
                }
            }
        }
        enter
    }

    /// Brings `enter` into the basis along its cycle; false when the basis is broken (only
    /// after numerical trouble).
    fn pivot(&mut self, enter: usize) -> bool {
        let (n, m) = (self.n, self.m);
        let nodes = n + m;
        let (adj, flow, basic) = (&self.adj, &mut self.flow, &mut self.basic);
        let (ei, ej) = (enter / m, enter % m);
        // The cycle: the tree path from column ej back to row ei, plus the entering cell.
        let mut parent = vec![usize::MAX; nodes];
        let mut queue = std::collections::VecDeque::from([n + ej]);
        parent[n + ej] = n + ej;
        while let Some(x) = queue.pop_front() {
            if x == ei {
                break;
            }
            for &y in &adj[x] {
                if parent[y] == usize::MAX {
                    parent[y] = x;
                    queue.push_back(y);
                }
            }
        }
        if parent[ei] == usize::MAX {
            return false; // the basis is not a spanning tree
        }
        // Cells along the path from ei to ej, alternating -, +, -, ... (the entering cell is +).
        let mut path = Vec::new();
        let mut x = ei;
        while x != n + ej {
            let p = parent[x];
            let cell = if x < n { x * m + (p - n) } else { p * m + (x - n) };
            path.push(cell);
            x = p;
        }
        let (mut theta, mut leave) = (f64::INFINITY, usize::MAX);
        for (k, &cell) in path.iter().enumerate() {
            if k % 2 == 0 && flow[cell] < theta {
                theta = flow[cell];
                leave = cell;
            }
        }
        if leave == usize::MAX {
            return false;
        }
        flow[enter] += theta;
        for (k, &cell) in path.iter().enumerate() {
            if k % 2 == 0 { flow[cell] -= theta } else { flow[cell] += theta }
        }
        flow[leave] = 0.0;
        basic[leave] = false;
        basic[enter] = true;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The optimum over every plan that moves mass in units of 1/k (exact for integer
    /// marginals: the transportation polytope has integral vertices).
    fn brute(a: &[u32], b: &[u32], cost: &[f64], k: u32) -> f64 {
        #[allow(clippy::too_many_arguments)] // the recursion's state, in a test
        fn rec(cell: usize, n: usize, m: usize, rows: &mut Vec<u32>, cols: &mut Vec<u32>, cost: &[f64], acc: f64, best: &mut f64) {
            if cell == n * m {
                if rows.iter().all(|&r| r == 0) && cols.iter().all(|&c| c == 0) {
                    *best = best.min(acc);
                }
                return;
            }
            let (i, j) = (cell / m, cell % m);
            for f in 0..=rows[i].min(cols[j]) {
                rows[i] -= f;
                cols[j] -= f;
                rec(cell + 1, n, m, rows, cols, cost, acc + f64::from(f) * cost[cell], best);
                rows[i] += f;
                cols[j] += f;
            }
        }
        let mut best = f64::INFINITY;
        rec(0, a.len(), b.len(), &mut a.to_vec(), &mut b.to_vec(), cost, 0.0, &mut best);
        best / f64::from(k)
    }

    #[test]
    fn matches_brute_force_transport_on_tiny_histograms() {
        let mut state = 7u64;
        let mut rnd = move |k: u64| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 33) % k
        };
        for case in 0..60 {
            let (n, m) = (2 + (case % 3), 2 + ((case / 3) % 3));
            let k = 6u32;
            // Random integer marginals summing to k.
            let split = |len: usize, rnd: &mut dyn FnMut(u64) -> u64| {
                let mut v = vec![0u32; len];
                for _ in 0..k {
                    v[rnd(len as u64) as usize] += 1;
                }
                v
            };
            let a = split(n, &mut rnd);
            let b = split(m, &mut rnd);
            let cost: Vec<f64> = (0..n * m).map(|_| rnd(100) as f64 / 10.0).collect();
            let fa: Vec<f64> = a.iter().map(|&x| f64::from(x)).collect();
            let fb: Vec<f64> = b.iter().map(|&x| f64::from(x)).collect();
            let got = emd(&fa, &fb, &cost);
            let want = brute(&a, &b, &cost, k);
            assert!((got - want).abs() < 1e-9, "case {case}: a {a:?} b {b:?} cost {cost:?}: {got} vs {want}");
        }
    }

    #[test]
    fn moving_a_point_mass_costs_its_distance() {
        assert!((emd(&[1.0], &[1.0], &[2.5]) - 2.5).abs() < 1e-12);
        // Half the mass stays, half moves by 3.
        let cost = [0.0, 3.0, 3.0, 0.0];
        assert!((emd(&[1.0, 1.0], &[2.0, 0.0], &cost) - 1.5).abs() < 1e-12);
    }
}
