//! Materials as `.rad` primitives (`modifier type identifier`, then the string, integer and
//! real arguments, each list led by its count), the way oconv and rtrace read them.

/// The reals as a primitive's last line: their count, then each in Rust's shortest digits
/// that read back to the same double.
fn reals_line(reals: &[f64]) -> String {
    let mut line = reals.len().to_string();
    for r in reals {
        line.push(' ');
        line.push_str(&r.to_string());
    }
    line
}

/// A `trans` material: `void trans NAME`, no strings, no integers, the seven reals
/// (r g b ρs roughness τ τs).
pub fn trans(name: &str, reals: &[f64]) -> String {
    format!("void trans {name}\n0\n0\n{}\n", reals_line(reals))
}

/// A `transfunc` material whose BTDF is the function `func` of the function file `file`.
pub fn transfunc(name: &str, func: &str, file: &str, reals: &[f64]) -> String {
    format!(
        "void transfunc {name}\n2 {func} {file}\n0\n{}\n",
        reals_line(reals)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_have_counted_argument_lists() {
        assert_eq!(
            trans("glass", &[1.0, 1.0, 1.0, 0.05, 0.1, 0.8, 0.5]),
            "void trans glass\n0\n0\n7 1 1 1 0.05 0.1 0.8 0.5\n"
        );
        assert_eq!(
            transfunc("m", "brtd", "model.cal", &[0.5, 1e-7]),
            "void transfunc m\n2 brtd model.cal\n0\n2 0.5 0.0000001\n"
        );
    }
}
