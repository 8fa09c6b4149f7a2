//! What a fit checks of its data and model before and after: enough positive data for the
//! free parameters, the model's error flags at its reals, negative samples.

use super::*;

/// What the error flags say of the model at its fitted reals: how many of the samples at
/// which transfunc evaluates its function raised which error (Radiance drops the lobe there,
/// as the fit did); an error where every evaluation raised one. With `quick`, only that error
/// is looked for: the count stops at the first sample without one.
pub(super) fn flag_note(
    m: &mut CalModel,
    geometry: &[Geometry],
    quick: bool,
) -> Result<Option<String>, Fatal> {
    let (mut evaluated, mut domain, mut range) = (0usize, 0usize, 0usize);
    for g in geometry {
        match m.lobe_errno(g)? {
            None => {}
            Some(e) => {
                evaluated += 1;
                match e {
                    Errno::None if quick => return Ok(None),
                    Errno::None => {}
                    Errno::Domain => domain += 1,
                    Errno::Range => range += 1,
                }
            }
        }
    }
    let raised = domain + range;
    if raised == 0 {
        return Ok(None);
    }
    let mut kinds = Vec::new();
    if range > 0 {
        kinds.push(format!(
            "{range} a range error: a division by zero, an overflow"
        ));
    }
    if domain > 0 {
        kinds.push(format!(
            "{domain} a domain error: sqrt, log, acos ... of an argument outside their domain"
        ));
    }
    let what = kinds.join("; ");
    let material = m.kind().name();
    if raised == evaluated {
        return Err(Fatal::runtime(format!(
            "the model's function raised an error at every one of the {evaluated} samples \
             where {material} evaluates it ({what}): Radiance drops the lobe at each, and the \
             fit has nothing to fit"
        )));
    }
    Ok(Some(format!(
        "the model's function raised an error at {raised} of the {evaluated} samples where \
         {material} evaluates it ({what}): Radiance drops the lobe there, as the fit did"
    )))
}

/// Whether the data can be fitted: as many points as free parameters (`free`, their
/// indices), some sample positive, and under the relative objective every incidence (which it
/// weighs by its own peak) with one.
pub(super) fn usable(
    pts: &[Point],
    objective: Objective,
    free: &[usize],
    gain: usize,
) -> Result<(), Fatal> {
    if pts.len() < free.len() + gain {
        let mut names: Vec<String> = free.iter().map(|i| format!("A{}", i + 1)).collect();
        if gain > 0 {
            names.push("the gain".to_owned());
        }
        return Err(Fatal::runtime(format!(
            "{} point{} cannot determine {} free parameters ({}): the fit is undetermined; \
             give more data or fix some of them",
            pts.len(),
            if pts.len() == 1 { "" } else { "s" },
            names.len(),
            names.join(", ")
        )));
    }
    if !pts.iter().any(|p| p.btdf > 0.0) {
        return Err(Fatal::runtime(
            "no sample has a positive value: the data are all zero or negative, there is nothing to fit",
        ));
    }
    if objective == Objective::Relative {
        let mut seen: Vec<(f64, f64)> = Vec::new();
        for p in pts {
            let inc = (p.theta_in, p.phi_in);
            if seen.contains(&inc) {
                continue;
            }
            seen.push(inc);
            let same = |q: &&Point| (q.theta_in, q.phi_in) == inc;
            if !pts.iter().filter(same).any(|q| q.btdf > 0.0) {
                return Err(Fatal::runtime(format!(
                    "the incidence theta_in {} phi_in {} has no positive value: the relative \
                     objective cannot weigh it (leave its file out, or use --objective seed)",
                    inc.0, inc.1
                )));
            }
        }
    }
    Ok(())
}

/// A note when many points (a tenth or more) are negative, which no BSDF is: the data's
/// offset or calibration is wrong, and the fit takes them as measured.
pub(super) fn negative_note(pts: &[Point]) -> Option<String> {
    let negative = pts.iter().filter(|p| p.btdf < 0.0).count();
    (negative > 0 && negative * 10 >= pts.len()).then(|| {
        format!(
            "{negative} of the {} points are negative (offset noise or bad calibration): \
             the fit takes them as measured",
            pts.len()
        )
    })
}
