//! The plain table format: one sample per line, `θi φi θo φo BSDF` in degrees and 1/sr,
//! separated by blanks or commas; `#` lines are comments. A table may hold several incidences.

use super::{DataError, Kind, Sample, Scan};

/// Whether a text looks like a table rather than a PAB-Opto file: no `#format` header and a
/// first data line of five numbers.
pub fn is_table(text: &str) -> bool {
    if text.lines().any(|l| {
        l.trim_start()
            .get(..7)
            .is_some_and(|p| p.eq_ignore_ascii_case("#format"))
    }) {
        return false;
    }
    text.lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .is_some_and(|l| fields(l).len() == 5 && fields(l).iter().all(|f| f.parse::<f64>().is_ok()))
}

/// A line's fields: what lies between commas and blanks (Unicode's whitespace).
fn fields(line: &str) -> Vec<&str> {
    if !line.is_ascii() {
        return split_fields(line);
    }
    // The same split byte by byte (by characters, it took half the time of reading a large
    // table): the ASCII characters that are whitespace are 9 to 13 and the space.
    let mut out = Vec::with_capacity(5);
    let mut start = None;
    for (i, b) in line.bytes().enumerate() {
        if b == b',' || matches!(b, b'\t'..=b'\r' | b' ') {
            if let Some(s) = start.take() {
                out.push(&line[s..i]);
            }
        } else if start.is_none() {
            start = Some(i);
        }
    }
    if let Some(s) = start {
        out.push(&line[s..]);
    }
    out
}

/// [`fields`] by characters.
fn split_fields(line: &str) -> Vec<&str> {
    line.split(|c: char| c == ',' || c.is_whitespace())
        .filter(|f| !f.is_empty())
        .collect()
}

/// Reads a table into one scan per incidence, in order of first appearance.
pub fn parse_table(text: &str, file: &str) -> Result<Vec<Scan>, DataError> {
    let mut scans: Vec<Scan> = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = raw.trim_end_matches('\r').trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f = fields(line);
        if f.len() != 5 {
            return Err(DataError::new(
                file,
                k + 1,
                None,
                format!(
                    "expected 5 values (theta_in phi_in theta_out phi_out BSDF), found {}",
                    f.len()
                ),
            ));
        }
        let mut v = [0.0; 5];
        for (i, s) in f.iter().enumerate() {
            v[i] = s
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    // The column, looked for only when it is needed.
                    let col = raw.find(s).map(|c| c + 1);
                    DataError::new(file, k + 1, col, format!("`{s}` is not a number"))
                })?;
        }
        for (i, (lo, hi)) in [(0.0, 180.0), (-360.0, 360.0), (0.0, 180.0), (-360.0, 360.0)]
            .iter()
            .enumerate()
        {
            if !(lo..=hi).contains(&&v[i]) {
                return Err(DataError::new(
                    file,
                    k + 1,
                    None,
                    format!("angle {} out of range [{lo}, {hi}]", v[i]),
                ));
            }
        }
        let sample = Sample {
            theta: v[2],
            phi: v[3],
            value: v[4],
            line: k + 1,
        };
        match scans
            .iter_mut()
            .find(|s| s.theta_in == v[0] && s.phi_in == v[1])
        {
            Some(s) => s.samples.push(sample),
            None => scans.push(Scan {
                file: file.to_owned(),
                kind: Kind::Bsdf,
                theta_in: v[0],
                phi_in: v[1],
                up_phi: 0.0,
                sample_name: None,
                metadata: Vec::new(),
                samples: vec![sample],
            }),
        }
    }
    if scans.is_empty() {
        return Err(DataError::new(file, 0, None, "no samples in the table"));
    }
    Ok(scans)
}

/// Reads a PAB-Opto file (one scan) or a table (one scan per incidence).
pub fn read_any(path: impl AsRef<std::path::Path>) -> Result<Vec<Scan>, DataError> {
    let path = path.as_ref();
    let name = path.display().to_string();
    let bytes = std::fs::read(path)
        .map_err(|e| DataError::new(&name, 0, None, format!("cannot read: {e}")))?;
    let text = String::from_utf8_lossy(&bytes);
    if is_table(&text) {
        parse_table(&text, &name)
    } else {
        super::parse(&text, &name).map(|s| vec![s])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_split_by_bytes_as_by_characters() {
        for line in [
            "0 0 180 0 0.5",
            "0,0,,170, 90 ,0.25",
            "1\t2\x0b3\x0c4\r5  6,",
            ",a,,b,",
            "",
            " ",
            "x",
            "0\u{a0}1\u{2003}2,3 4",
        ] {
            assert_eq!(fields(line), split_fields(line), "{line:?}");
        }
        for c in 0..=127u8 {
            let line = format!("a{}b", char::from(c));
            assert_eq!(fields(&line), split_fields(&line), "{c}");
        }
    }

    #[test]
    fn tables_group_by_incidence_and_round_trip_with_the_writer() {
        let text = "# theta_in phi_in theta_out phi_out BSDF\n0 0 180 0 0.5\n0,0,170,90,0.25\n30 0 150 0 2\n";
        assert!(is_table(text));
        let scans = parse_table(text, "t.txt").unwrap();
        assert_eq!(scans.len(), 2);
        assert_eq!(scans[0].samples.len(), 2);
        let written = super::super::write_table(&scans[1]).unwrap();
        let back = parse_table(&written, "w").unwrap();
        assert_eq!(back[0].samples[0].value.to_bits(), 2.0f64.to_bits());
        assert!(
            parse_table("0 0 180 0\n", "bad")
                .unwrap_err()
                .to_string()
                .contains("bad:1")
        );
        assert!(
            parse_table("0 0 180 x 1\n", "bad")
                .unwrap_err()
                .to_string()
                .contains("bad:1:9")
        );
    }

    #[test]
    fn several_bsdf_scans_are_one_table_that_reads_back_to_the_same_numbers() {
        let scan = |phi_in: f64, value: f64| Scan {
            file: "s".into(),
            kind: Kind::Bsdf,
            theta_in: 45.0,
            phi_in,
            up_phi: 0.0,
            sample_name: None,
            metadata: Vec::new(),
            samples: vec![Sample {
                theta: 87.5,
                phi: 357.5,
                value,
                line: 0,
            }],
        };
        let scans = [scan(0.0, 0.1 + 0.2), scan(-90.0, 1.0 / 3.0e-9)];
        let text = super::super::write_tables(&scans).unwrap();
        assert_eq!(text.lines().filter(|l| l.starts_with('#')).count(), 1);
        let back = parse_table(&text, "t").unwrap();
        assert_eq!(back.len(), 2);
        for (a, b) in back.iter().zip(&scans) {
            assert_eq!((a.theta_in, a.phi_in), (b.theta_in, b.phi_in));
            assert_eq!(a.samples[0].value.to_bits(), b.samples[0].value.to_bits());
        }
    }
}
