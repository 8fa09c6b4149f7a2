//! Radiance's own library through `radcal lint`, each file as its usage notes load it (the host
//! and the `-e`/`-f` companions of `fixtures/lint-corpus/hosts.tsv`): no syntax error anywhere,
//! and every other finding judged by hand in `fixtures/lint-corpus/review.tsv`. A finding without
//! a review line, a review line that no longer matches, or a verdict other than `true:` fails;
//! the whole listing, with positions, is an insta snapshot.

use crate::support;

use radcal::Host;
use radcal::lint::{self, Settings};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// `file -> (host, context sources)` from hosts.tsv.
fn hosts(lib: &Path) -> BTreeMap<String, (Host, Vec<String>)> {
    let text = std::fs::read_to_string(support::fixture("lint-corpus/hosts.tsv")).unwrap();
    let mut out = BTreeMap::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() || line.starts_with('#') {
            continue;
        }
        let mut cols = line.splitn(3, '\t');
        let (file, host) = (cols.next().unwrap(), cols.next().unwrap_or(""));
        let host = Host::parse(host)
            .unwrap_or_else(|| panic!("hosts.tsv:{}: unknown host {host:?}", n + 1));
        let words = support::shell_words(cols.next().unwrap_or(""))
            .unwrap_or_else(|e| panic!("hosts.tsv:{}: {e}", n + 1));
        let mut context = Vec::new();
        let mut w = words.iter();
        while let Some(opt) = w.next() {
            let arg = w
                .next()
                .unwrap_or_else(|| panic!("hosts.tsv:{}: {opt} without argument", n + 1));
            match opt.as_str() {
                "-e" => context.push(arg.clone()),
                "-f" => context.push(
                    std::fs::read_to_string(lib.join(arg))
                        .unwrap_or_else(|e| panic!("hosts.tsv:{}: {arg}: {e}", n + 1)),
                ),
                _ => panic!("hosts.tsv:{}: unknown option {opt}", n + 1),
            }
        }
        out.insert(file.to_owned(), (host, context));
    }
    out
}

#[test]
fn library_findings_are_all_reviewed() {
    let radiance = support::radiance();
    let hosts = hosts(&radiance.lib);
    let review_text = std::fs::read_to_string(support::fixture("lint-corpus/review.tsv")).unwrap();
    let mut review: BTreeMap<(String, String, String), (usize, String)> = BTreeMap::new();
    for (n, line) in review_text.lines().enumerate() {
        if line.trim().is_empty() || line.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = line.splitn(4, '\t').collect();
        assert_eq!(cols.len(), 4, "review.tsv:{}: expected 4 columns", n + 1);
        review.insert(
            (cols[0].into(), cols[1].into(), cols[2].into()),
            (n + 1, cols[3].into()),
        );
    }

    let mut listing = String::new();
    let mut problems = Vec::new();
    let mut seen = BTreeSet::new();
    for path in radiance.cal_files() {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let Some((host, context)) = hosts.get(&name) else {
            problems.push(format!(
                "{name}: no line in hosts.tsv (how is this file used?)"
            ));
            continue;
        };
        let src = String::from_utf8_lossy(&std::fs::read(&path).unwrap()).into_owned();
        let found = lint::check(
            &src,
            &Settings {
                host: *host,
                syntax_only: false,
                context: context.clone(),
            },
        );
        let index = radcal::syntax::span::LineIndex::new(&src);
        for d in &found {
            let ((l, c), _) = d.position(&index);
            listing.push_str(&format!(
                "{name}:{l}:{c}: {} {}: {}\n",
                d.severity.as_str(),
                d.code,
                d.message
            ));
            if d.code == radcal::syntax::diag::SYNTAX {
                problems.push(format!("{name}:{l}:{c}: syntax error: {}", d.message));
                continue;
            }
            let k = (name.clone(), d.code.to_owned(), d.message.clone());
            match review.get(&k) {
                None => problems.push(format!(
                    "{name}:{l}:{c}: not reviewed; add to review.tsv:\n{name}\t{}\t{}\ttrue: WHY",
                    d.code, d.message
                )),
                Some((n, verdict)) if !verdict.starts_with("true: ") => problems.push(format!(
                    "review.tsv:{n}: {name} {} `{}` is judged `{verdict}`: fix the rule",
                    d.code, d.message
                )),
                Some(_) => {}
            }
            seen.insert(k);
        }
    }
    for (k, (n, _)) in &review {
        if !seen.contains(k) {
            problems.push(format!(
                "review.tsv:{n}: {} {} `{}` is no longer found: remove the line",
                k.0, k.1, k.2
            ));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    insta::assert_snapshot!(listing);
}
