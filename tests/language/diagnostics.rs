//! Rendered syntax diagnostics (code frames with caret and span) for broken inputs.

use radcal::syntax::parser::parse;

/// Every syntax error of `src`, rendered as `radcal lint --syntax-only` prints them.
fn check(name: &str, src: &str) -> String {
    let parsed = parse(src);
    assert!(!parsed.errors.is_empty(), "{name} should not parse");
    parsed.errors.iter().map(|d| d.render(name, src)).collect()
}

macro_rules! case {
    ($test:ident, $src:expr) => {
        #[test]
        fn $test() {
            let rendered = check(concat!(stringify!($test), ".cal"), $src);
            insta::with_settings!({ omit_expression => true, description => $src }, {
                insta::assert_snapshot!(rendered);
            });
        }
    };
}

case!(operator_after_operator, "a = 1;\nb = 2 +* 3;\nc = 4;\n");
case!(missing_semicolon, "a = 1\nb = 2;\n");
case!(unclosed_paren, "f(x) = (x + 1;\n");
case!(two_signs, "y = --x;\n");
case!(bad_parameter, "f(1) = 2;\ng(`a) = 3;\n");
case!(not_a_name, "1x = 2;\n");
case!(missing_assign, "x 2;\n");
case!(lone_dot, "x = .;\n");
case!(missing_exponent, "x = 1e+;\ny = 2E;\n");
case!(
    unclosed_comment,
    "x = 1; { a comment { nested } that never ends\n"
);
case!(stray_characters, "x = a < b;\ny = a # b;\nz = \"s\";\n");
case!(channel_without_assign, "$1 2;\n");
case!(empty_call, "y = f();\n");
case!(
    several_errors_recovered,
    "a = 1 +;\nb = (2;\nc = 3;\nd = 4 5;\ne = 6\n"
);
case!(eof_in_expression, "x = sin(");

#[test]
fn radiance_style_caret() {
    let src = "\tb = 2 +* 3;\n";
    let p = parse(src);
    let d = &p.errors[0];
    let text = radcal::syntax::diag::radiance_syntax(
        Some("./bad.cal"),
        src,
        d.span.start as usize,
        &d.message,
    );
    assert_eq!(
        text,
        "./bad.cal, line 1:\n\tb = 2 +* 3;\n\t       ^ unexpected character\n"
    );
}
