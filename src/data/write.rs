//! Writer of pabopto2bsdf-compatible DSF files.

use std::fmt::Write as _;
use std::path::Path;

use super::{DataError, Scan, num};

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
    std::fs::write(path, text).map_err(|e| {
        DataError::new(
            &path.display().to_string(),
            0,
            None,
            format!("cannot write file: {e}"),
        )
    })
}
