//! Reader for PAB-Opto "Mountain" files.

use std::path::Path;

use super::{DataError, Kind, Sample, Scan};

/// Reads the file at `path` (named as given in errors). Invalid UTF-8 is replaced, not
/// refused (header comments may be Latin-1); it can only matter in a data line, which then
/// fails to parse as a number.
pub fn read(path: impl AsRef<Path>) -> Result<Scan, DataError> {
    let path = path.as_ref();
    let name = path.display().to_string();
    let bytes = std::fs::read(path)
        .map_err(|e| DataError::new(&name, 0, None, format!("cannot read file: {e}")))?;
    parse(&String::from_utf8_lossy(&bytes), &name)
}

/// Whitespace-separated tokens of `line` (spaces, TABs, stray CRs) with 1-based columns.
fn tokens(line: &str) -> Vec<(usize, &str)> {
    let mut out = Vec::new();
    let mut start = None;
    let mut col = 0;
    let mut start_col = 0;
    for (i, c) in line.char_indices() {
        col += 1;
        if c.is_whitespace() {
            if let Some(s) = start.take() {
                out.push((start_col, &line[s..i]));
            }
        } else if start.is_none() {
            start = Some(i);
            start_col = col;
        }
    }
    if let Some(s) = start {
        out.push((start_col, &line[s..]));
    }
    out
}

struct Header {
    kind: Option<Kind>,
    theta_in: Option<f64>,
    phi_in: Option<f64>,
    up_phi: f64,
    sample_name: Option<String>,
    metadata: Vec<(String, String)>,
    /// Line of a `# incident_angle`-style header with a space after `#`, for a hint.
    spaced_incidence: Option<usize>,
}

struct Ctx<'a> {
    file: &'a str,
}

impl Ctx<'_> {
    fn err(&self, line: usize, col: Option<usize>, msg: impl Into<String>) -> DataError {
        DataError::new(self.file, line, col, msg)
    }

    /// Parses a finite number in `lo..=hi`, `what` naming it in messages.
    fn number(
        &self,
        line: usize,
        (col, tok): (usize, &str),
        what: &str,
        range: Option<(f64, f64)>,
    ) -> Result<f64, DataError> {
        let v: f64 = tok
            .parse()
            .map_err(|_| self.err(line, Some(col), format!("{what}: `{tok}` is not a number")))?;
        if !v.is_finite() {
            return Err(self.err(
                line,
                Some(col),
                format!("{what}: `{tok}` is not a finite number"),
            ));
        }
        if let Some((lo, hi)) = range
            && !(lo..=hi).contains(&v)
        {
            return Err(self.err(
                line,
                Some(col),
                format!("{what} {tok} out of range [{lo}, {hi}]"),
            ));
        }
        Ok(v)
    }

    /// Exactly `n` values after the keyword, or an error naming the keyword.
    fn values<'t>(
        &self,
        line: usize,
        key: &str,
        toks: &[(usize, &'t str)],
        n: usize,
        key_col: usize,
    ) -> Result<Vec<(usize, &'t str)>, DataError> {
        if toks.len() != n {
            let col = toks.get(n).map_or(key_col, |t| t.0);
            return Err(self.err(
                line,
                Some(col),
                format!("#{key} needs {n} value(s), found {}", toks.len()),
            ));
        }
        Ok(toks.to_vec())
    }
}

const THETA: Option<(f64, f64)> = Some((0.0, 180.0));
const PHI: Option<(f64, f64)> = Some((-360.0, 360.0));

/// Parses the text of one file; `file` names it in errors and in [`Scan::file`].
pub fn parse(text: &str, file: &str) -> Result<Scan, DataError> {
    let cx = Ctx { file };
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut h = Header {
        kind: None,
        theta_in: None,
        phi_in: None,
        up_phi: 0.0,
        sample_name: None,
        metadata: Vec::new(),
        spaced_incidence: None,
    };
    let mut samples = Vec::new();
    let mut in_data = false;
    let mut last_line = 0;
    for (idx, raw) in text.split('\n').enumerate() {
        let lno = idx + 1;
        // CR on either end: CRLF, and pab's "NL-CR" line ends.
        let line = raw.trim_matches('\r');
        if line.trim().is_empty() {
            continue;
        }
        last_line = lno;
        if let Some(rest) = line.strip_prefix('#') {
            if in_data {
                return Err(cx.err(
                    lno,
                    Some(1),
                    "header line after data began (pabopto2bsdf needs all `#` lines first)",
                ));
            }
            header_line(&cx, &mut h, lno, rest)?;
            continue;
        }
        if !in_data {
            check_header(&cx, &h, lno)?;
            in_data = true;
        }
        let toks = tokens(line);
        if toks.len() != 3 {
            let col = toks.get(3).map_or(toks.last().map_or(1, |t| t.0), |t| t.0);
            return Err(cx.err(
                lno,
                Some(col),
                format!("expected 3 values (theta phi value), found {}", toks.len()),
            ));
        }
        let theta = cx.number(lno, toks[0], "theta", THETA)?;
        let phi = cx.number(lno, toks[1], "phi", PHI)?;
        let value = cx.number(lno, toks[2], "value", None)?;
        samples.push(Sample {
            theta,
            phi,
            value,
            line: lno,
        });
    }
    if !in_data {
        check_header(&cx, &h, last_line.max(1))?;
        return Err(cx.err(last_line.max(1), None, "no data lines after the header"));
    }
    Ok(Scan {
        file: file.to_string(),
        kind: h.kind.expect("checked"),
        theta_in: h.theta_in.expect("checked"),
        phi_in: h.phi_in.expect("checked"),
        up_phi: h.up_phi,
        sample_name: h.sample_name,
        metadata: h.metadata,
        samples,
    })
}

/// Checks that the header read so far is complete, before the data line `lno`.
fn check_header(cx: &Ctx, h: &Header, lno: usize) -> Result<(), DataError> {
    if h.kind.is_none() {
        return Err(cx.err(
            lno,
            None,
            "missing `#format: theta phi DSF|BSDF|BRDF|BTDF|[unit]` header before the data",
        ));
    }
    if h.theta_in.is_none() || h.phi_in.is_none() {
        let what = match (h.theta_in, h.phi_in) {
            (None, None) => "`#incident_angle theta phi` (or `#intheta`/`#inphi`)",
            (None, Some(_)) => "`#intheta theta`",
            _ => "`#inphi phi`",
        };
        let hint = match h.spaced_incidence {
            Some(l) => format!(" (line {l} has a space after `#`, which is not a keyword)"),
            None => String::new(),
        };
        return Err(cx.err(
            lno,
            None,
            format!("missing incidence angle: no {what} header before the data{hint}"),
        ));
    }
    Ok(())
}

/// The kind of data a `#format` header names (`value`, its `toks` with their columns).
fn format_kind(
    cx: &Ctx,
    lno: usize,
    value: &str,
    toks: &[(usize, &str)],
) -> Result<Kind, DataError> {
    let kind_tok = match toks {
        [t, p, k] if t.1.eq_ignore_ascii_case("theta") && p.1.eq_ignore_ascii_case("phi") => k,
        _ => {
            return Err(cx.err(
                lno,
                Some(toks.first().map_or(2, |t| t.0)),
                format!(
                    "unknown format `{value}`: expected `theta phi DSF|BSDF|BRDF|BTDF` \
                     or `theta phi [unit]`"
                ),
            ));
        }
    };
    let k = kind_tok.1;
    Ok(match k.to_ascii_uppercase().as_str() {
        "DSF" => Kind::Dsf,
        "BSDF" => Kind::Bsdf,
        "BRDF" => Kind::Brdf,
        "BTDF" => Kind::Btdf,
        _ if k.len() >= 2 && k.starts_with('[') && k.ends_with(']') => Kind::Raw {
            unit: k[1..k.len() - 1].to_string(),
        },
        _ => {
            return Err(cx.err(
                lno,
                Some(kind_tok.0),
                format!("unknown format `{k}`: expected DSF, BSDF, BRDF, BTDF or [unit]"),
            ));
        }
    })
}

/// One header line, `rest` being the text after `#`.
fn header_line(cx: &Ctx, h: &mut Header, lno: usize, rest: &str) -> Result<(), DataError> {
    let key_end = rest
        .find(|c: char| c.is_whitespace() || c == ':')
        .unwrap_or(rest.len());
    let key = &rest[..key_end];
    let mut after = &rest[key_end..];
    if let Some(a) = after.strip_prefix(':') {
        after = a;
    }
    let value = after.trim();
    // Columns of the value tokens relative to the whole line (+1 for `#`).
    let offset = 1 + rest[..rest.len() - after.len()].chars().count();
    let toks: Vec<(usize, &str)> = tokens(after)
        .into_iter()
        .map(|(c, t)| (c + offset, t))
        .collect();
    let lower = key.to_ascii_lowercase();
    match lower.as_str() {
        "format" => h.kind = Some(format_kind(cx, lno, value, &toks)?),
        "colorimetry" => {
            if !value.eq_ignore_ascii_case("CIE-Y") {
                return Err(cx.err(
                    lno,
                    Some(toks.first().map_or(2, |t| t.0)),
                    format!(
                        "#colorimetry `{value}`: spectral/colour data not supported yet \
                         (only CIE-Y)"
                    ),
                ));
            }
        }
        "spectral" => {
            return Err(cx.err(
                lno,
                Some(2),
                "spectral data file: spectral/colour data not supported yet",
            ));
        }
        "incident_angle" => {
            let v = cx.values(lno, key, &toks, 2, 2)?;
            h.theta_in = Some(cx.number(lno, v[0], "incident theta", THETA)?);
            h.phi_in = Some(cx.number(lno, v[1], "incident phi", PHI)?);
        }
        "intheta" => {
            let v = cx.values(lno, key, &toks, 1, 2)?;
            h.theta_in = Some(cx.number(lno, v[0], "incident theta", THETA)?);
        }
        "inphi" => {
            let v = cx.values(lno, key, &toks, 1, 2)?;
            h.phi_in = Some(cx.number(lno, v[0], "incident phi", PHI)?);
        }
        "upphi" => {
            let v = cx.values(lno, key, &toks, 1, 2)?;
            h.up_phi = cx.number(lno, v[0], "upphi", PHI)?;
        }
        "sample_name" => {
            let name = match value.strip_prefix('"') {
                Some(q) => match q.find('"') {
                    Some(end) => &q[..end],
                    None => {
                        return Err(cx.err(
                            lno,
                            Some(toks.first().map_or(2, |t| t.0)),
                            "#sample_name: missing closing `\"`",
                        ));
                    }
                },
                None => value,
            };
            h.sample_name = Some(name.to_string());
        }
        _ => {
            if key.is_empty() {
                let first = toks.first().map(|t| t.1.to_ascii_lowercase());
                if matches!(
                    first.as_deref(),
                    Some("incident_angle" | "intheta" | "inphi" | "incident_angle:")
                ) {
                    h.spaced_incidence = Some(lno);
                }
            }
            h.metadata.push((key.to_string(), value.to_string()));
        }
    }
    Ok(())
}
