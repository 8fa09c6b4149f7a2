//! Every model recovers its own parameters from `radcal synth` data with 3 % noise (the
//! identifiable ones: A4 is fixed, transmission data alone determine only A5·(1−A4)), and on
//! data made from the "new" model the seed's ranking of the fitted errors holds:
//! new < Phong < trans (current) < trans (4.0).

use crate::support::{self, calfile, fresh_dir, report_number, report_value};

/// Writes synthetic data of `model` with `params` into a fresh folder; its files.
fn synth(tag: &str, model: &str, params: &str) -> (Vec<String>, std::path::PathBuf) {
    let tmp = fresh_dir(&format!("fit-models-{tag}"));
    let data = tmp.join("data");
    let files = support::synth(
        &data,
        &[
            "--model",
            model,
            "--params",
            params,
            "--thetas",
            "0,20,40,60",
            "--grid",
            "6",
            "--noise",
            "0.03",
            "--seed",
            "7",
        ],
    );
    (files, tmp.join("out"))
}

/// Fits `model` to `files` from `start` with A5..A7 free, into a folder of `out` named after
/// the model; the reals and the RMS per point.
fn fit(model: &str, start: &str, files: &[String], out: &std::path::Path) -> (Vec<f64>, f64) {
    // A folder per model: radcal refuses to write one model's fit over another's.
    let stem = model.rsplit('/').next().unwrap_or(model);
    let out = &out.join(stem.trim_end_matches(".cal"));
    let (code, _, err) = support::fit(
        &[
            "--model", model, "--params", start, "--free", "A5,A6,A7", "--starts", "3",
        ],
        files,
        out,
    );
    assert_eq!(code, 0, "{model}: {err}");
    let json = std::fs::read_to_string(out.join("report.json")).unwrap();
    let reals = (1..=7)
        .map(|k| report_value(&json, &format!("A{k}")))
        .collect();
    (reals, report_number(&json, "\"rms_per_point\":"))
}

fn assert_recovers(model: &str, truth: &[f64; 7], start: &str) {
    let params: Vec<String> = truth.iter().map(f64::to_string).collect();
    let tag = model.rsplit('/').next().unwrap();
    let (files, out) = synth(tag, model, &params.join(","));
    let (got, _) = fit(model, start, &files, &out);
    for k in 4..7 {
        let rel = (got[k] - truth[k]).abs() / truth[k];
        assert!(
            rel < 0.01,
            "{model}: A{} = {} vs {} ({rel:.2e})",
            k + 1,
            got[k],
            truth[k]
        );
    }
}

#[test]
fn phong_recovers_its_parameters() {
    assert_recovers(
        &calfile("phong.cal"),
        &[1.0, 1.0, 1.0, 0.04, 0.85, 0.6, 30.0],
        "1,1,1,0.04,0.6,0.4,10",
    );
}

#[test]
fn trans_recovers_its_parameters() {
    let truth = [1.0, 1.0, 1.0, 0.0348859, 0.2070709, 0.8385432, 0.6247525];
    assert_recovers("trans", &truth, "1,1,1,0.0348859,0.1,0.6,0.4");
    assert_recovers("trans-4.0", &truth, "1,1,1,0.0348859,0.1,0.6,0.4");
}

#[test]
fn on_new_model_data_the_seed_ranking_holds() {
    // The seed's fitted values for its "new" model (alpha moved to A7, see the .cal file).
    let (new_model, phong_model) = (calfile("newTrans_brtd.cal"), calfile("phong.cal"));
    let (files, out) = synth(
        "ranking",
        &new_model,
        "1,1,1,0.0348859,0.820341,0.656167,0.201073",
    );
    let rms = |model: &str, start: &str| fit(model, start, &files, &out).1;
    let new = rms(&new_model, "1,1,1,0.0348859,0.6,0.5,0.3");
    let phong = rms(&phong_model, "1,1,1,0.0348859,0.6,0.5,20");
    let trans = rms("trans", "1,1,1,0.0348859,0.2,0.6,0.5");
    let trans40 = rms("trans-4.0", "1,1,1,0.0348859,0.2,0.6,0.5");
    assert!(
        new < phong && phong < trans && trans < trans40,
        "RMS per point: new {new}, Phong {phong}, trans {trans}, trans-4.0 {trans40}"
    );
}

#[test]
fn reflection_data_separate_rspec_from_the_transmittance() {
    let truth = [1.0, 1.0, 1.0, 0.0348859, 0.2070709, 0.8385432, 0.6247525];
    let tmp = fresh_dir("fit-models-reflection");
    let data = tmp.join("data");
    let params: Vec<String> = truth.iter().map(f64::to_string).collect();
    let files = support::synth(
        &data,
        &[
            "--model",
            "trans",
            "--params",
            &params.join(","),
            "--thetas",
            "0,30,60",
            "--grid",
            "6",
            "--noise",
            "0.03",
            "--reflection",
        ],
    );
    let out = tmp.join("out");
    // No --free: with reflection data, A4 is free by default.
    let (code, stdout, err) = support::fit(
        &["--model", "trans", "--params", "1,1,1,0.1,0.1,0.6,0.4"],
        &files,
        &out,
    );
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("reflectance data"), "{stdout}");
    let json = std::fs::read_to_string(out.join("report.json")).unwrap();
    for (k, want) in truth.iter().enumerate().skip(3) {
        let got = report_value(&json, &format!("A{}", k + 1));
        let rel = (got - want).abs() / want;
        assert!(rel < 0.01, "A{}: {got} vs {want} ({rel:.2e})", k + 1);
    }
    assert!(json.contains("\"unidentified\": []"), "{json}");
}

/// Synthetic reflection data of the opaque `model` (a built-in with `--params truth`, or a
/// `.rad` file in `dir`), 3 % noise, fitted from `start` with the default free set (the grey
/// colour, ρs and the lobe's own): each real recovered within 1 %.
fn assert_opaque_recovers(dir: &std::path::Path, model: &str, truth: &[f64], start: &str) {
    assert_recovers_at(dir, (model, truth, start), &[]);
}

/// [`assert_opaque_recovers`] with more of synth's options (`--phis`, say).
fn assert_recovers_at(
    dir: &std::path::Path,
    (model, truth, start): (&str, &[f64], &str),
    more: &[&str],
) {
    let params: Vec<String> = truth.iter().map(f64::to_string).collect();
    let data = dir.join("data");
    let mut args = vec![
        "--thetas",
        "0,20,40,60",
        "--grid",
        "6",
        "--noise",
        "0.03",
        "--seed",
        "11",
    ];
    args.extend_from_slice(more);
    let joined = params.join(",");
    let (model_arg, start_arg);
    if model.ends_with(".rad") {
        model_arg = dir.join(model).display().to_string();
        start_arg = dir.join(start).display().to_string();
        args.extend(["--model", &model_arg]);
    } else {
        model_arg = model.to_owned();
        start_arg = start.to_owned();
        args.extend(["--model", model, "--params", &joined]);
    }
    let files = support::synth(&data, &args);
    let out = dir.join("out");
    let fit_args: Vec<&str> = if model.ends_with(".rad") {
        vec!["--model", &start_arg]
    } else {
        vec!["--model", &model_arg, "--params", &start_arg]
    };
    let (code, _, err) = support::fit(&fit_args, &files, &out);
    assert_eq!(code, 0, "{model}: {err}");
    let json = std::fs::read_to_string(out.join("report.json")).unwrap();
    for (k, want) in truth.iter().enumerate() {
        let got = report_value(&json, &format!("A{}", k + 1));
        let rel = (got - want).abs() / want;
        assert!(
            rel < 0.01,
            "{model}: A{} = {got} vs {want} ({rel:.2e})",
            k + 1
        );
    }
}

#[test]
fn plastic_and_metal_recover_their_parameters_from_reflection_data() {
    let d = fresh_dir("fit-models-plastic");
    assert_opaque_recovers(
        &d,
        "plastic",
        &[0.6, 0.6, 0.6, 0.05, 0.12],
        "0.5,0.5,0.5,0.1,0.2",
    );
    let d = fresh_dir("fit-models-metal");
    assert_opaque_recovers(
        &d,
        "metal",
        &[0.7, 0.7, 0.7, 0.8, 0.15],
        "0.5,0.5,0.5,0.6,0.1",
    );
}

#[test]
fn plasfunc_and_metfunc_recover_their_parameters_from_reflection_data() {
    for kind in ["plasfunc", "metfunc"] {
        let d = fresh_dir(&format!("fit-models-{kind}"));
        std::fs::write(d.join("ggx.cal"), support::calfile_text("ggx.cal")).unwrap();
        for (name, reals) in [
            ("truth.rad", ".5 .5 .5 .06 .2"),
            ("start.rad", ".6 .6 .6 .1 .3"),
        ] {
            let text = format!("void {kind} paper\n2 brdf ggx.cal\n0\n5 {reals}\n");
            std::fs::write(d.join(name), text).unwrap();
        }
        assert_opaque_recovers(&d, "truth.rad", &[0.5, 0.5, 0.5, 0.06, 0.2], "start.rad");
    }
}

#[test]
fn a_free_gain_is_fitted_and_what_it_hides_is_reported() {
    let d = fresh_dir("fit-models-gain");
    let files = support::synth(
        &d.join("data"),
        &[
            "--model",
            "plastic",
            "--params",
            "0.6,0.6,0.6,0.05,0.12",
            "--thetas",
            "0,30,60",
            "--grid",
            "6",
            "--noise",
            "0.03",
        ],
    );
    // The detector's signal in its own units: 250 times the DSF.
    let raw = d.join("raw");
    std::fs::create_dir_all(&raw).unwrap();
    let mut scaled = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let lines: Vec<String> = text
            .lines()
            .map(|l| {
                let w: Vec<&str> = l.split_whitespace().collect();
                if l.starts_with('#') || w.len() != 3 {
                    return l.to_owned();
                }
                let v: f64 = w[2].parse().unwrap();
                format!("{} {} {}", w[0], w[1], v * 250.0)
            })
            .collect();
        let dest = raw.join(std::path::Path::new(f).file_name().unwrap());
        std::fs::write(&dest, lines.join("\n") + "\n").unwrap();
        scaled.push(dest.display().to_string());
    }
    // ρs fixed: the gain is determined, and the colour with it.
    let out = d.join("fixed-rspec");
    let (code, _, err) = support::fit(
        &["--model", "plastic", "--gain", "free", "--fix", "A4=0.05"],
        &scaled,
        &out,
    );
    assert_eq!(code, 0, "{err}");
    let json = std::fs::read_to_string(out.join("report.json")).unwrap();
    let gain = report_number(&json, "\"gain\": {\"value\":");
    assert!((gain / 250.0 - 1.0).abs() < 0.01, "gain {gain}");
    assert!(report_number(&json, "\"stderr\":") > 0.0, "{json}");
    let a1 = report_value(&json, "A1");
    assert!((a1 / 0.6 - 1.0).abs() < 0.01, "A1 {a1}");
    // The gain alone (every real fixed).
    let out = d.join("gain-alone");
    let (code, _, err) = support::fit(
        &[
            "--model",
            "plastic",
            "--params",
            "0.6,0.6,0.6,0.05,0.12",
            "--fix",
            "A1=0.6,A4=0.05,A5=0.12",
            "--gain",
            "free",
        ],
        &scaled,
        &out,
    );
    assert_eq!(code, 0, "{err}");
    let json = std::fs::read_to_string(out.join("report.json")).unwrap();
    let gain = report_number(&json, "\"gain\": {\"value\":");
    assert!((gain / 250.0 - 1.0).abs() < 0.01, "gain {gain}");
    // A pure mirror is refused: radcal evaluates the rough forms.
    let (code, _, err) = support::fit(
        &[
            "--model",
            "plastic",
            "--params",
            "0.6,0.6,0.6,0.05,0.12",
            "--fix",
            "A5=0",
        ],
        &scaled,
        &d.join("mirror"),
    );
    assert_eq!(code, 1);
    assert!(
        err.contains("plastic with roughness 0 is a pure mirror"),
        "{err}"
    );
    // Everything free: only the roughness is determined, and the report says so.
    let out = d.join("all-free");
    let (code, stdout, err) = support::fit(
        &["--model", "plastic", "--gain", "free", "--objective", "dsf"],
        &scaled,
        &out,
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        stdout.contains("A1, A4, the gain are not determined by these data"),
        "{stdout}"
    );
    assert!(stdout.contains("A1  = ") && stdout.contains("(free, not determined by the data)"));
    let json = std::fs::read_to_string(out.join("report.json")).unwrap();
    let a5 = report_value(&json, "A5");
    assert!((a5 / 0.12 - 1.0).abs() < 0.01, "A5 {a5}");
    let material = std::fs::read_to_string(out.join("material.rad")).unwrap();
    assert!(
        material.contains("void plastic plastic\n0\n0\n5 "),
        "{material}"
    );
}

#[test]
fn anisotropic_types_recover_their_parameters() {
    // Two incidence azimuths.
    let d = fresh_dir("fit-models-plastic2");
    let truth = [0.6, 0.6, 0.6, 0.05, 0.08, 0.2];
    let model = ("plastic2", &truth[..], "0.5,0.5,0.5,0.1,0.15,0.15");
    assert_recovers_at(&d, model, &["--phis", "0,90"]);
    let json = std::fs::read_to_string(d.join("out/report.json")).unwrap();
    assert!(!json.contains("one incidence azimuth"), "{json}");
    let d = fresh_dir("fit-models-metal2");
    std::fs::write(d.join("dir.cal"), "ux = 0.6;\nuy = 0.8;\n").unwrap();
    for (name, reals) in [
        ("truth.rad", ".7 .7 .7 .8 .1 .25"),
        ("start.rad", ".5 .5 .5 .6 .15 .15"),
    ] {
        let text = format!("void metal2 brushed\n4 ux uy 0 dir.cal\n0\n6 {reals}\n");
        std::fs::write(d.join(name), text).unwrap();
    }
    assert_opaque_recovers(
        &d,
        "truth.rad",
        &[0.7, 0.7, 0.7, 0.8, 0.1, 0.25],
        "start.rad",
    );
}

#[test]
fn trans2_recovers_its_parameters_from_both_hemispheres() {
    let truth = [1.0, 1.0, 1.0, 0.05, 0.1, 0.25, 0.8, 0.6];
    let tmp = fresh_dir("fit-models-trans2");
    let params: Vec<String> = truth.iter().map(f64::to_string).collect();
    let files = support::synth(
        &tmp.join("data"),
        &[
            "--model",
            "trans2",
            "--params",
            &params.join(","),
            "--thetas",
            "0,20,40,60",
            "--grid",
            "6",
            "--noise",
            "0.03",
            "--seed",
            "5",
            "--reflection",
        ],
    );
    let out = tmp.join("out");
    let (code, _, err) = support::fit(
        &[
            "--model",
            "trans2",
            "--params",
            "1,1,1,0.1,0.15,0.15,0.6,0.4",
        ],
        &files,
        &out,
    );
    assert_eq!(code, 0, "{err}");
    let json = std::fs::read_to_string(out.join("report.json")).unwrap();
    for (k, want) in truth.iter().enumerate().skip(3) {
        let got = report_value(&json, &format!("A{}", k + 1));
        let rel = (got - want).abs() / want;
        assert!(rel < 0.01, "A{}: {got} vs {want} ({rel:.2e})", k + 1);
    }
}
