//! `radcal synth`: synthetic scans of a model written as PAB-Opto files.

use super::*;

pub(super) fn synth_main(
    model: &str,
    params: Vec<f64>,
    function: String,
    (thetas, phis): (Vec<f64>, Vec<f64>),
    (grid, noise, seed, omega, reflection): (f64, f64, u64, f64, bool),
    out: &std::path::Path,
) -> ExitCode {
    use crate::material::synth::{Plan, synth};
    let raypath = std::env::var("RAYPATH").ok();
    let (source, params) =
        match crate::material::start::model(model, None, &function, raypath.as_deref()) {
            Ok(s) if params.is_empty() => (s.source, s.reals),
            Ok(s) if s.reals.is_empty() => (s.source, params),
            Ok(_) => {
                say!("radcal synth: --params: the reals are those of {model}; change them there");
                return ExitCode::from(2);
            }
            Err(e) => {
                say!("radcal synth: {e}");
                return ExitCode::from(2);
            }
        };
    let stem = model
        .rsplit('/')
        .next()
        .unwrap_or(model)
        .trim_end_matches(".cal")
        .trim_end_matches(".rad")
        .to_owned();
    let plan = Plan {
        source,
        params,
        thetas,
        phis,
        grid,
        noise,
        seed,
        omega,
        reflection,
    };
    let scans = match synth(&plan) {
        Ok(s) => s,
        Err(e) => {
            let shown = plan.source.locate(&e);
            say!("radcal synth: {shown}");
            return ExitCode::FAILURE;
        }
    };
    if let Err(e) = crate::util::files::make_folder(out) {
        say!("{e}");
        return ExitCode::from(2);
    }
    for s in &scans {
        // Named by θ alone where every incidence is at φ 0 (as before azimuths).
        let dest = if plan.phis.iter().all(|&p| p == 0.0) {
            out.join(format!("{stem}_{}.dsf", s.theta_in))
        } else {
            out.join(format!("{stem}_{}_{}.dsf", s.theta_in, s.phi_in))
        };
        if let Err(e) = crate::data::write_dsf_file(s, &dest) {
            say!("{e}");
            return ExitCode::FAILURE;
        }
    }
    ExitCode::SUCCESS
}
