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

/// How many reals a material type takes, as its Radiance code checks them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arity {
    /// Exactly this many (normal.c).
    Exactly(usize),
    /// This many or more (m_brdf.c: the model's own reals follow).
    AtLeast(usize),
}

/// The material types radcal writes, with the reals each takes.
pub const TYPES: &[(&str, Arity)] = &[
    ("trans", Arity::Exactly(7)),
    ("plastic", Arity::Exactly(5)),
    ("metal", Arity::Exactly(5)),
    ("plastic2", Arity::Exactly(6)),
    ("metal2", Arity::Exactly(6)),
    ("trans2", Arity::Exactly(8)),
    ("transfunc", Arity::AtLeast(6)),
    ("plasfunc", Arity::AtLeast(4)),
    ("metfunc", Arity::AtLeast(4)),
];

/// A material Radiance would refuse with `bad # arguments`: its type and how many reals it
/// was given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Refused {
    /// The material's type (`trans`, `plastic`, `transfunc` ...).
    pub kind: &'static str,
    /// The reals given.
    pub reals: usize,
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let wants = match arity(self.kind) {
            Some(Arity::Exactly(n)) => format!("exactly {n}"),
            Some(Arity::AtLeast(n)) => format!("at least {n}"),
            None => "no".to_owned(),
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

/// The reals a type radcal writes takes (see [`TYPES`]).
pub fn arity(ptype: &str) -> Option<Arity> {
    TYPES.iter().find(|t| t.0 == ptype).map(|t| t.1)
}

/// Whether a material of type `ptype` (one of [`TYPES`]) takes `n` reals.
pub fn check(ptype: &'static str, n: usize) -> Result<(), Refused> {
    let fits = match arity(ptype) {
        Some(Arity::Exactly(k)) => n == k,
        Some(Arity::AtLeast(k)) => n >= k,
        None => false,
    };
    if fits {
        Ok(())
    } else {
        Err(Refused {
            kind: ptype,
            reals: n,
        })
    }
}

/// Whether `trans` takes `n` reals (normal.c: exactly 7).
pub fn check_trans(n: usize) -> Result<(), Refused> {
    check("trans", n)
}

/// Whether `transfunc` takes `n` reals (m_brdf.c: at least 6, the colour, ρs, the
/// transmissivity and the transmitted specularity; the model's own after them).
pub fn check_transfunc(n: usize) -> Result<(), Refused> {
    check("transfunc", n)
}

/// A string argument as a `.rad` file holds it: quoted where it has white space.
fn word(s: &str) -> String {
    if s.is_empty() || s.contains(char::is_whitespace) {
        format!("\"{s}\"")
    } else {
        s.to_owned()
    }
}

/// A material primitive: `modifier ptype name`, the strings, no integers, the reals.
pub fn primitive(
    modifier: &str,
    ptype: &'static str,
    name: &str,
    strings: &[String],
    reals: &[f64],
) -> Result<String, Refused> {
    check(ptype, reals.len())?;
    let mut sline = strings.len().to_string();
    for s in strings {
        sline.push(' ');
        sline.push_str(&word(s));
    }
    Ok(format!(
        "{modifier} {ptype} {name}\n{sline}\n0\n{}\n",
        reals_line(reals)
    ))
}

/// A `trans` material: `void trans NAME`, no strings, no integers, the seven reals
/// (r g b ρs roughness τ τs).
pub fn trans(name: &str, reals: &[f64]) -> Result<String, Refused> {
    primitive("void", "trans", name, &[], reals)
}

/// A `transfunc` material whose BTDF is the function `func` of the function file `file`.
pub fn transfunc(name: &str, func: &str, file: &str, reals: &[f64]) -> Result<String, Refused> {
    primitive(
        "void",
        "transfunc",
        name,
        &[func.to_owned(), file.to_owned()],
        reals,
    )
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
        assert!(primitive("void", "plastic", "p", &[], &[1.0; 4]).is_err());
        assert_eq!(
            check("plasfunc", 3).unwrap_err().to_string(),
            "plasfunc takes at least 4 real arguments, not 3: Radiance would refuse the \
             material (bad # arguments)"
        );
        assert_eq!(
            primitive(
                "void",
                "plasfunc",
                "p",
                &["brdf".into(), "my file.cal".into()],
                &[0.5; 4]
            )
            .unwrap(),
            "void plasfunc p\n2 brdf \"my file.cal\"\n0\n4 0.5 0.5 0.5 0.5\n"
        );
    }
}
