//! `radcal lint`: the files (or `--material` scenes) checked and the findings printed.

use super::*;

pub(super) fn lint_main(
    host: &str,
    format: &str,
    (syntax_only, load, mut context): (bool, &[String], Vec<String>),
    explain: Option<&str>,
    material: Option<&std::path::Path>,
    files: &[std::path::PathBuf],
) -> ExitCode {
    if let Some(code) = explain {
        return match crate::lint::explain(code) {
            Some(doc) => {
                let mut out = Out::new();
                out.put(&doc);
                out.finish(ExitCode::SUCCESS)
            }
            None => {
                say!("radcal lint: no rule {code}");
                ExitCode::from(2)
            }
        };
    }
    let Some(host) = crate::host::Host::parse(host) else {
        say!(
            "radcal lint: unknown host {host} (rcalc, rtrace, pcomb, icalc, ev, rcomb or gensurf)"
        );
        return ExitCode::from(2);
    };
    let json = match format {
        "text" => false,
        "json" => true,
        _ => {
            say!("radcal lint: unknown format {format} (text or json)");
            return ExitCode::from(2);
        }
    };
    let raypath = std::env::var("RAYPATH").ok();
    let mut sources: Vec<(String, String)> =
        context.drain(..).map(|e| ("-e".to_owned(), e)).collect();
    for f in load {
        let Some(path) = crate::host::raypath::find_file(f, raypath.as_deref()) else {
            say!("radcal lint: cannot find file \"{f}\"");
            return ExitCode::from(2);
        };
        match std::fs::read(&path) {
            Ok(b) => sources.push((
                path.display().to_string(),
                String::from_utf8_lossy(&b).into_owned(),
            )),
            Err(e) => {
                say!("{}: cannot read: {e}", path.display());
                return ExitCode::from(2);
            }
        }
    }
    let mut status = 0u8;
    let mut report = Report {
        json,
        objects: Vec::new(),
        out: Out::new(),
    };
    // A broken -e or -f source is an error of its own (rcalc would stop there).
    for (name, text) in &sources {
        let errors = crate::syntax::parser::parse(text).errors;
        if !errors.is_empty() {
            status = 1;
        }
        report.add(name, text, &errors);
    }
    context = sources.into_iter().map(|(_, t)| t).collect();
    let settings = crate::lint::Settings {
        host,
        syntax_only,
        context,
    };
    if let Some(scene) = material {
        let text = match std::fs::read(scene) {
            Ok(b) => String::from_utf8_lossy(&b).into_owned(),
            Err(e) => {
                say!("{}: cannot read: {e}", scene.display());
                return ExitCode::from(2);
            }
        };
        for (name, src, found) in
            crate::lint::material::check_material(scene, &text, raypath.as_deref())
        {
            if crate::lint::has_errors(&found) {
                status = 1;
            }
            report.add(&name, &src, &found);
        }
    }
    for f in files {
        let name = f.display().to_string();
        let text = match std::fs::read(f) {
            Ok(b) => String::from_utf8_lossy(&b).into_owned(),
            Err(e) => {
                say!("{name}: cannot read: {e}");
                status = 2;
                continue;
            }
        };
        let found = crate::lint::check(&text, &settings);
        if crate::lint::has_errors(&found) && status == 0 {
            status = 1;
        }
        report.add(&name, &text, &found);
    }
    if report.json {
        let json = crate::lint::to_json(&report.objects);
        report.out.put(&json);
    }
    report.out.finish(ExitCode::from(status))
}

/// Where findings go: JSON objects kept for the end, or text written as they come.
struct Report {
    json: bool,
    objects: Vec<String>,
    out: Out,
}

impl Report {
    /// The findings of the source `text` named `name`.
    fn add(&mut self, name: &str, text: &str, found: &[crate::syntax::diag::Diagnostic]) {
        if self.json {
            self.objects
                .extend(crate::lint::json_objects(name, text, found));
        } else {
            for d in found {
                self.out.put(&d.render(name, text));
            }
        }
    }
}
