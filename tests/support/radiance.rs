//! The real Radiance binaries, as reference.
//!
//! Radiance comes from the `pyradiance` wheel, which bundles the command-line tools
//! (`rcalc`, `icalc`, ...) and Radiance's library of `.cal` files. On first use,
//! [`radiance()`] makes a Python venv at `<target>/radiance-ref`, installs the wheel
//! into it, checks that `rcalc` works, and writes a marker so later runs skip all that.
//!
//! Tests run in parallel threads, and several test binaries may run in parallel
//! processes, so the install is guarded by a `OnceLock` (threads) and by a lock file
//! `<target>/radiance-ref.lock` made with `create_new` (processes).
//!
//! Nothing here passes silently: if Radiance cannot be installed, every caller panics
//! with what failed and how to fix it.

use std::fs::{self, OpenOptions};
use std::io::{ErrorKind, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, SystemTime};

/// The pinned wheel.
pub const PYRADIANCE: &str = "pyradiance==1.3.1";

/// A lock file older than this is left over from a killed run, and is removed.
const STALE_LOCK: Duration = Duration::from_secs(15 * 60);

/// Where the reference Radiance lives.
#[derive(Debug, Clone)]
pub struct Radiance {
    /// The wheel's `pyradiance/bin`: `rcalc`, `icalc`, `cnt`, ...
    pub bin: PathBuf,
    /// The wheel's `pyradiance/lib`: Radiance's `.cal` library (the `RAYPATH` directory).
    pub lib: PathBuf,
}

impl Radiance {
    /// A command running `<bin>/<tool>`, with `RAYPATH` set to `.:<lib>`.
    pub fn command(&self, tool: &str) -> Command {
        let mut cmd = Command::new(self.bin.join(tool));
        cmd.env("RAYPATH", self.raypath());
        cmd
    }

    /// `RAYPATH` for the tools: `.:<lib>`.
    pub fn raypath(&self) -> String {
        format!(".:{}", self.lib.display())
    }

    /// Every `*.cal` file in the wheel's lib directory, sorted.
    pub fn cal_files(&self) -> Vec<PathBuf> {
        let entries = fs::read_dir(&self.lib).unwrap_or_else(|e| {
            panic!(
                "cannot list the Radiance library {}: {e}",
                self.lib.display()
            )
        });
        let mut files: Vec<PathBuf> = entries
            .map(|e| {
                e.unwrap_or_else(|e| {
                    panic!(
                        "cannot list the Radiance library {}: {e}",
                        self.lib.display()
                    )
                })
                .path()
            })
            .filter(|p| p.extension().is_some_and(|x| x == "cal") && p.is_file())
            .collect();
        files.sort();
        files
    }
}

/// The reference Radiance, installed on first use (see the module docs).
///
/// Panics, with a message saying what failed and how to fix it, if it cannot be installed.
pub fn radiance() -> &'static Radiance {
    static CELL: OnceLock<Result<Radiance, String>> = OnceLock::new();
    match CELL.get_or_init(install) {
        Ok(r) => r,
        Err(msg) => panic!("{msg}"),
    }
}

/// `$CARGO_TARGET_DIR` if set (relative to the crate if relative), else `<crate>/target`.
fn target_dir() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(dir) if !dir.is_empty() => manifest.join(dir),
        _ => manifest.join("target"),
    }
}

/// How to install by hand, for failure messages.
fn fix_hint(venv: &Path) -> String {
    let v = venv.display();
    format!(
        "To fix: install python3 with venv support (e.g. `apt-get install python3-venv`) and make\n\
         sure pip can reach its package index, or install by hand:\n\
         \x20   python3 -m venv {v} && {v}/bin/pip install {PYRADIANCE}\n\
         (then re-run the tests; delete {v} to start over)."
    )
}

/// Describes a finished command for failure messages.
fn describe(out: &Output) -> String {
    format!(
        "{}\n--- stdout ---\n{}\n--- stderr ---\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout).trim_end(),
        String::from_utf8_lossy(&out.stderr).trim_end()
    )
}

/// Runs `cmd` to completion; `Err` with the whole story if it cannot start or fails.
fn run(what: &str, cmd: &mut Command, venv: &Path) -> Result<Output, String> {
    let shown = format!("{cmd:?}");
    let out = cmd
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("Radiance reference install: {what} failed to start.\ncommand: {shown}\nerror: {e}\n\n{}", fix_hint(venv)))?;
    if !out.status.success() {
        return Err(format!(
            "Radiance reference install: {what} failed.\ncommand: {shown}\n{}\n\n{}",
            describe(&out),
            fix_hint(venv)
        ));
    }
    Ok(out)
}

/// Holds the cross-process lock file; removes it when dropped (also on panic).
struct LockGuard(PathBuf);

impl Drop for LockGuard {
    fn drop(&mut self) {
        let _ = fs::remove_file(&self.0);
    }
}

fn lock(path: &Path) -> Result<LockGuard, String> {
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    let mut warned = false;
    loop {
        match OpenOptions::new().write(true).create_new(true).open(path) {
            Ok(mut f) => {
                let _ = writeln!(f, "{}", std::process::id());
                return Ok(LockGuard(path.to_path_buf()));
            }
            Err(e) if e.kind() == ErrorKind::AlreadyExists => {
                let age = fs::metadata(path)
                    .and_then(|m| m.modified())
                    .ok()
                    .and_then(|t| SystemTime::now().duration_since(t).ok());
                if age.is_some_and(|a| a > STALE_LOCK) {
                    eprintln!("radiance-ref: removing stale lock {}", path.display());
                    let _ = fs::remove_file(path);
                    continue;
                }
                if !warned {
                    eprintln!(
                        "radiance-ref: waiting for another process to install Radiance ({})",
                        path.display()
                    );
                    warned = true;
                }
                std::thread::sleep(Duration::from_millis(250));
            }
            Err(e) => {
                return Err(format!(
                    "cannot create the lock file {}: {e}",
                    path.display()
                ));
            }
        }
    }
}

/// Finds `<venv>/lib/python3*/site-packages/pyradiance` with its `bin` and `lib`.
fn locate(venv: &Path) -> Option<Radiance> {
    let mut pys: Vec<PathBuf> = fs::read_dir(venv.join("lib"))
        .ok()?
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("python3"))
        .map(|e| e.path().join("site-packages").join("pyradiance"))
        .filter(|p| p.join("bin").is_dir() && p.join("lib").is_dir())
        .collect();
    pys.sort();
    let pkg = pys.pop()?;
    Some(Radiance {
        bin: pkg.join("bin"),
        lib: pkg.join("lib"),
    })
}

/// `echo 3 | rcalc -e '$1=-$1^2'` must print 9 (unary minus binds tighter than `^`).
fn sanity_check(r: &Radiance, venv: &Path) -> Result<(), String> {
    let mut cmd = r.command("rcalc");
    cmd.args(["-e", "$1=-$1^2"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let shown = format!("{cmd:?}");
    let fail = |detail: String| {
        format!(
            "Radiance reference install: sanity check `echo 3 | rcalc -e '$1=-$1^2'` failed.\ncommand: {shown}\n{detail}\n\n{}",
            fix_hint(venv)
        )
    };
    let mut child = cmd.spawn().map_err(|e| fail(format!("error: {e}")))?;
    child
        .stdin
        .take()
        .expect("stdin is piped")
        .write_all(b"3\n")
        .map_err(|e| fail(format!("error writing stdin: {e}")))?;
    let out = child
        .wait_with_output()
        .map_err(|e| fail(format!("error: {e}")))?;
    if !out.status.success() || String::from_utf8_lossy(&out.stdout).trim() != "9" {
        return Err(fail(format!("expected output `9`\n{}", describe(&out))));
    }
    Ok(())
}

fn install() -> Result<Radiance, String> {
    let target = target_dir();
    let venv = target.join("radiance-ref");
    let marker = venv.join(".radcal-ok");
    let ready = || {
        if marker.is_file() {
            locate(&venv)
        } else {
            None
        }
    };
    if let Some(r) = ready() {
        return Ok(r);
    }

    let _guard = lock(&target.join("radiance-ref.lock"))?;
    // Another process may have finished while we waited.
    if let Some(r) = ready() {
        return Ok(r);
    }
    let _ = fs::remove_file(&marker);
    eprintln!(
        "radiance-ref: installing {PYRADIANCE} into {} (once; takes a minute)",
        venv.display()
    );

    if !venv.join("bin").join("pip").is_file() {
        run(
            "`python3 -m venv`",
            Command::new("python3").arg("-m").arg("venv").arg(&venv),
            &venv,
        )?;
    }
    run(
        &format!("`pip install {PYRADIANCE}`"),
        Command::new(venv.join("bin").join("pip")).args([
            "install",
            "--no-input",
            "--disable-pip-version-check",
            PYRADIANCE,
        ]),
        &venv,
    )?;
    let r = locate(&venv).ok_or_else(|| {
        format!(
            "Radiance reference install: `pip install {PYRADIANCE}` succeeded, but no\n\
             {}/lib/python3*/site-packages/pyradiance/{{bin,lib}} was found.\n\n{}",
            venv.display(),
            fix_hint(&venv)
        )
    })?;
    sanity_check(&r, &venv)?;
    fs::write(&marker, format!("{PYRADIANCE}\n"))
        .map_err(|e| format!("cannot write {}: {e}", marker.display()))?;
    Ok(r)
}
