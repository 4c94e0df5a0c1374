//! The scaled normal equations of an arrow problem and their block Cholesky factorisation
//! (the Schur complement of the block-diagonal part).
//!
//! With the parameters ordered `[x_0 … x_{K−1}, s]`, the Gauss–Newton matrix `H = J̃ᵀJ̃` is
//!
//! ```text
//!     ┌ U_0          W_0     ┐      U_k = J_kᵀJ_k,   W_k = J_kᵀB_k,
//! H = │     ⋱        ⋮       │      V   = Σ_k B_kᵀB_k + CᵀC
//!     │        U_K−1 W_K−1   │
//!     └ W_0ᵀ … W_K−1ᵀ V      ┘
//! ```
//!
//! and `M = D⁻¹HD⁻¹ + λI` (D the scaling) factors as `M = LLᵀ` with
//! `L = [[L_U, 0], [Yᵀ, L_S]]`: `L_U = diag(L_k)`, `L_k L_kᵀ = U_k`, `Y_k = L_k⁻¹ W_k` and
//! `L_S L_Sᵀ = S = V − Σ_k Y_kᵀ Y_k`, the Schur complement. `L` is stored as the upper factors
//! `L_k = U_kᵀ` of `crate::linalg`. Every product runs over the overlap of the columns'
//! non-zero row ranges, so the marker-offset columns of `B_k` (three rows each) cost little.

use super::ArrowJacobian;
use crate::linalg::{dot, solve_upper, solve_upper_transpose};

/// A column's first and one-past-last non-zero row.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Rows {
    pub lo: usize,
    pub hi: usize,
}

impl Rows {
    /// The rows of `col` between its first and last non-zero.
    pub fn of(col: &[f64]) -> Rows {
        let m = col.len();
        let lo = col.iter().position(|&v| v != 0.0).unwrap_or(m);
        let hi = if lo == m {
            m
        } else {
            m - col.iter().rev().position(|&v| v != 0.0).unwrap_or(0)
        };
        Rows { lo, hi }
    }

    fn overlap(self, other: Rows) -> (usize, usize) {
        let lo = self.lo.max(other.lo);
        (lo, self.hi.min(other.hi).max(lo))
    }
}

/// `a · b` over the overlap of their row ranges.
#[inline]
fn dot_over(a: &[f64], ra: Rows, b: &[f64], rb: Rows) -> f64 {
    let (lo, hi) = ra.overlap(rb);
    dot(&a[lo..hi], &b[lo..hi])
}

/// In-place Cholesky `A = UᵀU` of the leading `n × n` block (upper triangle read), with the
/// pivot test made against `reference[j]` (the diagonal before any Schur subtraction): a pivot
/// `d_j ≤ tol · reference[j]` means singular to working precision.
fn cholesky(a: &mut [f64], ld: usize, n: usize, reference: &[f64], tol: f64) -> bool {
    for j in 0..n {
        let cj = j * ld;
        for i in 0..j {
            let ci = i * ld;
            let s = dot(&a[ci..ci + i], &a[cj..cj + i]);
            a[cj + i] = (a[cj + i] - s) / a[ci + i];
        }
        let d = a[cj + j] - dot(&a[cj..cj + j], &a[cj..cj + j]);
        if !(d > tol * reference[j].abs() && d > 0.0 && d.is_finite()) {
            return false;
        }
        a[cj + j] = d.sqrt();
    }
    true
}

/// The scaled Gauss–Newton blocks and, after [`Normal::factor`], the factor of `M`.
#[derive(Debug, Clone)]
pub(crate) struct Normal {
    /// Parameters per block, and their offsets in `x`.
    np: Vec<usize>,
    off: Vec<usize>,
    /// Shared parameters and their offset.
    ns: usize,
    soff: usize,
    /// Scaled `U_k` (`n_k × n_k`, full), `W_k` (`n_k × n_s`, leading dimension `n_k`), `V`.
    u: Vec<Vec<f64>>,
    w: Vec<Vec<f64>>,
    v: Vec<f64>,
    /// The factor: `L_k` (upper storage), `Y_k`, `L_S`.
    fu: Vec<Vec<f64>>,
    fy: Vec<Vec<f64>>,
    fs: Vec<f64>,
    /// Diagonal references of the factorisations (the matrix diagonal with λ).
    ref_s: Vec<f64>,
    ref_k: Vec<f64>,
    /// Scratch of length `n_s`.
    tmp: Vec<f64>,
}

impl Normal {
    pub fn new(np: &[usize], ns: usize) -> Normal {
        let mut off = Vec::with_capacity(np.len());
        let mut total = 0;
        for &n in np {
            off.push(total);
            total += n;
        }
        let nmax = np.iter().copied().max().unwrap_or(0);
        Normal {
            np: np.to_vec(),
            off,
            ns,
            soff: total,
            u: np.iter().map(|&n| vec![0.0; n * n]).collect(),
            w: np.iter().map(|&n| vec![0.0; n * ns]).collect(),
            v: vec![0.0; ns * ns],
            fu: np.iter().map(|&n| vec![0.0; n * n]).collect(),
            fy: np.iter().map(|&n| vec![0.0; n * ns]).collect(),
            fs: vec![0.0; ns * ns],
            ref_s: vec![0.0; ns],
            ref_k: vec![0.0; nmax],
            tmp: vec![0.0; ns],
        }
    }

    /// Builds the scaled blocks `D⁻¹HD⁻¹` from the (reweighted) Jacobian blocks `J_k`, `B_k`
    /// and `C` with their columns' row ranges. A `held` parameter gets a zero row and column
    /// and a unit diagonal, so that its step is zero.
    pub fn build(
        &mut self,
        jac: &ArrowJacobian,
        ranges: &BlockRanges,
        diag: &[f64],
        held: &[bool],
    ) {
        let ns = self.ns;
        let soff = self.soff;
        let prior = jac.prior.as_slice();
        let m0 = jac.prior.nrows();
        self.v.fill(0.0);
        for k in 0..self.np.len() {
            let (n, o, m) = (self.np[k], self.off[k], jac.pose[k].nrows());
            let (j, b) = (jac.pose[k].as_slice(), jac.shared[k].as_slice());
            let (rj, rb) = (&ranges.pose[k], &ranges.shared[k]);
            fn col(mat: &[f64], m: usize, c: usize) -> &[f64] {
                &mat[c * m..(c + 1) * m]
            }
            let u = &mut self.u[k];
            for c in 0..n {
                for a in 0..=c {
                    let h = if held[o + a] || held[o + c] {
                        0.0
                    } else {
                        dot_over(col(j, m, a), rj[a], col(j, m, c), rj[c])
                            / (diag[o + a] * diag[o + c])
                    };
                    u[a + c * n] = h;
                    u[c + a * n] = h;
                }
            }
            let w = &mut self.w[k];
            for c in 0..ns {
                for a in 0..n {
                    w[a + c * n] = if held[o + a] || held[soff + c] || rb[c].lo >= rb[c].hi {
                        0.0
                    } else {
                        dot_over(col(j, m, a), rj[a], col(b, m, c), rb[c])
                            / (diag[o + a] * diag[soff + c])
                    };
                }
            }
            for c in 0..ns {
                if rb[c].lo >= rb[c].hi || held[soff + c] {
                    continue;
                }
                for a in 0..=c {
                    if rb[a].lo >= rb[a].hi || held[soff + a] {
                        continue;
                    }
                    self.v[a + c * ns] += dot_over(col(b, m, a), rb[a], col(b, m, c), rb[c]);
                }
            }
        }
        let colp = |c: usize| &prior[c * m0..(c + 1) * m0];
        for c in 0..ns {
            if held[soff + c] {
                continue;
            }
            for a in 0..=c {
                if !held[soff + a] {
                    self.v[a + c * ns] +=
                        dot_over(colp(a), ranges.prior[a], colp(c), ranges.prior[c]);
                }
            }
        }
        for c in 0..ns {
            for a in 0..=c {
                let h = self.v[a + c * ns] / (diag[soff + a] * diag[soff + c]);
                self.v[a + c * ns] = h;
                self.v[c + a * ns] = h;
            }
        }
        // Unit diagonal for held parameters.
        for k in 0..self.np.len() {
            let (n, o) = (self.np[k], self.off[k]);
            for a in 0..n {
                if held[o + a] {
                    self.u[k][a + a * n] = 1.0;
                }
            }
        }
        for a in 0..ns {
            if held[soff + a] {
                self.v[a + a * ns] = 1.0;
            }
        }
    }

    /// Factors `M = D⁻¹HD⁻¹ + λI`, with the parameters in `fixed` (when given) removed as held
    /// ones are (zero row and column, unit diagonal). Returns `false` when a pivot is singular
    /// to working precision (relative tolerance `tol`).
    pub fn factor(&mut self, lambda: f64, fixed: Option<&[bool]>, tol: f64) -> bool {
        let ns = self.ns;
        let soff = self.soff;
        let is_fixed = |i: usize| fixed.is_some_and(|f| f[i]);
        // S starts as V + λI.
        for c in 0..ns {
            for a in 0..=c {
                self.fs[a + c * ns] = if is_fixed(soff + a) || is_fixed(soff + c) {
                    if a == c { 1.0 } else { 0.0 }
                } else {
                    self.v[a + c * ns] + if a == c { lambda } else { 0.0 }
                };
            }
            self.ref_s[c] = self.fs[c + c * ns];
        }
        for k in 0..self.np.len() {
            let (n, o) = (self.np[k], self.off[k]);
            let (u, fu) = (&self.u[k], &mut self.fu[k]);
            for c in 0..n {
                for a in 0..=c {
                    fu[a + c * n] = if is_fixed(o + a) || is_fixed(o + c) {
                        if a == c { 1.0 } else { 0.0 }
                    } else {
                        u[a + c * n] + if a == c { lambda } else { 0.0 }
                    };
                }
                self.ref_k[c] = fu[c + c * n];
            }
            if !cholesky(fu, n, n, &self.ref_k[..n], tol) {
                return false;
            }
            // Y_k = L_k⁻¹ W_k, column by column; then S −= Y_kᵀ Y_k.
            let (w, fy) = (&self.w[k], &mut self.fy[k]);
            for c in 0..ns {
                let dst = &mut fy[c * n..(c + 1) * n];
                if is_fixed(soff + c) {
                    dst.fill(0.0);
                    continue;
                }
                dst.copy_from_slice(&w[c * n..(c + 1) * n]);
                for (a, d) in dst.iter_mut().enumerate() {
                    if is_fixed(o + a) {
                        *d = 0.0;
                    }
                }
                solve_upper_transpose(fu, n, n, dst);
            }
            for c in 0..ns {
                let yc = &fy[c * n..(c + 1) * n];
                for a in 0..=c {
                    self.fs[a + c * ns] -= dot(&fy[a * n..(a + 1) * n], yc);
                }
            }
        }
        cholesky(&mut self.fs, ns, ns, &self.ref_s, tol)
    }

    /// The forward half `z = L⁻¹ b` (in place): the pose parts `L_k⁻¹ b_k`, then
    /// `L_S⁻¹(b_s − Σ Y_kᵀ L_k⁻¹ b_k)`.
    fn forward(&mut self, b: &mut [f64]) {
        let ns = self.ns;
        let soff = self.soff;
        self.tmp.copy_from_slice(&b[soff..soff + ns]);
        for k in 0..self.np.len() {
            let (n, o) = (self.np[k], self.off[k]);
            let bk = &mut b[o..o + n];
            solve_upper_transpose(&self.fu[k], n, n, bk);
            let fy = &self.fy[k];
            for c in 0..ns {
                self.tmp[c] -= dot(&fy[c * n..(c + 1) * n], bk);
            }
        }
        solve_upper_transpose(&self.fs, ns, ns, &mut self.tmp);
        b[soff..soff + ns].copy_from_slice(&self.tmp);
    }

    /// Solves `M x = b` in place, after a successful [`factor`](Self::factor).
    pub fn solve(&mut self, b: &mut [f64]) {
        let ns = self.ns;
        let soff = self.soff;
        self.forward(b);
        solve_upper(&self.fs, ns, ns, &mut b[soff..soff + ns]);
        let (head, xs) = b.split_at_mut(soff);
        for k in 0..self.np.len() {
            let (n, o) = (self.np[k], self.off[k]);
            let bk = &mut head[o..o + n];
            let fy = &self.fy[k];
            for (c, &xc) in xs[..ns].iter().enumerate() {
                if xc != 0.0 {
                    for (v, y) in bk.iter_mut().zip(&fy[c * n..(c + 1) * n]) {
                        *v -= y * xc;
                    }
                }
            }
            solve_upper(&self.fu[k], n, n, bk);
        }
    }

    /// `‖L⁻¹ w‖² = wᵀ M⁻¹ w` (Moré's Newton correction), using `scratch` (length n).
    pub fn inverse_norm2(&mut self, w: &[f64], scratch: &mut [f64]) -> f64 {
        scratch.copy_from_slice(w);
        self.forward(scratch);
        dot(scratch, scratch)
    }

    /// `qᵀ (D⁻¹HD⁻¹) q`, the Gauss–Newton model term `‖J̃ p‖²` of `p = D⁻¹ q` (held
    /// components of `q` must be zero).
    pub fn quad(&self, q: &[f64]) -> f64 {
        let ns = self.ns;
        let qs = &q[self.soff..self.soff + ns];
        let mut total = 0.0;
        for k in 0..self.np.len() {
            let (n, o) = (self.np[k], self.off[k]);
            let qk = &q[o..o + n];
            let (u, w) = (&self.u[k], &self.w[k]);
            for c in 0..n {
                total += qk[c] * dot(&u[c * n..(c + 1) * n], qk);
            }
            for c in 0..ns {
                if qs[c] != 0.0 {
                    total += 2.0 * qs[c] * dot(&w[c * n..(c + 1) * n], qk);
                }
            }
        }
        for c in 0..ns {
            total += qs[c] * dot(&self.v[c * ns..(c + 1) * ns], qs);
        }
        total
    }

    /// `out = (D⁻¹HD⁻¹) q`.
    pub fn mul(&self, q: &[f64], out: &mut [f64]) {
        let ns = self.ns;
        let soff = self.soff;
        let qs = &q[soff..soff + ns];
        let (head, tail) = out.split_at_mut(soff);
        let os = &mut tail[..ns];
        for (c, o) in os.iter_mut().enumerate() {
            *o = dot(&self.v[c * ns..(c + 1) * ns], qs);
        }
        for k in 0..self.np.len() {
            let (n, o) = (self.np[k], self.off[k]);
            let qk = &q[o..o + n];
            let (u, w) = (&self.u[k], &self.w[k]);
            let ok = &mut head[o..o + n];
            for a in 0..n {
                // U and W columns: U symmetric, so column a is row a.
                let mut s = dot(&u[a * n..(a + 1) * n], qk);
                for (c, &qc) in qs.iter().enumerate() {
                    s += w[a + c * n] * qc;
                }
                ok[a] = s;
            }
            for c in 0..ns {
                os[c] += dot(&w[c * n..(c + 1) * n], qk);
            }
        }
    }
}

/// The row ranges of every Jacobian column, per block.
#[derive(Debug, Clone, Default)]
pub(crate) struct BlockRanges {
    pub pose: Vec<Vec<Rows>>,
    pub shared: Vec<Vec<Rows>>,
    pub prior: Vec<Rows>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// A random arrow problem's dense normal matrix against the block factorisation.
    #[test]
    fn block_factor_solves_the_dense_system() {
        let np = [3usize, 2, 4];
        let ns = 3;
        let rows = [5usize, 4, 6];
        let m0 = 2;
        let val =
            |i: usize, j: usize, s: usize| (((i * 31 + j * 17 + s * 7) % 23) as f64 - 11.0) / 7.0;
        let pose: Vec<Vec<f64>> = (0..3)
            .map(|k| (0..rows[k] * np[k]).map(|t| val(t, k, 1)).collect())
            .collect();
        let shared: Vec<Vec<f64>> = (0..3)
            .map(|k| {
                (0..rows[k] * ns)
                    .map(|t| if t % 4 == 0 { 0.0 } else { val(t, k, 2) })
                    .collect()
            })
            .collect();
        let prior: Vec<f64> = (0..m0 * ns).map(|t| val(t, 9, 3)).collect();
        let n = np.iter().sum::<usize>() + ns;
        let m = rows.iter().sum::<usize>() + m0;
        // Dense Jacobian.
        let mut jd = DMatrix::zeros(m, n);
        let (mut ro, mut co) = (0, 0);
        for k in 0..3 {
            for i in 0..rows[k] {
                for j in 0..np[k] {
                    jd[(ro + i, co + j)] = pose[k][i + j * rows[k]];
                }
                for j in 0..ns {
                    jd[(ro + i, n - ns + j)] = shared[k][i + j * rows[k]];
                }
            }
            ro += rows[k];
            co += np[k];
        }
        for i in 0..m0 {
            for j in 0..ns {
                jd[(ro + i, n - ns + j)] = prior[i + j * m0];
            }
        }
        let diag: Vec<f64> = (0..n).map(|j| 0.5 + 0.1 * j as f64).collect();
        let held = vec![false; n];
        let ranges = BlockRanges {
            pose: (0..3)
                .map(|k| {
                    (0..np[k])
                        .map(|c| Rows::of(&pose[k][c * rows[k]..(c + 1) * rows[k]]))
                        .collect()
                })
                .collect(),
            shared: (0..3)
                .map(|k| {
                    (0..ns)
                        .map(|c| Rows::of(&shared[k][c * rows[k]..(c + 1) * rows[k]]))
                        .collect()
                })
                .collect(),
            prior: (0..ns)
                .map(|c| Rows::of(&prior[c * m0..(c + 1) * m0]))
                .collect(),
        };
        let mut normal = Normal::new(&np, ns);
        let layout = super::super::ArrowLayout::new(&[(3, 5), (2, 4), (4, 6)], ns, m0);
        let mut jac = ArrowJacobian::new(&layout);
        for k in 0..3 {
            jac.pose[k].as_mut_slice().copy_from_slice(&pose[k]);
            jac.shared[k].as_mut_slice().copy_from_slice(&shared[k]);
        }
        jac.prior.as_mut_slice().copy_from_slice(&prior);
        assert_eq!(jac.to_dense(&layout), jd);
        normal.build(&jac, &ranges, &diag, &held);
        let dinv = DMatrix::from_diagonal(&DVector::from_iterator(n, diag.iter().map(|d| 1.0 / d)));
        let lambda = 0.3;
        let mdense = &dinv * jd.transpose() * &jd * &dinv + DMatrix::identity(n, n) * lambda;
        assert!(normal.factor(lambda, None, 1e-14));
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        let mut x = b.clone();
        normal.solve(&mut x);
        let xd = mdense
            .clone()
            .lu()
            .solve(&DVector::from_column_slice(&b))
            .unwrap();
        for i in 0..n {
            assert!((x[i] - xd[i]).abs() < 1e-10, "{i}: {} vs {}", x[i], xd[i]);
        }
        let mut scratch = vec![0.0; n];
        let bd = DVector::from_column_slice(&b);
        let want = bd.dot(&(mdense.clone().lu().solve(&bd).unwrap()));
        assert!((normal.inverse_norm2(&b, &mut scratch) - want).abs() < 1e-10);
        let hs = &mdense - DMatrix::identity(n, n) * lambda;
        assert!((normal.quad(&b) - bd.dot(&(&hs * &bd))).abs() < 1e-10);
        let mut out = vec![0.0; n];
        normal.mul(&b, &mut out);
        let hb = &hs * &bd;
        for i in 0..n {
            assert!((out[i] - hb[i]).abs() < 1e-10);
        }
    }
}
