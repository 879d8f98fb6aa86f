//! Global parameterization onto the unit square by Floater's mean value coordinates.

use std::collections::HashMap;
use std::fmt;

use glam::DVec2;

use crate::mesh::TileMesh;

/// Solver settings of [`mvc_parameterize`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MvcOptions {
    /// Stop when the residual norm falls below `tolerance ×` the right-hand side norm.
    pub tolerance: f64,
    /// Iteration limit of the BiCGSTAB solver (per coordinate).
    pub max_iterations: usize,
}

impl Default for MvcOptions {
    fn default() -> Self {
        Self {
            tolerance: 1e-11,
            max_iterations: 20_000,
        }
    }
}

/// A parameterization: flat coordinates per mesh vertex.
#[derive(Clone, Debug, PartialEq)]
pub struct Parameterization {
    /// `(u, v)` per vertex, in `[origin, origin + (1, 1)]` (not wrapped: seam vertices on opposite
    /// edges differ by exactly 1).
    pub uvs: Vec<DVec2>,
    /// Solver iterations used (the larger of u and v).
    pub iterations: usize,
    /// Final relative residual (the larger of u and v).
    pub residual: f64,
}

/// Why a mesh cannot be parameterized.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ParamError {
    /// An edge is shared by more than two triangles.
    NonManifold,
    /// The boundary is not one closed loop through the four corners in order.
    BadBoundary(String),
    /// The solver did not reach the tolerance.
    NotConverged,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamError::NonManifold => write!(f, "an edge is shared by more than two triangles"),
            ParamError::BadBoundary(s) => write!(f, "unsuitable boundary: {s}"),
            ParamError::NotConverged => write!(f, "the sparse solver did not converge"),
        }
    }
}

impl std::error::Error for ParamError {}

/// The boundary loop split into the four chains bottom (corner 0→1), right (1→2), top (2→3) and
/// left (3→0), following the triangles' orientation.
fn boundary_chains(mesh: &TileMesh) -> Result<[Vec<u32>; 4], ParamError> {
    let mut count: HashMap<(u32, u32), u32> = HashMap::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *count.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    if count.values().any(|&c| c > 2) {
        return Err(ParamError::NonManifold);
    }
    let mut next: HashMap<u32, u32> = HashMap::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if count[&(a.min(b), a.max(b))] == 1 && next.insert(a, b).is_some() {
                return Err(ParamError::BadBoundary(format!(
                    "vertex {a} starts two boundary edges"
                )));
            }
        }
    }
    let c = mesh.corners;
    if !next.contains_key(&c[0]) {
        return Err(ParamError::BadBoundary(
            "corner 0 is not on the boundary".into(),
        ));
    }
    let mut chains: [Vec<u32>; 4] = Default::default();
    let mut side = 0;
    let mut v = c[0];
    chains[0].push(v);
    let mut steps = 0;
    loop {
        v = *next
            .get(&v)
            .ok_or_else(|| ParamError::BadBoundary(format!("boundary stops at vertex {v}")))?;
        steps += 1;
        if steps > next.len() {
            return Err(ParamError::BadBoundary(
                "boundary loop does not close".into(),
            ));
        }
        chains[side].push(v);
        if side < 3 && v == c[side + 1] {
            side += 1;
            chains[side].push(v);
        } else if v == c[0] {
            break;
        }
    }
    if side != 3 || steps != next.len() {
        return Err(ParamError::BadBoundary(
            "the boundary is not one loop through corners 0, 1, 2, 3 in order".into(),
        ));
    }
    Ok(chains)
}

/// Normalized cumulative chord length along a chain.
fn chord_params(mesh: &TileMesh, chain: &[u32]) -> Vec<f64> {
    let mut s = vec![0.0];
    for w in chain.windows(2) {
        let d = (mesh.positions[w[1] as usize] - mesh.positions[w[0] as usize]).length();
        s.push(s.last().copied().unwrap_or(0.0) + d);
    }
    let total = s.last().copied().unwrap_or(0.0);
    let n = s.len();
    s.iter()
        .enumerate()
        .map(|(k, &x)| {
            if total > 0.0 {
                x / total
            } else {
                k as f64 / (n - 1) as f64
            }
        })
        .collect()
}

/// Boundary parameters of two opposite chains (the second given in the same direction as the
/// first); averaged where the chains have the same number of vertices, so both get the same values.
fn matched_params(mesh: &TileMesh, a: &[u32], b: &[u32]) -> (Vec<f64>, Vec<f64>) {
    let (pa, pb) = (chord_params(mesh, a), chord_params(mesh, b));
    if pa.len() == pb.len() {
        let m: Vec<f64> = pa.iter().zip(&pb).map(|(x, y)| 0.5 * (x + y)).collect();
        (m.clone(), m)
    } else {
        (pa, pb)
    }
}

/// Floater's mean value parameterization of a tile mesh with its boundary fixed on the square.
///
/// The boundary chains go to the sides of the square `[origin, origin + (1,1)]` (corner `k` of
/// [`TileMesh::corners`] to the square's corner `k`), each by normalized chord length; opposite
/// chains with the same number of vertices get identical parameters (averaged), so seam vertices on
/// opposite edges have coordinates differing by exactly `(1, 0)` or `(0, 1)` and the flat space
/// tiles. Each interior vertex is then the mean-value-weighted average of its neighbours,
/// `w_ij = (tan(α/2) + tan(β/2)) / |p_j − p_i|` with α, β the 3D angles at `p_i` of the two
/// triangles beside edge `ij`; the sparse system is solved by Jacobi-preconditioned BiCGSTAB
/// starting from the vertices' `(x, y)`. With a convex boundary the weights being positive makes
/// the map one-to-one (Floater 2003), also for meshes that fold over.
pub fn mvc_parameterize(
    mesh: &TileMesh,
    opts: &MvcOptions,
) -> Result<Parameterization, ParamError> {
    let n = mesh.positions.len();
    let [bottom, right, top, left] = boundary_chains(mesh)?;
    let mut fixed: Vec<Option<DVec2>> = vec![None; n];
    let o = mesh.origin;
    let top_rev: Vec<u32> = top.iter().rev().copied().collect();
    let left_rev: Vec<u32> = left.iter().rev().copied().collect();
    let (pb, pt) = matched_params(mesh, &bottom, &top_rev);
    let (pr, pl) = matched_params(mesh, &right, &left_rev);
    for (v, t) in bottom.iter().zip(&pb) {
        fixed[*v as usize] = Some(o + DVec2::new(*t, 0.0));
    }
    for (v, t) in top_rev.iter().zip(&pt) {
        fixed[*v as usize] = Some(o + DVec2::new(*t, 1.0));
    }
    for (v, t) in right.iter().zip(&pr) {
        fixed[*v as usize] = Some(o + DVec2::new(1.0, *t));
    }
    for (v, t) in left_rev.iter().zip(&pl) {
        fixed[*v as usize] = Some(o + DVec2::new(0.0, *t));
    }
    for (k, &c) in mesh.corners.iter().enumerate() {
        let corner = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)][k];
        fixed[c as usize] = Some(o + DVec2::new(corner.0, corner.1));
    }

    // mean value weights, accumulated per directed edge (i → j)
    let mut weights: Vec<HashMap<u32, f64>> = vec![HashMap::new(); n];
    for t in &mesh.triangles {
        for k in 0..3 {
            let (i, j, l) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            let p = mesh.positions[i as usize];
            let (e1, e2) = (
                mesh.positions[j as usize] - p,
                mesh.positions[l as usize] - p,
            );
            let (l1, l2) = (e1.length(), e2.length());
            if l1 == 0.0 || l2 == 0.0 {
                continue;
            }
            // tan(α/2) = sin α / (1 + cos α)
            let half_tan = e1.cross(e2).length() / (l1 * l2 + e1.dot(e2)).max(1e-300);
            *weights[i as usize].entry(j).or_default() += half_tan / l1;
            *weights[i as usize].entry(l).or_default() += half_tan / l2;
        }
    }

    let interior: Vec<usize> = (0..n).filter(|&v| fixed[v].is_none()).collect();
    let mut index = vec![usize::MAX; n];
    for (k, &v) in interior.iter().enumerate() {
        index[v] = k;
    }
    // rows scaled by the weight sum: x_i − Σ (w_ij / Σw) x_j = Σ_boundary (w_ij / Σw) b_j
    let m = interior.len();
    let mut row_start = Vec::with_capacity(m + 1);
    let mut cols = Vec::new();
    let mut vals = Vec::new();
    let mut rhs = vec![DVec2::ZERO; m];
    row_start.push(0);
    for (k, &v) in interior.iter().enumerate() {
        let mut ws: Vec<(u32, f64)> = weights[v].iter().map(|(&j, &w)| (j, w)).collect();
        ws.sort_unstable_by_key(|e| e.0);
        let total: f64 = ws.iter().map(|e| e.1).sum();
        for (j, w) in ws {
            if j as usize == v {
                continue;
            }
            let w = w / total;
            match fixed[j as usize] {
                Some(b) => rhs[k] += b * w,
                None => {
                    cols.push(index[j as usize] as u32);
                    vals.push(w);
                }
            }
        }
        row_start.push(cols.len());
    }
    let a = Csr {
        row_start,
        cols,
        vals,
    };
    let mut uvs: Vec<DVec2> = (0..n)
        .map(|v| fixed[v].unwrap_or(mesh.positions[v].truncate()))
        .collect();
    let mut iterations = 0;
    let mut residual: f64 = 0.0;
    for axis in 0..2 {
        let b: Vec<f64> = rhs.iter().map(|r| r[axis]).collect();
        let mut x: Vec<f64> = interior.iter().map(|&v| uvs[v][axis]).collect();
        let (it, res) = bicgstab(&a, &b, &mut x, opts.tolerance, opts.max_iterations);
        iterations = iterations.max(it);
        residual = residual.max(res);
        if res > opts.tolerance {
            return Err(ParamError::NotConverged);
        }
        for (k, &v) in interior.iter().enumerate() {
            uvs[v][axis] = x[k];
        }
    }
    Ok(Parameterization {
        uvs,
        iterations,
        residual,
    })
}

/// `I − W` in compressed rows (the unit diagonal is implicit, `vals` holds `W`).
struct Csr {
    row_start: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<f64>,
}

impl Csr {
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        for (r, out) in y.iter_mut().enumerate() {
            let mut s = x[r];
            for k in self.row_start[r]..self.row_start[r + 1] {
                s -= self.vals[k] * x[self.cols[k] as usize];
            }
            *out = s;
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// BiCGSTAB for `(I − W) x = b` (rows already scaled, so Jacobi preconditioning is the identity);
/// returns the iterations and the final relative residual.
fn bicgstab(a: &Csr, b: &[f64], x: &mut [f64], tol: f64, max_iter: usize) -> (usize, f64) {
    let n = b.len();
    if n == 0 {
        return (0, 0.0);
    }
    let bnorm = dot(b, b).sqrt().max(1e-300);
    let mut r = vec![0.0; n];
    a.apply(x, &mut r);
    for (ri, bi) in r.iter_mut().zip(b) {
        *ri = bi - *ri;
    }
    let r0 = r.clone();
    let (mut rho, mut alpha, mut omega) = (1.0, 1.0, 1.0);
    let mut v = vec![0.0; n];
    let mut p = vec![0.0; n];
    let mut s = vec![0.0; n];
    let mut t = vec![0.0; n];
    let mut res = dot(&r, &r).sqrt() / bnorm;
    let mut iters = 0;
    while iters < max_iter {
        if res <= tol {
            return (iters, res);
        }
        iters += 1;
        let rho_new = dot(&r0, &r);
        if rho_new.abs() < 1e-300 {
            break;
        }
        let beta = (rho_new / rho) * (alpha / omega);
        rho = rho_new;
        for k in 0..n {
            p[k] = r[k] + beta * (p[k] - omega * v[k]);
        }
        a.apply(&p, &mut v);
        alpha = rho / dot(&r0, &v);
        for k in 0..n {
            s[k] = r[k] - alpha * v[k];
        }
        if dot(&s, &s).sqrt() / bnorm <= tol {
            for k in 0..n {
                x[k] += alpha * p[k];
            }
            a.apply(x, &mut t);
            let true_res = b
                .iter()
                .zip(&t)
                .map(|(bi, ti)| (bi - ti).powi(2))
                .sum::<f64>();
            return (iters, true_res.sqrt() / bnorm);
        }
        a.apply(&s, &mut t);
        let tt = dot(&t, &t);
        omega = if tt > 0.0 { dot(&t, &s) / tt } else { 0.0 };
        for k in 0..n {
            x[k] += alpha * p[k] + omega * s[k];
            r[k] = s[k] - omega * t[k];
        }
        res = dot(&r, &r).sqrt() / bnorm;
        if omega == 0.0 {
            break;
        }
    }
    // recompute the true residual
    a.apply(x, &mut t);
    let true_res = b
        .iter()
        .zip(&t)
        .map(|(bi, ti)| (bi - ti).powi(2))
        .sum::<f64>();
    (iters, true_res.sqrt() / bnorm)
}
