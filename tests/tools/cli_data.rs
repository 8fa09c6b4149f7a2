//! `radcal data` from the command line: conversions, the hemisphere split, exit statuses.

use crate::support::{fixture, fresh_dir, radcal};

#[test]
fn a_scan_with_both_sides_is_split_and_grazing_samples_are_reported() {
    let dir = fresh_dir("cli-data-split");
    let d = dir.to_str().unwrap();
    let (code, _, err) = radcal(&[
        "data",
        "convert",
        "--to",
        "dsf",
        "-o",
        d,
        &fixture("data/btdf_grazing.txt"),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("2 samples at theta = 90"), "{err}");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "btdf_grazing_reflection.dsf",
            "btdf_grazing_transmission.dsf"
        ]
    );
    let t = std::fs::read_to_string(dir.join("btdf_grazing_transmission.dsf")).unwrap();
    assert_eq!(t.lines().filter(|l| !l.starts_with('#')).count(), 3);
}

#[test]
fn raw_data_needs_a_beam_and_malformed_files_fail_with_their_place() {
    let dir = fresh_dir("cli-data-raw");
    let d = dir.to_str().unwrap();
    let (code, _, err) = radcal(&[
        "data",
        "convert",
        "--to",
        "dsf",
        "-o",
        d,
        &fixture("data/raw_pgii_crlf.txt"),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("--beam"), "{err}");
    let (code, _, _) = radcal(&[
        "data",
        "convert",
        "--to",
        "table",
        "--beam-flux",
        "2",
        "-o",
        d,
        &fixture("data/raw_pgii_crlf.txt"),
    ]);
    assert_eq!(code, 0);
    let (code, _, err) = radcal(&["data", "info", &fixture("data/bad_two_numbers.txt")]);
    assert_eq!(code, 1);
    assert!(
        err.contains("bad_two_numbers.txt:4:5: expected 3 values"),
        "{err}"
    );
}
