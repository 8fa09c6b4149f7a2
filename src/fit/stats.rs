//! Standard errors, correlations, and the free parameters the data cannot tell apart.

use super::points::Cosine;
use super::*;
use crate::util::num::count_f64;

pub(super) type Stats = (
    Vec<Param>,
    Vec<(usize, usize, f64)>,
    Vec<String>,
    Option<f64>,
);

/// Standard errors and correlations from (JᵀJ)⁻¹·s², and what the data cannot determine;
/// with a free gain (`setup.gain`, JᵀJ's last row and column), the gain's standard error.
pub(super) fn statistics(
    a: &[f64],
    pts: &[Point],
    setup: &Setup,
    free: &[usize],
    cost: f64,
    jtj: &DMatrix<f64>,
) -> Stats {
    let mut params: Vec<Param> = a
        .iter()
        .zip(&setup.free)
        .map(|(&v, &f)| Param {
            value: v,
            stderr: None,
            free: f,
        })
        .collect();
    let mut correlations = Vec::new();
    let mut unidentified = Vec::new();
    let gain = setup.gain == Gain::Free;
    let nfree = free.len() + usize::from(gain);
    if nfree == 0 || jtj.nrows() != nfree {
        return (params, correlations, unidentified, None);
    }
    let dof = pts.len().saturating_sub(nfree).max(1);
    let s2 = cost / count_f64(dof);
    // nalgebra's `svd` iterates without a bound, and forever on a matrix that is not
    // finite: the same decomposition (its tolerance, 5 ε) with a bound, and none tried at all
    // on such a matrix, which is singular for this purpose.
    let svd = jtj
        .iter()
        .all(|x| x.is_finite())
        .then(|| {
            jtj.clone()
                .try_svd(false, false, 5.0 * f64::EPSILON, 10_000)
        })
        .flatten();
    let (smax, smin) = svd.map_or((f64::NAN, f64::NAN), |svd| {
        (svd.singular_values.max(), svd.singular_values.min())
    });
    let singular = smin.is_nan() || smin <= smax * 1e-10;
    let inverse = if singular {
        None
    } else {
        jtj.clone().try_inverse()
    };
    let mut gain_stderr = None;
    match inverse {
        Some(inv) => {
            if gain {
                gain_stderr = Some((inv[(nfree - 1, nfree - 1)] * s2).max(0.0).sqrt());
            }
            for (c, &i) in free.iter().enumerate() {
                params[i].stderr = Some((inv[(c, c)] * s2).max(0.0).sqrt());
            }
            for (c1, &i1) in free.iter().enumerate() {
                for (c2, &i2) in free.iter().enumerate().skip(c1 + 1) {
                    let rho = inv[(c1, c2)] / (inv[(c1, c1)] * inv[(c2, c2)]).sqrt();
                    correlations.push((i1, i2, rho));
                    if rho.abs() > 0.999 {
                        unidentified.push(format!(
                            "A{} and A{} are correlated at {rho:.4}: the data determine a combination of them, not each",
                            i1 + 1,
                            i2 + 1
                        ));
                    }
                }
            }
        }
        None if smax.is_nan() => unidentified.push(
            "JᵀJ is not finite: the model or the data overflow, and the free parameters are not determined"
                .to_owned(),
        ),
        None => {
            // The parameters outside the null space are still determined: their standard
            // errors from the pseudo-inverse; the others are named.
            let undetermined = match determined(jtj, s2) {
                Some(se) => {
                    let name = |c: usize| {
                        free.get(c)
                            .map_or_else(|| "the gain".to_owned(), |i| format!("A{}", i + 1))
                    };
                    let mut names = Vec::new();
                    for (c, e) in se.iter().enumerate() {
                        match (free.get(c), e) {
                            (Some(&i), Some(e)) => params[i].stderr = Some(*e),
                            (None, Some(e)) => gain_stderr = Some(*e),
                            (_, None) => names.push(name(c)),
                        }
                    }
                    names.join(", ")
                }
                None => "the free parameters".to_owned(),
            };
            unidentified.push(format!(
                "JᵀJ is singular (condition {:.3e}): {undetermined} are not determined by these \
                 data, only combinations of them",
                smax / smin.max(f64::MIN_POSITIVE)
            ));
        }
    }
    // The gain in what the data cannot determine: say why.
    if singular && gain && gain_stderr.is_none() {
        unidentified.insert(
            0,
            "with --gain free the data measure the model times the gain: the gain and what \
             scales the whole BSDF (a plastic's grey colour and rspec together: only \
             gain·rspec and gain·colour·(1 - rspec) are measured) are not told apart; fix the \
             gain (--gain X, from a beam scan) or one of them (--fix)"
                .to_owned(),
        );
    }
    (params, correlations, unidentified, gain_stderr)
}

/// For a singular JᵀJ: each parameter's standard error where the data determine it (its
/// component along every direction JᵀJ does not see is nil), from the pseudo-inverse (s²:
/// the residual variance); `None` for those they do not.
fn determined(jtj: &DMatrix<f64>, s2: f64) -> Option<Vec<Option<f64>>> {
    let svd = jtj
        .clone()
        .try_svd(true, true, 5.0 * f64::EPSILON, 10_000)?;
    let v = svd.v_t.as_ref()?.transpose();
    let sv = &svd.singular_values;
    let tol = sv.max() * 1e-10;
    let n = jtj.nrows();
    let mut pinv = DMatrix::zeros(n, n);
    let mut null = Vec::new();
    for k in 0..sv.len() {
        let col = v.column(k);
        if sv[k] > tol {
            pinv += (col * col.transpose()) / sv[k];
        } else {
            null.push(col.clone_owned());
        }
    }
    Some(
        (0..n)
            .map(|c| {
                null.iter()
                    .all(|z| z[c].abs() < 1e-6)
                    .then(|| (pinv[(c, c)] * s2).max(0.0).sqrt())
            })
            .collect(),
    )
}

/// The seed's error measure, whatever was minimised, over all and per incidence, with the
/// direct-hemispherical transmittance and reflectance of data and model (`f`, the model at
/// each point; `omega`, each point's solid angle): one pass.
pub(super) fn measures(pts: &[Point], f: &[f64], omega: &[f64]) -> (f64, Vec<Incidence>) {
    let (mut cos_in, mut cos_out) = (Cosine::new(), Cosine::new());
    let mut total = 0.0;
    let mut per_incidence: Vec<Incidence> = Vec::new();
    let mut i = 0;
    for (k, p) in pts.iter().enumerate() {
        let same = |e: &Incidence| e.theta_in == p.theta_in && e.phi_in == p.phi_in;
        // Points come grouped by incidence: the one before's is the first guess.
        i = match per_incidence
            .get(i)
            .filter(|e| same(e))
            .map(|_| i)
            .or_else(|| per_incidence.iter().position(same))
        {
            Some(i) => i,
            None => {
                per_incidence.push(Incidence {
                    theta_in: p.theta_in,
                    phi_in: p.phi_in,
                    points: 0,
                    rms: 0.0,
                    tau_data: 0.0,
                    tau_model: 0.0,
                    rho_data: 0.0,
                    rho_model: 0.0,
                });
                per_incidence.len() - 1
            }
        };
        let r = (p.btdf - f[k]) * cos_in.of(p.theta_in);
        total += r * r;
        let e = &mut per_incidence[i];
        e.points += 1;
        e.rms += r * r;
        let w = cos_out.of(p.theta_out).abs() * omega[k];
        if is_reflection(p) {
            e.rho_data += p.btdf * w;
            e.rho_model += f[k] * w;
        } else {
            e.tau_data += p.btdf * w;
            e.tau_model += f[k] * w;
        }
    }
    let rms = (total / count_f64(pts.len())).sqrt();
    for e in &mut per_incidence {
        let m = count_f64(e.points);
        e.rms = (e.rms / m).sqrt();
    }
    (rms, per_incidence)
}
