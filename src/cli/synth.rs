//! `radcal synth`: synthetic scans of a model written as PAB-Opto files.

use super::*;

pub(super) fn synth_main(
    model: &str,
    params: Vec<f64>,
    function: String,
    thetas: Vec<f64>,
    (grid, noise, seed, omega, reflection): (f64, f64, u64, f64, bool),
    out: &std::path::Path,
) -> ExitCode {
    use crate::material::TransVersion;
    use crate::material::synth::{Plan, Source, synth};
    let source = match model {
        "trans" => Source::Trans(TransVersion::Head),
        "trans-4.0" => Source::Trans(TransVersion::V40),
        file => {
            let raypath = std::env::var("RAYPATH").ok();
            let Some(path) = crate::host::raypath::find_file(file, raypath.as_deref()) else {
                eprintln!("radcal synth: cannot find file '{file}'");
                return ExitCode::from(2);
            };
            let text = match std::fs::read(&path) {
                Ok(b) => String::from_utf8_lossy(&b).into_owned(),
                Err(e) => {
                    eprintln!("{}: cannot read: {e}", path.display());
                    return ExitCode::from(2);
                }
            };
            let name = path
                .file_name()
                .map_or_else(|| file.to_owned(), |n| n.to_string_lossy().into_owned());
            Source::Cal {
                name,
                text,
                func: function,
            }
        }
    };
    let stem = model
        .rsplit('/')
        .next()
        .unwrap_or(model)
        .trim_end_matches(".cal")
        .to_owned();
    let plan = Plan {
        source,
        params,
        thetas,
        grid,
        noise,
        seed,
        omega,
        reflection,
    };
    let scans = match synth(&plan) {
        Ok(s) => s,
        Err(e) => {
            let shown = match &plan.source {
                Source::Cal { name, text, .. } => e.located(name, text),
                Source::Trans(_) => e.to_string(),
            };
            eprintln!("radcal synth: {shown}");
            return ExitCode::FAILURE;
        }
    };
    if let Err(e) = std::fs::create_dir_all(out) {
        eprintln!("{}: cannot create: {e}", out.display());
        return ExitCode::from(2);
    }
    for s in &scans {
        let dest = out.join(format!("{stem}_{}.dsf", s.theta_in));
        if let Err(e) = crate::data::write_dsf_file(s, &dest) {
            eprintln!("{e}");
            return ExitCode::FAILURE;
        }
    }
    ExitCode::SUCCESS
}
