//! `radcal synth`: synthetic scans from the built-in trans and from .cal models.

use crate::support::{cal_source, calfile_text, plan};
use radcal::data;
use radcal::material::Source;
use radcal::material::synth::{Plan, synth};
use radcal::material::{Builtin, TransVersion};

/// The built-in trans at 0° and 40° on a 5° grid, with `noise`.
fn trans_plan(params: Vec<f64>, noise: f64, seed: u64) -> Plan {
    Plan {
        noise,
        seed,
        ..plan(
            Source::Builtin(Builtin::Trans(TransVersion::Head)),
            &params,
            &[0.0, 40.0],
            5.0,
        )
    }
}

#[test]
fn a_diffuse_trans_scan_integrates_to_its_transmittance() {
    // tspec = 0: the BTDF is trans*(1-rspec)/pi everywhere.
    let scans = synth(&trans_plan(vec![1.0, 1.0, 1.0, 0.1, 0.2, 0.5, 0.0], 0.0, 1)).unwrap();
    for s in &scans {
        let t = data::transmittance(s, 5.0, 5.0).unwrap();
        assert!(
            (t.tau - 0.45).abs() < 0.005,
            "theta {}: tau {}",
            s.theta_in,
            t.tau
        );
    }
}

#[test]
fn noise_is_seeded_and_of_the_size_asked() {
    let params = vec![1.0, 1.0, 1.0, 0.03, 0.2, 0.84, 0.62];
    let clean = synth(&trans_plan(params.clone(), 0.0, 1)).unwrap();
    let a = synth(&trans_plan(params.clone(), 0.03, 7)).unwrap();
    let b = synth(&trans_plan(params.clone(), 0.03, 7)).unwrap();
    let c = synth(&trans_plan(params, 0.03, 8)).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
    let rel: Vec<f64> = a[0]
        .samples
        .iter()
        .zip(&clean[0].samples)
        .filter(|(_, c)| c.value > 0.0)
        .map(|(n, c)| n.value / c.value - 1.0)
        .collect();
    let rms = (rel.iter().map(|r| r * r).sum::<f64>() / rel.len() as f64).sqrt();
    assert!((rms - 0.03).abs() < 0.003, "rms {rms}");
}

#[test]
fn a_cal_model_and_bad_plans() {
    let plan = plan(
        cal_source("phong.cal", &calfile_text("phong.cal")),
        &[1.0, 1.0, 1.0, 0.0082, 0.8204, 0.6493, 45.0],
        &[0.0],
        5.0,
    );
    let s = synth(&plan).unwrap();
    // The peak is straight through: theta_out = 180 - theta_in.
    let peak = s[0]
        .samples
        .iter()
        .max_by(|a, b| a.value.total_cmp(&b.value))
        .unwrap();
    assert!(peak.theta > 175.0, "{peak:?}");
    let missing_arg = Plan {
        params: vec![1.0, 1.0, 1.0, 0.0, 0.8, 0.6],
        ..plan
    };
    let err = synth(&missing_arg).unwrap_err();
    assert_eq!(err.message, "missing real argument 7");
    assert!(synth(&trans_plan(vec![1.0; 6], 0.0, 1)).is_err());
}

#[test]
fn azimuths_of_incidence_make_a_scan_each() {
    let d = crate::support::fresh_dir("synth-phis");
    let files = crate::support::synth(
        &d,
        &[
            "--model",
            "plastic2",
            "--params",
            "0.5,0.5,0.5,0.05,0.1,0.2",
            "--thetas",
            "30",
            "--phis",
            "0,90",
            "--grid",
            "30",
        ],
    );
    let names: Vec<String> = files
        .iter()
        .map(|f| {
            std::path::Path::new(f)
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    assert_eq!(names, ["plastic2_30_0.dsf", "plastic2_30_90.dsf"]);
    let scans = data::read_any(std::path::Path::new(&files[1])).unwrap();
    assert_eq!((scans[0].theta_in, scans[0].phi_in), (30.0, 90.0));
}
