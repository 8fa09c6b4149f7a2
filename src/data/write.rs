//! Writer of pabopto2bsdf-compatible DSF files.

use std::fmt::Write as _;
use std::path::Path;

use super::{DataError, Kind, Scan, num};

/// The scan as a pabopto2bsdf input file with DSF values (BSDF/BRDF/BTDF are converted with
/// |cos θout|; raw data is refused). Header, in the exact form pabopto2bsdf accepts (no space
/// after `#`, single spaces, LF line ends):
///
/// ```text
/// #sample_name "NAME"        (if known; `"` in the name becomes `'`)
/// #format: theta phi DSF
/// #intheta θ
/// #inphi φ
/// #upphi φ                   (if nonzero)
/// #datapoints_in_file N      (ignored by pabopto2bsdf)
/// θ φ dsf                    (one line per sample, file order)
/// ```
///
/// Metadata keywords are not written.
pub fn write_dsf(scan: &Scan) -> Result<String, DataError> {
    let dsf = scan.to_dsf()?;
    let mut out = String::new();
    if let Some(name) = &dsf.sample_name {
        let clean: String = name
            .chars()
            .map(|c| match c {
                '"' => '\'',
                c if c.is_control() => ' ',
                c => c,
            })
            .collect();
        let _ = writeln!(out, "#sample_name \"{clean}\"");
    }
    out.push_str("#format: theta phi DSF\n");
    let _ = writeln!(out, "#intheta {}", num(dsf.theta_in));
    let _ = writeln!(out, "#inphi {}", num(dsf.phi_in));
    if dsf.up_phi != 0.0 {
        let _ = writeln!(out, "#upphi {}", num(dsf.up_phi));
    }
    let _ = writeln!(out, "#datapoints_in_file {}", dsf.samples.len());
    for s in &dsf.samples {
        let _ = writeln!(out, "{} {} {}", num(s.theta), num(s.phi), num(s.value));
    }
    Ok(out)
}

/// [`write_dsf`] to a file.
pub fn write_dsf_file(scan: &Scan, path: impl AsRef<Path>) -> Result<(), DataError> {
    let path = path.as_ref();
    let text = write_dsf(scan)?;
    crate::util::files::write_atomic(path, text.as_bytes()).map_err(|e| {
        DataError::new(
            &path.display().to_string(),
            0,
            None,
            format!("cannot write file: {e}"),
        )
    })
}

/// BSDF values of a scan (DSF / |cos θout|); samples exactly at 90° have none, and are an
/// error rather than dropped.
fn bsdf_values(scan: &Scan) -> Result<Vec<f64>, DataError> {
    let dsf = scan.to_dsf()?;
    let grazing: Vec<usize> = dsf
        .samples
        .iter()
        .filter(|s| s.theta == 90.0)
        .map(|s| s.line)
        .take(5)
        .collect();
    if !grazing.is_empty() {
        return Err(DataError::new(
            &scan.file,
            grazing[0],
            None,
            format!(
                "samples at theta = 90 (lines {grazing:?}...) have no BSDF (|cos| = 0); write DSF instead"
            ),
        ));
    }
    Ok(dsf
        .samples
        .iter()
        .map(|s| s.value / s.theta.to_radians().cos().abs())
        .collect())
}

/// The scan as a PAB-Opto BTDF file (every sample must be on the transmission side).
pub fn write_btdf(scan: &Scan) -> Result<String, DataError> {
    if let Some(s) = scan
        .samples
        .iter()
        .find(|s| scan.side_of(s.theta) != super::Side::Transmission)
    {
        return Err(DataError::new(
            &scan.file,
            s.line,
            None,
            format!(
                "theta {} is not on the transmission side: a BTDF file holds transmission only",
                s.theta
            ),
        ));
    }
    let values = bsdf_values(scan)?;
    let dsf = write_dsf(scan)?;
    let mut out = dsf.replace("#format: theta phi DSF", "#format: theta phi BTDF");
    // Replace the data lines, keeping the header.
    let header_end = out
        .lines()
        .take_while(|l| l.starts_with('#'))
        .map(|l| l.len() + 1)
        .sum();
    out.truncate(header_end);
    for (s, v) in scan.samples.iter().zip(values) {
        let _ = writeln!(out, "{} {} {}", num(s.theta), num(s.phi), num(v));
    }
    Ok(out)
}

/// The header line of a plain table.
const TABLE_HEADER: &str = "# theta_in phi_in theta_out phi_out BSDF\n";

/// Appends the rows of `scan` with the BSDF `values`, one per sample, to a table.
fn table_rows(out: &mut String, scan: &Scan, values: &[f64]) {
    for (s, &v) in scan.samples.iter().zip(values) {
        let _ = writeln!(
            out,
            "{} {} {} {} {}",
            num(scan.theta_in),
            num(scan.phi_in),
            num(s.theta),
            num(s.phi),
            num(v)
        );
    }
}

/// The scan as a plain table: `θi φi θo φo BSDF` per line, whitespace separated, degrees.
pub fn write_table(scan: &Scan) -> Result<String, DataError> {
    let values = bsdf_values(scan)?;
    let mut out = String::from(TABLE_HEADER);
    table_rows(&mut out, scan, &values);
    Ok(out)
}

/// Several scans as one plain table (one header, then each scan's rows in order), as
/// [`write_table`] writes one; the values of BSDF, BRDF and BTDF scans written as they are
/// (they read back to the same numbers), DSF values divided by |cos θout|.
pub fn write_tables(scans: &[Scan]) -> Result<String, DataError> {
    let mut out = String::from(TABLE_HEADER);
    for scan in scans {
        let values = match scan.kind {
            Kind::Bsdf | Kind::Brdf | Kind::Btdf => scan.samples.iter().map(|s| s.value).collect(),
            Kind::Dsf | Kind::Raw { .. } => bsdf_values(scan)?,
        };
        table_rows(&mut out, scan, &values);
    }
    Ok(out)
}
