//! `radcal rcalc` on an input that pauses (a pipe whose writer is slow, a terminal): what has
//! come is computed and written before more is waited for, by the interpreter, the native
//! code's blocks of records and its read-ahead alike; a fatal error stops at once.

use crate::support;
use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Long enough for a loaded machine; a run that waits for the input's end never gets there.
const PATIENCE: Duration = Duration::from_secs(60);

const ENGINES: [&[&str]; 3] = [&["--interp"], &["--jit-after=0"], &[]];

fn spawn(engine: &[&str], program: &str) -> Child {
    spawn_with(engine, &[], program)
}

fn spawn_with(engine: &[&str], options: &[&str], program: &str) -> Child {
    support::radcal_command()
        .arg("rcalc")
        .args(engine)
        .args(options)
        .args(["-e", program])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("radcal runs")
}

/// Records 1 to `n`, one number a line, written to the child's input, which stays open.
fn feed(child: &mut Child, n: usize) -> std::process::ChildStdin {
    let mut stdin = child.stdin.take().expect("piped");
    let text: String = (1..=n).map(|k| format!("{k}\n")).collect();
    stdin.write_all(text.as_bytes()).expect("the records go in");
    stdin.flush().expect("flushed");
    stdin
}

#[test]
fn what_came_is_written_before_more_is_waited_for() {
    // Past the interpreter's first 1,024 records, one block of 4,096 and part of the next;
    // then part of a line, which waits for its end.
    const N: usize = 6000;
    for engine in ENGINES {
        let mut child = spawn(engine, "$1=$1*2");
        let mut stdin = feed(&mut child, N);
        stdin.write_all(b"60").expect("part of a line goes in");
        stdin.flush().expect("flushed");
        let stdout = child.stdout.take().expect("piped");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                if tx.send(line.expect("text")).is_err() {
                    break;
                }
            }
        });
        let lines = receive(&rx, &mut child, N, &format!("{engine:?}"));
        for (k, line) in lines.iter().enumerate() {
            assert_eq!(
                line,
                &(2 * (k + 1)).to_string(),
                "{engine:?}, record {}",
                k + 1
            );
        }
        stdin.write_all(b"01\n").expect("the line's end goes in");
        stdin.flush().expect("flushed");
        match rx.recv_timeout(PATIENCE) {
            Ok(line) => assert_eq!(line, "12002", "{engine:?}"),
            Err(_) => {
                let _ = child.kill();
                panic!("{engine:?}: the last record not written");
            }
        }
        drop(stdin);
        let status = child.wait().expect("radcal ends");
        assert!(status.success(), "{engine:?}: {status}");
    }
}

#[test]
fn a_fatal_error_stops_without_waiting_for_more_input() {
    for engine in ENGINES {
        let mut child = spawn(engine, "$1=$1;$2=if($1-2000,nosuch,$1)");
        let stdin = feed(&mut child, 6000);
        let deadline = Instant::now() + PATIENCE;
        let status = loop {
            if let Some(status) = child.try_wait().expect("radcal's status") {
                break status;
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                panic!("{engine:?}: still running after the fatal error, waiting for input");
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        drop(stdin);
        assert!(!status.success(), "{engine:?}: {status}");
        let mut err = String::new();
        child
            .stderr
            .take()
            .expect("piped")
            .read_to_string(&mut err)
            .expect("text");
        assert!(err.contains("nosuch"), "{engine:?}: {err}");
        let mut out = String::new();
        child
            .stdout
            .take()
            .expect("piped")
            .read_to_string(&mut out)
            .expect("text");
        let want: String = (1..=2000).map(|k| format!("{k}\t{k}\n")).collect();
        assert_eq!(out, format!("{want}2001"), "{engine:?}");
    }
}

/// `n` records (lines, doubles) from `rx` within [`PATIENCE`], or says how many came.
fn receive<T>(rx: &mpsc::Receiver<T>, child: &mut Child, n: usize, what: &str) -> Vec<T> {
    let deadline = Instant::now() + PATIENCE;
    let mut got = Vec::new();
    while got.len() < n {
        let wait = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(wait) {
            Ok(v) => got.push(v),
            Err(_) => {
                let _ = child.kill();
                panic!(
                    "{what}: {} of {n} records written while the input waits for more",
                    got.len()
                );
            }
        }
    }
    got
}

#[test]
fn binary_records_that_came_are_written_before_more_are_waited_for() {
    // Past the interpreter's first 1,024 records, one block of 4,096 and part of the next;
    // then half a record, which waits for its other half.
    const N: usize = 6000;
    for engine in ENGINES {
        let mut child = spawn_with(engine, &["-id1", "-od"], "$1=$1*2");
        let mut stdin = child.stdin.take().expect("piped");
        let mut bytes: Vec<u8> = (1..=N).flat_map(|k| (k as f64).to_ne_bytes()).collect();
        let last = ((N + 1) as f64).to_ne_bytes();
        bytes.extend_from_slice(&last[..3]);
        stdin.write_all(&bytes).expect("the records go in");
        stdin.flush().expect("flushed");
        let mut stdout = child.stdout.take().expect("piped");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut b = [0u8; 8];
            while stdout.read_exact(&mut b).is_ok() {
                if tx.send(f64::from_ne_bytes(b)).is_err() {
                    break;
                }
            }
        });
        let got = receive(&rx, &mut child, N, &format!("{engine:?}"));
        for (k, v) in got.iter().enumerate() {
            assert_eq!(*v, 2.0 * (k + 1) as f64, "{engine:?}, record {}", k + 1);
        }
        stdin.write_all(&last[3..]).expect("the rest goes in");
        stdin.flush().expect("flushed");
        let got = receive(&rx, &mut child, 1, &format!("{engine:?}, the last record"));
        assert_eq!(got, [2.0 * (N + 1) as f64], "{engine:?}");
        drop(stdin);
        let status = child.wait().expect("radcal ends");
        assert!(status.success(), "{engine:?}: {status}");
        assert!(
            rx.recv_timeout(PATIENCE).is_err(),
            "{engine:?}: more output"
        );
    }
}
