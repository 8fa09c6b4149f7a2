//! Bad input and failing devices (issue 19): one test per class of failure, each run as a
//! user runs radcal, through the binary. Every one of them failed before its fix: a panic, a
//! hang, an exit status of 0, or data written over.

use crate::support::{calfile, edited_dsf, fresh_dir, model_scans, radcal, radcal_command};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

/// Runs `radcal ARGS` with standard output on `/dev/full`: exit status and stderr.
fn to_full_device(args: &[&str]) -> (i32, String) {
    let full = std::fs::File::create("/dev/full").expect("/dev/full opens");
    let out = radcal_command()
        .args(args)
        .stdout(full)
        .stderr(Stdio::piped())
        .output()
        .expect("radcal runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Runs `radcal ARGS`, killed after `limit`: exit status and stderr, or `None` if it ran on.
fn within(limit: Duration, args: &[&str]) -> Option<(i32, String)> {
    let mut child = radcal_command()
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("radcal runs");
    let started = Instant::now();
    while started.elapsed() < limit {
        if let Some(status) = child.try_wait().expect("the child can be waited for") {
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                let _ = std::io::Read::read_to_string(&mut e, &mut err);
            }
            return Some((status.code().unwrap_or(-1), err));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    None
}

/// A copy of the DSF file `from` with every value zero.
fn zeroed(from: &str, to: &Path) -> String {
    edited_dsf(from, to, |t, p, _| Some(format!("{t} {p} 0")))
}

#[test]
fn output_lost_to_a_full_device_is_an_error() {
    let dir = fresh_dir("hardening-full");
    let files = model_scans(&dir);
    let warns = dir.join("warns.cal");
    std::fs::write(&warns, "y = sin(1, 2);\n").unwrap();
    for args in [
        vec!["lint", "--explain", "CAL001"],
        vec!["data", "info", &files[0]],
        vec!["lint", warns.to_str().unwrap()],
    ] {
        let (code, err) = to_full_device(&args);
        assert_eq!(code, 1, "radcal {}: {err}", args.join(" "));
        assert!(
            err.contains("cannot write to standard output") && !err.contains("panicked"),
            "radcal {}: {err}",
            args.join(" ")
        );
    }
}

#[test]
fn an_incidence_without_usable_data_is_refused_without_a_hang() {
    let dir = fresh_dir("hardening-zero");
    let files = model_scans(&dir);
    let zero = zeroed(&files[0], &dir.join("zero.dsf"));
    let out = dir.join("out");
    let out = out.to_str().unwrap();
    for objective in ["seed", "ngan", "relative"] {
        for data in [vec![zero.as_str()], vec![zero.as_str(), files[1].as_str()]] {
            let mut args = vec![
                "fit",
                "--model",
                "trans",
                "--objective",
                objective,
                "--out",
                out,
            ];
            args.push("--data");
            args.extend(data.iter().copied());
            let Some((code, err)) = within(Duration::from_secs(60), &args) else {
                panic!("radcal {} ran past a minute", args.join(" "));
            };
            if data.len() == 1 || objective == "relative" {
                assert_eq!(code, 1, "radcal {}: {err}", args.join(" "));
                assert!(err.contains("positive value"), "{err}");
            } else {
                // Zeros beside a good incidence are data the seed's objectives can weigh.
                assert_eq!(code, 0, "radcal {}: {err}", args.join(" "));
            }
            let _ = std::fs::remove_dir_all(out);
        }
    }
}

#[test]
fn a_material_radiance_would_refuse_is_never_written() {
    let dir = fresh_dir("hardening-refused");
    let files = model_scans(&dir);
    let out = dir.join("out");
    let model = calfile("newTrans_brtd.cal");
    for (m, params, why) in [
        (
            model.as_str(),
            "1,1",
            "transfunc takes at least 6 real arguments, not 2",
        ),
        (
            "trans",
            "1,1,1,0.05,0.1,0.8",
            "trans takes exactly 7 real arguments, not 6",
        ),
    ] {
        let (code, _, err) = crate::support::fit(&["--model", m, "--params", params], &files, &out);
        assert_eq!(code, 1, "{err}");
        assert!(err.contains(why), "{err}");
        assert!(!out.join("material.rad").exists());
    }
}

#[test]
fn contradictory_settings_are_refused() {
    let dir = fresh_dir("hardening-contradiction");
    let files = model_scans(&dir);
    let (code, _, err) = crate::support::fit(
        &[
            "--model",
            &calfile("newTrans_brtd.cal"),
            "--params",
            "1,1,1,0.0287632,0.6,0.5,0.3",
            "--free",
            "A5",
            "--fix",
            "A5=0.7",
        ],
        &files,
        &dir.join("out"),
    );
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("A5 is both in --free and in --fix"), "{err}");
}

#[test]
fn no_output_overwrites_an_input_or_another_fit() {
    let dir = fresh_dir("hardening-overwrite");
    let files = model_scans(&dir);
    let before = std::fs::read(&files[0]).unwrap();
    // data convert into the inputs' own folder, with a grid that would change them.
    let (code, _, err) = radcal(&[
        "data",
        "convert",
        "--to",
        "dsf",
        "--grid",
        "20",
        "-o",
        dir.to_str().unwrap(),
        &files[0],
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("is one of the inputs: not overwritten"),
        "{err}"
    );
    assert_eq!(std::fs::read(&files[0]).unwrap(), before);
    // Two inputs of the same stem into one folder: the second is not written over the first.
    let other = fresh_dir("hardening-overwrite-other");
    let twin = other.join(PathBuf::from(&files[0]).file_name().unwrap());
    std::fs::copy(&files[1], &twin).unwrap();
    let conv = dir.join("conv");
    let (code, _, err) = radcal(&[
        "data",
        "convert",
        "--to",
        "dsf",
        "-o",
        conv.to_str().unwrap(),
        &files[0],
        twin.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("written already"), "{err}");
    // A fit of one model, then a fit of another into the same folder.
    let out = dir.join("fit");
    let cal = [
        "--model",
        &calfile("newTrans_brtd.cal"),
        "--params",
        "1,1,1,0.0287632,0.6,0.5,0.3",
    ];
    let (code, _, err) = crate::support::fit(&cal, &files, &out);
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = crate::support::fit(&["--model", "trans"], &files, &out);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("holds the fit of newTrans_brtd.cal"), "{err}");
    assert!(out.join("newTrans_brtd.cal").exists());
    // --out naming a file.
    let (code, _, err) =
        crate::support::fit(&["--model", "trans"], &files, &out.join("report.txt"));
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("is a file, not a folder"), "{err}");
}

#[test]
fn a_model_failing_at_every_sample_is_refused_with_the_count() {
    let dir = fresh_dir("hardening-failing");
    let files = model_scans(&dir);
    for (body, kind) in [
        ("A7/(A7-A7)", "range error"),
        ("sqrt(-1-A7)", "domain error"),
    ] {
        let cal = dir.join("failing.cal");
        std::fs::write(&cal, format!("brtd(lx, ly, lz, om) = {body};\n")).unwrap();
        let (code, _, err) = crate::support::fit(
            &[
                "--model",
                cal.to_str().unwrap(),
                "--params",
                "1,1,1,0,1,1,0.5",
            ],
            &files,
            &dir.join(format!("out-{}", kind.replace(' ', "-"))),
        );
        assert_eq!(code, 1, "{body}: {err}");
        assert!(err.contains("at every one of the"), "{body}: {err}");
        assert!(err.contains(kind), "{body}: {err}");
    }
}

#[test]
fn a_beam_flux_for_calibrated_data_is_said_to_be_unused() {
    let dir = fresh_dir("hardening-flux");
    let files = model_scans(&dir);
    let conv = dir.join("conv");
    let (code, _, err) = radcal(&[
        "data",
        "convert",
        "--to",
        "dsf",
        "--beam-flux",
        "2",
        "-o",
        conv.to_str().unwrap(),
        &files[0],
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("already calibrated"), "{err}");
}

#[test]
fn grids_too_fine_are_refused_before_anything_is_allocated() {
    let dir = fresh_dir("hardening-grid");
    let files = model_scans(&dir);
    let synth_out = dir.join("synth");
    let conv = dir.join("conv");
    for (args, count) in [
        (
            vec![
                "synth",
                "--model",
                "trans",
                "--params",
                "1,1,1,0.05,0.1,0.8,0.5",
                "--thetas",
                "0",
                "--grid",
                "0.001",
                "-o",
                synth_out.to_str().unwrap(),
            ],
            "32400000000 samples",
        ),
        (
            vec![
                "data",
                "convert",
                "--to",
                "dsf",
                "--grid",
                "0.001",
                "-o",
                conv.to_str().unwrap(),
                &files[0],
            ],
            "180000 x 360000 cells",
        ),
    ] {
        let Some((code, err)) = within(Duration::from_secs(20), &args) else {
            panic!("radcal {} ran past 20 s", args.join(" "));
        };
        assert_eq!(code, 1, "radcal {}: {err}", args.join(" "));
        assert!(err.contains(count), "{err}");
    }
}

#[test]
fn every_command_evaluates_as_deep_as_rcalc() {
    let dir = fresh_dir("hardening-depth");
    let cal = dir.join("deep.cal");
    std::fs::write(
        &cal,
        "depth(n) = if(n - .5, 1 + depth(n - 1), 0);\n\
         brtd(lx, ly, lz, om) = A7 * depth(20000) / 20000;\n",
    )
    .unwrap();
    let cal = cal.to_str().unwrap();
    let mut rcalc = radcal_command()
        .args(["rcalc", "-f", cal, "-e", "A7 = 1; $1 = depth(20000)"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::io::Write::write_all(&mut rcalc.stdin.take().unwrap(), b"1\n").unwrap();
    let out = rcalc.wait_with_output().unwrap();
    assert_eq!(String::from_utf8_lossy(&out.stdout), "20000\n");
    // synth, eval and fit evaluate the same function as deep (once a limit of 1 MiB of
    // stack against rcalc's 1 GiB: "recursion too deep").
    let (code, _, err) = radcal(&[
        "eval",
        "--model",
        cal,
        "--params",
        "1,1,1,0,1,1,0.5",
        "--thetas",
        "0",
        "--grid",
        "30",
        "--hemisphere",
        "transmission",
        "-o",
        dir.join("eval").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let data = dir.join("data");
    let (code, _, err) = radcal(&[
        "synth",
        "--model",
        cal,
        "--params",
        "1,1,1,0,1,1,0.5",
        "--thetas",
        "0",
        "--grid",
        "10",
        "-o",
        data.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let files = crate::support::files_in(&data);
    let (code, _, err) = crate::support::fit(
        &[
            "--model",
            cal,
            "--params",
            "1,1,1,0,1,1,0.4",
            "--free",
            "A7",
        ],
        &files,
        &dir.join("fit"),
    );
    assert_eq!(code, 0, "{err}");
}

#[test]
fn runtime_errors_of_a_model_name_their_place() {
    let dir = fresh_dir("hardening-place");
    let files = model_scans(&dir);
    for (name, text, said) in [
        (
            "rec.cal",
            "f(x) = f(x) + 1;\nbrtd(lx, ly, lz, om) = f(1) * A7;\n",
            "rec.cal:1:1: f`rec(): recursion too deep",
        ),
        (
            "undef.cal",
            "brtd(lx, ly, lz, om) =\n  nothere * A7;\n",
            "undef.cal:2:3: nothere`undef: undefined variable",
        ),
    ] {
        let cal = dir.join(name);
        std::fs::write(&cal, text).unwrap();
        let cal = cal.to_str().unwrap();
        let (code, _, err) = radcal(&[
            "synth",
            "--model",
            cal,
            "--params",
            "1,1,1,0,1,1,0.5",
            "--thetas",
            "0",
            "--grid",
            "30",
            "-o",
            dir.join("s").to_str().unwrap(),
        ]);
        assert_eq!(code, 1, "{err}");
        assert!(err.contains(said), "{err}");
        let (code, _, err) = radcal(&[
            "eval",
            "--model",
            cal,
            "--params",
            "1,1,1,0,1,1,0.5",
            "--thetas",
            "0",
            "--grid",
            "30",
            "-o",
            dir.join("e").to_str().unwrap(),
        ]);
        assert_eq!(code, 1, "{err}");
        assert!(err.contains(said), "{err}");
        let (code, _, err) = crate::support::fit(
            &["--model", cal, "--params", "1,1,1,0,1,1,0.5"],
            &files,
            &dir.join(format!("fit-{name}")),
        );
        assert_eq!(code, 1, "{err}");
        assert!(err.contains(said), "{err}");
    }
}

#[test]
fn a_nul_byte_ends_what_rcalc_reads_of_its_line() {
    let dir = fresh_dir("hardening-nul");
    let cal = dir.join("nul.cal");
    std::fs::write(&cal, b"x = 1;\ny = 2 \0 + ;\n").unwrap();
    let (code, out, err) = radcal(&["rcalc", "-n", "-f", cal.to_str().unwrap(), "-e", "$1=x"]);
    assert_eq!((code, out.as_str()), (0, "1\n"), "{err}");
}

/// What each class of bad input is told, as a user reads it (the temporary folder written
/// `DIR`, the crate's `CRATE`): one snapshot, so that a message that loses its place or its reason shows.
#[test]
fn the_messages_of_bad_input_with_their_places() {
    let dir = fresh_dir("hardening-messages");
    let files = model_scans(&dir);
    let d = dir.to_str().unwrap().to_owned();
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_owned()
    };
    let undef = write("undef.cal", "brtd(lx, ly, lz, om) =\n  nothere * A7;\n");
    let broken = write("broken.cal", "brtd(lx, ly, lz, om) = (A7 * ;\n");
    let failing = write("failing.cal", "brtd(lx, ly, lz, om) = sqrt(-1 - A7);\n");
    let zero = zeroed(&files[0], &dir.join("zero.dsf"));
    let out = format!("{d}/out");
    let model = calfile("newTrans_brtd.cal");
    let runs: Vec<Vec<&str>> = vec![
        vec![
            "fit",
            "--model",
            &undef,
            "--params",
            "1,1,1,0,1,1,0.5",
            "--out",
            &out,
            "--data",
            &files[0],
        ],
        vec![
            "fit",
            "--model",
            &broken,
            "--params",
            "1,1,1,0,1,1,0.5",
            "--out",
            &out,
            "--data",
            &files[0],
        ],
        vec![
            "fit",
            "--model",
            &failing,
            "--params",
            "1,1,1,0,1,1,0.5",
            "--out",
            &out,
            "--data",
            &files[0],
        ],
        vec![
            "fit", "--model", &model, "--params", "1,1", "--out", &out, "--data", &files[0],
        ],
        vec![
            "fit", "--model", "trans", "--free", "A5", "--fix", "A5=0.7", "--out", &out, "--data",
            &files[0],
        ],
        vec![
            "fit",
            "--model",
            "trans",
            "--objective",
            "relative",
            "--out",
            &out,
            "--data",
            &zero,
            &files[1],
        ],
        vec![
            "synth",
            "--model",
            "trans",
            "--params",
            "1,1,1,0.05,0.1,0.8,0.5",
            "--thetas",
            "0",
            "--grid",
            "0.001",
            "-o",
            &out,
        ],
        vec!["data", "convert", "--to", "dsf", "-o", &d, &files[0]],
        vec![
            "data", "convert", "--to", "dsf", "--grid", "0.001", "-o", &out, &files[0],
        ],
    ];
    let mut seen = String::new();
    for args in runs {
        let (code, _, err) = radcal(&args);
        let root = env!("CARGO_MANIFEST_DIR");
        let shown = args.join(" ").replace(&d, "DIR").replace(root, "CRATE");
        let err = err.replace(&d, "DIR").replace(root, "CRATE");
        seen.push_str(&format!("$ radcal {shown}\nexit {code}\n{err}\n"));
    }
    insta::assert_snapshot!(seen);
}
