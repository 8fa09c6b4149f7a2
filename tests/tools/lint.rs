//! One fixture per rule, positive and negative, with the rendered findings as snapshots.

use crate::support;
use radcal::Host;
use radcal::lint::{self, Settings};

/// What `radcal lint --host HOST` prints for `src`, for the rule `code` only.
fn findings(code: &str, host: Host, src: &str) -> String {
    let found = lint::check(
        src,
        &Settings {
            host,
            syntax_only: false,
            ..Default::default()
        },
    );
    found
        .iter()
        .filter(|d| d.code == code)
        .map(|d| d.render("fixture.cal", src))
        .collect()
}

macro_rules! rule {
    ($test:ident, $code:expr, $host:expr, flags: $bad:expr, passes: $good:expr) => {
        #[test]
        fn $test() {
            let bad = findings($code, $host, $bad);
            assert!(!bad.is_empty(), "{} should flag:\n{}", $code, $bad);
            let good = findings($code, $host, $good);
            assert!(good.is_empty(), "{} should not flag:\n{}\n{good}", $code, $good);
            insta::with_settings!({ omit_expression => true, description => $bad }, {
                insta::assert_snapshot!(bad);
            });
        }
    };
}

use Host::{Rcalc, Rtrace};

rule!(undefined_name, "CAL001", Rtrace,
    flags: "brtd(x,y,z) = exp(-x/alpah) + nosuch(y);\ng = brtd;\n",
    passes: "alpha = A7;\nbrtd(x,y,z) = exp(-x/alpha) * Dz + sq(y);\nsum(f,n) = if(n, f(n) + sum(f, n-1), 0);\ntotal = sum(brtd, 3);\n");
rule!(too_few_arguments, "CAL002", Rcalc,
    flags: "f(a,b) = a + b;\nx = f(1);\ny = atan2(1);\n",
    passes: "f(a,b) = a;\nx = f(1);\ny = atan2(1, 2);\n");
rule!(extra_arguments, "CAL003", Rcalc,
    flags: "y = atan2(1, 2, 3);\nf(a) = a;\nz = f(1, 2);\n",
    passes: "y = atan2(1, 2);\nz = select(1, 2, 3, 4) + max(1, 2, 3);\n");
rule!(long_name, "CAL004", Rcalc,
    flags: &format!("{} = 1;\n", "n".repeat(128)),
    passes: &format!("{} = 1;\n", "n".repeat(127)));
rule!(constant_reads_data, "CAL005", Rtrace,
    flags: "c : Dz*2;\nd : e + 1;\ne = $1;\nk : arg(1);\n",
    passes: "c = Dz*2;\nk : PI/2;\n");
rule!(constant_redefined, "CAL006", Rcalc,
    flags: "k : 2;\ny = k;\nk : 3;\nPI = 3;\n",
    passes: "k = 2;\nk = 3;\nc : 2;\nc : 2;\nPI : 3.14159265358979323846;\n");
rule!(definition_hides_library, "CAL007", Rcalc,
    flags: "exp(x) = 1 + x;\n",
    passes: "myexp(x) = 1 + x;\nsin = 2;\n");
rule!(variable_cycle, "CAL008", Rcalc,
    flags: "a = b + 1;\nb = a + 1;\ns = s + $1;\n",
    passes: "a = b + 1;\nb = 2;\n");
rule!(division_by_zero, "CAL009", Rcalc,
    flags: "y = $1 / 0;\nz = 2 / -0.0;\n",
    passes: "y = $1 / 0.5;\nz = 0 / $1;\n");
rule!(negated_power, "CAL010", Rcalc,
    flags: "g = exp(-$1^2);\n",
    passes: "g = exp(-($1^2));\nh = (-$1)^2;\n");
rule!(unused_definition, "CAL011", Rcalc,
    flags: "$1 = phong($1);\nphong(x) = x*2;\nphomg(x) = x^2;\n",
    passes: "$1 = phong($1) + k;\nphong(x) = x*2;\nk = 1;\n");
rule!(not_as_boolean, "CAL012", Rtrace,
    flags: "w = Dx * not(Dz);\n",
    passes: "w = if(not(Dz), Dx, 0);\n");

rule!(function_argument_not_a_name, "CAL013", Rcalc,
    flags: "apply(f, x) = f(x);\ny = apply(sqrt(2), 3);\nz = apply(2, 3);\n",
    passes: "apply(f, x) = f(x);\ntwice(g, x) = apply(g, apply(g, x));\ny = twice(sqrt, 16);\n");

#[test]
fn json_has_the_fields_scripts_read() {
    let src = "y = $1 / 0;\n";
    let found = lint::check(src, &Settings::default());
    let json = lint::to_json(&lint::json_objects("f.cal", src, &found));
    insta::assert_snapshot!(json, @r#"
    [
      {"code":"CAL009","severity":"error","message":"division by zero","file":"f.cal","line":1,"column":10,"end_line":1,"end_column":11}
    ]
    "#);
}

#[test]
fn every_rule_is_documented() {
    for r in lint::rules::ALL {
        let doc = lint::explain(r.code).expect("documented");
        for part in ["What:", "Why:", "Example:"] {
            assert!(doc.contains(part), "{} lacks {part}", r.code);
        }
    }
}

/// The README's table of rules is the registry, `lint::rules::ALL`: the same codes, names and
/// summaries, in the same order, after the row of syntax errors (the parser's code, not a
/// rule's).
#[test]
fn the_readmes_rule_table_is_the_registry() {
    let path = support::crate_file("README.md");
    let readme = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let lines: Vec<&str> = readme.lines().collect();
    let head = lines
        .iter()
        .position(|l| *l == "| code | name | flags |")
        .expect("README.md has a table `| code | name | flags |`");
    assert_eq!(
        lines.get(head + 1),
        Some(&"|---|---|---|"),
        "README.md:{}",
        head + 2
    );
    // Each row as `| code | name | summary |`, its cells trimmed (a summary may hold a `|`).
    let rows: Vec<String> = lines[head + 2..]
        .iter()
        .take_while(|l| l.starts_with('|'))
        .enumerate()
        .map(|(k, l)| {
            let inner = l.strip_prefix('|').and_then(|l| l.strip_suffix('|'));
            let cells: Vec<&str> = inner.map_or(vec![], |i| i.splitn(3, '|').collect());
            assert_eq!(
                cells.len(),
                3,
                "README.md:{}: a row of the rule table is `| code | name | flags |`: {l}",
                head + 3 + k
            );
            format!(
                "| {} | {} | {} |",
                cells[0].trim(),
                cells[1].trim(),
                cells[2].trim()
            )
        })
        .collect();
    let syntax = format!("| {} | ", radcal::syntax::diag::SYNTAX);
    assert!(
        rows.first().is_some_and(|r| r.starts_with(&syntax)),
        "README.md:{}: the rule table starts with the syntax errors' row, {syntax}...",
        head + 3
    );
    let table = &rows[1..];
    let registry: Vec<String> = lint::rules::ALL
        .iter()
        .map(|r| format!("| {} | {} | {} |", r.code, r.name, r.summary))
        .collect();
    if table != registry {
        let list = |rows: Vec<&String>| -> String {
            if rows.is_empty() {
                return "    (none)\n".into();
            }
            rows.iter().map(|r| format!("    {r}\n")).collect()
        };
        let codes = |rows: &[String]| -> Vec<String> {
            rows.iter()
                .map(|r| r.split('|').nth(1).unwrap_or("").trim().to_owned())
                .collect()
        };
        panic!(
            "README.md's rule table (line {}) differs from lint::rules::ALL (code, name, summary, \
             in order):\n  rows the README lacks (as the registry has them):\n{}  rows the \
             registry lacks:\n{}  the README's order: {:?}\n  the registry's:     {:?}",
            head + 1,
            list(registry.iter().filter(|r| !table.contains(r)).collect()),
            list(table.iter().filter(|r| !registry.contains(r)).collect()),
            codes(table),
            codes(&registry),
        );
    }
}

/// Writes `files` into a fresh folder under the target directory and checks `scene.rad`.
fn material(files: &[(&str, &str)]) -> Vec<String> {
    let dir = support::fresh_dir(&format!("lint-material-{}", files[0].1.len()));
    for (name, text) in files {
        std::fs::write(dir.join(name), text).unwrap();
    }
    let scene = dir.join("scene.rad");
    let text = std::fs::read_to_string(&scene).unwrap();
    lint::material::check_material(&scene, &text, Some(""))
        .into_iter()
        .flat_map(|(file, _, found)| {
            let file = std::path::Path::new(&file)
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned();
            found
                .into_iter()
                .map(move |d| format!("{file}: {}: {}", d.severity.as_str(), d.message))
        })
        .collect()
}

#[test]
fn material_checks() {
    let found = material(&[
        (
            "scene.rad",
            "void transfunc t1\n2 brtd model.cal\n0\n6 1 1 1 0 .5 .5\n\nvoid transfunc t2\n2 nosuch model.cal\n0\n7 1 1 1 0 .5 .5 2\n\nvoid plasfunc p\n2 brtd gone.cal\n0\n4 1 1 1 .1\n",
        ),
        ("model.cal", "brtd(x,y,z,o,extra) = A5 * A7 * x + extra;\n"),
    ]);
    insta::assert_snapshot!(found.join("\n"), @r#"
    scene.rad: error: transfunc "t2": nosuch(): undefined function
    scene.rad: error: plasfunc "p": cannot find function file "gone.cal"
    model.cal: warning: brtd(): reads A5, but Radiance already multiplies its result by trans (A5)
    model.cal: warning: brtd(): does not look at the side of the light; the same function serves reflection and transmission
    model.cal: error: brtd(): Radiance passes 4 arguments; `extra` is never given
    model.cal: error: missing real argument 7 for transfunc "t1" (it gives 6)
    "#);
}

#[test]
fn a_sound_material_passes() {
    let found = material(&[
        (
            "scene.rad",
            "void transfunc glass\n2 brtd lobe.cal\n0\n7 1 1 1 0 .8 .6 20\n",
        ),
        (
            "lobe.cal",
            "c(x,y,z) = x*Dx + y*Dy + z*Dz;\nbrtd(x,y,z) = if(x*NxP + y*NyP + z*NzP, 0, (A7 + 2)/(2*PI) * if(c(x,y,z), c(x,y,z)^A7, 0));\n",
        ),
    ]);
    assert!(found.is_empty(), "{found:#?}");
}

#[test]
fn pattern_data_and_texture_materials() {
    let found = material(&[
        (
            "scene.rad",
            "void colordata cd\n9 red green blue d.dat d.dat d.dat pat.cal u v\n0\n0\n\n             void brightfunc bf\n2 u*gain pat.cal\n0\n1 2\n\n             void colorfunc cf\n6 red(1,2,3) 1+ A3 pat.cal -rz 90\n0\n1 1\n\n             void texfunc tf\n4 nosuch 0 0 pat.cal\n0\n0\n\n             void brightdata bd\n4 gain missing.dat pat.cal u\n0\n0\n\n             void mixfunc mf\n4 cd bf mix pat.cal\n0\n0\n\n             void plasdata pd\n4 red d.dat pat.cal green\n0\n4 1 1 1 0\n\n             void aBSDF ab\n5 d.dat 0 0 zz .\n0\n0\n",
        ),
        ("d.dat", "1\n0 1 2\n1 1\n"),
        (
            "pat.cal",
            "u = Px;\nv = Py;\ngain = 2;\nmix = .5;\nred(r,g,b) = r;\ngreen(r) = r;\nblue(r,g,b) = b;\nunused = 3;\n",
        ),
    ]);
    insta::assert_snapshot!(found.join("\n"), @r#"
    scene.rad: error: colorfunc "cf": unexpected character
    scene.rad: error: missing real argument 3 for colorfunc "cf" (it gives 1)
    scene.rad: error: texfunc "tf": nosuch: undefined variable
    scene.rad: error: brightdata "bd": gain(): undefined function (it is a variable)
    scene.rad: error: brightdata "bd": cannot find data file "missing.dat"
    scene.rad: error: aBSDF "ab": zz: undefined variable
    pat.cal: warning: unused: defined but never used by the materials of scene.rad
    "#);
}

#[test]
fn constants_of_per_record_data_in_each_host() {
    let flags = |host, src: &str| findings("CAL005", host, src);
    assert!(!flags(Host::Pcomb, "k : ri(1) * 2;\n").is_empty());
    assert!(!flags(Host::Pcomb, "k : x / xmax;\n").is_empty());
    assert!(!flags(Rcalc, "k : recno + 1;\n").is_empty());
    assert!(!flags(Host::Rcomb, "k : ci(1, 2);\n").is_empty());
    // Exposures and sizes are fixed per picture: pcomb declares them with `:`.
    assert!(flags(Host::Pcomb, "e : WE / le(1);\nw : xmax * 2;\n").is_empty());
}

/// Like `material`, with each finding's place (`file:line:column`).
fn material_at(files: &[(&str, &str)]) -> Vec<String> {
    let dir = support::fresh_dir(&format!("lint-scene-{}", files[0].1.len()));
    for (name, text) in files {
        std::fs::write(dir.join(name), text).unwrap();
    }
    let scene = dir.join("scene.rad");
    let text = std::fs::read_to_string(&scene).unwrap();
    lint::material::check_material(&scene, &text, Some(""))
        .into_iter()
        .flat_map(|(file, text, found)| {
            let name = std::path::Path::new(&file)
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned();
            let index = radcal::syntax::span::LineIndex::new(&text);
            found.into_iter().map(move |d| {
                let ((line, col), _) = d.position(&index);
                format!(
                    "{name}:{line}:{col}: {}: {}",
                    d.severity.as_str(),
                    d.message
                )
            })
        })
        .collect()
}

/// A sound BRDF file for the scene tests.
const LOBE: &str = "brtd(x,y,z) = if(x*NxP + y*NyP + z*NzP, 0, A7);\n";

#[test]
fn scene_aliases_and_commands_read_as_oconv_reads_them() {
    let found = material_at(&[
        (
            "scene.rad",
            "# a comment, then a material\nvoid transfunc t\n2 brtd lobe.cal\n0\n7 1 1 1 0 .5 .5 2\n\nvoid alias other t\ninherit alias third other\nother polygon p\n0\n0\n9 0 0 0 1 0 0 1 1 0\n!xform -t 1 0 0 \\\n    box.rad \\\n    part.rad\n!genprism t prism 4 0 0 1 0 1 1 0 1 -l 0 0 1 | xform -rx 90 -t 0 0 1\nthird sphere s 0 0 4 0 0 0 1 # after the last real, a comment\n\"third\" ring 'r g' 0 0 8 0 0 0 0 0 1 0 1\n",
        ),
        ("lobe.cal", LOBE),
    ]);
    insta::assert_snapshot!(found.join("\n"), @r#"
    scene.rad:13:1: warning: command `xform` not run: the primitives it writes are not checked
    scene.rad:16:1: warning: command `genprism` not run: the primitives it writes are not checked
    "#);
}

#[test]
fn scene_bad_aliases_and_modifiers() {
    let found = material_at(&[(
        "scene.rad",
        "void alias a nothere\nvoid alias b void\nnomat sphere s 0 0 4 0 0 0 1\ninherit plastic p 0 0 5 1 1 1 0 0\nvoid plastic void 0 0 5 1 1 1 0 0\nvoid plastik q 0 0 5 1 1 1 0 0\nvoid plastic m # a comment here is a word\n0 0 5 1 1 1 0 0\n",
    )]);
    insta::assert_snapshot!(found.join("\n"), @r#"
    scene.rad:1:14: warning: bad reference "nothere" for alias "a": no such modifier
    scene.rad:2:14: error: bad reference "void" for alias "b"
    scene.rad:3:1: warning: undefined modifier "nomat"
    scene.rad:4:1: error: inappropriate use of 'inherit' modifier (only an alias takes it)
    scene.rad:5:14: error: illegal modifier name "void"
    scene.rad:6:6: error: unknown type "plastik"
    scene.rad:7:16: error: bad arguments for plastic "m": `#` is not a count of string arguments
    "#);
}

#[test]
fn scene_cut_short_is_reported_at_its_end() {
    let found = material_at(&[("scene.rad", "void plastic m\n0\n0\n5 .5 .5\n\n")]);
    insta::assert_snapshot!(found.join("\n"), @r#"
    scene.rad:4:8: error: the scene file ends inside a primitive: plastic "m" has 2 of its 5 real arguments
    "#);
}

#[test]
fn scene_malformed_primitive_between_good_ones() {
    let found = material_at(&[
        (
            "scene.rad",
            "void transfunc t1\n2 brtd lobe.cal\n0\n6 1 1 1 0 .5 .5\n\nvoid plastic bad\n0 0 5 .5 .5 .5 0 x\n\nvoid transfunc t2\n2 nosuch lobe.cal\n0\n7 1 1 1 0 .5 .5 2\n",
        ),
        ("lobe.cal", LOBE),
    ]);
    insta::assert_snapshot!(found.join("\n"), @r#"
    scene.rad:7:18: error: bad arguments for plastic "bad": `x` is not a number
    scene.rad:10:3: error: transfunc "t2": nosuch(): undefined function
    lobe.cal:1:44: error: missing real argument 7 for transfunc "t1" (it gives 6)
    "#);
}

#[test]
fn real_arguments_only_where_the_material_reaches() {
    // As Radiance's source.cal: A2..A4 in functions `flatcorr` never calls, A1 only when
    // there is one (`AC`).
    let found = material_at(&[
        (
            "scene.rad",
            "void brightfunc flat\n2 flatcorr(1) src.cal\n0\n0\n\nvoid brightfunc box\n2 boxcorr(1) src.cal\n0\n2 1 .5\n",
        ),
        (
            "src.cal",
            "corr(v) = noneg(if(AC-.5, A1*v, v));\nflatcorr(v) = corr(v) / Rdot;\nboxprojection = abs(Dx)*A3*A4 + abs(Dy)*A2*A4 + abs(Dz)*A2*A3;\nboxcorr(v) = noneg(A1*v) / boxprojection;\n",
        ),
    ]);
    insta::assert_snapshot!(found.join("\n"), @r#"
    src.cal:3:25: error: missing real argument 3 for brightfunc "box" (it gives 2)
    src.cal:3:28: error: missing real argument 4 for brightfunc "box" (it gives 2)
    src.cal:3:44: error: missing real argument 4 for brightfunc "box" (it gives 2)
    src.cal:3:60: error: missing real argument 3 for brightfunc "box" (it gives 2)
    "#);
}
