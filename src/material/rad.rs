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

/// A material Radiance would refuse with `bad # arguments`: its type and how many reals it
/// was given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Refused {
    /// `trans` or `transfunc`.
    pub kind: &'static str,
    /// The reals given.
    pub reals: usize,
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let wants = if self.kind == "trans" {
            "exactly 7"
        } else {
            "at least 6"
        };
        write!(
            f,
            "{} takes {wants} real arguments, not {}: Radiance would refuse the material \
             (bad # arguments)",
            self.kind, self.reals
        )
    }
}

impl std::error::Error for Refused {}

/// Whether `trans` takes `n` reals (normal.c: exactly 7).
pub fn check_trans(n: usize) -> Result<(), Refused> {
    if n == 7 {
        Ok(())
    } else {
        Err(Refused {
            kind: "trans",
            reals: n,
        })
    }
}

/// Whether `transfunc` takes `n` reals (m_brdf.c: at least 6, the colour, ρs, the
/// transmissivity and the transmitted specularity; the model's own after them).
pub fn check_transfunc(n: usize) -> Result<(), Refused> {
    if n >= 6 {
        Ok(())
    } else {
        Err(Refused {
            kind: "transfunc",
            reals: n,
        })
    }
}

/// A `trans` material: `void trans NAME`, no strings, no integers, the seven reals
/// (r g b ρs roughness τ τs).
pub fn trans(name: &str, reals: &[f64]) -> Result<String, Refused> {
    check_trans(reals.len())?;
    Ok(format!("void trans {name}\n0\n0\n{}\n", reals_line(reals)))
}

/// A `transfunc` material whose BTDF is the function `func` of the function file `file`.
pub fn transfunc(name: &str, func: &str, file: &str, reals: &[f64]) -> Result<String, Refused> {
    check_transfunc(reals.len())?;
    Ok(format!(
        "void transfunc {name}\n2 {func} {file}\n0\n{}\n",
        reals_line(reals)
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_have_counted_argument_lists() {
        assert_eq!(
            trans("glass", &[1.0, 1.0, 1.0, 0.05, 0.1, 0.8, 0.5]).unwrap(),
            "void trans glass\n0\n0\n7 1 1 1 0.05 0.1 0.8 0.5\n"
        );
        assert_eq!(
            transfunc("m", "brtd", "model.cal", &[1.0, 1.0, 1.0, 0.0, 0.5, 1e-7]).unwrap(),
            "void transfunc m\n2 brtd model.cal\n0\n6 1 1 1 0 0.5 0.0000001\n"
        );
    }

    #[test]
    fn materials_radiance_would_refuse_are_not_written() {
        assert_eq!(
            transfunc("m", "brtd", "model.cal", &[1.0, 1.0]).unwrap_err(),
            Refused {
                kind: "transfunc",
                reals: 2
            }
        );
        assert!(trans("t", &[1.0; 6]).is_err());
        assert!(trans("t", &[1.0; 8]).is_err());
    }
}
