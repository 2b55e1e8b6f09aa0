//! Ruiz equilibration by powers of two: the problem as the iterations see
//! it (`P̃ = DPD`, `q̃ = Dq`, `Ã = EAD`), and the products with `Ã`.

use super::*;

/// The problem as the iterations see it: `P̃ = DPD`, `q̃ = Dq`, `Ã = EAD`,
/// `l̃ = El`, `ũ = Eu` for the diagonal powers of two `D` (`d`) and `E` (`e`)
/// of Ruiz equilibration, so that `x = Dx̃` and the multipliers `y = Eỹ`.
#[derive(Debug, Clone)]
pub(super) struct Scaled {
    pub(super) p: DMatrix<f64>,
    pub(super) q: DVector<f64>,
    pub(super) a: DMatrix<f64>,
    pub(super) l: DVector<f64>,
    pub(super) u: DVector<f64>,
    pub(super) d: DVector<f64>,
    pub(super) e: DVector<f64>,
    /// One pass's factors (`n`, `m`).
    pub(super) step_d: Vec<f64>,
    pub(super) step_e: Vec<f64>,
    /// The previous pass's factors (`n`, `m`), to see a pass undo it.
    pub(super) last_d: Vec<f64>,
    pub(super) last_e: Vec<f64>,
    /// One pass's column and row ∞-norms (`n`, `m`); once equilibrated,
    /// those of `[P̃; Ã]`'s columns and `Ã`'s rows (the last pass measures
    /// the data as left).
    pub(super) norm_d: Vec<f64>,
    pub(super) norm_e: Vec<f64>,
    /// The part of `P̃`'s columns in `norm_d`: a pass whose column factors
    /// are all 1 leaves `P̃` as it was, and its sweep skips `P̃`.
    pub(super) norm_p: Vec<f64>,
    /// The rows of `P`'s and `A`'s nonzero entries, column after column,
    /// and each column's range in them (`None` for a column of `P` without
    /// zeros): found by the copy, swept by the passes after it (a zero stays
    /// zero and never sets a norm; a bounds row of `A` has one entry in `n`).
    pub(super) nonzero_p: Vec<usize>,
    pub(super) nonzero_a: Vec<usize>,
    pub(super) columns: Vec<Listed>,
}

/// Where one column's nonzero rows are in [`Scaled`]'s lists: `p` in
/// `nonzero_p` (`None`: the column of `P` has no zero), `a` in `nonzero_a`.
#[derive(Debug, Clone, Copy)]
pub(super) struct Listed {
    pub(super) p: Option<(usize, usize)>,
    pub(super) a: (usize, usize),
}

impl Default for Scaled {
    fn default() -> Self {
        Self {
            p: DMatrix::zeros(0, 0),
            q: DVector::zeros(0),
            a: DMatrix::zeros(0, 0),
            l: DVector::zeros(0),
            u: DVector::zeros(0),
            d: DVector::zeros(0),
            e: DVector::zeros(0),
            step_d: Vec::new(),
            step_e: Vec::new(),
            last_d: Vec::new(),
            last_e: Vec::new(),
            norm_d: Vec::new(),
            norm_e: Vec::new(),
            norm_p: Vec::new(),
            nonzero_p: Vec::new(),
            nonzero_a: Vec::new(),
            columns: Vec::new(),
        }
    }
}

/// The power of two nearest `1/√norm` (1 for a zero or non-finite norm),
/// within `2^±RUIZ_STEP`: `2^k`, `k = round(−½·log2 norm)`.
pub(super) fn ruiz_factor(norm: f64) -> f64 {
    // round(−½·log2 norm) is 0 exactly on (½, 2): the common case, no log.
    if (norm > 0.5 && norm < 2.0) || norm == 0.0 || !norm.is_finite() {
        return 1.0;
    }
    // norm = 2^e·(1 + f), f ∈ [0, 1): −½·log2 norm = −(e + log2(1 + f))/2
    // rounds to −⌈e/2⌉ while log2(1 + f) is inside (0, 1). Away from its ends
    // (f within 1e-10 of 0 or 1) the rounding error of `log2`, below 1e-12
    // for any exponent, cannot cross a rounding boundary, so the exponent
    // bits give the same k as the formula without a log; so do they for an
    // exact power of two (log2 of it is exact); near the ends, and for
    // subnormal norms, the formula decides.
    let bits = norm.to_bits();
    let (biased, fraction) = ((bits >> 52) & 0x7ff, bits & ((1 << 52) - 1));
    const EDGE: u64 = 450_360; // ≈ 1e-10 · 2^52
    let e = biased as i32 - 1023;
    let k = if biased != 0 && fraction > EDGE && fraction < (1 << 52) - EDGE {
        -(e + 1).div_euclid(2)
    } else if biased != 0 && fraction == 0 {
        // norm = 2^e exactly, log2 = e: −e/2, a half rounded away from zero.
        if e % 2 == 0 {
            -e / 2
        } else if e > 0 {
            -(e + 1) / 2
        } else {
            (1 - e) / 2
        }
    } else {
        // A finite norm's log2 is within ±1075, so k is an integer in ±538:
        // the conversion is exact.
        (-0.5 * norm.log2()).round() as i32
    };
    let k = k.clamp(-RUIZ_STEP, RUIZ_STEP);
    // 2^k for |k| ≤ 32 from its exponent bits (exactly `2f64.powi(k)`).
    f64::from_bits(((1023 + k) as u64) << 52)
}

impl Scaled {
    /// Equilibrates `qp` into these buffers (allocating only when its size
    /// changes): passes of Ruiz scaling of `[P Aᵀ; A 0]` until every row and
    /// column has an ∞-norm within a factor 2 of 1 (or `RUIZ_PASSES`). The
    /// factors are powers of two, so the scaled data are exact. (Starting
    /// from the last tick's factors saves passes, but drifts to equilibria
    /// on which the squeeze spec's answers miss the optimality check.)
    pub(super) fn equilibrate(&mut self, qp: &QpProblem) {
        let (n, m) = (qp.n(), qp.m());
        if self.p.shape() != (n, n) {
            self.p = DMatrix::zeros(n, n);
        }
        if self.a.shape() != (m, n) {
            self.a = DMatrix::zeros(m, n);
        }
        for (v, len) in [
            (&mut self.q, n),
            (&mut self.d, n),
            (&mut self.l, m),
            (&mut self.u, m),
            (&mut self.e, m),
        ] {
            if v.len() != len {
                *v = DVector::zeros(len);
            }
        }
        for (v, len) in [
            (&mut self.step_d, n),
            (&mut self.norm_d, n),
            (&mut self.norm_p, n),
            (&mut self.last_d, n),
            (&mut self.step_e, m),
            (&mut self.norm_e, m),
            (&mut self.last_e, m),
        ] {
            v.resize(len, 0.0);
        }
        // Room for every entry, so a pattern that fills in never allocates.
        self.nonzero_p.clear();
        self.nonzero_a.clear();
        self.columns.clear();
        reserve(&mut self.nonzero_p, n * n);
        reserve(&mut self.nonzero_a, m * n);
        reserve(&mut self.columns, n);
        self.d.as_mut_slice().fill(1.0);
        self.e.as_mut_slice().fill(1.0);
        // The copy is the first pass's scaling (by 1); each sweep scales by
        // the last pass's factors and measures the result's norms at once.
        self.step_d.fill(1.0);
        self.step_e.fill(1.0);
        let (mut copy, mut last_sweep) = (true, false);
        // Column-major slices: column j of P̃ and Ã is contiguous; after the
        // copy a sweep visits only the entries it listed as nonzero.
        let (p_in, a_in) = (qp.p().as_slice(), qp.a().as_slice());
        for pass in 0..=RUIZ_PASSES {
            let Self {
                p,
                a,
                step_d,
                step_e,
                norm_d,
                norm_e,
                norm_p,
                nonzero_p,
                nonzero_a,
                columns,
                ..
            } = self;
            let (p, a) = (p.as_mut_slice(), a.as_mut_slice());
            // Factors of 1 on every column leave P̃ unchanged (D̃ P̃ D̃ = P̃).
            let sweep_p = step_d.iter().any(|&f| f != 1.0);
            norm_e.fill(0.0);
            for j in 0..n {
                let (pc, ac) = (&mut p[j * n..(j + 1) * n], &mut a[j * m..(j + 1) * m]);
                // `if x > w { w = x }` is `w = w.max(x)` (a NaN is skipped by
                // both) without max's NaN handling per entry.
                let mut norm = 0.0f64;
                if copy {
                    pc.copy_from_slice(&p_in[j * n..(j + 1) * n]);
                    ac.copy_from_slice(&a_in[j * m..(j + 1) * m]);
                    let mut zeros = 0;
                    for v in pc.iter() {
                        let x = v.abs();
                        zeros += usize::from(x == 0.0);
                        if x > norm {
                            norm = x;
                        }
                    }
                    norm_p[j] = norm;
                    let p_range = (zeros > 0).then(|| {
                        let from = nonzero_p.len();
                        nonzero_p.extend((0..n).filter(|&i| pc[i] != 0.0));
                        (from, nonzero_p.len())
                    });
                    let a_from = nonzero_a.len();
                    for (r, v) in ac.iter().enumerate() {
                        if *v == 0.0 {
                            continue;
                        }
                        nonzero_a.push(r);
                        let x = v.abs();
                        if x > norm {
                            norm = x;
                        }
                        if x > norm_e[r] {
                            norm_e[r] = x;
                        }
                    }
                    columns.push(Listed {
                        p: p_range,
                        a: (a_from, nonzero_a.len()),
                    });
                } else {
                    let dj = step_d[j];
                    let Listed {
                        p: p_range,
                        a: (a_from, a_to),
                    } = columns[j];
                    if !sweep_p {
                        norm = norm_p[j];
                    } else if let Some((p_from, p_to)) = p_range {
                        for &i in &nonzero_p[p_from..p_to] {
                            let v = &mut pc[i];
                            *v *= step_d[i] * dj;
                            let x = v.abs();
                            if x > norm {
                                norm = x;
                            }
                        }
                    } else {
                        // A column without zeros (a Gram matrix's): straight through.
                        for (v, &di) in pc.iter_mut().zip(step_d.iter()) {
                            *v *= di * dj;
                            let x = v.abs();
                            if x > norm {
                                norm = x;
                            }
                        }
                    }
                    norm_p[j] = norm;
                    for &r in &nonzero_a[a_from..a_to] {
                        let v = &mut ac[r];
                        *v *= step_e[r] * dj;
                        let x = v.abs();
                        if x > norm {
                            norm = x;
                        }
                        if x > norm_e[r] {
                            norm_e[r] = x;
                        }
                    }
                }
                norm_d[j] = norm;
            }
            copy = false;
            for (d, f) in self.d.as_mut_slice().iter_mut().zip(&self.step_d) {
                *d *= f;
            }
            for (e, f) in self.e.as_mut_slice().iter_mut().zip(&self.step_e) {
                *e *= f;
            }
            if pass == RUIZ_PASSES || last_sweep {
                break;
            }
            self.last_d.copy_from_slice(&self.step_d);
            self.last_e.copy_from_slice(&self.step_e);
            for (f, &norm) in self.step_d.iter_mut().zip(&self.norm_d) {
                *f = ruiz_factor(norm);
            }
            for (f, &norm) in self.step_e.iter_mut().zip(&self.norm_e) {
                *f = ruiz_factor(norm);
            }
            if self.step_d.iter().chain(&self.step_e).all(|&f| f == 1.0) {
                break;
            }
            // A pass that undoes the last one (powers of two: exactly)
            // returns to the state before it, and from there the passes
            // alternate between two states: the one the last pass reaches is
            // known by parity, so the passes left are skipped, with the same
            // result to the bit (on a serial chain one column's factor flips
            // between ½ and 2, and every solve ran all the passes).
            let undoes = pass > 0
                && (self.step_d.iter().zip(&self.last_d))
                    .chain(self.step_e.iter().zip(&self.last_e))
                    .all(|(s, l)| s * l == 1.0);
            if undoes && (RUIZ_PASSES - pass).is_multiple_of(2) {
                break;
            }
            last_sweep = undoes;
        }
        for (to, from, factor) in [
            (&mut self.q, qp.q(), &self.d),
            (&mut self.l, qp.l(), &self.e),
            (&mut self.u, qp.u(), &self.e),
        ] {
            let pairs = from.as_slice().iter().zip(factor.as_slice());
            for (t, (v, f)) in to.as_mut_slice().iter_mut().zip(pairs) {
                *t = v * f;
            }
        }
    }

    /// `ax = a x` for `a` the equilibrated `Ã` or the problem's own `A`
    /// (their zeros are the same), over the nonzero entries found by
    /// [`equilibrate`](Self::equilibrate): the sums of nalgebra's `gemv`
    /// (column after column) without their zero terms.
    pub(super) fn a_mul(&self, a: &DMatrix<f64>, x: &DVector<f64>, ax: &mut DVector<f64>) {
        let (m, a, ax) = (a.nrows(), a.as_slice(), ax.as_mut_slice());
        ax.fill(0.0);
        for (j, listed) in self.columns.iter().enumerate() {
            let (from, to) = listed.a;
            let xj = x[j];
            for &r in &self.nonzero_a[from..to] {
                ax[r] += a[j * m + r] * xj;
            }
        }
    }

    /// The 2-norms of `Ã`'s rows into `norms`, summed column by column in
    /// the order of nalgebra's `row(r).norm()`, over the nonzero entries
    /// (a zero adds an exact zero).
    pub(super) fn row_norms_into(&self, norms: &mut Vec<f64>) {
        let (m, a) = (self.a.nrows(), self.a.as_slice());
        norms.clear();
        norms.resize(m, 0.0);
        for (j, listed) in self.columns.iter().enumerate() {
            let (from, to) = listed.a;
            for &r in &self.nonzero_a[from..to] {
                let v = a[j * m + r];
                norms[r] += v * v;
            }
        }
        for w in norms.iter_mut() {
            *w = w.sqrt();
        }
    }

    /// How far `x + t·d`, `t ≥ 0`, goes before it reaches a row of `Ã` not in
    /// `active` (`None` when none stops it; a row `d` runs along, to 1e-9 of
    /// the row's and the step's size, is not one), with `Ãx` and `Ãd` left in
    /// the buffers.
    pub(super) fn blocking(
        &self,
        x: &DVector<f64>,
        d: &DVector<f64>,
        active: &[Active],
        ax: &mut DVector<f64>,
        ad: &mut DVector<f64>,
    ) -> Option<f64> {
        self.a_mul(&self.a, x, ax);
        self.a_mul(&self.a, d, ad);
        let d_size = amax(d);
        let mut nearest: Option<f64> = None;
        for r in 0..self.a.nrows() {
            let along = ad[r];
            if along.abs() <= 1e-9 * self.norm_e[r] * d_size || active.iter().any(|c| c.row == r) {
                continue;
            }
            let bound = if along > 0.0 { self.u[r] } else { self.l[r] };
            if bound.is_finite() {
                let t = ((bound - ax[r]) / along).max(0.0);
                nearest = Some(nearest.map_or(t, |s: f64| s.min(t)));
            }
        }
        nearest
    }
}
