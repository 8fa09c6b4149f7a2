//! Linting Radiance's own library (the wheel's lib/*.cal, installed by the tests under
//! target/radiance-ref) against one run of the real rcalc over each of the same files.
//!
//! `cargo bench --bench lint`. Without the reference installed, both rows are skipped with a
//! note (run `cargo test` once first).

use std::hint::black_box;
use std::path::PathBuf;

fn main() {
    divan::main();
}

fn wheel() -> Option<(PathBuf, PathBuf)> {
    let venv = concat!(env!("CARGO_MANIFEST_DIR"), "/target/radiance-ref/lib");
    let py = std::fs::read_dir(venv)
        .ok()?
        .flatten()
        .find(|e| e.file_name().to_string_lossy().starts_with("python"))?;
    let root = py.path().join("site-packages/pyradiance");
    root.join("bin/rcalc")
        .exists()
        .then(|| (root.join("bin/rcalc"), root.join("lib")))
}

fn corpus(lib: &std::path::Path) -> Vec<(PathBuf, String)> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(lib)
        .map(|d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "cal"))
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            (
                p.clone(),
                String::from_utf8_lossy(&std::fs::read(&p).unwrap_or_default()).into_owned(),
            )
        })
        .collect()
}

#[divan::bench(sample_count = 10)]
fn lint_the_corpus(b: divan::Bencher) {
    let Some((_, lib)) = wheel() else {
        eprintln!("lint_the_corpus: no Radiance reference (run `cargo test` once)");
        return;
    };
    let files = corpus(&lib);
    let settings = radcal::lint::Settings {
        host: radcal::Host::Rtrace,
        syntax_only: false,
        context: Vec::new(),
    };
    b.bench_local(|| {
        for (_, text) in &files {
            black_box(radcal::lint::check(text, &settings));
        }
    });
}

#[divan::bench(sample_count = 3)]
fn rcalc_over_the_corpus(b: divan::Bencher) {
    let Some((rcalc, lib)) = wheel() else {
        eprintln!("rcalc_over_the_corpus: no Radiance reference (run `cargo test` once)");
        return;
    };
    let files = corpus(&lib);
    b.bench_local(|| {
        for (path, _) in &files {
            let _ = std::process::Command::new(&rcalc)
                .env("RAYPATH", format!(".:{}", lib.display()))
                .args(["-n", "-w", "-f"])
                .arg(path)
                .args(["-e", "$1=0"])
                .output();
        }
    });
}
