//! What the fitting benches against scipy share (`mod common;` in each): the Python with
//! numpy and scipy they run their scripts in, the data written as a table both sides read,
//! and the one-line JSON the scripts print.

use radcal::fit::Point;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The crate's target folder.
pub fn target() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("target")
}

/// A bench's Python script, `benches/NAME`.
pub fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("benches")
        .join(name)
}

/// A Python with numpy and scipy: the venv target/scipy-ref, made on first use (`python3 -m
/// venv` and `pip install numpy scipy`). The error says what to install.
pub fn python() -> Result<PathBuf, String> {
    let venv = target().join("scipy-ref");
    let py = venv.join("bin/python");
    let ok = |py: &Path| {
        Command::new(py)
            .args(["-c", "import numpy, scipy"])
            .status()
            .is_ok_and(|s| s.success())
    };
    if ok(&py) {
        return Ok(py);
    }
    let run = |cmd: &mut Command| -> Result<(), String> {
        let out = cmd.output().map_err(|e| format!("{cmd:?}: {e}"))?;
        if out.status.success() {
            Ok(())
        } else {
            Err(format!(
                "{cmd:?} failed: {}",
                String::from_utf8_lossy(&out.stderr)
            ))
        }
    };
    eprintln!("making {} (numpy, scipy) ...", venv.display());
    run(Command::new("python3").args(["-m", "venv"]).arg(&venv))
        .and_then(|()| {
            run(Command::new(&py).args(["-m", "pip", "install", "-q", "numpy", "scipy"]))
        })
        .and_then(|()| {
            if ok(&py) {
                Ok(py)
            } else {
                Err(format!("{} cannot import numpy and scipy", venv.display()))
            }
        })
        .map_err(|e| {
            format!(
                "{e}\nInstall Python 3 with venv and pip (network access to PyPI), then run the bench again."
            )
        })
}

/// Writes the points as a table (`θi φi θo φo BSDF` per line, every number with the digits
/// that read back to it), the file both sides read.
pub fn write_table(path: &Path, pts: &[Point]) {
    let table: String = pts
        .iter()
        .map(|p| {
            format!(
                "{} {} {} {} {:e}\n",
                p.theta_in, p.phi_in, p.theta_out, p.phi_out, p.btdf
            )
        })
        .collect();
    std::fs::write(path, table).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

/// A number field of a JSON object (the scripts' one-line output, radcal's report.json); NaN
/// where it is missing.
pub fn field(json: &str, key: &str) -> f64 {
    let k = format!("\"{key}\": ");
    let Some(at) = json.find(&k).map(|i| i + k.len()) else {
        return f64::NAN;
    };
    json[at..]
        .split([',', '}', '\n'])
        .next()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(f64::NAN)
}
