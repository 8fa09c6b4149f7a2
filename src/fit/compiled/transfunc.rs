//! m_brdf.c's arithmetic (transfunc's, plasfunc's and metfunc's) over a compiled function's
//! outputs: the grey BSDF a material renders from the function's value and error flag, per
//! case (which side is lit, whether the lobe is on), its derivatives in the real arguments,
//! and the least-squares moments of a block of samples from which
//! [`super::Staged::fold_sums`] forms JᵀJ and Jᵀr.

use crate::material::{FTINY, FuncKind, Split};

/// Each sample's case in m_brdf.c's transfunc arithmetic: none of the two sides (NONE), or
/// the side (REFLECTED or not) and whether the lobe is on (ACTIVE).
const ACTIVE: u8 = 1;
const REFLECTED: u8 = 2;
pub(super) const NONE: u8 = 4;
/// How many cases (the index of a case is its value).
const CASES: usize = 5;

/// The material's factors at its reals (plasfunc and metfunc: no transmission).
pub(super) struct Transfunc {
    kind: FuncKind,
    /// The colour, and its mean.
    colour: [f64; 3],
    grey: f64,
    /// The reflected lobe's multiplier: ρs, or for metfunc grey·ρs (the lobe coloured).
    rlobe: f64,
    rspec: f64,
    trans: f64,
    tspec: f64,
    tau: f64,
    tau_s: f64,
    tau_d: f64,
    /// τd/π, the diffuse transmission.
    td_pi: f64,
    rho_d: f64,
}

/// One real's ∂BSDF/∂A: a + b·v (v the lobe, 0 where it is off) in transmission (ta, tb)
/// and in reflection (ra, rb), and which compiled derivative of the function it has, if any
/// (times the lobe's multiplier where the lobe is on).
#[derive(Clone, Copy)]
pub(super) struct Coef {
    ta: f64,
    tb: f64,
    ra: f64,
    rb: f64,
    dv: Option<usize>,
}

impl Transfunc {
    pub(super) fn new(kind: FuncKind, reals: &[f64]) -> Transfunc {
        let real = |k: usize| reals.get(k).copied().unwrap_or(0.0);
        let colour = [real(0), real(1), real(2)];
        let grey = (colour[0] + colour[1] + colour[2]) / 3.0;
        let split = Split::of(kind, reals);
        let (trans, tspec) = if kind.transmits() {
            (real(4), real(5))
        } else {
            (0.0, 0.0)
        };
        Transfunc {
            kind,
            colour,
            grey,
            rlobe: if kind == FuncKind::Metfunc {
                grey * split.rspec
            } else {
                split.rspec
            },
            rspec: split.rspec,
            trans,
            tspec,
            tau: split.tau,
            tau_s: split.tau_s,
            tau_d: split.tau_d,
            td_pi: split.tau_d / std::f64::consts::PI,
            rho_d: split.rho_d,
        }
    }

    /// The coefficients of the reals `wanted` (0-based); `derivs`: the reals whose
    /// derivative of the function is compiled, in output order.
    pub(super) fn coefficients(&self, derivs: &[usize], wanted: &[usize]) -> Vec<Coef> {
        let pi = std::f64::consts::PI;
        let Transfunc {
            grey,
            rspec,
            trans,
            tspec,
            tau,
            tau_s,
            tau_d,
            rho_d,
            ..
        } = *self;
        // plasfunc's and metfunc's reals past A4 are the model's own.
        let transmits = self.kind.transmits();
        let metal = self.kind == FuncKind::Metfunc;
        wanted
            .iter()
            .map(|&j| {
                let (ta, tb) = match j {
                    0..=2 => (tau_d / pi / 3.0, tau_s / 3.0),
                    3 => (-grey * trans * (1.0 - tspec) / pi, -grey * trans * tspec),
                    4 if transmits => (
                        grey * (1.0 - rspec) * (1.0 - tspec) / pi,
                        grey * (1.0 - rspec) * tspec,
                    ),
                    5 if transmits => (-grey * tau / pi, grey * tau),
                    _ => (0.0, 0.0),
                };
                let (ra, rb) = match j {
                    0..=2 if metal => (rho_d / pi / 3.0, rspec / 3.0),
                    0..=2 => (rho_d / pi / 3.0, 0.0),
                    3 if metal => (grey * (trans - 1.0) / pi, grey),
                    3 => (grey * (trans - 1.0) / pi, 1.0),
                    4 if transmits => (-grey * (1.0 - rspec) / pi, 0.0),
                    _ => (0.0, 0.0),
                };
                let dv = derivs.iter().position(|&x| x == j);
                Coef { ta, tb, ra, rb, dv }
            })
            .collect()
    }

    /// By case: a, b and the multiplier of the function's derivative (0 where the lobe is
    /// off, and everything 0 where neither side is lit).
    fn table(&self, c: &Coef) -> [(f64, f64, f64); CASES] {
        let mut table = [(0.0, 0.0, 0.0); CASES];
        table[0] = (c.ta, c.tb, 0.0);
        table[usize::from(ACTIVE)] = (c.ta, c.tb, self.grey * self.tau_s);
        table[usize::from(REFLECTED)] = (c.ra, c.rb, 0.0);
        table[usize::from(REFLECTED | ACTIVE)] = (c.ra, c.rb, self.rlobe);
        table
    }

    /// Whether every sample (their cosines `cos_light`) is lit from the far side, and
    /// transmits: then each sample's BSDF is [`Transfunc::transmitted`].
    fn transmission_only(&self, cos_light: &[f64]) -> bool {
        self.transmits_behind(lit_behind(cos_light))
    }

    /// [`Transfunc::transmission_only`] for samples of which it is known whether all are
    /// lit from the far side (`behind`, as [`lit_behind`] finds it).
    pub(super) fn transmits_behind(&self, behind: bool) -> bool {
        self.tau > FTINY && behind
    }

    /// A transmission sample's grey BSDF from the function's value `v` and error flag
    /// `errno`, whether the lobe is on, and the lobe (`v` where it is on, else 0): the
    /// general arithmetic of [`Transfunc::lobes`] for that case, without branches.
    #[inline(always)]
    fn transmitted(&self, v: f64, errno: f64) -> (f64, bool, f64) {
        let [r0, r1, r2] = self.colour;
        let on = (self.tau_s > FTINY) & (errno == 0.0) & (v > FTINY);
        let vk = if on { v } else { 0.0 };
        let d = self.td_pi + self.tau_s * vk;
        ((r0 * d + r1 * d + r2 * d) / 3.0, on, vk)
    }

    /// The grey BSDF at each sample (`values`), from the function's values `v` and error
    /// flags `errno`, with each sample's case and lobe (the function's value where the lobe
    /// is on, else 0).
    pub(super) fn lobes(
        &self,
        cos_light: &[f64],
        (v, errno): (&[f64], &[f64]),
        values: &mut [f64],
        case: &mut [u8],
        lobe: &mut [f64],
    ) {
        let n = cos_light.len();
        let (v, errno, values) = (&v[..n], &errno[..n], &mut values[..n]);
        let (case, lobe) = (&mut case[..n], &mut lobe[..n]);
        let pi = std::f64::consts::PI;
        let [r0, r1, r2] = self.colour;
        let Transfunc {
            rspec,
            tau,
            tau_s,
            rho_d,
            ..
        } = *self;
        let td_pi = self.td_pi;
        let metal = self.kind == FuncKind::Metfunc;
        if self.transmission_only(cos_light) {
            for k in 0..n {
                let (value, on, vk) = self.transmitted(v[k], errno[k]);
                values[k] = value;
                lobe[k] = vk;
                case[k] = u8::from(on);
            }
            return;
        }
        for k in 0..n {
            let c = cos_light[k];
            case[k] = NONE;
            lobe[k] = 0.0;
            values[k] = if c.abs() <= FTINY {
                0.0
            } else if c > 0.0 {
                // Reflection: C·(1−τ−ρs)/π + ρs·v, the lobe not coloured.
                if tau >= 1.0 - FTINY {
                    0.0
                } else {
                    let active = rspec > FTINY && errno[k] == 0.0 && v[k] > FTINY;
                    let spec = if active { rspec * v[k] } else { 0.0 };
                    case[k] = REFLECTED | u8::from(active);
                    lobe[k] = if active { v[k] } else { 0.0 };
                    if metal {
                        // metfunc: C·((1−ρs)/π + ρs·v), as CalModel::bsdf.
                        let d = rho_d / pi + spec;
                        (r0 * d + r1 * d + r2 * d) / 3.0
                    } else {
                        ((r0 * rho_d / pi + spec)
                            + (r1 * rho_d / pi + spec)
                            + (r2 * rho_d / pi + spec))
                            / 3.0
                    }
                }
            } else if tau <= FTINY {
                0.0
            } else {
                let active = tau_s > FTINY && errno[k] == 0.0 && v[k] > FTINY;
                let vk = if active { v[k] } else { 0.0 };
                case[k] = u8::from(active);
                lobe[k] = vk;
                let d = td_pi + tau_s * vk;
                // As CalModel::bsdf: per channel, then their mean.
                (r0 * d + r1 * d + r2 * d) / 3.0
            };
        }
    }
}

/// Whether every sample (their cosines `cos_light`) is lit from the viewer's far side.
pub(super) fn lit_behind(cos_light: &[f64]) -> bool {
    cos_light.iter().all(|&c| c < -FTINY)
}

/// m_brdf.c's transfunc arithmetic over the compiled outputs `outs` (the function's value,
/// the derivatives in the reals `derivs`, the error flag): the grey BSDF at each sample and
/// its derivatives in the reals `wanted`.
pub(super) fn assemble(
    tf: &Transfunc,
    cos_light: &[f64],
    outs: &[&[f64]],
    derivs: &[usize],
    wanted: &[usize],
    values: &mut [f64],
    jacobian: &mut [&mut [f64]],
) {
    let n = cos_light.len();
    let (mut case, mut lobe) = (vec![NONE; n], vec![0.0; n]);
    let flags = (outs[0], outs[derivs.len() + 1]);
    tf.lobes(cos_light, flags, values, &mut case, &mut lobe);
    for (col, c) in jacobian.iter_mut().zip(tf.coefficients(derivs, wanted)) {
        let table = tf.table(&c);
        let col = &mut col[..n];
        match c.dv.map(|i| &outs[1 + i][..n]) {
            Some(dv) => {
                for (((o, &c), &l), &d) in col.iter_mut().zip(&case).zip(&lobe).zip(dv) {
                    let (a, b, m) = table[usize::from(c & 7).min(4)];
                    let d = if c & ACTIVE != 0 { m * d } else { 0.0 };
                    *o = a + b * l + d;
                }
            }
            None => {
                for ((o, &c), &l) in col.iter_mut().zip(&case).zip(&lobe) {
                    let (a, b, _) = table[usize::from(c & 7).min(4)];
                    *o = a + b * l;
                }
            }
        }
    }
}

/// How many compiled derivatives [`Staged::fold_sums`](super::Staged::fold_sums) takes.
pub const MOMENTS: usize = 4;

/// The least-squares sums of the samples (see [`Staged::fold_sums`](super::Staged::fold_sums)): Σr² of the
/// residuals r = w·(d − BSDF), JᵀJ (row-major, k × k for the k reals asked for) and Jᵀr,
/// J = ∂r/∂A.
#[derive(Debug, Clone, PartialEq)]
pub struct Sums {
    /// Σr², the cost.
    pub cost: f64,
    /// JᵀJ, row-major, k × k.
    pub jtj: Vec<f64>,
    /// Jᵀr, k long.
    pub jtr: Vec<f64>,
}

/// A block's samples for [`Staged::fold_sums`]: the data and weights, the BSDF, each
/// sample's case and lobe ([`Transfunc::lobes`]), the compiled derivatives of the function.
pub(super) struct Block<'a> {
    pub(super) data: &'a [f64],
    pub(super) weights: &'a [f64],
    pub(super) values: &'a [f64],
    pub(super) case: &'a [u8],
    pub(super) lobe: &'a [f64],
    pub(super) dv: &'a [&'a [f64]],
}

/// Adds a run's sums (`m`, `f`) to its case's and clears them.
fn add<const D: usize>(
    moments: &mut [[f64; D]; D],
    first: &mut [f64; D],
    m: &mut [[f64; D]; D],
    f: &mut [f64; D],
) {
    for p in 0..D {
        for q in 0..D {
            moments[p][q] += m[p][q];
        }
        first[p] += f[p];
    }
    *m = [[0.0; D]; D];
    *f = [0.0; D];
}

impl Block<'_> {
    /// The sums, `D` = 2 + the number of compiled derivatives. ∂BSDF/∂A is, in each case,
    /// e·u with u = (1, lobe, the derivatives where the lobe is on) and e the real's
    /// coefficients ([`Transfunc::table`]); so JᵀJ = Σ_case eᵀ·(Σ w²·u·uᵀ)·e and
    /// Jᵀr = −Σ_case e·(Σ w·r·u).
    pub(super) fn moments<const D: usize>(&self) -> Moments {
        let n = self.values.len();
        let mut moments = [[[0.0; D]; D]; CASES];
        let mut first = [[0.0; D]; CASES];
        let mut cost = 0.0;
        let dv: [&[f64]; D] = std::array::from_fn(|i| {
            i.checked_sub(2)
                .and_then(|i| self.dv.get(i))
                .map_or(&[][..], |d| &d[..n])
        });
        // The sums of a run of samples of one case (samples come in runs of a case), added
        // to that case's at the run's end.
        let (mut m, mut f) = ([[0.0; D]; D], [0.0; D]);
        let mut run = usize::from(self.case.first().map_or(0, |c| c & 7)).min(CASES - 1);
        let (data, weights) = (&self.data[..n], &self.weights[..n]);
        let (values, case, lobe) = (&self.values[..n], &self.case[..n], &self.lobe[..n]);
        for k in 0..n {
            let c = usize::from(case[k] & 7).min(CASES - 1);
            if c != run {
                add(&mut moments[run], &mut first[run], &mut m, &mut f);
                run = c;
            }
            let on = case[k] & ACTIVE != 0;
            let r = weights[k] * (data[k] - values[k]);
            cost += r * r;
            accumulate(&mut m, &mut f, weights[k], r, lobe[k], on, &dv, k);
        }
        add(&mut moments[run], &mut first[run], &mut m, &mut f);
        Moments::of(cost, &moments, &first)
    }
}

/// One sample's terms of the sums ([`Block::moments`]): weight `w`, residual `r`, lobe
/// `lobe`, whether it is on, the compiled derivatives `dv` (from the third on) at `k`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn accumulate<const D: usize>(
    m: &mut [[f64; D]; D],
    f: &mut [f64; D],
    w: f64,
    r: f64,
    lobe: f64,
    on: bool,
    dv: &[&[f64]; D],
    k: usize,
) {
    let mut u = [0.0; D];
    u[0] = 1.0;
    u[1] = lobe;
    for i in 2..D {
        u[i] = if on { dv[i][k] } else { 0.0 };
    }
    let (w2, wr) = (w * w, w * r);
    for p in 0..D {
        let wp = w2 * u[p];
        for q in p..D {
            m[p][q] += wp * u[q];
        }
        f[p] += wr * u[p];
    }
}

/// [`Transfunc::lobes`] and [`Block::moments`] in one pass over a block of transmission
/// samples only ([`Transfunc::transmission_only`]): the function's values `v`, error flags
/// `errno` and derivatives `dv`; the BSDF into `values`. The same arithmetic in the same
/// order as the two apart, so the same bits, without the cases and lobes stored between.
pub(super) fn transmission_moments<const D: usize>(
    tf: &Transfunc,
    (v, errno): (&[f64], &[f64]),
    dv: &[&[f64]],
    (data, weights): (&[f64], &[f64]),
    values: &mut [f64],
) -> Moments {
    let n = values.len();
    let mut moments = [[[0.0; D]; D]; CASES];
    let mut first = [[0.0; D]; CASES];
    let mut cost = 0.0;
    let dv: [&[f64]; D] = std::array::from_fn(|i| {
        i.checked_sub(2)
            .and_then(|i| dv.get(i))
            .map_or(&[][..], |d| &d[..n])
    });
    let (mut m, mut f) = ([[0.0; D]; D], [0.0; D]);
    let (v, errno, data, weights) = (&v[..n], &errno[..n], &data[..n], &weights[..n]);
    // The case of a transmission sample is whether its lobe is on (ACTIVE or 0).
    let mut run = v
        .first()
        .map_or(0, |&v0| usize::from(tf.transmitted(v0, errno[0]).1));
    for k in 0..n {
        let (value, on, vk) = tf.transmitted(v[k], errno[k]);
        values[k] = value;
        let c = usize::from(on);
        if c != run {
            add(&mut moments[run], &mut first[run], &mut m, &mut f);
            run = c;
        }
        let r = weights[k] * (data[k] - value);
        cost += r * r;
        accumulate(&mut m, &mut f, weights[k], r, vk, on, &dv, k);
    }
    add(&mut moments[run], &mut first[run], &mut m, &mut f);
    Moments::of(cost, &moments, &first)
}

/// The sums [`Block::moments`] makes, `d` = 2 + the number of compiled derivatives: Σr², and
/// per case Σ w²·u·uᵀ (upper triangle, row-major d × d) and Σ w·r·u.
#[derive(Debug, Clone)]
pub(super) struct Moments {
    d: usize,
    cost: f64,
    m: Vec<f64>,
    f: Vec<f64>,
}

impl Moments {
    fn of<const D: usize>(
        cost: f64,
        moments: &[[[f64; D]; D]; CASES],
        first: &[[f64; D]; CASES],
    ) -> Moments {
        Moments {
            d: D,
            cost,
            m: moments.iter().flatten().flatten().copied().collect(),
            f: first.iter().flatten().copied().collect(),
        }
    }

    pub(super) fn add(&mut self, o: &Moments) {
        self.cost += o.cost;
        for (a, b) in self.m.iter_mut().zip(&o.m) {
            *a += b;
        }
        for (a, b) in self.f.iter_mut().zip(&o.f) {
            *a += b;
        }
    }

    /// JᵀJ and Jᵀr of the reals whose coefficients are `coef`: ∂BSDF/∂A is, in each case,
    /// e·u with e the real's coefficients ([`Transfunc::table`]), so JᵀJ = Σ_case eᵀ·M·e and
    /// Jᵀr = −Σ_case e·F.
    pub(super) fn sums(&self, tf: &Transfunc, coef: &[Coef]) -> Sums {
        let d = self.d;
        let nk = coef.len();
        let (mut jtj, mut jtr) = (vec![0.0; nk * nk], vec![0.0; nk]);
        let tables: Vec<[(f64, f64, f64); CASES]> = coef.iter().map(|c| tf.table(c)).collect();
        // A coefficient 0 takes no part (a moment may overflow where the lobe is huge, and
        // 0·∞ would make JᵀJ NaN where the Jacobian itself is finite).
        let term = |a: f64, b: f64| if a == 0.0 { 0.0 } else { a * b };
        for c in 0..CASES {
            let (m, f) = (
                &self.m[c * d * d..(c + 1) * d * d],
                &self.f[c * d..(c + 1) * d],
            );
            let e: Vec<Vec<f64>> = coef
                .iter()
                .zip(&tables)
                .map(|(cf, t)| {
                    let (a, b, mult) = t[c];
                    let mut e = vec![0.0; d];
                    e[0] = a;
                    e[1] = b;
                    if let Some(i) = cf.dv {
                        e[2 + i] = mult;
                    }
                    e
                })
                .collect();
            for i in 0..nk {
                jtr[i] -= (0..d).map(|p| term(e[i][p], f[p])).sum::<f64>();
                for j in 0..nk {
                    let mut s = 0.0;
                    for p in 0..d {
                        for q in 0..d {
                            let mpq = if p <= q { m[p * d + q] } else { m[q * d + p] };
                            s += term(e[i][p], term(e[j][q], mpq));
                        }
                    }
                    jtj[i * nk + j] += s;
                }
            }
        }
        Sums {
            cost: self.cost,
            jtj,
            jtr,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fused_transmission_moments_are_those_of_lobes_and_moments() {
        let n = 200;
        let x = |k: usize, s: f64| ((crate::util::num::count_f64(k) + 1.0) * s).sin();
        // Lobes off where the value is small or flagged, in runs and alone.
        let v: Vec<f64> = (0..n)
            .map(|k| {
                if k % 7 == 3 {
                    1e-9
                } else {
                    x(k, 0.37).abs() * 5.0
                }
            })
            .collect();
        let errno: Vec<f64> = (0..n)
            .map(|k| if (40..46).contains(&k) { 2.0 } else { 0.0 })
            .collect();
        let d1: Vec<f64> = (0..n).map(|k| x(k, 1.3)).collect();
        let d2: Vec<f64> = (0..n).map(|k| x(k, 2.1) * 1e3).collect();
        let data: Vec<f64> = (0..n).map(|k| x(k, 0.11).abs()).collect();
        let weights: Vec<f64> = (0..n).map(|k| 0.5 + x(k, 0.05).abs()).collect();
        let cos = vec![-0.5; n];
        for reals in [
            [0.9, 0.8, 0.7, 0.03, 0.8, 0.6, 0.2],
            [1.0, 1.0, 1.0, 0.0, 0.5, 0.0, 0.2],
        ] {
            let tf = Transfunc::new(FuncKind::Transfunc, &reals);
            assert!(tf.transmission_only(&cos));
            let dv: [&[f64]; 2] = [&d1, &d2];
            let mut fused = vec![0.0; n];
            let a =
                transmission_moments::<4>(&tf, (&v, &errno), &dv, (&data, &weights), &mut fused);
            let (mut values, mut case, mut lobe) = (vec![0.0; n], vec![NONE; n], vec![0.0; n]);
            tf.lobes(&cos, (&v, &errno), &mut values, &mut case, &mut lobe);
            let block = Block {
                data: &data,
                weights: &weights,
                values: &values,
                case: &case,
                lobe: &lobe,
                dv: &dv,
            };
            let b = block.moments::<4>();
            let bits = |m: &Moments| {
                let mut all = vec![m.cost.to_bits()];
                all.extend(m.m.iter().chain(&m.f).map(|x| x.to_bits()));
                all
            };
            assert_eq!(bits(&a), bits(&b), "{reals:?}");
            assert_eq!(
                fused.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                values.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
            );
            // Runs of both cases (the lobe on and off), or with tspec 0 the lobe off everywhere.
            let on = case.iter().filter(|&&c| c == ACTIVE).count();
            assert!(if reals[5] == 0.0 {
                on == 0
            } else {
                on > 0 && on < n
            });
        }
    }
}
