//! A real scan's shape end to end: a pgII-like raw scan (`support::pgii`: a spiral of samples,
//! each its own azimuth, none on the plane of incidence) converted to DSF and fitted; the plot
//! shows the samples near the plane of incidence, and says how near.

use crate::support::pgii::{INCIDENT, pgii_samples, write_pgii_raw};
use crate::support::{self, files_in, fresh_dir, radcal};

#[test]
fn the_fixture_has_the_real_files_quirks() {
    let samples = pgii_samples();
    assert!((2000..8000).contains(&samples.len()), "{}", samples.len());
    assert!(samples.iter().any(|s| s.0 == 89.9998));
    assert!(samples.iter().all(|s| (-180.0..=180.0).contains(&s.1)));
    assert!(samples.iter().any(|s| s.1 < -90.0) && samples.iter().any(|s| s.1 > 90.0));
    assert!(
        samples.iter().filter(|s| s.2 < 0.0).count() > 10,
        "offset noise"
    );
    // Each sample its own azimuth.
    let mut phis: Vec<f64> = samples.iter().map(|s| s.1).collect();
    phis.sort_by(f64::total_cmp);
    phis.dedup();
    assert_eq!(phis.len(), samples.len());
    // The peak near the specular direction (θi, φi + 180°), in µA.
    let peak = samples
        .iter()
        .copied()
        .fold((0.0, 0.0, 0.0), |a, s| if s.2 > a.2 { s } else { a });
    assert!((peak.0 - INCIDENT.0).abs() < 1.0, "{peak:?}");
    assert!(
        peak.1.abs() > 178.0 && (0.01..1.0).contains(&peak.2),
        "{peak:?}"
    );
}

/// The fixture written at `raw` and converted into `conv` with `--beam-flux 1` (its DSF the
/// detector's signal): the DSF files.
fn converted(raw: &std::path::Path, conv: &std::path::Path) -> Vec<String> {
    write_pgii_raw(raw);
    let (code, _, err) = radcal(&[
        "data",
        "convert",
        "--to",
        "dsf",
        "--beam-flux",
        "1",
        raw.to_str().unwrap(),
        "-o",
        conv.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    files_in(conv)
}

#[test]
fn a_real_scan_fits_and_its_plot_shows_the_plane_of_incidence() {
    let tmp = fresh_dir("real-scan");
    let (raw, conv, out) = (tmp.join("scan_uA.txt"), tmp.join("conv"), tmp.join("fit"));
    let dsf = converted(&raw, &conv);
    assert_eq!(dsf.len(), 1, "{dsf:?}");
    let text = std::fs::read_to_string(&dsf[0]).unwrap();
    assert!(text.contains("#intheta 26.8421"), "{}", &text[..300]);
    let (code, stdout, err) = support::fit(&["--model", "trans"], &dsf, &out);
    assert_eq!(code, 0, "{err}");
    let points = pgii_samples().len();
    assert!(stdout.contains(&format!("{points} points")), "{stdout}");
    // The chart says which samples it shows, and draws them: not an empty frame.
    let svg = std::fs::read_to_string(out.join("plot.svg")).unwrap();
    let at = svg
        .find("in-plane: ")
        .unwrap_or_else(|| panic!("no in-plane note in the SVG"));
    let note = &svg[at..at + svg[at..].find('<').unwrap()];
    let words: Vec<&str> = note.split_whitespace().collect();
    assert_eq!(&words[2..4], ["samples", "within"], "{note}");
    assert!(note.contains("° of the plane of incidence"), "{note}");
    let shown: usize = words[1].parse().unwrap();
    let band: f64 = words[4].trim_end_matches('°').parse().unwrap();
    assert!([0.25, 0.5, 1.0, 2.0, 5.0].contains(&band), "{note}");
    assert!(shown >= 30 && shown < points / 4, "{note}");
    // A marker per positive sample, and the legend's.
    let markers = svg.matches("<circle").count();
    assert!(
        markers > shown * 3 / 4 && markers <= shown + 1,
        "{markers} markers: {note}"
    );
    let png = std::fs::read(out.join("plot.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}

/// The README's worked example on the fixture: the raw scan converted with `--beam-flux 1`
/// (its DSF the detector's signal), `plastic` fitted with a free gain to the DSF itself.
#[test]
fn a_raw_scan_fits_plastic_with_a_free_gain_to_its_dsf() {
    let tmp = fresh_dir("real-scan-plastic");
    let (raw, conv, out) = (tmp.join("scan_uA.txt"), tmp.join("conv"), tmp.join("fit"));
    let dsf = converted(&raw, &conv);
    let (code, stdout, err) = support::fit(
        &["--model", "plastic", "--gain", "free", "--objective", "dsf"],
        &dsf,
        &out,
    );
    assert_eq!(code, 0, "{err}");
    // Reflection only: trans's transmission would be unseen; plastic's gain, grey colour and
    // rspec are not told apart, and the report says so, while the roughness is determined.
    assert!(stdout.contains("objective dsf"), "{stdout}");
    assert!(
        stdout.contains("A1, A4, the gain are not determined by these data"),
        "{stdout}"
    );
    let json = std::fs::read_to_string(out.join("report.json")).unwrap();
    assert!(json.contains("\"gain\": {\"value\": "), "{json}");
    let a5 = support::report_value(&json, "A5");
    assert!(a5 > 0.01 && a5 < 1.0, "A5 {a5}");
    // The roughness keeps its standard error.
    let a5_entry = json
        .split("\"A5\": ")
        .nth(1)
        .unwrap()
        .split('}')
        .next()
        .unwrap();
    assert!(!a5_entry.contains("null"), "{a5_entry}");
    let material = std::fs::read_to_string(out.join("material.rad")).unwrap();
    assert!(
        material.contains("void plastic plastic\n0\n0\n5 "),
        "{material}"
    );
}
