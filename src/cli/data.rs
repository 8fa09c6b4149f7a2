//! `radcal data info` and `radcal data convert`.

use super::*;

pub(super) fn data_info_main(json: bool, files: &[std::path::PathBuf]) -> ExitCode {
    let mut status = 0u8;
    let mut objects = Vec::new();
    let mut out = Out::new();
    for f in files {
        match crate::data::read_any(f) {
            Ok(scans) => {
                for scan in &scans {
                    if let Some(w) = scan.count_warning() {
                        say!("{w}");
                    }
                    let info = crate::data::info(scan);
                    if json {
                        objects.push(info.to_json());
                    } else {
                        out.put(&info.to_text());
                    }
                }
            }
            Err(e) => {
                say!("{e}");
                status = 1;
            }
        }
    }
    if json {
        let all: Vec<&str> = objects.iter().map(|o| o.trim_end()).collect();
        out.put(&format!("[{}]\n", all.join(",\n")));
    }
    out.finish(ExitCode::from(status))
}

pub(super) fn data_convert_main(
    to: &str,
    beam: Option<&std::path::Path>,
    beam_flux: Option<f64>,
    hemisphere: &str,
    grid: Option<(f64, bool)>,
    out: &std::path::Path,
    files: &[std::path::PathBuf],
) -> ExitCode {
    use crate::data::Side;
    let sides: &[Side] = match hemisphere {
        "transmission" => &[Side::Transmission],
        "reflection" => &[Side::Reflection],
        "both" => &[Side::Reflection, Side::Transmission],
        _ => {
            say!(
                "radcal data convert: --hemisphere {hemisphere}: expected transmission, reflection or both"
            );
            return ExitCode::from(2);
        }
    };
    let ext = match to {
        "dsf" => "dsf",
        "btdf" => "btdf",
        "table" => "txt",
        _ => {
            say!("radcal data convert: --to {to}: expected dsf, btdf or table");
            return ExitCode::from(2);
        }
    };
    let flux = match (beam, beam_flux) {
        (Some(b), _) => match crate::data::read(b).and_then(|s| {
            if let Some(w) = s.count_warning() {
                say!("{w}");
            }
            crate::data::beam_flux(&s)
        }) {
            Ok(f) => Some(f),
            Err(e) => {
                say!("{e}");
                return ExitCode::FAILURE;
            }
        },
        (None, f) => f,
    };
    if let Err(e) = crate::util::files::make_folder(out) {
        say!("{e}");
        return ExitCode::from(2);
    }
    let mut job = Convert {
        to,
        ext,
        sides,
        hemisphere,
        grid,
        flux,
        out,
        inputs: files
            .iter()
            .map(std::path::PathBuf::as_path)
            .chain(beam)
            .collect(),
        written: Vec::new(),
    };
    let mut status = 0u8;
    for f in files {
        status = status.max(job.file(f));
    }
    ExitCode::from(status)
}

/// A `data convert`: what it was asked, and the files it wrote so far.
struct Convert<'a> {
    to: &'a str,
    ext: &'a str,
    sides: &'a [crate::data::Side],
    hemisphere: &'a str,
    grid: Option<(f64, bool)>,
    flux: Option<f64>,
    out: &'a std::path::Path,
    /// The files read (never written over).
    inputs: Vec<&'a std::path::Path>,
    written: Vec<std::path::PathBuf>,
}

impl Convert<'_> {
    /// Converts the scans of one input file; the exit status it earns.
    fn file(&mut self, f: &std::path::Path) -> u8 {
        let file_stem = f
            .file_stem()
            .map_or_else(|| "data".into(), |s| s.to_string_lossy().into_owned());
        let scans = match crate::data::read_any(f) {
            Ok(s) => s,
            Err(e) => {
                say!("{e}");
                return 1;
            }
        };
        for w in scans.iter().filter_map(crate::data::Scan::count_warning) {
            say!("{w}");
        }
        let several = scans.len() > 1;
        let mut status = 0;
        for scan in scans {
            let stem = if several {
                format!("{file_stem}_{}", scan.theta_in)
            } else {
                file_stem.clone()
            };
            status = status.max(self.scan(scan, &stem));
        }
        status
    }

    /// A scan calibrated with the beam's flux where it is raw (and the flux said to be unused
    /// where it is not).
    fn calibrated(
        &self,
        scan: crate::data::Scan,
    ) -> Result<crate::data::Scan, crate::data::DataError> {
        match (scan.kind.is_raw(), self.flux) {
            (true, Some(flux)) => crate::data::normalise(&scan, flux),
            (true, None) => Err(crate::data::DataError::new(
                &scan.file,
                0,
                None,
                "raw detector data: give the beam's flux with --beam FILE or --beam-flux X",
            )),
            (false, Some(_)) => {
                say!(
                    "{}: already calibrated ({}): the beam's flux is not used",
                    scan.file,
                    scan.kind
                );
                Ok(scan)
            }
            (false, None) => Ok(scan),
        }
    }

    /// Writes the asked hemispheres of one scan, named from `stem`; the exit status it earns.
    fn scan(&mut self, scan: crate::data::Scan, stem: &str) -> u8 {
        use crate::data::Side;
        let scan = match self.calibrated(scan) {
            Ok(s) => s,
            Err(e) => {
                say!("{e}");
                return 1;
            }
        };
        let counts = scan.hemisphere_counts();
        if counts.grazing > 0 {
            say!(
                "{}: {} samples at theta = 90 belong to neither hemisphere and are not written",
                scan.file,
                counts.grazing
            );
        }
        let present: Vec<Side> = self
            .sides
            .iter()
            .copied()
            .filter(|&s| scan.hemisphere(s).next().is_some())
            .collect();
        if present.is_empty() {
            say!(
                "{}: no samples in the {} hemisphere",
                scan.file,
                self.hemisphere
            );
            return 1;
        }
        let mut status = 0;
        for &side in &present {
            let name = if present.len() > 1 {
                let half = if side == Side::Reflection {
                    "reflection"
                } else {
                    "transmission"
                };
                format!("{stem}_{half}.{}", self.ext)
            } else {
                format!("{stem}.{}", self.ext)
            };
            let dest = self.out.join(name);
            status = status.max(match self.claim(&dest) {
                Ok(()) => write_side(&scan, side, self.grid, self.to, &dest),
                Err(why) => {
                    say!("{}: {why}: not overwritten", dest.display());
                    1
                }
            });
        }
        status
    }

    /// Takes `dest` for an output: never an input, nor a file this run wrote already.
    fn claim(&mut self, dest: &std::path::Path) -> Result<(), &'static str> {
        if self
            .inputs
            .iter()
            .any(|i| crate::util::files::same_file(i, dest))
        {
            return Err("is one of the inputs");
        }
        if self.written.iter().any(|w| w == dest) {
            return Err("written already from another input of the same name");
        }
        self.written.push(dest.to_owned());
        Ok(())
    }
}

/// Writes the `side` of `scan` to `dest` as `to` says, resampled on `grid` if given; the exit
/// status it earns (0, or 1 where it failed and said why).
fn write_side(
    scan: &crate::data::Scan,
    side: crate::data::Side,
    grid: Option<(f64, bool)>,
    to: &str,
    dest: &std::path::Path,
) -> u8 {
    let mut part = scan.only(side);
    if let Some((step, isotropic)) = grid {
        match crate::data::resample(&part, step, isotropic) {
            Ok(r) => {
                if let Some(w) = r.narrow_peak {
                    say!(
                        "{}: the peak is {w:.2} degrees wide (FWHM), narrower than two cells of the {step} degree grid ({} degrees): it will be smeared; use a finer grid",
                        scan.file,
                        2.0 * step
                    );
                }
                part = r.scan;
            }
            Err(e) => {
                say!("{e}");
                return 1;
            }
        }
    }
    let text = match to {
        "dsf" => crate::data::write_dsf(&part),
        "btdf" => crate::data::write_btdf(&part),
        _ => crate::data::write_table(&part),
    };
    match text {
        Ok(text) => {
            if let Err(e) = crate::util::files::write_atomic(dest, text.as_bytes()) {
                say!("{}: cannot write: {e}", dest.display());
                return 1;
            }
        }
        Err(e) => {
            say!("{e}");
            return 1;
        }
    }
    0
}
