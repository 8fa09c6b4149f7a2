//! `radcal eval`: the BSDF of each type radcal renders, tabulated (snapshots of small
//! tables), read back by `radcal fit` and `radcal data info`, equal to `radcal synth`'s DSF
//! over |cos θo|, and bad input refused with a message.

use crate::support::{self, calfile, calfile_text, files_in, fresh_dir, radcal, report_value};
use std::path::Path;

/// Runs `radcal eval ARGS -o DIR`, asserting it succeeds; the files it wrote.
fn eval(dir: &Path, args: &[&str]) -> Vec<String> {
    let mut all = vec!["eval"];
    all.extend_from_slice(args);
    all.extend(["-o", dir.to_str().expect("a UTF-8 path")]);
    let (code, _, err) = radcal(&all);
    assert_eq!(code, 0, "radcal {}: {err}", all.join(" "));
    files_in(dir)
}

/// The small grid of the snapshots: two polar angles and two azimuths of incidence, 30°
/// cells.
const SMALL: [&str; 6] = ["--thetas", "0,45", "--phis", "0,90", "--grid", "30"];

/// The one table `radcal eval MODEL SMALL ARGS` writes, as text, and its file's name.
fn table(name: &str, model: &str, args: &[&str]) -> (String, String) {
    let dir = fresh_dir(&format!("eval-{name}"));
    let mut all = vec!["--model", model];
    all.extend_from_slice(&SMALL);
    all.extend_from_slice(args);
    let files = eval(&dir.join("out"), &all);
    assert_eq!(files.len(), 1, "{files:?}");
    let file = Path::new(&files[0]).file_name().unwrap().to_string_lossy();
    (
        std::fs::read_to_string(&files[0]).unwrap(),
        file.into_owned(),
    )
}

/// A folder `eval-NAME` holding `ggx.cal` and `paper.rad`, a material of `kind` calling it.
fn ggx_material(kind: &str, reals: &str) -> String {
    let d = fresh_dir(&format!("eval-{kind}-material"));
    std::fs::write(d.join("ggx.cal"), calfile_text("ggx.cal")).unwrap();
    let rad = d.join("paper.rad");
    std::fs::write(
        &rad,
        format!("void {kind} paper\n2 brdf ggx.cal\n0\n5 {reals}\n"),
    )
    .unwrap();
    rad.display().to_string()
}

#[test]
fn a_table_of_each_type() {
    let phong = calfile("phong.cal");
    let plasfunc = ggx_material("plasfunc", ".5 .5 .5 .06 .2");
    let metfunc = ggx_material("metfunc", ".7 .7 .7 .8 .15");
    let cases: [(&str, &str, &[&str], &str); 9] = [
        (
            "trans",
            "trans",
            &["--params", "1,1,1,0.05,0.1,0.8,0.5"],
            "trans.txt",
        ),
        (
            "plastic",
            "plastic",
            &["--params", "0.5,0.5,0.5,0.05,0.1"],
            "plastic.txt",
        ),
        (
            "metal",
            "metal",
            &["--params", "0.7,0.7,0.7,0.8,0.15"],
            "metal.txt",
        ),
        (
            "transfunc",
            &phong,
            &["--params", "1,1,1,0.0082,0.8204,0.6493,45"],
            "phong.txt",
        ),
        ("plasfunc", &plasfunc, &[], "paper.txt"),
        ("metfunc", &metfunc, &[], "paper.txt"),
        (
            "plastic2",
            "plastic2",
            &["--params", "0.5,0.5,0.5,0.05,0.08,0.2"],
            "plastic2.txt",
        ),
        (
            "metal2",
            "metal2",
            &["--params", "0.7,0.7,0.7,0.8,0.2,0.08"],
            "metal2.txt",
        ),
        (
            "trans2",
            "trans2",
            &["--params", "1,1,1,0.05,0.1,0.25,0.8,0.5"],
            "trans2.txt",
        ),
    ];
    for (name, model, args, file) in cases {
        let (text, written) = table(name, model, args);
        assert_eq!(written, file, "{name}");
        // Reflection for every type (12 azimuths, 3 rings, 4 incidences), and transmission
        // for those that transmit.
        let rows = text.lines().filter(|l| !l.starts_with('#')).count();
        let transmits = matches!(name, "trans" | "transfunc" | "trans2");
        assert_eq!(rows, 144 * if transmits { 2 } else { 1 }, "{name}");
        insta::assert_snapshot!(format!("table_{name}"), text);
    }
}

#[test]
fn a_table_reads_back_into_data_info_and_fit_recovers_its_material() {
    let d = fresh_dir("eval-fit-back");
    let truth = [0.5, 0.05, 0.1];
    let files = eval(
        &d.join("table"),
        &[
            "--model",
            "plastic",
            "--params",
            "0.5,0.5,0.5,0.05,0.1",
            "--thetas",
            "0,30,60",
            "--phis",
            "0,45",
            "--grid",
            "5",
        ],
    );
    let (code, info, err) = radcal(&["data", "info", &files[0]]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        info.matches("points: 1296 (0 negative)").count(),
        6,
        "{info}"
    );
    assert!(
        info.contains("incidence: theta 60 phi 45 (front side)"),
        "{info}"
    );
    let (code, _, err) = support::fit(
        &["--model", "plastic", "--params", "0.4,0.4,0.4,0.08,0.15"],
        &files,
        &d.join("fit"),
    );
    assert_eq!(code, 0, "{err}");
    let json = std::fs::read_to_string(d.join("fit").join("report.json")).unwrap();
    for (k, want) in ["A1", "A4", "A5"].iter().zip(truth) {
        let got = report_value(&json, k);
        assert!(((got - want) / want).abs() < 1e-6, "{k}: {got} vs {want}");
    }
}

/// The data lines of a DSF file: (θ, φ, value) as written.
fn data_lines(path: &str) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(str::to_owned)
        .collect()
}

#[test]
fn the_bsdf_is_synths_dsf_over_the_cosine() {
    let d = fresh_dir("eval-synth");
    let common = [
        "--model",
        "trans",
        "--params",
        "1,1,1,0.05,0.1,0.8,0.5",
        "--thetas",
        "0,30",
        "--grid",
        "10",
    ];
    let synth = support::synth(&d.join("synth"), &common);
    let mut args = common.to_vec();
    args.extend(["--hemisphere", "transmission"]);
    let table = eval(&d.join("table"), &args);
    let text = std::fs::read_to_string(&table[0]).unwrap();
    let mut rows = text.lines().filter(|l| !l.starts_with('#'));
    for (theta_in, file) in ["0", "30"].iter().zip(&synth) {
        assert!(file.ends_with(&format!("trans_{theta_in}.dsf")), "{file}");
        for line in data_lines(file) {
            let dsf: Vec<f64> = line.split(' ').map(|w| w.parse().unwrap()).collect();
            let row: Vec<f64> = rows
                .next()
                .expect("as many rows as synth's samples")
                .split(' ')
                .map(|w| w.parse().unwrap())
                .collect();
            assert_eq!(row[..4], [theta_in.parse().unwrap(), 0.0, dsf[0], dsf[1]]);
            let want = dsf[2] / dsf[0].to_radians().cos().abs();
            assert!(
                (row[4] - want).abs() <= 1e-14 * want.abs(),
                "{line}: {} vs {want}",
                row[4]
            );
        }
    }
    assert!(rows.next().is_none());
    // As DSF files: synth's samples, written the same.
    args.extend(["--format", "dsf"]);
    let dsf = eval(&d.join("dsf"), &args);
    let names: Vec<_> = dsf
        .iter()
        .map(|f| {
            Path::new(f)
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    assert_eq!(names, ["trans_0_0.dsf", "trans_30_0.dsf"]);
    for (e, s) in dsf.iter().zip(&synth) {
        assert_eq!(data_lines(e), data_lines(s));
    }
    let header = std::fs::read_to_string(&dsf[1]).unwrap();
    assert!(header.contains("#intheta 30\n#inphi 0\n"), "{header}");
}

#[test]
fn dsf_files_are_one_per_incidence_and_hemisphere() {
    let d = fresh_dir("eval-dsf");
    let files = eval(
        &d.join("out"),
        &[
            "--model",
            &calfile("phong.cal"),
            "--params",
            "1,1,1,0.0082,0.8204,0.6493,45",
            "--thetas",
            "30",
            "--phis",
            "0,-90",
            "--grid",
            "15",
            "--format",
            "dsf",
        ],
    );
    let names: Vec<_> = files
        .iter()
        .map(|f| {
            Path::new(f)
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    assert_eq!(
        names,
        [
            "phong_30_-90_reflection.dsf",
            "phong_30_-90_transmission.dsf",
            "phong_30_0_reflection.dsf",
            "phong_30_0_transmission.dsf",
        ]
    );
    let text = std::fs::read_to_string(&files[1]).unwrap();
    assert!(text.contains("#intheta 30\n#inphi -90\n"), "{text}");
    let (code, info, err) = radcal(&["data", "info", &files[1]]);
    assert_eq!(code, 0, "{err}");
    assert!(info.contains("reflection 0, transmission 144"), "{info}");
}

#[test]
fn bad_input_is_refused_with_a_message() {
    let d = fresh_dir("eval-bad");
    let out = d.join("out").display().to_string();
    let plastic = ["--model", "plastic", "--params", "0.5,0.5,0.5,0.05,0.1"];
    let rad = d.join("two.rad");
    std::fs::write(
        &rad,
        "void plastic a\n0\n0\n5 .5 .5 .5 .05 .1\n\nvoid metal b\n0\n0\n5 .5 .5 .5 .8 .1\n",
    )
    .unwrap();
    let rad = rad.display().to_string();
    let cases: [(&[&str], i32, &str); 13] = [
        (
            &["--thetas", "90"],
            1,
            "angle of incidence 90: it must be in [0, 90)",
        ),
        (
            &["--thetas", "-5"],
            1,
            "angle of incidence -5: it must be in [0, 90)",
        ),
        (
            &["--thetas", "0", "--phis", "nan"],
            1,
            "azimuth of incidence NaN",
        ),
        (
            &["--thetas", "0", "--phis", "inf"],
            1,
            "azimuth of incidence inf",
        ),
        (
            &["--thetas", "0", "--grid", "0"],
            1,
            "--grid 0: it must be in (0, 90] degrees",
        ),
        (
            &["--thetas", "0", "--grid", "-1"],
            1,
            "--grid -1: it must be in (0, 90]",
        ),
        (
            &["--thetas", "0", "--grid", "0.01"],
            1,
            "samples, more than the 10000000",
        ),
        (&["--thetas", "0,0"], 1, "incidence (0, 0) is given twice"),
        (
            &["--thetas", "0", "--omega", "0"],
            1,
            "--omega 0: a source's solid angle",
        ),
        (
            &["--thetas", "0", "--hemisphere", "front"],
            2,
            "--hemisphere front: expected reflection, transmission or both",
        ),
        (
            &["--thetas", "0", "--format", "csv"],
            2,
            "--format csv: expected table or dsf",
        ),
        (
            &["--thetas", "0", "--params", "1,2"],
            1,
            "plastic takes 5 real arguments, not 2",
        ),
        (
            &["--thetas", "0", "--name", "x"],
            2,
            "--name x: picks a primitive of a .rad model",
        ),
    ];
    for (args, status, message) in cases {
        let mut all = vec!["eval"];
        if args.contains(&"--params") {
            all.extend(&plastic[..2]);
        } else {
            all.extend(plastic);
        }
        all.extend(args);
        all.extend(["-o", &out]);
        let (code, _, err) = radcal(&all);
        assert_eq!(code, status, "{all:?}: {err}");
        assert!(err.contains(message), "{all:?}: {err}");
        assert!(!err.contains("panicked"), "{all:?}: {err}");
    }
    for (model, extra, status, message) in [
        ("nosuch.cal", &[][..], 2, "cannot find file 'nosuch.cal'"),
        (rad.as_str(), &[][..], 2, "two.rad"),
        (
            rad.as_str(),
            &["--name", "a", "--params", "1,1,1,0,0"][..],
            2,
            "--params: the reals are those of",
        ),
    ] {
        let mut all = vec!["eval", "--model", model, "--thetas", "0"];
        all.extend(extra);
        all.extend(["-o", &out]);
        let (code, _, err) = radcal(&all);
        assert_eq!(code, status, "{all:?}: {err}");
        assert!(err.contains(message), "{all:?}: {err}");
    }
    assert!(!Path::new(&out).join("plastic.txt").exists());
    // An opaque material's transmission is asked for: zeros, and a note.
    let (code, _, err) = radcal(&[
        "eval",
        "--model",
        "plastic",
        "--params",
        "0.5,0.5,0.5,0.05,0.1",
        "--thetas",
        "0",
        "--grid",
        "30",
        "--hemisphere",
        "transmission",
        "-o",
        &out,
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("note: plastic does not transmit"), "{err}");
    let text = std::fs::read_to_string(Path::new(&out).join("plastic.txt")).unwrap();
    assert!(text.lines().skip(1).all(|l| l.ends_with(" 0")), "{text}");
}
