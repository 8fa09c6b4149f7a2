//! `radcal fit` end to end: synthetic data from the "new" model, the fit recovers the
//! parameters that made it, and writes a material, the reports and the model beside them.

use crate::support::{self, calfile, fresh_dir, radcal, report_value};

#[test]
fn fit_recovers_the_new_model_and_writes_a_material() {
    let tmp = fresh_dir("cli-fit");
    let (data, out) = (tmp.join("data"), tmp.join("out"));
    let model = &calfile("newTrans_brtd.cal");
    let truth = [0.82, 0.656, 0.2];
    let params = format!("1,1,1,0.03,{},{},{}", truth[0], truth[1], truth[2]);
    let files = support::synth(
        &data,
        &[
            "--model", model, "--params", &params, "--thetas", "0,30,60", "--grid", "6", "--noise",
            "0.03", "--seed", "5",
        ],
    );
    let (code, stdout, err) = support::fit(
        &[
            "--model",
            model,
            "--params",
            "1,1,1,0.03,0.6,0.5,0.3",
            "--free",
            "A5,A6,A7",
        ],
        &files,
        &out,
    );
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("RMS per point"), "{stdout}");
    let json = std::fs::read_to_string(out.join("report.json")).unwrap();
    for key in [
        "\"model\"",
        "\"objective\"",
        "\"rms_per_point\"",
        "\"parameters\"",
        "\"per_incidence\"",
        "\"A7\"",
    ] {
        assert!(json.contains(key), "{key} missing from {json}");
    }
    // Each free parameter within 1% of the value the data were made with.
    for (k, want) in ["A5", "A6", "A7"].iter().zip(truth) {
        let got = report_value(&json, k);
        assert!(((got - want) / want).abs() < 0.01, "{k}: {got} vs {want}");
    }
    let material = std::fs::read_to_string(out.join("material.rad")).unwrap();
    assert!(
        material
            .contains("void transfunc newTrans_brtd\n2 brtd newTrans_brtd.cal\n0\n7 1 1 1 0.03 "),
        "{material}"
    );
    assert!(out.join("newTrans_brtd.cal").exists());
    // The plots: a PNG, and an SVG with one panel per incidence.
    let png = std::fs::read(out.join("plot.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let svg = std::fs::read_to_string(out.join("plot.svg")).unwrap();
    assert!(svg.starts_with("<svg"), "{}", &svg[..100]);
    for t in ["θi = 0°", "θi = 30°", "θi = 60°"] {
        assert!(svg.contains(t), "no panel {t} in the SVG");
    }
    // To 8 significant digits: the last ones move with the solver's path to the minimum.
    insta::assert_snapshot!("new_model_material", significant(&material, 8));
    assert!(
        std::fs::read_to_string(out.join("report.txt"))
            .unwrap()
            .contains("theta_in")
    );
}

/// `text` with each decimal fraction (a number with a '.') written to `digits` significant
/// digits.
fn significant(text: &str, digits: usize) -> String {
    let number = |c: char| c.is_ascii_digit() || matches!(c, '.' | 'e' | 'E' | '-' | '+');
    let mut out = String::new();
    let mut rest = text;
    while let Some(start) = rest.find(|c: char| c.is_ascii_digit()) {
        out.push_str(&rest[..start]);
        let len = rest[start..]
            .find(|c: char| !number(c))
            .unwrap_or(rest.len() - start);
        let word = &rest[start..start + len];
        match word.parse::<f64>() {
            Ok(v) if word.contains('.') => out.push_str(&format!("{v:.*e}", digits - 1)),
            _ => out.push_str(word),
        }
        rest = &rest[start + len..];
    }
    out.push_str(rest);
    out
}

/// `radcal ARGS` stops with exit status 1 and says `says`.
fn refused(args: &[&str], says: &str) {
    let (code, _, err) = radcal(args);
    assert_eq!(code, 1, "{args:?}: {err}");
    assert!(err.contains(says), "{args:?}: {err}");
}

#[test]
fn fit_refuses_bad_requests_with_a_message() {
    refused(
        &[
            "fit",
            "--model",
            "nosuch.cal",
            "--data",
            "x.dsf",
            "--out",
            "/tmp/never",
        ],
        "cannot find file 'nosuch.cal'",
    );
    refused(
        &[
            "fit",
            "--model",
            "trans",
            "--data",
            "x.dsf",
            "--free",
            "A9",
            "--out",
            "/tmp/never",
        ],
        "--free A9",
    );
    for (flag, says) in [
        (
            "--omega=-1",
            "--omega -1: a source's solid angle is in (0, 2 pi] sr",
        ),
        ("--starts=0", "--starts 0: between 1 and 1000"),
    ] {
        refused(
            &[
                "fit",
                "--model",
                "trans",
                "--data",
                "x.dsf",
                flag,
                "--out",
                "/tmp/never",
            ],
            says,
        );
    }
}

#[test]
fn fit_writes_a_trans_material() {
    let tmp = fresh_dir("cli-fit-trans");
    let (data, out) = (tmp.join("data"), tmp.join("out"));
    let params = "1,1,1,0.0348859,0.2070709,0.8385432,0.6247525";
    let files = support::synth(
        &data,
        &[
            "--model", "trans", "--params", params, "--thetas", "0,30", "--grid", "6",
        ],
    );
    let (code, _, err) = support::fit(&["--model", "trans", "--fix", "A4=0.0348859"], &files, &out);
    assert_eq!(code, 0, "{err}");
    let material = std::fs::read_to_string(out.join("material.rad")).unwrap();
    // Noise-free data: the fit lands on the values that made them.
    let reals = support::material_reals(&material);
    for (got, want) in reals
        .iter()
        .zip([1.0, 1.0, 1.0, 0.0348859, 0.2070709, 0.8385432, 0.6247525])
    {
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }
    insta::assert_snapshot!(
        "trans_material",
        material.lines().skip(1).collect::<Vec<_>>()[..3].join("\n")
    );
}

#[test]
fn a_fit_file_sets_values_freedom_and_bounds() {
    let tmp = fresh_dir("cli-fit-file");
    let (data, out) = (tmp.join("data"), tmp.join("out"));
    let model = &calfile("phong.cal");
    let files = support::synth(
        &data,
        &[
            "--model",
            model,
            "--params",
            "1,1,1,0.04,0.85,0.6,30",
            "--thetas",
            "0,40",
            "--grid",
            "6",
        ],
    );
    let fit_file = tmp.join("phong.fit");
    std::fs::write(
        &fit_file,
        "# Phong, transfunc's layout\nA1 1\nA2 1\nA3 1\nA4 = 0.04 fixed\nA5 0.5 free 0 1\nA6 0.5 free\nA7 10 free 1 200   # the exponent\n",
    )
    .unwrap();

    let (code, _, err) = support::fit(
        &["--model", model, "--fit-file", fit_file.to_str().unwrap()],
        &files,
        &out,
    );
    assert_eq!(code, 0, "{err}");
    let material = std::fs::read_to_string(out.join("material.rad")).unwrap();
    let reals = support::material_reals(&material);
    for (got, want) in reals.iter().zip([1.0, 1.0, 1.0, 0.04, 0.85, 0.6, 30.0]) {
        assert!((got - want).abs() <= 1e-6 * want, "{got} vs {want}");
    }
    // A bound that excludes the start, and a broken line, are refused with their place.
    std::fs::write(&fit_file, "A5 0.5 free 0 1\nA6 0.5 fee\n").unwrap();
    refused(
        &[
            "fit",
            "--model",
            model,
            "--fit-file",
            fit_file.to_str().unwrap(),
            "--data",
            &files[0],
            "--out",
            out.to_str().unwrap(),
        ],
        "phong.fit:2:8: `fee` is not a number",
    );
    refused(
        &[
            "fit",
            "--model",
            model,
            "--params",
            "1,1,1,0.04,0.5,0.5,10",
            "--bounds",
            "A7=20:100",
            "--data",
            &files[0],
            "--out",
            out.to_str().unwrap(),
        ],
        "A7 starts at 10, outside its bounds [20, 100]",
    );
}

#[test]
fn a_start_material_radcal_cannot_fit_is_refused_with_its_place() {
    let d = fresh_dir("cli-fit-bad-rad");
    let data = support::synth(
        &d.join("data"),
        &[
            "--model",
            "plastic",
            "--params",
            ".5,.5,.5,.05,.1",
            "--thetas",
            "30",
        ],
    );
    std::fs::write(d.join("f.cal"), "g(x,y,z,o) = 1;\n").unwrap();
    for (name, text, want) in [
        (
            "poly.rad",
            "void polygon p\n0\n0\n9 0 0 0 1 0 0 0 1 0\n",
            ":1:1: `p` is a polygon primitive: radcal fits trans, plastic, metal, trans2, plastic2, metal2, transfunc, plasfunc and metfunc materials",
        ),
        (
            "strings.rad",
            "void metal m\n1 x\n0\n5 .5 .5 .5 .9 .1\n",
            ":2:3: metal takes no string arguments",
        ),
        (
            "nofunc.rad",
            "void plasfunc p\n2 brdf f.cal\n0\n5 .5 .5 .5 .05 .1\n",
            ":2:3: `brdf` is not defined as a function in f.cal",
        ),
        (
            "nofile.rad",
            "void metfunc p\n2 brdf none.cal\n0\n5 .5 .5 .5 .05 .1\n",
            ":2:8: cannot find file 'none.cal'",
        ),
    ] {
        let rad = d.join(name);
        std::fs::write(&rad, text).unwrap();
        let (code, _, err) =
            support::fit(&["--model", rad.to_str().unwrap()], &data, &d.join("out"));
        assert_eq!(code, 1, "{name}: {err}");
        assert!(
            err.contains(&format!("{}{want}", rad.display())),
            "{name}: {err}"
        );
    }
}
