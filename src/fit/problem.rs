//! The least-squares problem: the objectives' weights, the model's values and derivatives at
//! every sample (compiled, `trans`'s formula, or interpreted), the normal equations, and the
//! problem as argmin's operator, Jacobian and cost.

use super::points::cosines;
use super::*;

/// What the fit minimises: Σ (w_k·(data_k − model_k))².
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Objective {
    /// The seed's: w = cos θi.
    #[default]
    Seed,
    /// Ngan et al. (2005): w = cos θi·√ω_k, ω_k the solid angle each sample stands for.
    Ngan,
    /// Relative error: w = 1 / max(data, 0.001·the incidence's peak).
    Relative,
    /// What the instrument measures: residuals of the DSF = BSDF·|cos θo|, w = cos θi·|cos θo|
    /// (no noise blown up near grazing by the division that makes a BSDF of a signal).
    Dsf,
}

impl Objective {
    /// The objective `--objective NAME` names (`seed`, `ngan`, `relative`).
    pub fn parse(s: &str) -> Option<Objective> {
        match s {
            "seed" => Some(Objective::Seed),
            "ngan" => Some(Objective::Ngan),
            "relative" => Some(Objective::Relative),
            "dsf" => Some(Objective::Dsf),
            _ => None,
        }
    }

    /// Its name, as `--objective` and the reports spell it.
    pub fn name(self) -> &'static str {
        match self {
            Objective::Seed => "seed",
            Objective::Ngan => "ngan",
            Objective::Relative => "relative",
            Objective::Dsf => "dsf",
        }
    }

    /// The formula, for reports.
    pub fn formula(self) -> &'static str {
        match self {
            Objective::Seed => "sum of ((data - model) cos theta_in)^2",
            Objective::Ngan => {
                "sum of omega_k ((data - model) cos theta_in)^2, omega_k the solid angle of sample k (Ngan et al. 2005)"
            }
            Objective::Relative => {
                "sum of ((data - model) / max(data, 0.001 peak of its incidence))^2"
            }
            Objective::Dsf => {
                "sum of ((DSF_data - DSF_model) cos theta_in)^2, DSF = BSDF |cos theta_out|"
            }
        }
    }

    /// The weight of each point; `omega`: the points' [`solid_angles`].
    pub fn weights(self, pts: &[Point], omega: &[f64]) -> Vec<f64> {
        let cos_in = cosines(pts.iter().map(|p| p.theta_in));
        match self {
            Objective::Seed => cos_in,
            Objective::Ngan => cos_in
                .iter()
                .zip(omega)
                .map(|(c, w)| c * w.sqrt())
                .collect(),
            Objective::Dsf => cos_in
                .iter()
                .zip(cosines(pts.iter().map(|p| p.theta_out)))
                .map(|(c, o)| c * o.abs())
                .collect(),
            Objective::Relative => {
                let mut peak: Vec<(f64, f64, f64)> = Vec::new();
                for p in pts {
                    match peak
                        .iter_mut()
                        .find(|e| e.0 == p.theta_in && e.1 == p.phi_in)
                    {
                        Some(e) => e.2 = e.2.max(p.btdf),
                        None => peak.push((p.theta_in, p.phi_in, p.btdf)),
                    }
                }
                pts.iter()
                    .map(|p| {
                        let top = peak
                            .iter()
                            .find(|e| e.0 == p.theta_in && e.1 == p.phi_in)
                            .map_or(1.0, |e| e.2);
                        1.0 / p.btdf.max(1e-3 * top).max(f64::MIN_POSITIVE)
                    })
                    .collect()
            }
        }
    }
}

/// The calibration factor between the data and the model: measured = gain × the model's
/// BSDF (a raw scan normalised by an unknown beam flux).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Gain {
    /// Known (1 for calibrated data).
    Fixed(f64),
    /// Fitted: the last of the free parameters.
    #[default]
    Free,
}

impl Gain {
    /// The gain `--gain` names: `free` or a positive number.
    pub fn parse(s: &str) -> Option<Gain> {
        if s == "free" {
            return Some(Gain::Free);
        }
        s.parse::<f64>()
            .ok()
            .filter(|g| g.is_finite() && *g > 0.0)
            .map(Gain::Fixed)
    }
}

/// How a fit evaluates the model: values at every sample and their derivatives in the reals.
pub(super) enum Evaluator<'m> {
    /// A built-in's own formula and its derivatives.
    Builtin(Builtin),
    /// An anisotropic material's formula, with the u direction at each sample.
    Aniso(AnisoKind, Vec<[f64; 3]>),
    /// Interpreted, derivatives by central differences (a model the JIT or the forward-mode
    /// differentiation cannot take).
    Interp(&'m mut CalModel),
    /// Compiled over the staged samples, with exact derivatives.
    Compiled(Box<Staged>),
}

/// The least-squares problem at a point, as the solver uses it: the cost Σ r_k² of the
/// residuals r_k = w_k·(data_k − model_k), and the normal equations of its linearisation,
/// JᵀJ and Jᵀr (J = ∂r/∂x in the free parameters; empty when not computed).
#[derive(Debug, Clone)]
pub struct NormalEquations {
    /// Σ r_k².
    pub cost: f64,
    /// JᵀJ (n×n in the n free parameters).
    pub jtj: DMatrix<f64>,
    /// Jᵀr.
    pub jtr: DVector<f64>,
}

impl NormalEquations {
    pub(super) fn has_jacobian(&self) -> bool {
        self.jtj.nrows() > 0
    }

    /// The sums over one block of samples: `data`, `weights`, the model's values `f` and its
    /// derivatives in the free parameters `df` (one column each; none: no Jacobian). One
    /// pass over the samples, each sum taken in sample order.
    pub(super) fn block(
        data: &[f64],
        weights: &[f64],
        f: &[f64],
        df: &[&[f64]],
    ) -> NormalEquations {
        match df.len() {
            0 => NormalEquations::block_of::<0>(data, weights, f, df),
            1 => NormalEquations::block_of::<1>(data, weights, f, df),
            2 => NormalEquations::block_of::<2>(data, weights, f, df),
            3 => NormalEquations::block_of::<3>(data, weights, f, df),
            4 => NormalEquations::block_of::<4>(data, weights, f, df),
            _ => NormalEquations::block_any(data, weights, f, df),
        }
    }

    /// [`NormalEquations::block`] for `K` free parameters (the loops over them unrolled).
    pub(super) fn block_of<const K: usize>(
        data: &[f64],
        weights: &[f64],
        f: &[f64],
        df: &[&[f64]],
    ) -> NormalEquations {
        let n = f.len();
        let (data, weights) = (&data[..n], &weights[..n]);
        let cols: [&[f64]; K] = std::array::from_fn(|c| &df[c][..n]);
        let mut cost = 0.0;
        let mut jtr = [0.0; K];
        let mut jtj = [[0.0; K]; K];
        for k in 0..n {
            let w = weights[k];
            let r = w * (data[k] - f[k]);
            cost += r * r;
            // ∂r/∂A = −w·∂f/∂A.
            let j: [f64; K] = std::array::from_fn(|c| -w * cols[c][k]);
            for c1 in 0..K {
                jtr[c1] += j[c1] * r;
                for c2 in 0..=c1 {
                    jtj[c1][c2] += j[c1] * j[c2];
                }
            }
        }
        NormalEquations {
            cost,
            jtj: DMatrix::from_fn(K, K, |a, b| if b <= a { jtj[a][b] } else { 0.0 }),
            jtr: DVector::from_row_slice(&jtr),
        }
    }

    /// [`NormalEquations::block`] for any number of free parameters: the same sums, in the same order.
    pub(super) fn block_any(
        data: &[f64],
        weights: &[f64],
        f: &[f64],
        df: &[&[f64]],
    ) -> NormalEquations {
        let n = f.len();
        let nf = df.len();
        let mut cost = 0.0;
        let mut jtr = DVector::zeros(nf);
        let mut jtj = DMatrix::zeros(nf, nf);
        let mut j = vec![0.0; nf];
        for k in 0..n {
            let w = weights[k];
            let r = w * (data[k] - f[k]);
            cost += r * r;
            for (c, d) in df.iter().enumerate() {
                j[c] = -w * d[k];
            }
            for c1 in 0..nf {
                jtr[c1] += j[c1] * r;
                for c2 in 0..=c1 {
                    jtj[(c1, c2)] += j[c1] * j[c2];
                }
            }
        }
        NormalEquations { cost, jtj, jtr }
    }

    /// The sums of blocks, in their order (JᵀJ made symmetric).
    pub(super) fn sum(
        parts: impl IntoIterator<Item = NormalEquations>,
        nf: usize,
    ) -> NormalEquations {
        let mut total = NormalEquations {
            cost: 0.0,
            jtj: DMatrix::zeros(nf, nf),
            jtr: DVector::zeros(nf),
        };
        for p in parts {
            total.cost += p.cost;
            if p.jtj.nrows() == nf {
                total.jtj += p.jtj;
                total.jtr += p.jtr;
            }
        }
        for c1 in 0..nf {
            for c2 in 0..c1 {
                total.jtj[(c2, c1)] = total.jtj[(c1, c2)];
            }
        }
        total
    }

    /// The sums over every sample, a [`BLOCK_SAMPLES`] at a time (as the compiled engine takes them).
    pub(super) fn of(
        data: &[f64],
        weights: &[f64],
        f: &[f64],
        df: &DMatrix<f64>,
    ) -> NormalEquations {
        let n = f.len();
        let nf = if df.nrows() == n { df.ncols() } else { 0 };
        let cols: Vec<&[f64]> = (0..nf)
            .map(|c| &df.as_slice()[c * n..(c + 1) * n])
            .collect();
        let parts = (0..n.div_ceil(BLOCK_SAMPLES)).map(|b| {
            let r = b * BLOCK_SAMPLES..((b + 1) * BLOCK_SAMPLES).min(n);
            let d: Vec<&[f64]> = cols.iter().map(|c| &c[r.clone()]).collect();
            NormalEquations::block(&data[r.clone()], &weights[r.clone()], &f[r.clone()], &d)
        });
        let mut total = NormalEquations::sum(parts, nf);
        if nf == 0 {
            total.jtj = DMatrix::zeros(0, 0);
            total.jtr = DVector::zeros(0);
        }
        total
    }
}

/// A point of the free parameters, the sums there and the model's values there.
pub(super) type Evaluated = (Vec<f64>, NormalEquations, DVector<f64>);

/// Whether a type (`ptype`) that takes `want` reals was given `got`.
fn reals_count(ptype: &str, want: usize, got: usize) -> Result<(), Fatal> {
    if want == got {
        Ok(())
    } else {
        Err(Fatal::runtime(format!(
            "{ptype} takes {want} real arguments, not {got}"
        )))
    }
}

/// The least-squares problem argmin sees, in the free parameters: the residuals
/// w_k·(data_k − model_k), through their cost and normal equations ([`NormalEquations`]).
pub struct Problem<'m> {
    pub(super) engine: RefCell<Evaluator<'m>>,
    pub(super) geometry: Vec<Geometry>,
    pub(super) data: DVector<f64>,
    pub(super) weights: DVector<f64>,
    /// All reals; the free ones are replaced by the parameter vector.
    pub(super) template: Vec<f64>,
    pub(super) free: Vec<usize>,
    /// The reals the engines differentiate in: the free ones, then their followers.
    pub(super) derived: Vec<usize>,
    /// For each of `derived`, the free parameter (its column) it moves with.
    pub(super) column: Vec<usize>,
    /// (follower, leader): reals that take another's value.
    pub(super) tied: Vec<(usize, usize)>,
    /// The calibration factor; a free one is the parameter after the free reals.
    pub(super) gain: Gain,
    pub(super) lower: Vec<f64>,
    pub(super) upper: Vec<f64>,
    /// The last point evaluated, its sums and the model's values there (the solver asks for
    /// the cost, then the rest; the fit ends where it last evaluated, as a rule).
    pub(super) last: RefCell<Option<Evaluated>>,
    pub(super) evaluations: Cell<usize>,
}

impl std::fmt::Debug for Problem<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Problem")
            .field("samples", &self.geometry.len())
            .field("free", &self.free)
            .finish_non_exhaustive()
    }
}

pub(super) fn error(e: impl std::fmt::Display) -> argmin::core::Error {
    argmin::core::Error::msg(e.to_string())
}

impl Problem<'_> {
    /// The reals for a vector of free values, clamped into their bounds (followers take
    /// their leader's value).
    pub(super) fn reals(&self, x: &[f64]) -> Vec<f64> {
        let mut a = self.template.clone();
        for (k, &i) in self.free.iter().enumerate() {
            a[i] = x[k].clamp(self.lower[i], self.upper[i]);
        }
        self.follow(&mut a);
        a
    }

    /// The followers of `a` set to their leaders' values.
    fn follow(&self, a: &mut [f64]) {
        for &(f, l) in &self.tied {
            a[f] = a[l];
        }
    }

    /// Whether some derivative is taken in a follower (then the engines' sums are made in
    /// [`Problem::derived`] and contracted).
    fn ties(&self) -> bool {
        self.derived.len() != self.free.len()
    }

    /// The gain at the parameters `x`.
    pub(super) fn gain_at(&self, x: &[f64]) -> f64 {
        match self.gain {
            Gain::Fixed(g) => g,
            Gain::Free => x.get(self.free.len()).copied().unwrap_or(1.0),
        }
    }

    /// Normal equations in the reals `derived` (and a free gain, last) made those of the
    /// free parameters: a free parameter's column of the Jacobian is the sum of its reals'
    /// (J' = J·T, so J'ᵀJ' = Tᵀ·JᵀJ·T and J'ᵀr = Tᵀ·Jᵀr).
    pub(super) fn contract(&self, ne: NormalEquations) -> NormalEquations {
        if !self.ties() || !ne.has_jacobian() {
            return ne;
        }
        let gain = usize::from(self.gain == Gain::Free);
        let nf = self.free.len() + gain;
        // The gain's column, after the derived reals, goes to the last free parameter.
        let column: Vec<usize> = self
            .column
            .iter()
            .copied()
            .chain((gain == 1).then_some(nf - 1))
            .collect();
        let (mut jtj, mut jtr) = (DMatrix::zeros(nf, nf), DVector::zeros(nf));
        for (a, &ca) in column.iter().enumerate() {
            jtr[ca] += ne.jtr[a];
            for (b, &cb) in column.iter().enumerate() {
                jtj[(ca, cb)] += ne.jtj[(a, b)];
            }
        }
        NormalEquations {
            cost: ne.cost,
            jtj,
            jtr,
        }
    }

    /// The model at every sample and its derivatives in the free reals (rows: samples).
    /// `jacobian: false` asks for the values only: the interpreted engine then skips its
    /// central differences (the others get derivatives at little cost and return them).
    pub(super) fn model(
        &self,
        a: &[f64],
        jacobian: bool,
    ) -> Result<(DVector<f64>, DMatrix<f64>), Fatal> {
        self.evaluations.set(self.evaluations.get() + 1);
        let n = self.geometry.len();
        let mut f = DVector::zeros(n);
        let interp = matches!(&*self.engine.borrow(), Evaluator::Interp(_));
        let rows = if interp && !jacobian { 0 } else { n };
        let mut j = DMatrix::zeros(rows, self.free.len());
        match &mut *self.engine.borrow_mut() {
            Evaluator::Builtin(b) => {
                reals_count(b.rad_type(), b.nreals(), a.len())?;
                for (k, g) in self.geometry.iter().enumerate() {
                    let v = b.bsdf(a, g);
                    f[k] = (v[0] + v[1] + v[2]) / 3.0;
                    let grad = b.gradient_of_reals(a, g);
                    for (&i, &c) in self.derived.iter().zip(&self.column) {
                        j[(k, c)] += grad[i];
                    }
                }
            }
            Evaluator::Aniso(kind, u) => {
                reals_count(kind.name(), kind.nreals(), a.len())?;
                for (k, (g, &u)) in self.geometry.iter().zip(u.iter()).enumerate() {
                    let v = aniso_bsdf(*kind, a, g, u);
                    f[k] = (v[0] + v[1] + v[2]) / 3.0;
                    let grad = aniso_gradient(*kind, a, g, u);
                    for (&i, &c) in self.derived.iter().zip(&self.column) {
                        j[(k, c)] += grad[i];
                    }
                }
            }
            Evaluator::Interp(m) => {
                let mut eval = |a: &[f64], out: &mut DVector<f64>| -> Result<(), Fatal> {
                    m.set_reals(a);
                    for (k, g) in self.geometry.iter().enumerate() {
                        let v = m.bsdf(g)?;
                        out[k] = (v[0] + v[1] + v[2]) / 3.0;
                    }
                    Ok(())
                };
                eval(a, &mut f)?;
                let (mut fu, mut fd) = (DVector::zeros(n), DVector::zeros(n));
                for (c, &i) in self.free.iter().enumerate().filter(|_| jacobian) {
                    let h = 1e-6 * a[i].abs().max(1e-3);
                    let (mut up, mut dn) = (a.to_vec(), a.to_vec());
                    up[i] = (a[i] + h).min(self.upper[i]);
                    dn[i] = (a[i] - h).max(self.lower[i]);
                    // The followers move with their leader: the derivative is the total one.
                    self.follow(&mut up);
                    self.follow(&mut dn);
                    eval(&up, &mut fu)?;
                    eval(&dn, &mut fd)?;
                    j.set_column(c, &((&fu - &fd) / (up[i] - dn[i])));
                }
            }
            Evaluator::Compiled(s) => {
                // The Jacobian's storage is column-major: one column per derived real,
                // added into its free parameter's.
                let mut jd = DMatrix::zeros(n, self.derived.len());
                let mut cols: Vec<&mut [f64]> = jd.as_mut_slice().chunks_mut(n.max(1)).collect();
                s.evaluate_into(a, &self.derived, f.as_mut_slice(), &mut cols)?;
                if self.ties() {
                    for (d, &c) in self.column.iter().enumerate() {
                        for k in 0..n {
                            j[(k, c)] += jd[(k, d)];
                        }
                    }
                } else {
                    j = jd;
                }
            }
        }
        Ok((f, j))
    }

    /// The cost and normal equations at `x` (cached for the last `x`); `jacobian: false`
    /// lets the interpreted engine skip its derivatives (the others compute them anyway).
    pub(super) fn normal(&self, x: &[f64], jacobian: bool) -> Result<NormalEquations, Fatal> {
        if let Some((at, ne, _)) = &*self.last.borrow()
            && at == x
            && (ne.has_jacobian() || !jacobian || self.free.is_empty())
        {
            return Ok(ne.clone());
        }
        let a = self.reals(x);
        if self.gain != Gain::Fixed(1.0) {
            let (ne, f) = self.gained(x, &a, jacobian)?;
            *self.last.borrow_mut() = Some((x.to_vec(), ne.clone(), f));
            return Ok(ne);
        }
        let (data, weights) = (self.data.as_slice(), self.weights.as_slice());
        let compiled = match &mut *self.engine.borrow_mut() {
            Evaluator::Compiled(s) => {
                self.evaluations.set(self.evaluations.get() + 1);
                let nf = self.derived.len();
                // The last evaluation's column takes this one's values (it is replaced).
                let mut values = self
                    .last
                    .borrow_mut()
                    .take()
                    .map(|l| l.2)
                    .filter(|f| f.len() == data.len())
                    .unwrap_or_else(|| DVector::zeros(data.len()));
                let sums =
                    match s.fold_sums(&a, &self.derived, data, weights, values.as_mut_slice())? {
                        Some(sums) => vec![NormalEquations {
                            cost: sums.cost,
                            jtj: DMatrix::from_row_slice(nf, nf, &sums.jtj),
                            jtr: DVector::from_vec(sums.jtr),
                        }],
                        None => {
                            let parts = s.fold_blocks(&a, &self.derived, &|r, f, df| {
                                let d: Vec<&[f64]> = df.iter().map(|c| &c[..]).collect();
                                (
                                    NormalEquations::block(&data[r.clone()], &weights[r], f, &d),
                                    f.to_vec(),
                                )
                            })?;
                            let mut sums = Vec::with_capacity(parts.len());
                            let mut k = 0;
                            for (ne, f) in parts {
                                sums.push(ne);
                                values.as_mut_slice()[k..k + f.len()].copy_from_slice(&f);
                                k += f.len();
                            }
                            sums
                        }
                    };
                Some((self.contract(NormalEquations::sum(sums, nf)), values))
            }
            _ => None,
        };
        let (ne, f) = match compiled {
            Some(done) => done,
            // The other engines give whole columns.
            None => {
                let (f, j) = self.model(&a, jacobian)?;
                (NormalEquations::of(data, weights, f.as_slice(), &j), f)
            }
        };
        *self.last.borrow_mut() = Some((x.to_vec(), ne.clone(), f));
        Ok(ne)
    }

    /// [`Problem::normal`] with a gain other than 1: the model's values g·f, the Jacobian
    /// g·∂f/∂A and, for a free gain, a last column f.
    fn gained(
        &self,
        x: &[f64],
        a: &[f64],
        jacobian: bool,
    ) -> Result<(NormalEquations, DVector<f64>), Fatal> {
        let g = self.gain_at(x);
        let free_gain = self.gain == Gain::Free;
        let (data, weights) = (self.data.as_slice(), self.weights.as_slice());
        // `jac`: whether the Jacobian is formed (then a free gain has its column).
        let block = |r: std::ops::Range<usize>, f: &[f64], df: &[&[f64]], jac: bool| {
            let gf: Vec<f64> = f.iter().map(|v| g * v).collect();
            let mut cols: Vec<Vec<f64>> = df
                .iter()
                .map(|c| c.iter().map(|d| g * d).collect())
                .collect();
            if free_gain && jac {
                cols.push(f.to_vec());
            }
            let d: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
            (
                NormalEquations::block(&data[r.clone()], &weights[r], &gf, &d),
                gf,
            )
        };
        let compiled = match &mut *self.engine.borrow_mut() {
            Evaluator::Compiled(s) => {
                self.evaluations.set(self.evaluations.get() + 1);
                Some(s.fold_blocks(a, &self.derived, &|r, f, df| {
                    let d: Vec<&[f64]> = df.iter().map(|c| &c[..]).collect();
                    block(r, f, &d, true)
                })?)
            }
            _ => None,
        };
        if let Some(parts) = compiled {
            let nd = self.derived.len() + usize::from(free_gain);
            let mut values = Vec::with_capacity(data.len());
            let mut sums = Vec::with_capacity(parts.len());
            for (ne, gf) in parts {
                sums.push(ne);
                values.extend(gf);
            }
            let ne = self.contract(NormalEquations::sum(sums, nd));
            return Ok((ne, DVector::from_vec(values)));
        }
        let (f, j) = self.model(a, jacobian)?;
        let n = f.len();
        // The interpreted engine forms no Jacobian when none is asked for.
        let jac = j.nrows() == n;
        let cols: Vec<Vec<f64>> = if jac {
            j.column_iter()
                .map(|c| c.iter().copied().collect())
                .collect()
        } else {
            Vec::new()
        };
        let d: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
        let mut parts = Vec::new();
        let mut values = Vec::with_capacity(n);
        for b in 0..n.div_ceil(BLOCK_SAMPLES) {
            let r = b * BLOCK_SAMPLES..((b + 1) * BLOCK_SAMPLES).min(n);
            let df: Vec<&[f64]> = d.iter().map(|c| &c[r.clone()]).collect();
            let (ne, gf) = block(r.clone(), &f.as_slice()[r], &df, jac);
            parts.push(ne);
            values.extend(gf);
        }
        let nf = if jac {
            self.free.len() + usize::from(free_gain)
        } else {
            0
        };
        let mut ne = NormalEquations::sum(parts, nf);
        if nf == 0 {
            ne.jtj = DMatrix::zeros(0, 0);
            ne.jtr = DVector::zeros(0);
        }
        Ok((ne, DVector::from_vec(values)))
    }

    /// [`Problem::normal`] and the model's values at `x`.
    pub(super) fn at(
        &self,
        x: &[f64],
        jacobian: bool,
    ) -> Result<(NormalEquations, DVector<f64>), Fatal> {
        let ne = self.normal(x, jacobian)?;
        let f = self.last.borrow().as_ref().map(|l| l.2.clone());
        Ok((ne, f.unwrap_or_default()))
    }

    /// The cost at `x` from the model's values alone (for searches that need no derivatives).
    pub(super) fn cost(&self, x: &[f64]) -> Result<f64, Fatal> {
        if let Some((at, ne, _)) = &*self.last.borrow()
            && at == x
        {
            return Ok(ne.cost);
        }
        let a = self.reals(x);
        let values = match &mut *self.engine.borrow_mut() {
            Evaluator::Compiled(s) => {
                self.evaluations.set(self.evaluations.get() + 1);
                Some(s.values(&a)?)
            }
            _ => None,
        };
        let f = match values {
            Some(v) => DVector::from_vec(v),
            None => self.model(&a, false)?.0,
        } * self.gain_at(x);
        Ok((&self.data - f).component_mul(&self.weights).norm_squared())
    }
}

/// The problem as argmin's executors take it (they own what they run).
pub(super) struct Ls<'p, 'm>(pub(super) &'p Problem<'m>);

impl argmin::core::Operator for Ls<'_, '_> {
    type Param = Vec<f64>;
    type Output = NormalEquations;

    fn apply(&self, x: &Vec<f64>) -> Result<NormalEquations, argmin::core::Error> {
        self.0.normal(x, false).map_err(error)
    }
}

impl argmin::core::Jacobian for Ls<'_, '_> {
    type Param = Vec<f64>;
    type Jacobian = NormalEquations;

    fn jacobian(&self, x: &Vec<f64>) -> Result<NormalEquations, argmin::core::Error> {
        self.0.normal(x, true).map_err(error)
    }
}

impl argmin::core::CostFunction for Ls<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, x: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        self.0.cost(x).map_err(error)
    }
}
