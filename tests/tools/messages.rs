//! The data's problems stated as such (the hardening issue's messages): a file cut short, a
//! transmittance on cells of the data's own spacing, a narrow-peak warning whose figures
//! support it, and a fit the data cannot determine or whose data are negative. Each test
//! failed before its fix.

use crate::support::{
    calfile, crate_file, edited_dsf, fresh_dir, lambertian, model_scans, radcal, steps,
};
use radcal::data::{self, Kind};

const FREE: &[&str] = &[
    "--model",
    "", // the model, filled in
    "--params",
    "1,1,1,0.0287632,0.6,0.5,0.3",
    "--free",
    "A5,A6,A7",
];

fn fit_options(model: &str) -> Vec<&str> {
    let mut o = FREE.to_vec();
    o[1] = model;
    o
}

#[test]
fn a_file_cut_short_is_said_to_be_so_by_every_command() {
    let dir = fresh_dir("messages_cut_short");
    let full = crate_file("examples/new_model/newTrans_brtd_0.dsf");
    let mut kept = 0;
    let cut = edited_dsf(&full, &dir.join("cut.dsf"), |t, p, v| {
        kept += 1;
        (kept <= 95).then(|| format!("{t} {p} {v}"))
    });
    let warning =
        format!("{cut}: the header announces 1296 points (#datapoints_in_file), the file holds 95");
    // data info: the counts as they are, exit 0 (the data may still be wanted), the warning.
    let (code, out, err) = radcal(&["data", "info", &cut]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("points: 95 "), "{out}");
    assert!(err.contains(&warning), "{err}");
    // The whole file: no warning.
    let (code, _, err) = radcal(&["data", "info", &full]);
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("announces"), "{err}");
    // data convert and fit read it with the same warning.
    let conv = dir.join("converted");
    let (code, _, err) = radcal(&[
        "data",
        "convert",
        "--to",
        "dsf",
        "-o",
        conv.to_str().unwrap(),
        &cut,
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains(&warning), "{err}");
    let model = calfile("newTrans_brtd.cal");
    let (code, _, err) = crate::support::fit(
        &fit_options(&model),
        std::slice::from_ref(&cut),
        &dir.join("fit"),
    );
    assert_eq!(code, 0, "{err}");
    assert!(err.contains(&warning), "{err}");
}

/// A Lambertian transmitter of `tau` at normal incidence, sampled every `step` degrees in θ
/// (from the back normal, 0 included) and φ, as a DSF scan.
fn lambertian_every(step: f64, tau: f64) -> data::Scan {
    let thetas: Vec<f64> = steps(0.0, step, 90.0 - 1e-9)
        .iter()
        .map(|t| 180.0 - t)
        .collect();
    lambertian(
        Kind::Dsf,
        0.0,
        tau,
        &thetas,
        &steps(0.0, step, 360.0 - 1e-9),
    )
}

#[test]
fn the_transmittance_is_estimated_on_the_datas_own_spacing() {
    let tau = 0.8;
    for step in [5.0, 10.0] {
        let scan = lambertian_every(step, tau);
        assert_eq!(data::spacing(&scan), (step, step));
        let t = data::info(&scan).transmittance.unwrap();
        assert!(t.from_data);
        assert_eq!((t.theta_step, t.phi_step), (step, step));
        // Every cell holds a sample but the ring beyond the last θ (half a step below 90
        // degrees, where no sample can be): almost nothing of the hemisphere is left out.
        let ring = (360.0 / step) as usize;
        assert_eq!(t.cells_used + ring, t.cells_total, "{t:?}");
        assert!(t.uncovered_projected < 0.01, "{t:?}");
        assert!(
            (t.tau - tau).abs() < 0.03 * tau,
            "{step} degrees: tau {} for {tau}",
            t.tau
        );
    }
    // The bundled example (5 degree data), through the binary: 5x5 cells, none empty, and
    // the transmittance the fit finds (0.80 at normal incidence), not 0.32.
    let (code, out, err) = radcal(&[
        "data",
        "info",
        &crate_file("examples/new_model/newTrans_brtd_0.dsf"),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("5x5 deg cells (the data's spacing), 1296/1296 cells, uncovered 0 sr"),
        "{out}"
    );
    let tau_line = out
        .lines()
        .find(|l| l.starts_with("transmittance:"))
        .unwrap();
    let shown: f64 = tau_line.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!((shown - 0.80).abs() < 0.01, "{tau_line}");
}

#[test]
fn a_narrow_peak_warning_shows_figures_that_support_it() {
    let dir = fresh_dir("messages_narrow_peak");
    // The peak at 150, the nearest sample under half of it at 160: a width of
    // 19.99999999999995 degrees, shown as 20.00, which is not narrower than two 10 degree
    // cells.
    let file = |name: &str, low_at: f64| {
        let path = dir.join(name);
        std::fs::write(
            &path,
            format!(
                "#format: theta phi DSF\n#intheta 0\n#inphi 0\n130 0 0.8\n140 0 0.9\n150 0 1\n\
                 {low_at} 0 0.1\n"
            ),
        )
        .unwrap();
        path.to_str().unwrap().to_string()
    };
    let convert = |input: &str, out: &str| {
        radcal(&[
            "data",
            "convert",
            "--to",
            "dsf",
            "--grid",
            "10",
            "-o",
            dir.join(out).to_str().unwrap(),
            input,
        ])
    };
    let edge = file("edge.dsf", 160.0);
    let (code, _, err) = convert(&edge, "edge");
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("narrower"), "{err}");
    // A peak truly narrower (10 degrees) is still reported, with the two cells' width.
    let narrow = file("narrow.dsf", 155.0);
    let (code, _, err) = convert(&narrow, "narrow");
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains(
            "the peak is 10.00 degrees wide (FWHM), narrower than two cells of the 10 degree \
             grid (20 degrees)"
        ),
        "{err}"
    );
}

#[test]
fn a_fit_with_fewer_points_than_free_parameters_is_refused() {
    let dir = fresh_dir("messages_undetermined");
    let one = dir.join("one.dsf");
    std::fs::write(
        &one,
        "#format: theta phi DSF\n#intheta 0\n#inphi 0\n170 0 0.5\n",
    )
    .unwrap();
    let model = calfile("newTrans_brtd.cal");
    let (code, _, err) = crate::support::fit(
        &fit_options(&model),
        &[one.to_str().unwrap().to_string()],
        &dir.join("fit"),
    );
    assert_ne!(code, 0, "{err}");
    assert!(
        err.contains("1 point cannot determine 3 free parameters (A5, A6, A7)"),
        "{err}"
    );
    assert!(!dir.join("fit/material.rad").exists());
}

#[test]
fn negative_data_are_reported_as_negative() {
    let dir = fresh_dir("messages_negative");
    let files = model_scans(&dir.join("scans"));
    // The 30 degree scan with its sign turned: offset noise gone wrong.
    let negative = edited_dsf(&files[1], &dir.join("negative.dsf"), |t, p, v| {
        Some(format!("{t} {p} {}", -v))
    });
    let model = calfile("newTrans_brtd.cal");
    let (code, out, err) = crate::support::fit(
        &fit_options(&model),
        &[files[0].clone(), negative],
        &dir.join("fit"),
    );
    assert_eq!(code, 0, "{err}");
    let line = out
        .lines()
        .find(|l| l.contains("theta_in    30"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        line.contains("(negative: offset noise or bad calibration)"),
        "{line}"
    );
    let zero_line = out.lines().find(|l| l.contains("theta_in     0")).unwrap();
    assert!(!zero_line.contains("negative"), "{zero_line}");
    assert!(
        out.contains("points are negative (offset noise or bad calibration)"),
        "{out}"
    );
}
