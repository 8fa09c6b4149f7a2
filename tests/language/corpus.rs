//! Every `.cal` file shipped with Radiance parses without syntax errors, and printing
//! its tree and parsing that again gives the same tree.

use crate::support;

use radcal::syntax::parser::parse;

#[test]
fn radiance_library_parses_and_round_trips() {
    let radiance = support::radiance();
    let files = radiance.cal_files();
    assert!(
        files.len() >= 100,
        "expected at least 100 .cal files in {}, found {}: the Radiance install looks broken",
        radiance.lib.display(),
        files.len()
    );

    let mut failures = Vec::new();
    for path in &files {
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        let bytes =
            std::fs::read(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
        let source = String::from_utf8_lossy(&bytes);

        let parsed = parse(&source);
        if !parsed.errors.is_empty() {
            let rendered: String = parsed
                .errors
                .iter()
                .map(|d| d.render(&name, &source))
                .collect();
            failures.push(format!(
                "{name}: {} syntax error(s)\n{rendered}",
                parsed.errors.len()
            ));
            continue;
        }

        let printed = parsed.program.to_string();
        let reparsed = parse(&printed);
        if !reparsed.errors.is_empty() {
            let printed_name = format!("{name} (printed)");
            let rendered: String = reparsed
                .errors
                .iter()
                .map(|d| d.render(&printed_name, &printed))
                .collect();
            failures.push(format!(
                "{name}: the printed tree does not parse\n{rendered}"
            ));
            continue;
        }
        let (before, after) = (
            parsed.program.without_spans(),
            reparsed.program.without_spans(),
        );
        if before != after {
            let first = before
                .stmts
                .iter()
                .zip(&after.stmts)
                .position(|(a, b)| a != b);
            let detail = match first {
                Some(i) => format!(
                    "first differing statement #{i}:\n  parsed:   {}\n  reparsed: {}\n  parsed tree:   {:?}\n  reparsed tree: {:?}",
                    before.stmts[i], after.stmts[i], before.stmts[i], after.stmts[i]
                ),
                None => format!(
                    "statement counts differ: {} parsed, {} reparsed",
                    before.stmts.len(),
                    after.stmts.len()
                ),
            };
            failures.push(format!(
                "{name}: printing and parsing again changes the tree\n{detail}"
            ));
        }
    }

    assert!(
        failures.is_empty(),
        "{} of {} Radiance .cal files failed:\n\n{}",
        failures.len(),
        files.len(),
        failures.join("\n")
    );
}
