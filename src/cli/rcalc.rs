//! `radcal rcalc`: the arguments handed to [`crate::rcalc`] as they are, on the terminal's streams.

use super::*;

pub(super) fn rcalc_main(mut args: Vec<String>) -> ExitCode {
    let mut settings = crate::rcalc::Settings {
        argv0: "rcalc".into(),
        raypath: std::env::var("RAYPATH").ok(),
        stack_budget: STACK - crate::calc::STACK_SLACK,
        jit_after: crate::rcalc::JIT_AFTER,
        stdin_fd: Some(0),
        ..crate::rcalc::Settings::default()
    };
    let mut bad = None;
    let files_start = args
        .iter()
        .position(|a| !a.starts_with('-'))
        .unwrap_or(args.len());
    let before = args.len();
    let mut k = 0;
    args.retain(|a| {
        k += 1;
        let after = a.strip_prefix("--jit-after=");
        let ours = k <= files_start && (a == "--ieee" || a == "--interp" || after.is_some());
        if ours && a == "--ieee" {
            settings.mode = crate::calc::ErrorMode::Ieee;
        }
        if ours && a == "--interp" {
            settings.engine = crate::rcalc::Engine::Interp;
        }
        if ours && let Some(n) = after {
            match n.parse() {
                Ok(n) => settings.jit_after = n,
                Err(_) => bad = Some(a.clone()),
            }
        }
        !ours
    });
    if let Some(a) = bad {
        say!("rcalc: {a}: expected a number of records");
        return ExitCode::FAILURE;
    }
    let _ = before;
    let stdin = std::io::stdin();
    // (As a named file is read: 64 KB at a time.)
    let mut input = std::io::BufReader::with_capacity(1 << 16, stdin.lock());
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::with_capacity(1 << 16, stdout.lock());
    let stderr: crate::rcalc::Stderr = Arc::new(Mutex::new(std::io::stderr()));
    let status = crate::rcalc::run(&args, &settings, &mut input, &mut out, &stderr);
    let _ = out.flush();
    ExitCode::from(u8::try_from(status).unwrap_or(1))
}
