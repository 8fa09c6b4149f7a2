//! Against real Radiance (the wheel's `oconv` and `rtrace`): a virtual goniophotometer
//! measures a material's BTDF as the instrument would. A large sample in z = 0 (front normal
//! +z), a distant source of 0.1° on the front side, `rtrace -ab 0`, viewers on the far side
//! looking back at the sample's centre; BTDF = L / (L_source·ω·|cos θi|).
//!
//! * The materials radcal emits (`trans`, and `transfunc` with both shipped models), rendered
//!   so, match radcal's own evaluation within 0.1 % at every direction, in transmission and
//!   (viewers on the light's side, BRDF = L / (L_source·ω·cos θi)) in reflection.
//! * The opaque types (`plastic`, `metal`, and `plasfunc`, `metfunc` with the shipped
//!   `ggx.cal`), the anisotropic ones (`plastic2`, `metal2` oriented by its function file,
//!   `trans2` on both sides) and materials under a transform, fitted from `.rad` start
//!   materials or by name, render as radcal evaluates them.
//! * Data rendered by rtrace from a material of each type, fitted by radcal, give that
//!   material back.

use crate::support::{self, calfile, calfile_text, fresh_dir, grey, material_reals as reals};
use radcal::material::{
    Builtin, CalModel, FuncKind, Geometry, TransVersion, direction, trans_bsdf,
};
use std::path::Path;

/// The source's radiance and full angle (degrees).
const SOURCE: f64 = 1e6;
const ANGLE: f64 = 0.1;

/// The solid angle rtrace gives a distant source of `ANGLE` (srcsupp.c).
fn omega() -> f64 {
    2.0 * std::f64::consts::PI * (1.0 - (ANGLE.to_radians() / 2.0).cos())
}

/// The outgoing directions measured: on the far side (θo > 90°, transmission) and on the
/// light's side (reflection), several azimuths.
fn directions() -> Vec<(f64, f64)> {
    let mut out = vec![(180.0, 0.0), (0.0, 0.0)];
    for k in 1..=16 {
        for to in [180.0 - 5.0 * f64::from(k), 5.0 * f64::from(k)] {
            for po in [0.0, 30.0, 90.0, 150.0, 175.0, 180.0, 185.0, 270.0] {
                out.push((to, po));
            }
        }
    }
    out
}

/// BTDF of `material` (a scene fragment defining the modifier `sample`) for light from
/// (θi, φi), at `dirs`, as rtrace renders it; `.cal` files are found in `dir`.
fn measure(
    dir: &Path,
    material: &str,
    theta_in: f64,
    phi_in: f64,
    dirs: &[(f64, f64)],
) -> Vec<f64> {
    let r = support::radiance();
    let l = direction(theta_in, phi_in);
    // rtrace reads words of at most 31 characters: numbers go in exponent form.
    let scene = format!(
        "{material}\nvoid light bright\n0\n0\n3 {SOURCE} {SOURCE} {SOURCE}\n\n\
         bright source sun\n0\n0\n4 {:.15e} {:.15e} {:.15e} {ANGLE}\n\n\
         sample polygon panel\n0\n0\n12 -1000 -1000 0  1000 -1000 0  1000 1000 0  -1000 1000 0\n",
        l[0], l[1], l[2]
    );
    std::fs::write(dir.join("scene.rad"), scene).unwrap();
    let oct = r
        .command("oconv")
        .current_dir(dir)
        .arg("scene.rad")
        .output()
        .unwrap();
    assert!(
        oct.status.success(),
        "oconv: {}",
        String::from_utf8_lossy(&oct.stderr)
    );
    std::fs::write(dir.join("scene.oct"), &oct.stdout).unwrap();
    let rays: String = dirs
        .iter()
        .map(|&(to, po)| {
            let o = direction(to, po);
            format!(
                "{:.15e} {:.15e} {:.15e} {:.15e} {:.15e} {:.15e}\n",
                10.0 * o[0],
                10.0 * o[1],
                10.0 * o[2],
                -o[0],
                -o[1],
                -o[2]
            )
        })
        .collect();
    std::fs::write(dir.join("rays.txt"), rays).unwrap();
    let raypath = format!("{}:{}", dir.display(), r.lib.display());
    let out = r
        .command("rtrace")
        .current_dir(dir)
        .env("RAYPATH", raypath)
        .args([
            "-h-", "-ov", "-ab", "0", "-av", "0", "0", "0", "-ds", "0", "-dj", "0", "-dt", "0",
        ])
        .args([
            "-dc", "1", "-dr", "0", "-dp", "0", "-ss", "0", "-st", "1", "-w",
        ])
        .args(["-fa", "scene.oct"])
        .stdin(std::fs::File::open(dir.join("rays.txt")).unwrap())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "rtrace: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let norm = SOURCE * omega() * theta_in.to_radians().cos().abs();
    let values: Vec<f64> = text
        .lines()
        .map(|line| {
            let rgb: Vec<f64> = line
                .split_whitespace()
                .map(|x| x.parse().unwrap())
                .collect();
            assert_eq!(rgb.len(), 3, "rtrace printed {line:?}");
            (rgb[0] + rgb[1] + rgb[2]) / 3.0 / norm
        })
        .collect();
    assert_eq!(values.len(), dirs.len(), "rtrace printed {text}");
    values
}

/// Fits `model` to synthetic data of itself; the folder of the emitted material.
fn emitted(name: &str, model: &str, truth: &str, start: &str) -> std::path::PathBuf {
    let d = fresh_dir(&format!("rtrace-{name}"));
    let data = d.join("data");
    let files = support::synth(
        &data,
        &[
            "--model", model, "--params", truth, "--thetas", "0,30,60", "--grid", "6", "--noise",
            "0.02",
        ],
    );
    let out = d.join("fit");
    let (code, _, err) = support::fit(
        &["--model", model, "--params", start, "--free", "A5,A6,A7"],
        &files,
        &out,
    );
    assert_eq!(code, 0, "{err}");
    out
}

/// Fits the material of the `.rad` file or built-in `model` (with the default free set) to
/// synthetic reflection data made by `truth` (a `.rad` file, or `--params` for a built-in);
/// the folder of the emitted material. `dir`: where the `.rad` files and `ggx.cal` are.
fn emitted_opaque(dir: &Path, model: &str, truth: &str) -> std::path::PathBuf {
    let data = dir.join("data");
    let mut args = vec!["--thetas", "0,30,60", "--grid", "6", "--noise", "0.02"];
    let truth_path = dir.join(truth);
    let truth_path = truth_path.to_str().unwrap();
    if truth.ends_with(".rad") {
        args.extend(["--model", truth_path]);
    } else {
        args.extend(["--model", model, "--params", truth]);
    }
    let files = support::synth(&data, &args);
    let out = dir.join("fit");
    let model_path = dir.join(model);
    let model = if model.ends_with(".rad") {
        model_path.to_str().unwrap()
    } else {
        model
    };
    let (code, _, err) = support::fit(&["--model", model], &files, &out);
    assert_eq!(code, 0, "{err}");
    out
}

/// Renders `dir/material.rad` (renamed `sample`) and compares with `eval` at every direction.
fn compare(dir: &Path, eval: &mut dyn FnMut(&Geometry) -> f64) {
    let text = std::fs::read_to_string(dir.join("material.rad")).unwrap();
    let body: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
    // `void TYPE NAME` -> `void TYPE sample`
    let head: Vec<&str> = body[0].split_whitespace().collect();
    let material = format!("void {} sample\n{}", head[1], body[1..].join("\n"));
    let dirs = directions();
    let mut lit = 0;
    let mut worst: f64 = 0.0;
    for (ti, pi) in [(0.0, 0.0), (30.0, 0.0), (50.0, 90.0), (70.0, 0.0)] {
        let got = measure(dir, &material, ti, pi, &dirs);
        for (k, &d) in dirs.iter().enumerate() {
            let want = eval(&support::geometry(ti, pi, d.0, d.1, omega()));
            let err = (got[k] - want).abs();
            assert!(
                err <= 1e-3 * want.abs().max(got[k].abs()) + 1e-9,
                "{}: θi {ti} φi {pi}, θo {} φo {}: rtrace {} vs radcal {want}",
                dir.display(),
                d.0,
                d.1,
                got[k]
            );
            if want > 1e-3 {
                lit += 1;
                worst = worst.max(err / want);
            }
        }
    }
    assert!(lit > 100, "only {lit} directions with light");
    // The agreement measured, for the README (`--nocapture`).
    eprintln!(
        "{}: {lit} lit directions, largest relative difference {worst:.2e}",
        dir.display()
    );
}

#[test]
fn emitted_trans_material_renders_as_radcal_evaluates_it() {
    let truth = "1,1,1,0.0348859,0.2070709,0.8385432,0.6247525";
    let dir = emitted("trans", "trans", truth, "1,1,1,0.0348859,0.1,0.6,0.4");
    let a: [f64; 7] = reals(&std::fs::read_to_string(dir.join("material.rad")).unwrap())
        .try_into()
        .unwrap();
    compare(&dir, &mut |g| grey(trans_bsdf(&a, TransVersion::Head, g)));
}

fn transfunc(name: &str, file: &str, truth: &str, start: &str) {
    let model = calfile(file);
    let dir = emitted(name, &model, truth, start);
    let text = std::fs::read_to_string(dir.join(file)).unwrap();
    let a = reals(&std::fs::read_to_string(dir.join("material.rad")).unwrap());
    let mut m = CalModel::new(file, &text, "brtd", a).unwrap();
    compare(&dir, &mut |g| grey(m.bsdf(g).unwrap()));
}

#[test]
fn emitted_new_model_material_renders_as_radcal_evaluates_it() {
    transfunc(
        "new",
        "newTrans_brtd.cal",
        "1,1,1,0.0348859,0.820341,0.656167,0.201073",
        "1,1,1,0.0348859,0.6,0.5,0.3",
    );
}

#[test]
fn emitted_phong_material_renders_as_radcal_evaluates_it() {
    transfunc(
        "phong",
        "phong.cal",
        "1,1,1,0.04,0.85,0.6,30",
        "1,1,1,0.04,0.6,0.4,10",
    );
}

#[test]
fn data_rendered_from_trans_fit_back_to_that_trans() {
    let d = fresh_dir("rtrace-trans-data");
    let truth = [1.0, 1.0, 1.0, 0.05, 0.15, 0.8, 0.7];
    let material = format!(
        "void trans sample\n0\n0\n7 {}\n",
        truth.map(|x| x.to_string()).join(" ")
    );
    // Both hemispheres: the reflection one tells rspec (A4) from the transmittance.
    let mut dirs = Vec::new();
    for k in 0..=15 {
        for j in 0..12 {
            dirs.push((180.0 - 6.0 * f64::from(k), 30.0 * f64::from(j)));
            dirs.push((6.0 * f64::from(k), 30.0 * f64::from(j)));
        }
    }
    let mut table = String::from("# theta_in phi_in theta_out phi_out BTDF, rendered by rtrace\n");
    for ti in [0.0, 20.0, 40.0, 60.0] {
        let v = measure(&d, &material, ti, 0.0, &dirs);
        for (k, &(to, po)) in dirs.iter().enumerate() {
            table.push_str(&format!("{ti} 0 {to} {po} {}\n", v[k]));
        }
    }
    std::fs::write(d.join("rendered.txt"), table).unwrap();
    let out = d.join("fit");
    let omega = omega().to_string();
    let (code, _, err) = support::fit(
        &[
            "--model",
            "trans",
            "--params",
            "1,1,1,0.05,0.3,0.6,0.4",
            "--free",
            "A5,A6,A7",
            "--omega",
            &omega,
        ],
        &[d.join("rendered.txt").display().to_string()],
        &out,
    );
    assert_eq!(code, 0, "{err}");
    let got = reals(&std::fs::read_to_string(out.join("material.rad")).unwrap());
    for k in 4..7 {
        let rel = (got[k] - truth[k]).abs() / truth[k];
        assert!(
            rel < 1e-3,
            "A{}: {} vs {} ({rel:.2e})",
            k + 1,
            got[k],
            truth[k]
        );
    }
}

#[test]
fn emitted_plastic_and_metal_render_as_radcal_evaluates_them() {
    for (b, truth) in [
        (Builtin::Plastic, "0.6,0.6,0.6,0.05,0.12"),
        (Builtin::Metal, "0.7,0.7,0.7,0.8,0.15"),
    ] {
        let d = fresh_dir(&format!("rtrace-{}", b.name()));
        let dir = emitted_opaque(&d, b.name(), truth);
        let text = std::fs::read_to_string(dir.join("material.rad")).unwrap();
        assert!(
            text.contains(&format!("void {} {}\n0\n0\n5 ", b.name(), b.name())),
            "{text}"
        );
        let a = reals(&text);
        compare(&dir, &mut |g| grey(b.bsdf(&a, g)));
    }
}

#[test]
fn emitted_plasfunc_and_metfunc_render_as_radcal_evaluates_them() {
    for kind in [FuncKind::Plasfunc, FuncKind::Metfunc] {
        let d = fresh_dir(&format!("rtrace-{}", kind.name()));
        std::fs::write(d.join("ggx.cal"), calfile_text("ggx.cal")).unwrap();
        let rad = |name: &str, reals: &str| {
            let text = format!("void {} paper\n2 brdf ggx.cal\n0\n5 {reals}\n", kind.name());
            std::fs::write(d.join(name), text).unwrap();
        };
        rad("truth.rad", ".5 .5 .5 .06 .2");
        rad("start.rad", ".6 .6 .6 .1 .3");
        let dir = emitted_opaque(&d, "start.rad", "truth.rad");
        let text = std::fs::read_to_string(dir.join("material.rad")).unwrap();
        assert!(
            text.contains(&format!(
                "void {} paper\n2 brdf ggx.cal\n0\n5 ",
                kind.name()
            )),
            "{text}"
        );
        let a = reals(&text);
        let cal = std::fs::read_to_string(dir.join("ggx.cal")).unwrap();
        let mut m = CalModel::new("ggx.cal", &cal, "brdf", a)
            .unwrap()
            .with_kind(kind);
        compare(&dir, &mut |g| grey(m.bsdf(g).unwrap()));
    }
}

/// Renders `material` (a scene fragment defining `sample`, its reals `truth`) with rtrace at
/// the incidences `incidences` and the directions `dirs`, writes the values as a table, fits
/// it with `fit` (the options before `--data`; `dir` holds what they name) and checks the
/// reals `check` come back within 0.1 %.
fn rendered_fits_back(
    d: &Path,
    material: &str,
    (truth, check): (&[f64], &[usize]),
    incidences: &[(f64, f64)],
    dirs: &[(f64, f64)],
    fit: &[&str],
) {
    let mut table = String::from("# theta_in phi_in theta_out phi_out BSDF, rendered by rtrace\n");
    for &(ti, pi) in incidences {
        let v = measure(d, material, ti, pi, dirs);
        for (k, &(to, po)) in dirs.iter().enumerate() {
            table.push_str(&format!("{ti} {pi} {to} {po} {}\n", v[k]));
        }
    }
    std::fs::write(d.join("rendered.txt"), table).unwrap();
    let out = d.join("fit");
    let omega = omega().to_string();
    let mut args = fit.to_vec();
    args.extend(["--omega", &omega]);
    let (code, _, err) = support::fit(&args, &[d.join("rendered.txt").display().to_string()], &out);
    assert_eq!(code, 0, "{err}");
    let got = reals(&std::fs::read_to_string(out.join("material.rad")).unwrap());
    for &k in check {
        let rel = (got[k] - truth[k]).abs() / truth[k];
        assert!(
            rel < 1e-3,
            "{}: A{}: {} vs {} ({rel:.2e})",
            d.display(),
            k + 1,
            got[k],
            truth[k]
        );
    }
}

/// Reflection directions on a grid (and, with `both`, the transmission ones).
fn grid_directions(both: bool) -> Vec<(f64, f64)> {
    let mut dirs = Vec::new();
    for k in 0..15 {
        for j in 0..24 {
            dirs.push((3.0 + 6.0 * f64::from(k), 15.0 * f64::from(j)));
            if both {
                dirs.push((177.0 - 6.0 * f64::from(k), 15.0 * f64::from(j)));
            }
        }
    }
    dirs
}

#[test]
fn data_rendered_from_each_type_fit_back_to_that_material() {
    let line = |t: &[f64]| t.iter().map(f64::to_string).collect::<Vec<_>>().join(" ");
    let same = [(0.0, 0.0), (20.0, 0.0), (40.0, 0.0), (60.0, 0.0)];
    // Two incidence azimuths for the anisotropic ones.
    let turned = [
        (0.0, 0.0),
        (30.0, 0.0),
        (30.0, 90.0),
        (60.0, 0.0),
        (60.0, 90.0),
    ];
    for (ptype, truth) in [
        ("plastic", &[0.6, 0.6, 0.6, 0.05, 0.12][..]),
        ("metal", &[0.7, 0.7, 0.7, 0.8, 0.15][..]),
    ] {
        let d = fresh_dir(&format!("rtrace-{ptype}-data"));
        let material = format!("void {ptype} sample\n0\n0\n5 {}\n", line(truth));
        let reflection = grid_directions(false);
        let check = (truth, &[0, 3, 4][..]);
        rendered_fits_back(
            &d,
            &material,
            check,
            &same,
            &reflection,
            &["--model", ptype],
        );
    }
    let truth = [0.6, 0.6, 0.6, 0.05, 0.08, 0.2];
    let d = fresh_dir("rtrace-plastic2-data");
    let material = format!("void plastic2 sample\n4 1 0 0 .\n0\n6 {}\n", line(&truth));
    let check = (&truth[..], &[0, 3, 4, 5][..]);
    let dirs = grid_directions(false);
    rendered_fits_back(
        &d,
        &material,
        check,
        &turned,
        &dirs,
        &["--model", "plastic2"],
    );
    let truth = [0.9, 0.9, 0.9, 0.05, 0.1, 0.25, 0.8, 0.6];
    let d = fresh_dir("rtrace-trans2-data");
    let material = format!("void trans2 sample\n4 1 0 0 .\n0\n8 {}\n", line(&truth));
    let check = (&truth[..], &[3, 4, 5, 6, 7][..]);
    let dirs = grid_directions(true);
    let fit = [
        "--model",
        "trans2",
        "--params",
        "0.9,0.9,0.9,0.1,0.15,0.15,0.6,0.4",
    ];
    rendered_fits_back(&d, &material, check, &turned, &dirs, &fit);
    // metal2 oriented by its function file, from a start material.
    let d = fresh_dir("rtrace-metal2-data");
    std::fs::write(d.join("dir.cal"), "ux = 0.6;\nuy = 0.8;\n").unwrap();
    let truth = [0.7, 0.7, 0.7, 0.8, 0.1, 0.25];
    let material = format!(
        "void metal2 sample\n4 ux uy 0 dir.cal\n0\n6 {}\n",
        line(&truth)
    );
    let start = d.join("start.rad");
    let text = "void metal2 m\n4 ux uy 0 dir.cal\n0\n6 .5 .5 .5 .6 .15 .15\n";
    std::fs::write(&start, text).unwrap();
    let check = (&truth[..], &[0, 3, 4, 5][..]);
    let fit = ["--model", start.to_str().unwrap()];
    rendered_fits_back(&d, &material, check, &turned, &grid_directions(false), &fit);
    // plasfunc and metfunc with the shipped GGX lobe, from start materials.
    for kind in ["plasfunc", "metfunc"] {
        let d = fresh_dir(&format!("rtrace-{kind}-data"));
        std::fs::write(d.join("ggx.cal"), calfile_text("ggx.cal")).unwrap();
        let truth = [0.5, 0.5, 0.5, 0.06, 0.2];
        let material = format!(
            "void {kind} sample\n2 brdf ggx.cal\n0\n5 {}\n",
            line(&truth)
        );
        let start = d.join("start.rad");
        let text = format!("void {kind} paper\n2 brdf ggx.cal\n0\n5 .6 .6 .6 .1 .3\n");
        std::fs::write(&start, text).unwrap();
        let check = (&truth[..], &[0, 3, 4][..]);
        let dirs = grid_directions(false);
        let fit = ["--model", start.to_str().unwrap()];
        rendered_fits_back(&d, &material, check, &same, &dirs, &fit);
    }
}

#[test]
fn emitted_anisotropic_materials_render_as_radcal_evaluates_them() {
    use radcal::material::{AnisoKind, Orientation, aniso_bsdf};
    // By name (u along x), and from a .rad file whose u comes from its function file.
    for (kind, truth) in [
        (AnisoKind::Plastic2, "0.6,0.6,0.6,0.05,0.08,0.2"),
        (AnisoKind::Trans2, "0.9,0.9,0.9,0.05,0.1,0.25,0.8,0.6"),
    ] {
        let d = fresh_dir(&format!("rtrace-{}", kind.name()));
        let data = d.join("data");
        let mut args = vec![
            "--model",
            kind.name(),
            "--params",
            truth,
            "--thetas",
            "0,30,60",
            "--grid",
            "6",
            "--noise",
            "0.02",
        ];
        if kind.transmits() {
            args.push("--reflection");
        }
        let files = support::synth(&data, &args);
        let out = d.join("fit");
        let (code, _, err) = support::fit(&["--model", kind.name()], &files, &out);
        assert_eq!(code, 0, "{err}");
        let text = std::fs::read_to_string(out.join("material.rad")).unwrap();
        assert!(text.contains("\n4 1 0 0 .\n0\n"), "{text}");
        let a = reals(&text);
        compare(&out, &mut |g| {
            grey(aniso_bsdf(kind, &a, g, [1.0, 0.0, 0.0]))
        });
    }
    let d = fresh_dir("rtrace-metal2");
    std::fs::write(d.join("dir.cal"), "ux = 0.6;\nuy = 0.8;\n").unwrap();
    for (name, reals) in [
        ("truth.rad", ".7 .7 .7 .8 .1 .25"),
        ("start.rad", ".5 .5 .5 .6 .15 .15"),
    ] {
        let text = format!("void metal2 brushed\n4 ux uy 0 dir.cal\n0\n6 {reals}\n");
        std::fs::write(d.join(name), text).unwrap();
    }
    let out = emitted_opaque(&d, "start.rad", "truth.rad");
    let text = std::fs::read_to_string(out.join("material.rad")).unwrap();
    assert!(
        text.contains("void metal2 brushed\n4 ux uy 0 dir.cal\n"),
        "{text}"
    );
    let a = reals(&text);
    let cal = std::fs::read_to_string(out.join("dir.cal")).unwrap();
    let mut o = Orientation::new(["ux", "uy", "0"], Some(("dir.cal", &cal)), a.clone()).unwrap();
    compare(&out, &mut |g| {
        let u = o.at(g).unwrap();
        grey(aniso_bsdf(AnisoKind::Metal2, &a, g, u))
    });
}

#[test]
fn emitted_transformed_materials_render_as_radcal_evaluates_them() {
    use radcal::material::{AnisoKind, Orientation, Xf, aniso_bsdf};
    let xf = |s: &str| -> Vec<String> { s.split_whitespace().map(str::to_owned).collect() };
    // A lobe narrower along the file's x than its y, turned by 30 degrees about the normal.
    let d = fresh_dir("rtrace-plasfunc-rz");
    let cal = "hx(lx) = lx - Dx;  hy(ly) = ly - Dy;\n\
               brdf(lx, ly, lz) = A5 * exp(-(hx(lx)^2/A6 + hy(ly)^2/0.1));\n";
    std::fs::write(d.join("stretch.cal"), cal).unwrap();
    for (name, reals) in [
        ("truth.rad", ".5 .5 .5 .1 2 .02"),
        ("start.rad", ".6 .6 .6 .2 1 .05"),
    ] {
        let text = format!("void plasfunc s\n4 brdf stretch.cal -rz 30\n0\n6 {reals}\n");
        std::fs::write(d.join(name), text).unwrap();
    }
    let out = emitted_opaque(&d, "start.rad", "truth.rad");
    let text = std::fs::read_to_string(out.join("material.rad")).unwrap();
    assert!(text.contains("4 brdf stretch.cal -rz 30\n"), "{text}");
    let a = reals(&text);
    let inverse = Xf::parse(&xf("-rz 30"), true).unwrap();
    let mut m = CalModel::new("stretch.cal", cal, "brdf", a)
        .unwrap()
        .with_kind(FuncKind::Plasfunc)
        .with_transform(inverse);
    compare(&out, &mut |g| grey(m.bsdf(g).unwrap()));
    // metal2 along x, turned by 60 degrees and mirrored: u follows the forward transform.
    let d = fresh_dir("rtrace-metal2-rz");
    for (name, reals) in [
        ("truth.rad", ".7 .7 .7 .8 .08 .25"),
        ("start.rad", ".5 .5 .5 .6 .15 .15"),
    ] {
        let text = format!("void metal2 m\n7 1 0 0 . -rz 60 -my\n0\n6 {reals}\n");
        std::fs::write(d.join(name), text).unwrap();
    }
    let out = emitted_opaque(&d, "start.rad", "truth.rad");
    let a = reals(&std::fs::read_to_string(out.join("material.rad")).unwrap());
    let t = xf("-rz 60 -my");
    let turn = (Xf::parse(&t, true).unwrap(), Xf::parse(&t, false).unwrap());
    let mut o = Orientation::new(["1", "0", "0"], None, a.clone())
        .unwrap()
        .with_transform(turn);
    compare(&out, &mut |g| {
        let u = o.at(g).unwrap();
        grey(aniso_bsdf(AnisoKind::Metal2, &a, g, u))
    });
}
