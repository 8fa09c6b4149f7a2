//! PAB-Opto reader/writer and `info` on hand-made fixtures with the quirks of real pgII output
//! (TAB-separated headers, CRLF, `[uA]` raw data, negative values, φ in [−180,180]).

use crate::support::{self, lambertian, steps};
use radcal::data::{self, DataError, Kind, Sample, Scan, Side};

/// The data fixture `name`.
fn fixture(name: &str) -> String {
    support::fixture(&format!("data/{name}"))
}

/// Reads a fixture, naming it by its bare file name so messages and snapshots are stable.
fn load(name: &str) -> Result<Scan, DataError> {
    let bytes = std::fs::read(fixture(name)).expect("fixture exists");
    data::parse(&String::from_utf8(bytes).expect("utf-8 fixture"), name)
}

fn load_ok(name: &str) -> Scan {
    load(name).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn raw_pgii_with_tabs_and_crlf() {
    let bytes = std::fs::read(fixture("raw_pgii_crlf.txt")).unwrap();
    assert!(
        bytes.windows(2).any(|w| w == b"\r\n"),
        "fixture must keep its CRLF line ends"
    );
    let scan = load_ok("raw_pgii_crlf.txt");
    assert_eq!(
        scan.kind,
        Kind::Raw {
            unit: "uA".to_string()
        }
    );
    assert_eq!(
        (scan.theta_in, scan.phi_in, scan.up_phi),
        (26.8421, 0.0, 0.0)
    );
    assert_eq!(scan.sample_name.as_deref(), Some("Fixture_glossy_paper"));
    assert_eq!(scan.samples.len(), 12);
    assert_eq!(scan.negatives(), 3);
    assert_eq!(
        scan.samples[2],
        Sample {
            theta: 89.96565,
            phi: 44.39506,
            value: -4.574e-06,
            line: 23
        }
    );
    // Blank line 26 is skipped, line numbers stay those of the file.
    assert_eq!(scan.samples[5].line, 27);
    assert!(scan.samples.iter().any(|s| s.phi == -180.0));
    // Unknown keywords are kept in order with their raw value text.
    let keys: Vec<&str> = scan.metadata.iter().map(|(k, _)| k.as_str()).collect();
    assert_eq!(
        keys,
        [
            "pgII",
            "see",
            "mountain-version",
            "measured_at",
            "database_id",
            "datapoints_in_db",
            "integrated_value",
            "sample_label",
            "lamp",
            "beamshape",
            "mcomment",
            "front_integral",
            "incident_and_front_integral",
            "mountain_minimum_angle",
            "datapoints_in_file",
        ]
    );
    let get = |k: &str| {
        scan.metadata
            .iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.as_str())
    };
    assert_eq!(get("integrated_value"), Some("0.026\t6.3"));
    assert_eq!(get("mountain_minimum_angle"), Some("0.0014 [deg]"));
    assert_eq!(get("mountain-version"), Some("\"pab mountain V3.2.3\""));
    // Raw data has no DSF, and cannot be written as a DSF file.
    assert_eq!(scan.dsf(0), None);
    assert!(scan.to_dsf().is_err());
    let err = data::write_dsf(&scan).unwrap_err();
    assert!(err.message.contains("normalisation"), "{err}");
    // Front incidence, all samples in the reflection hemisphere.
    let h = scan.hemisphere_counts();
    assert_eq!((h.reflection, h.transmission, h.grazing), (12, 0, 0));
}

#[test]
fn nl_cr_line_ends_and_bom() {
    let text = "\u{feff}#format: theta phi DSF\n\r#intheta 10\n\r#inphi 0\n\r100 0 0.5\n\r";
    let scan = data::parse(text, "nlcr.txt").unwrap();
    assert_eq!(scan.samples.len(), 1);
    assert_eq!(scan.samples[0].line, 4);
}

#[test]
fn dsf_with_intheta_inphi_and_phi_0_360() {
    let scan = load_ok("dsf_intheta.txt");
    assert_eq!(scan.kind, Kind::Dsf);
    assert_eq!((scan.theta_in, scan.phi_in, scan.up_phi), (30.0, 0.0, 90.0));
    assert_eq!(scan.sample_name.as_deref(), Some("Synthetic diffuser"));
    assert_eq!(
        scan.metadata,
        [("comment".to_string(), "written by hand".to_string())]
    );
    assert_eq!(scan.samples.len(), 9);
    assert!(scan.samples.iter().all(|s| (0.0..360.0).contains(&s.phi)));
    // A DSF file's value is the DSF.
    assert_eq!(scan.dsf(1), "0.1234567890123456789".parse().ok());
    // −0.0 is kept as written (and is not counted as negative).
    assert!(scan.samples[5].value.is_sign_negative());
    assert_eq!(scan.negatives(), 1);
    let h = scan.hemisphere_counts();
    assert_eq!((h.reflection, h.transmission, h.grazing), (0, 9, 0));
}

#[test]
fn btdf_with_grazing_samples() {
    let scan = load_ok("btdf_grazing.txt");
    // `#format` without a colon, lower-case kind.
    assert_eq!(scan.kind, Kind::Btdf);
    let h = scan.hemisphere_counts();
    assert_eq!((h.reflection, h.transmission, h.grazing), (1, 3, 2));
    let grazing: Vec<f64> = scan.hemisphere(Side::Grazing).map(|s| s.phi).collect();
    assert_eq!(grazing, [0.0, 180.0]);
    let refl: Vec<usize> = scan.hemisphere(Side::Reflection).map(|s| s.line).collect();
    assert_eq!(refl, [9]);
    // DSF = BTDF·|cos θout|.
    assert!((scan.dsf(2).unwrap() - 0.3 * 91f64.to_radians().cos().abs()).abs() < 1e-15);
    assert_eq!(scan.dsf(4), Some(0.35));
    assert_eq!(scan.side_of(90.0), Side::Grazing);
}

#[test]
fn back_incidence_swaps_hemispheres() {
    let text = "#format: theta phi BSDF\n#incident_angle 150 0\n30 0 1\n150 0 1\n170 0 1\n";
    let scan = data::parse(text, "back.txt").unwrap();
    assert!(!scan.front_incidence());
    let h = scan.hemisphere_counts();
    assert_eq!((h.reflection, h.transmission, h.grazing), (2, 1, 0));
}

fn error_of(name: &str) -> String {
    match load(name) {
        Ok(_) => panic!("{name} should not parse"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn malformed_files_name_file_line_and_column() {
    let cases = [
        (
            "bad_two_numbers.txt",
            "bad_two_numbers.txt:4:5: expected 3 values (theta phi value), found 2",
        ),
        (
            "bad_text_number.txt",
            "bad_text_number.txt:4:7: value: `0,25` is not a number",
        ),
        (
            "bad_angle_range.txt",
            "bad_angle_range.txt:4:1: theta 181 out of range [0, 180]",
        ),
        (
            "bad_phi_range.txt",
            "bad_phi_range.txt:4:5: phi 400 out of range [-360, 360]",
        ),
        (
            "bad_header_after_data.txt",
            "bad_header_after_data.txt:4:1: header line after data began \
             (pabopto2bsdf needs all `#` lines first)",
        ),
        (
            "bad_unknown_format.txt",
            "bad_unknown_format.txt:1:20: unknown format `XYZ`: expected DSF, BSDF, BRDF, \
             BTDF or [unit]",
        ),
        (
            "bad_no_format.txt",
            "bad_no_format.txt:3: missing `#format: theta phi DSF|BSDF|BRDF|BTDF|[unit]` \
             header before the data",
        ),
        (
            "bad_no_incidence.txt",
            "bad_no_incidence.txt:3: missing incidence angle: no `#incident_angle theta phi` \
             (or `#intheta`/`#inphi`) header before the data (line 2 has a space after `#`, \
             which is not a keyword)",
        ),
        (
            "bad_colorimetry.txt",
            "bad_colorimetry.txt:1:15: #colorimetry `CIE-XYZ`: spectral/colour data not \
             supported yet (only CIE-Y)",
        ),
        (
            "bad_incidence_range.txt",
            "bad_incidence_range.txt:2:17: incident theta 200 out of range [0, 180]",
        ),
    ];
    for (name, want) in cases {
        assert_eq!(error_of(name), want);
    }
}

#[test]
fn more_malformed_inputs() {
    let err = |text: &str| data::parse(text, "t.txt").unwrap_err();
    let hdr = "#format: theta phi DSF\n#incident_angle 30 0\n";
    // Data before any header.
    let e = err("100 0 0.1\n#format: theta phi DSF\n");
    assert_eq!((e.line, e.column), (1, None));
    // Too many values: the extra one is pointed at, not dropped.
    let e = err(&format!("{hdr}100 0 0.1 7\n"));
    assert_eq!(
        e.to_string(),
        "t.txt:3:11: expected 3 values (theta phi value), found 4"
    );
    // Non-finite numbers.
    let e = err(&format!("{hdr}100 0 NaN\n"));
    assert_eq!(
        e.to_string(),
        "t.txt:3:7: value: `NaN` is not a finite number"
    );
    let e = err(&format!("{hdr}100 inf 1\n"));
    assert_eq!((e.line, e.column), (3, Some(5)));
    // Header only.
    let e = err(hdr);
    assert_eq!(e.to_string(), "t.txt:2: no data lines after the header");
    // Empty file.
    let e = err("");
    assert!(e.message.contains("missing `#format"), "{e}");
    // Incident angle with a missing value; only theta given.
    let e = err("#format: theta phi DSF\n#incident_angle 30\n100 0 1\n");
    assert_eq!(
        e.to_string(),
        "t.txt:2:2: #incident_angle needs 2 value(s), found 1"
    );
    let e = err("#format: theta phi DSF\n#intheta 30\n100 0 1\n");
    assert!(e.message.contains("`#inphi phi`"), "{e}");
    // Spectral pgII files are refused.
    let e = err("#spectral data generated by mountain\n");
    assert!(e.message.contains("not supported yet"), "{e}");
    // Malformed #format lines.
    let e = err("#format: phi theta DSF\n");
    assert_eq!(e.line, 1);
    let e = err("#format: theta phi\n");
    assert_eq!(e.line, 1);
    // Unterminated sample name.
    let e = err("#sample_name \"abc\n");
    assert!(e.message.contains("closing"), "{e}");
    // I/O error names the file and has no line.
    let e = data::read(fixture("does_not_exist.txt")).unwrap_err();
    assert_eq!(e.line, 0);
    assert!(
        e.to_string()
            .contains("does_not_exist.txt: cannot read file"),
        "{e}"
    );
}

#[test]
fn lenient_header_forms() {
    // `#keyword:` with a colon, tabs, case-insensitive kind, CIE-Y accepted.
    let text = "#colorimetry: CIE-Y\n#FORMAT:\ttheta\tphi\tBrdf\n#incident_angle:\t5\t-170\n\
                #sample_name\tunquoted name\n10 -175 0.5\n";
    let scan = data::parse(text, "t.txt").unwrap();
    assert_eq!(scan.kind, Kind::Brdf);
    assert_eq!((scan.theta_in, scan.phi_in), (5.0, -170.0));
    assert_eq!(scan.sample_name.as_deref(), Some("unquoted name"));
    assert!(scan.metadata.is_empty());
}

fn bits(samples: &[Sample]) -> Vec<(u64, u64, u64)> {
    samples
        .iter()
        .map(|s| (s.theta.to_bits(), s.phi.to_bits(), s.value.to_bits()))
        .collect()
}

#[test]
fn read_write_read_round_trip_is_bit_exact() {
    let scan = load_ok("dsf_intheta.txt");
    let text = data::write_dsf(&scan).unwrap();
    insta::assert_snapshot!("dsf_written", text);
    let back = data::parse(&text, "written.txt").unwrap();
    assert_eq!(bits(&back.samples), bits(&scan.samples));
    assert_eq!(back.kind, Kind::Dsf);
    assert_eq!(
        (back.theta_in, back.phi_in, back.up_phi),
        (scan.theta_in, scan.phi_in, scan.up_phi)
    );
    assert_eq!(back.sample_name, scan.sample_name);
    // Header in the exact form pabopto2bsdf accepts.
    assert!(text.contains("\n#format: theta phi DSF\n"));
    assert!(
        text.lines()
            .filter(|l| l.starts_with('#'))
            .all(|l| !l.starts_with("# "))
    );

    // Awkward values: subnormals, extremes, negative zero, many digits.
    let mut synthetic = scan.clone();
    synthetic.samples = [
        5e-324,
        f64::MAX,
        -f64::MIN_POSITIVE,
        -0.0,
        1.0 / 3.0,
        123456789.0123456,
        1e-5,
        9.999999999999999e14,
    ]
    .iter()
    .enumerate()
    .map(|(i, &v)| Sample {
        theta: 90.0 + (i as f64 + 1.0) / 7.0,
        phi: -180.0 + (i as f64) * 0.1,
        value: v,
        line: 0,
    })
    .collect();
    let back = data::parse(&data::write_dsf(&synthetic).unwrap(), "s.txt").unwrap();
    assert_eq!(bits(&back.samples), bits(&synthetic.samples));
}

#[test]
fn writing_a_btdf_converts_to_dsf() {
    let scan = load_ok("btdf_grazing.txt");
    let path = support::fresh_dir("data-btdf-as-dsf").join("btdf_grazing.dsf");
    data::write_dsf_file(&scan, &path).unwrap();
    let back = data::read(&path).unwrap();
    assert_eq!(back.kind, Kind::Dsf);
    for (i, s) in back.samples.iter().enumerate() {
        assert_eq!(Some(s.value), scan.dsf(i));
    }
}

#[test]
fn info_snapshots() {
    for name in ["raw_pgii_crlf.txt", "dsf_intheta.txt", "btdf_grazing.txt"] {
        let info = data::info(&load_ok(name));
        insta::assert_snapshot!(name, info.to_text());
    }
}

#[test]
fn info_json() {
    let mut scan = load_ok("btdf_grazing.txt");
    scan.sample_name = Some("a \"quoted\"\\name\twith\ncontrol\u{1}".to_string());
    let json = data::info(&scan).to_json();
    insta::assert_snapshot!("btdf_grazing_json", json);
    assert!(json.contains(r#""sample_name":"a \"quoted\"\\name\twith\ncontrol\u0001""#));
    let raw = data::info(&load_ok("raw_pgii_crlf.txt")).to_json();
    assert!(raw.contains("\"kind\":\"raw [uA]\""), "{raw}");
    assert!(raw.ends_with(",\"transmittance\":null}"), "{raw}");
}

/// A Lambertian transmitter of transmittance `rho` at normal incidence, as a `kind` scan on a
/// dense grid of the transmission hemisphere: θ' from the back normal and φ every `dtheta` and
/// `dphi`, from half a step.
fn lambertian_grid(kind: Kind, rho: f64, dtheta: f64, dphi: f64) -> Scan {
    let thetas: Vec<f64> = steps(dtheta / 2.0, dtheta, 90.0)
        .iter()
        .map(|t| 180.0 - t)
        .collect();
    lambertian(
        kind,
        0.0,
        rho,
        &thetas,
        &steps(-180.0 + dphi / 2.0, dphi, 180.0),
    )
}

#[test]
fn lambertian_transmittance_is_recovered() {
    let rho = 0.42;
    // BTDF = ρ/π on a 1°×3° grid (not aligned with the 2°×5° cells).
    let btdf = lambertian_grid(Kind::Btdf, rho, 1.0, 3.0);
    let t = data::info(&btdf).transmittance.unwrap();
    assert!((t.tau - rho).abs() < 0.02 * rho, "tau {}", t.tau);
    assert_eq!(t.cells_used, t.cells_total);
    assert_eq!(t.uncovered_sr, 0.0);
    // The same as a DSF file: DSF = ρ/π·cos θ'.
    let dsf = lambertian_grid(Kind::Dsf, rho, 1.0, 3.0);
    let t2 = data::info(&dsf).transmittance.unwrap();
    assert!((t2.tau - t.tau).abs() < 1e-12);
    // A sparse grid leaves cells empty: the estimate says how much is missing.
    let sparse = lambertian_grid(Kind::Btdf, rho, 4.0, 10.0);
    let t3 = data::transmittance(&sparse, 2.0, 5.0).unwrap();
    assert!(t3.cells_used < t3.cells_total);
    assert!(t3.uncovered_sr > 0.0);
    // Missing projected solid angle explains the shortfall of a Lambertian estimate.
    let expected = rho * (1.0 - t3.uncovered_projected);
    assert!(
        (t3.tau - expected).abs() < 0.02 * rho,
        "{} vs {expected}",
        t3.tau
    );
    // Raw data and reflection-only scans have none.
    assert!(
        data::info(&load_ok("raw_pgii_crlf.txt"))
            .transmittance
            .is_none()
    );
    let mut refl = btdf.clone();
    refl.theta_in = 120.0;
    assert!(data::transmittance(&refl, 2.0, 5.0).is_none());
}

proptest::proptest! {
    /// Any text gives a scan or an error, never a panic.
    #[test]
    fn never_panics(body in "[#a-z:\\[\\]\" \t\r\n0-9.eE+-]{0,200}") {
        let text = format!("#format: theta phi DSF\n#incident_angle 30 0\n{body}");
        let _ = data::parse(&body, "p.txt");
        if let Ok(scan) = data::parse(&text, "p.txt") {
            let _ = data::info(&scan).to_json();
            let _ = data::write_dsf(&scan);
        }
    }
}
