//! A fit's setup from what the user says: `--params`, a fit file, `--free`, `--fix` and
//! `--bounds` merged into the starting reals, the free set and the bounds, with the defaults
//! (trans's start, bounds by the meaning of each real) and their checks. Errors are
//! [`SetupError`]s, whose messages name the option or the fit file's line and column.

pub use super::layout::Layout;

/// Why the settings of a fit are refused; shown, the message names the option or the fit
/// file's line and column.
#[derive(Debug, Clone, PartialEq)]
pub enum SetupError {
    /// A fit file's line is malformed.
    FitFile {
        /// The file as named.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column of the word at fault.
        column: usize,
        /// What is wrong there.
        what: FitFileError,
    },
    /// The fit file, read without `--params`, skips this real (0-based).
    NoValue(usize),
    /// The fit file sets a real (0-based) beyond the `--params` given (how many).
    BeyondParams(usize, usize),
    /// A starting real (0-based) that is not finite.
    NotFinite(usize, f64),
    /// `--free` names no real of the model (the option's word, how many reals).
    Free(String, usize),
    /// `--fix` without `=`.
    FixForm(String),
    /// `--fix` of no real of the model, or with a value that is not finite.
    Fix(String, usize),
    /// `--bounds` malformed, of no real of the model, or with lower above upper.
    Bounds(String, usize),
    /// A free real (0-based) whose bounds are one value.
    NoRoom(usize, f64, f64),
    /// A free real (0-based) that starts outside its bounds.
    Outside(usize, f64, f64, f64),
    /// A real (0-based) both in `--free` and in `--fix`, or fixed twice.
    Contradiction(usize, &'static str),
    /// A material that does not transmit (its type), fitted to data without reflection.
    Opaque(&'static str),
}

/// What is wrong on a fit file's line.
#[derive(Debug, Clone, PartialEq)]
pub enum FitFileError {
    /// The first word is not `An`.
    NotAReal(String),
    /// A number is missing at the end of the line.
    ExpectedNumber,
    /// A word that should be a finite number.
    NotANumber(String),
    /// The lower bound is above the upper.
    Reversed(f64, f64),
    /// Words after the bounds.
    Unexpected(String),
    /// The real appears on an earlier line too.
    SetTwice(String),
}

impl std::fmt::Display for FitFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FitFileError::NotAReal(name) => write!(
                f,
                "`{name}` is not a real argument (A1, A2, ... A{MAX_REALS})"
            ),
            FitFileError::ExpectedNumber => f.write_str("expected a number"),
            FitFileError::NotANumber(w) => write!(f, "`{w}` is not a number"),
            FitFileError::Reversed(lo, hi) => write!(f, "lower bound {lo} above upper {hi}"),
            FitFileError::Unexpected(w) => write!(f, "unexpected `{w}`"),
            FitFileError::SetTwice(name) => write!(f, "{name} is set twice"),
        }
    }
}

impl std::fmt::Display for SetupError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SetupError::FitFile {
                file,
                line,
                column,
                what,
            } => write!(f, "{file}:{line}:{column}: {what}"),
            SetupError::NoValue(k) => write!(f, "the fit file gives no value for A{}", k + 1),
            SetupError::BeyondParams(k, n) => write!(
                f,
                "the fit file sets A{} but --params has {n} values",
                k + 1
            ),
            SetupError::NotFinite(k, x) => {
                write!(f, "A{} = {x}: not a number a material can hold", k + 1)
            }
            SetupError::Free(w, n) => write!(f, "--free {w}: not one of A1..A{n}"),
            SetupError::FixForm(w) => write!(f, "--fix {w}: expected An=value"),
            SetupError::Fix(w, n) => write!(
                f,
                "--fix {w}: expected An=value with n in 1..{n} and a finite value"
            ),
            SetupError::Bounds(w, n) => write!(
                f,
                "--bounds {w}: expected An=lower:upper with n in 1..{n} and lower <= upper"
            ),
            SetupError::NoRoom(k, lo, hi) => write!(
                f,
                "A{}: the bounds [{lo}, {hi}] leave it no room; fix it instead",
                k + 1
            ),
            SetupError::Outside(k, x, lo, hi) => write!(
                f,
                "A{} starts at {x}, outside its bounds [{lo}, {hi}]",
                k + 1
            ),
            SetupError::Contradiction(k, what) => write!(f, "A{} is {what}", k + 1),
            SetupError::Opaque(t) => write!(
                f,
                "{t} does not transmit: the data hold no reflection samples, there is nothing \
                 for it to fit"
            ),
        }
    }
}

impl std::error::Error for SetupError {}

/// The most real arguments a fit takes (a fit file naming `A1000000000` would otherwise size
/// the reals by it).
pub const MAX_REALS: usize = 1000;

/// `An` as an index (0-based), for n in 1..=[`MAX_REALS`].
pub fn index(name: &str) -> Option<usize> {
    name.trim()
        .strip_prefix('A')?
        .parse::<usize>()
        .ok()
        .filter(|&k| (1..=MAX_REALS).contains(&k))
        .map(|k| k - 1)
}

/// One line of a fit file.
#[derive(Debug, Clone, PartialEq)]
pub struct FitLine {
    /// Which real, 0-based.
    pub index: usize,
    /// Its starting value.
    pub value: f64,
    /// `free` or `fixed`, where the line says.
    pub free: Option<bool>,
    /// Its bounds (lower, upper), where the line gives them.
    pub bounds: Option<(f64, f64)>,
}

/// Reads a fit file: `An value [free|fixed] [lower upper]` per line (an `=` after `An` is
/// allowed), `#` to the end of a line is a comment. Errors name the file, line and column.
pub fn parse_fit_file(text: &str, file: &str) -> Result<Vec<FitLine>, SetupError> {
    let mut out: Vec<FitLine> = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("");
        let mut words: Vec<(usize, &str)> = Vec::new();
        let mut at = 0;
        for w in line.split_whitespace() {
            let pos = line[at..].find(w).map_or(at, |p| p + at);
            words.push((pos + 1, w));
            at = pos + w.len();
        }
        words.retain(|w| w.1 != "=");
        if words.is_empty() {
            continue;
        }
        let err = |column: usize, what: FitFileError| SetupError::FitFile {
            file: file.to_owned(),
            line: k + 1,
            column,
            what,
        };
        let (c0, name) = words[0];
        let name = name.trim_end_matches('=');
        let Some(index) = index(name) else {
            return Err(err(c0, FitFileError::NotAReal(name.to_owned())));
        };
        let number = |i: usize| -> Result<f64, SetupError> {
            let (c, w) = words
                .get(i)
                .copied()
                .ok_or_else(|| err(line.len() + 1, FitFileError::ExpectedNumber))?;
            w.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| err(c, FitFileError::NotANumber(w.to_owned())))
        };
        let value = number(1)?;
        let mut next = 2;
        let free = match words.get(2).map(|w| w.1) {
            Some("free") => {
                next = 3;
                Some(true)
            }
            Some("fixed") => {
                next = 3;
                Some(false)
            }
            _ => None,
        };
        let bounds = if words.len() > next {
            let (lo, hi) = (number(next)?, number(next + 1)?);
            if lo > hi {
                return Err(err(words[next].0, FitFileError::Reversed(lo, hi)));
            }
            if words.len() > next + 2 {
                let (c, w) = words[next + 2];
                return Err(err(c, FitFileError::Unexpected(w.to_owned())));
            }
            Some((lo, hi))
        } else {
            None
        };
        if out.iter().any(|l| l.index == index) {
            return Err(err(c0, FitFileError::SetTwice(name.to_owned())));
        }
        out.push(FitLine {
            index,
            value,
            free,
            bounds,
        });
    }
    Ok(out)
}

/// What the command line and a fit file say of the reals.
#[derive(Debug, Clone, Copy)]
pub struct Said<'a> {
    /// `--params`.
    pub params: &'a [f64],
    /// The fit file's lines.
    pub lines: &'a [FitLine],
    /// `--free An`: only these are free.
    pub free: &'a [String],
    /// `--fix An=value`.
    pub fix: &'a [String],
    /// `--bounds An=lower:upper`.
    pub bounds: &'a [String],
}

/// The reals of a fit: where they start, which are free, their bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct Reals {
    /// The starting values.
    pub start: Vec<f64>,
    /// Which are free.
    pub free: Vec<bool>,
    /// Their lower bounds.
    pub lower: Vec<f64>,
    /// Their upper bounds.
    pub upper: Vec<f64>,
    /// Reals that take another's value, as (follower, leader), 0-based: A2 and A3 follow A1
    /// where the grey colour is free (grey data measure one value for the three).
    pub tied: Vec<(usize, usize)>,
    /// What the setup decided that the report should say (parameters fixed because the data
    /// cannot see them).
    pub notes: Vec<String>,
}

/// The starting reals: `--params` with the fit file's values over them, or the fit file's
/// alone (empty when neither gives any).
pub fn start_values(said: &Said<'_>) -> Result<Vec<f64>, SetupError> {
    let lines = said.lines;
    let mut start = said.params.to_vec();
    if start.is_empty() && !lines.is_empty() {
        let n = lines.iter().map(|l| l.index + 1).max().unwrap_or(0);
        start = vec![f64::NAN; n];
        for l in lines {
            start[l.index] = l.value;
        }
        if let Some(k) = start.iter().position(|x| x.is_nan()) {
            return Err(SetupError::NoValue(k));
        }
    } else {
        for l in lines {
            match start.get_mut(l.index) {
                Some(x) => *x = l.value,
                None => {
                    return Err(SetupError::BeyondParams(l.index, start.len()));
                }
            }
        }
    }
    if let Some(k) = start.iter().position(|x| !x.is_finite()) {
        return Err(SetupError::NotFinite(k, start[k]));
    }
    Ok(start)
}

/// The bounds of `n` reals by what they mean ([`Layout`]): colours and fractions lie in
/// [0, 1] (a roughness too, above 0); a `.cal` model's own arguments only need to stay
/// positive.
pub fn default_bounds(n: usize, layout: &Layout) -> (Vec<f64>, Vec<f64>) {
    let lower = (0..n)
        .map(|i| {
            if layout.roughness.contains(&i) {
                1e-3
            } else {
                0.0
            }
        })
        .collect();
    let upper = (0..n)
        .map(|i| if i < layout.fractions { 1.0 } else { 1e6 })
        .collect();
    (lower, upper)
}

/// The free set and the bounds of reals starting at `start` (free unless said otherwise: as
/// the [`Layout`] says), checked: a free real has room within its bounds and starts inside
/// them. A free colour (any of A1..A3) is one grey value: A1, which A2 and A3 follow,
/// starting at their mean.
pub fn reals(said: &Said<'_>, start: Vec<f64>, layout: &Layout) -> Result<Reals, SetupError> {
    let mut start = start;
    let n = start.len();
    let mut free: Vec<bool> = (0..n)
        .map(|i| i >= layout.free_from || layout.free.contains(&i))
        .collect();
    for l in said.lines {
        if let (Some(f), true) = (l.free, l.index < n) {
            free[l.index] = f;
        }
    }
    if !said.free.is_empty() {
        free = vec![false; n];
        for f in said.free {
            match index(f).filter(|&i| i < n) {
                Some(i) => free[i] = true,
                None => return Err(SetupError::Free(f.clone(), n)),
            }
        }
    }
    let mut fixed = Vec::new();
    for f in said.fix {
        let Some((k, v)) = f.split_once('=') else {
            return Err(SetupError::FixForm(f.clone()));
        };
        let (Some(i), Some(v)) = (
            index(k).filter(|&i| i < n),
            v.trim().parse::<f64>().ok().filter(|v| v.is_finite()),
        ) else {
            return Err(SetupError::Fix(f.clone(), n));
        };
        if said.free.iter().any(|f| index(f) == Some(i)) {
            return Err(SetupError::Contradiction(i, "both in --free and in --fix"));
        }
        if fixed.contains(&i) {
            return Err(SetupError::Contradiction(i, "fixed twice by --fix"));
        }
        fixed.push(i);
        start[i] = v;
        free[i] = false;
    }
    let mut tied = Vec::new();
    if n >= 3 && free[..3].iter().any(|&f| f) {
        if let Some(&i) = fixed.iter().find(|&&i| i < 3) {
            return Err(SetupError::Contradiction(
                i,
                "fixed by --fix while the grey colour A1..A3 is free (grey data measure one \
                 value for the three)",
            ));
        }
        if let Some(l) = said
            .lines
            .iter()
            .find(|l| l.index < 3 && l.free == Some(false))
        {
            return Err(SetupError::Contradiction(
                l.index,
                "fixed by the fit file while the grey colour A1..A3 is free (grey data \
                 measure one value for the three)",
            ));
        }
        let grey = (start[0] + start[1] + start[2]) / 3.0;
        start[..3].fill(grey);
        free[..3].copy_from_slice(&[true, false, false]);
        tied = vec![(1, 0), (2, 0)];
    }
    let (mut lower, mut upper) = default_bounds(n, layout);
    for l in said.lines {
        if let (Some((lo, hi)), true) = (l.bounds, l.index < n) {
            lower[l.index] = lo;
            upper[l.index] = hi;
        }
    }
    for b in said.bounds {
        let parsed = b.split_once('=').and_then(|(k, v)| {
            let (lo, hi) = v.split_once(':')?;
            Some((
                index(k)?,
                lo.trim().parse::<f64>().ok()?,
                hi.trim().parse::<f64>().ok()?,
            ))
        });
        match parsed {
            Some((i, lo, hi)) if i < n && lo <= hi => {
                lower[i] = lo;
                upper[i] = hi;
            }
            _ => {
                return Err(SetupError::Bounds(b.clone(), n));
            }
        }
    }
    for i in 0..n {
        if free[i] && lower[i] == upper[i] {
            return Err(SetupError::NoRoom(i, lower[i], upper[i]));
        }
        if free[i] && !(lower[i]..=upper[i]).contains(&start[i]) {
            return Err(SetupError::Outside(i, start[i], lower[i], upper[i]));
        }
    }
    Ok(Reals {
        start,
        free,
        lower,
        upper,
        tied,
        notes: Vec::new(),
    })
}

/// Whether the command line or the fit file says whether the real `i` is free.
fn said_of(said: &Said<'_>, i: usize) -> bool {
    said.fix
        .iter()
        .any(|f| f.split_once('=').and_then(|(k, _)| index(k)) == Some(i))
        || said.lines.iter().any(|l| l.index == i && l.free.is_some())
}

/// The free set made to follow the data: where the type says so, rspec (A4) is freed by
/// reflection data, which separate it from the transmittance, and on data without
/// transmission the reals reflection does not see are fixed (with a note); each unless the
/// command line or the fit file says what the real is. A material that does not transmit
/// needs reflection data.
pub fn follow_data(
    reals: &mut Reals,
    said: &Said<'_>,
    layout: &Layout,
    seen: &Seen,
) -> Result<(), SetupError> {
    let Seen {
        reflection,
        transmission,
        azimuths,
    } = *seen;
    if !layout.transmits && !reflection {
        return Err(SetupError::Opaque(layout.ptype));
    }
    if layout.rspec_by_reflection {
        free_rspec(reals, said, reflection)?;
    }
    if reflection && !transmission && said.free.is_empty() {
        for &(i, what) in layout.unseen_in_reflection {
            if i < reals.free.len() && reals.free[i] && !said_of(said, i) {
                reals.free[i] = false;
                reals.notes.push(format!(
                    "A{} ({what}) is fixed at its start, {}: the data hold no transmission, \
                     and reflection does not see it",
                    i + 1,
                    reals.start[i]
                ));
            }
        }
    }
    if let [u, v] = *layout.roughness
        && azimuths == 1
        && reals.free.get(u) == Some(&true)
        && reals.free.get(v) == Some(&true)
    {
        reals.notes.push(format!(
            "the data hold one incidence azimuth: the roughnesses along u and across it (A{} \
             and A{}) are told apart by the lobe's shape off the plane of incidence alone; a \
             second azimuth (phi_in + 90) determines both better",
            u + 1,
            v + 1
        ));
    }
    Ok(())
}

/// What the data hold, for [`follow_data`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Seen {
    /// Samples of the reflection hemisphere.
    pub reflection: bool,
    /// Samples of the transmission hemisphere.
    pub transmission: bool,
    /// How many incidence azimuths.
    pub azimuths: usize,
}

impl Seen {
    /// What the points `pts` hold.
    pub fn of(pts: &[crate::fit::Point]) -> Seen {
        let mut phis: Vec<u64> = pts.iter().map(|p| p.phi_in.to_bits()).collect();
        phis.sort_unstable();
        phis.dedup();
        Seen {
            reflection: pts.iter().any(crate::fit::is_reflection),
            transmission: pts.iter().any(|p| !crate::fit::is_reflection(p)),
            azimuths: phis.len(),
        }
    }
}

/// Frees rspec (A4) where reflection data separate it from the transmittance, unless the
/// command line or the fit file says what A4 is.
pub fn free_rspec(reals: &mut Reals, said: &Said<'_>, reflection: bool) -> Result<(), SetupError> {
    let n = reals.start.len();
    let a4_said = said_of(said, 3);
    if said.free.is_empty() && !a4_said && n > 3 && reflection {
        reals.free[3] = true;
        if !(reals.lower[3]..=reals.upper[3]).contains(&reals.start[3]) {
            return Err(SetupError::Outside(
                3,
                reals.start[3],
                reals.lower[3],
                reals.upper[3],
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn said<'a>(params: &'a [f64], lines: &'a [FitLine], opts: [&'a [String]; 3]) -> Said<'a> {
        Said {
            params,
            lines,
            free: opts[0],
            fix: opts[1],
            bounds: opts[2],
        }
    }

    /// `trans`'s starting reals where none are given.
    fn trans_start() -> Vec<f64> {
        crate::material::Builtin::Trans(crate::material::TransVersion::Head)
            .default_start()
            .to_vec()
    }

    fn strings(s: &[&str]) -> Vec<String> {
        s.iter().map(|s| (*s).to_owned()).collect()
    }

    #[test]
    fn the_fit_file_sets_values_over_params_and_alone() {
        let lines = parse_fit_file("A2 0.5 free\nA1 = 0.25 # comment\n", "f").unwrap();
        let none: &[String] = &[];
        let over = start_values(&said(&[1.0, 1.0, 1.0], &lines, [none; 3])).unwrap();
        assert_eq!(over, vec![0.25, 0.5, 1.0]);
        let alone = start_values(&said(&[], &lines, [none; 3])).unwrap();
        assert_eq!(alone, vec![0.25, 0.5]);
        let gap = parse_fit_file("A3 1\n", "f").unwrap();
        assert_eq!(
            start_values(&said(&[], &gap, [none; 3]))
                .unwrap_err()
                .to_string(),
            "the fit file gives no value for A1"
        );
        assert_eq!(
            start_values(&said(&[1.0], &gap, [none; 3]))
                .unwrap_err()
                .to_string(),
            "the fit file sets A3 but --params has 1 values"
        );
    }

    #[test]
    fn a_real_past_the_limit_is_not_a_real() {
        let e = parse_fit_file("A1000000000000 1\n", "x.fit").unwrap_err();
        assert_eq!(
            e.to_string(),
            "x.fit:1:1: `A1000000000000` is not a real argument (A1, A2, ... A1000)"
        );
    }

    #[test]
    fn fit_file_errors_name_line_and_column() {
        assert_eq!(
            parse_fit_file("A1 1\n  B2 3\n", "x.fit")
                .unwrap_err()
                .to_string(),
            "x.fit:2:3: `B2` is not a real argument (A1, A2, ... A1000)"
        );
        assert_eq!(
            parse_fit_file("A1 1 free 2 1\n", "x.fit")
                .unwrap_err()
                .to_string(),
            "x.fit:1:11: lower bound 2 above upper 1"
        );
    }

    #[test]
    fn free_fix_and_bounds_merge_in_order() {
        let none: &[String] = &[];
        let lines = parse_fit_file("A6 0.8 fixed\nA7 0.5 free 0.1 0.9\n", "f").unwrap();
        let r = reals(&said(&[], &lines, [none; 3]), trans_start(), &Layout::TRANS).unwrap();
        assert_eq!(r.free, vec![false, false, false, false, true, false, true]);
        assert_eq!((r.lower[4], r.upper[6]), (1e-3, 0.9));
        assert_eq!((r.lower[6], r.upper[5]), (0.1, 1.0));
        let free = strings(&["A1"]);
        let fix = strings(&["A5=0.2"]);
        let bounds = strings(&["A1=0:2"]);
        let r = reals(
            &said(&[], &[], [&free, &fix, &bounds]),
            trans_start(),
            &Layout::TRANS,
        )
        .unwrap();
        assert_eq!(r.free.iter().filter(|f| **f).count(), 1);
        assert!(r.free[0]);
        assert_eq!((r.start[4], r.upper[0]), (0.2, 2.0));
        // A .cal model's own reals are bounded only below.
        let (lower, upper) = default_bounds(8, &Layout::TRANSFUNC);
        assert_eq!((lower[4], upper[6], upper[7]), (0.0, 1e6, 1e6));
    }

    #[test]
    fn bad_settings_are_refused_with_the_option() {
        let none: &[String] = &[];
        let bad = strings(&["A9"]);
        let e = reals(
            &said(&[], &[], [&bad, none, none]),
            trans_start(),
            &Layout::TRANS,
        );
        assert_eq!(e.unwrap_err().to_string(), "--free A9: not one of A1..A7");
        let (free, fix) = (strings(&["A5"]), strings(&["A5=0.7"]));
        let e = reals(
            &said(&[], &[], [&free, &fix, none]),
            trans_start(),
            &Layout::TRANS,
        );
        assert_eq!(
            e.unwrap_err().to_string(),
            "A5 is both in --free and in --fix"
        );
        let fix = strings(&["A5=0.7", "A5=0.8"]);
        let e = reals(
            &said(&[], &[], [none, &fix, none]),
            trans_start(),
            &Layout::TRANS,
        );
        assert_eq!(e.unwrap_err().to_string(), "A5 is fixed twice by --fix");
        let narrow = strings(&["A5=0.3:0.3"]);
        let e = reals(
            &said(&[], &[], [none, none, &narrow]),
            trans_start(),
            &Layout::TRANS,
        );
        assert_eq!(
            e.unwrap_err().to_string(),
            "A5: the bounds [0.3, 0.3] leave it no room; fix it instead"
        );
    }

    #[test]
    fn reflection_data_free_rspec_unless_said() {
        let none: &[String] = &[];
        let s = said(&[], &[], [none; 3]);
        let mut r = reals(&s, trans_start(), &Layout::TRANS).unwrap();
        free_rspec(&mut r, &s, false).unwrap();
        assert!(!r.free[3]);
        free_rspec(&mut r, &s, true).unwrap();
        assert!(r.free[3]);
        let fix = strings(&["A4=0.1"]);
        let s = said(&[], &[], [none, &fix, none]);
        let mut r = reals(&s, trans_start(), &Layout::TRANS).unwrap();
        free_rspec(&mut r, &s, true).unwrap();
        assert!(!r.free[3]);
    }
}
