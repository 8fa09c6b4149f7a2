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
        (Some(b), _) => match crate::data::read(b).and_then(|s| crate::data::beam_flux(&s)) {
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
    let inputs: Vec<&std::path::Path> = files
        .iter()
        .map(std::path::PathBuf::as_path)
        .chain(beam.map(std::path::Path::new))
        .collect();
    let mut written: Vec<std::path::PathBuf> = Vec::new();
    let mut status = 0u8;
    for f in files {
        let file_stem = f
            .file_stem()
            .map_or_else(|| "data".into(), |s| s.to_string_lossy().into_owned());
        let scans = match crate::data::read_any(f) {
            Ok(s) => s,
            Err(e) => {
                say!("{e}");
                status = 1;
                continue;
            }
        };
        let several = scans.len() > 1;
        for scan in scans {
            let stem = if several {
                format!("{file_stem}_{}", scan.theta_in)
            } else {
                file_stem.clone()
            };
            let scan = match (scan.kind.is_raw(), flux) {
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
            };
            let scan = match scan {
                Ok(s) => s,
                Err(e) => {
                    say!("{e}");
                    status = 1;
                    continue;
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
            let present: Vec<Side> = sides
                .iter()
                .copied()
                .filter(|&s| scan.hemisphere(s).next().is_some())
                .collect();
            for &side in &present {
                let name = if present.len() > 1 {
                    format!(
                        "{stem}_{}.{ext}",
                        if side == Side::Reflection {
                            "reflection"
                        } else {
                            "transmission"
                        }
                    )
                } else {
                    format!("{stem}.{ext}")
                };
                let dest = out.join(name);
                if inputs
                    .iter()
                    .any(|i| crate::util::files::same_file(i, &dest))
                {
                    say!("{}: is one of the inputs: not overwritten", dest.display());
                    status = 1;
                    continue;
                }
                if written.contains(&dest) {
                    say!(
                        "{}: written already from another input of the same name: not overwritten",
                        dest.display()
                    );
                    status = 1;
                    continue;
                }
                written.push(dest.clone());
                status = status.max(write_side(&scan, side, grid, to, &dest));
            }
            if present.is_empty() {
                say!("{}: no samples in the {hemisphere} hemisphere", scan.file);
                status = 1;
            }
        }
    }
    ExitCode::from(status)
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
                        "{}: the peak is {w:.2} degrees wide (FWHM), narrower than two cells of the {step} degree grid: it will be smeared; use a finer grid",
                        scan.file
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
