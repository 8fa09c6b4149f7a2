//! Goniophotometer measurement data: PAB-Opto "Mountain" files (pgII output and
//! pabopto2bsdf input).
//!
//! * [`read`] / [`parse`] read one file (one incidence direction) into a [`Scan`], accepting
//!   everything pabopto2bsdf accepts (`#format: theta phi DSF|BSDF|BRDF|BTDF`) plus raw
//!   pgII detector files (`#format: theta phi [uA]`), TAB-separated headers, `#keyword value`
//!   and `#keyword: value`, CRLF (and pab's "NL-CR") line ends. Malformed input gives a
//!   [`DataError`] naming the file, line and (where useful) column; nothing is dropped
//!   silently, negative values are kept.
//! * [`write_dsf`] writes a pabopto2bsdf-compatible DSF file.
//! * [`info()`] summarises a scan, including a direct-hemispherical transmittance estimate.
//!
//! Angles are degrees, as in the file: θ from the sample's front normal (0..180), φ
//! counter-clockwise seen from the front, in [−180,180] or [0,360) (both accepted, kept as
//! written). Following pabopto2bsdf, DSF = BSDF·|cos θout|.

mod info;
mod normalise;
mod read;
mod resample;
mod table;
mod write;

pub use info::{Info, Transmittance, info, own_transmittance, spacing, transmittance};
pub use normalise::{beam_flux, normalise};
pub use read::{parse, read};
pub use resample::{Resampled, resample};
pub use table::{is_table, parse_table, read_any};
pub use write::{write_btdf, write_dsf, write_dsf_file, write_table, write_tables};

use std::fmt;

/// A number in the shortest form that reads back to the same `f64` (Rust's `{}` / `{:e}`
/// are both shortest round-trip); exponent form for very small or large magnitudes.
pub(crate) fn num(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 || (1e-5..1e15).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// The most cells or samples a grid that radcal writes may have (a 0.1° grid over a
/// hemisphere has 3.24 million): a finer one is refused before anything is allocated, with
/// the count it would have had.
pub const MAX_GRID: usize = 10_000_000;

/// How many cells of `step` degrees cover `span` degrees: ⌈span/step⌉ (`step` > 0; an
/// absurdly small step saturates at `usize::MAX`, which callers bound).
#[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // positive, saturating
pub(crate) fn cells(span: f64, step: f64) -> usize {
    (span / step).ceil() as usize
}

/// The cell of `x` (degrees) among `n` cells of `step` degrees from 0: ⌊x/step⌋, the last
/// cell for `x` at or past the end (and the first for a negative `x`: `as` saturates at 0).
#[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // saturating, see above
pub(crate) fn cell(x: f64, step: f64, n: usize) -> usize {
    ((x / step) as usize).min(n - 1)
}

/// What the values of a file mean (`#format: theta phi KIND`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Kind {
    /// Distribution function, BSDF·|cos θout| (1/sr).
    Dsf,
    /// Bidirectional scattering distribution function (1/sr).
    Bsdf,
    /// BSDF of the reflection hemisphere (1/sr).
    Brdf,
    /// BSDF of the transmission hemisphere (1/sr).
    Btdf,
    /// Raw detector signal, e.g. `[uA]`; needs a beam-flux normalisation before it is a DSF.
    Raw {
        /// The unit as written between the brackets, e.g. `uA`.
        unit: String,
    },
}

impl Kind {
    /// True for raw detector data, which has no DSF without a normalisation.
    pub fn is_raw(&self) -> bool {
        matches!(self, Kind::Raw { .. })
    }
}

impl fmt::Display for Kind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Kind::Dsf => f.write_str("DSF"),
            Kind::Bsdf => f.write_str("BSDF"),
            Kind::Brdf => f.write_str("BRDF"),
            Kind::Btdf => f.write_str("BTDF"),
            Kind::Raw { unit } => write!(f, "raw [{unit}]"),
        }
    }
}

/// One measured point: outgoing direction and value, exactly as in the file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// θout in degrees, \[0, 180\].
    pub theta: f64,
    /// φout in degrees, [−360,360].
    pub phi: f64,
    /// The value as written (its meaning is given by [`Scan::kind`]).
    pub value: f64,
    /// 1-based line number in the file.
    pub line: usize,
}

/// One measurement file: one incidence direction and its outgoing samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// The file name used in messages.
    pub file: String,
    /// What the values are (DSF, BSDF, ..., raw signal).
    pub kind: Kind,
    /// θin in degrees, \[0, 180\] (θin < 90: light arrives on the front side).
    pub theta_in: f64,
    /// φin in degrees.
    pub phi_in: f64,
    /// `#upphi`: azimuth of the sample's "up" direction (default 0).
    pub up_phi: f64,
    /// `#sample_name "..."` without the quotes.
    pub sample_name: Option<String>,
    /// Every header keyword not interpreted above, in file order, with its raw value text
    /// (keyword without `#` and without a trailing `:`; value trimmed). A header line with a
    /// space after `#` has an empty keyword.
    pub metadata: Vec<(String, String)>,
    /// The outgoing samples, in file order.
    pub samples: Vec<Sample>,
}

/// Which hemisphere an outgoing direction lies in, relative to the incidence side.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The hemisphere the light comes from.
    Reflection,
    /// The hemisphere behind the sample.
    Transmission,
    /// θout exactly 90°: in the sample plane, neither hemisphere.
    Grazing,
}

/// Sample counts per [`Side`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct HemisphereCounts {
    /// Samples in the reflection hemisphere.
    pub reflection: usize,
    /// Samples in the transmission hemisphere.
    pub transmission: usize,
    /// Samples at θout = 90° exactly.
    pub grazing: usize,
}

impl Scan {
    /// True if light arrives on the front side (θin ≤ 90; exactly 90 counts as front).
    pub fn front_incidence(&self) -> bool {
        self.theta_in <= 90.0
    }

    /// The hemisphere of the outgoing direction `theta_out` (degrees).
    pub fn side_of(&self, theta_out: f64) -> Side {
        if theta_out == 90.0 {
            Side::Grazing
        } else if (theta_out < 90.0) == self.front_incidence() {
            Side::Reflection
        } else {
            Side::Transmission
        }
    }

    /// How many samples fall in the reflection and transmission hemispheres and how many
    /// lie exactly at θout = 90°.
    pub fn hemisphere_counts(&self) -> HemisphereCounts {
        let mut c = HemisphereCounts::default();
        for s in &self.samples {
            match self.side_of(s.theta) {
                Side::Reflection => c.reflection += 1,
                Side::Transmission => c.transmission += 1,
                Side::Grazing => c.grazing += 1,
            }
        }
        c
    }

    /// The samples of one hemisphere (or the grazing ones), in file order.
    pub fn hemisphere(&self, side: Side) -> impl Iterator<Item = &Sample> + '_ {
        self.samples
            .iter()
            .filter(move |s| self.side_of(s.theta) == side)
    }

    /// The same scan with only the samples of one hemisphere.
    pub fn only(&self, side: Side) -> Scan {
        let mut out = self.clone();
        out.samples = self.hemisphere(side).cloned().collect();
        out
    }

    /// The number of points the header announces (`#datapoints_in_file N`, kept by the
    /// reader among the [`metadata`](Scan::metadata)); `None` without one, or when its value
    /// is not a count.
    pub fn announced_points(&self) -> Option<usize> {
        self.metadata
            .iter()
            .rev()
            .find(|(k, _)| k.eq_ignore_ascii_case("datapoints_in_file"))
            .and_then(|(_, v)| v.split_whitespace().next()?.parse().ok())
    }

    /// The warning for a file cut short (or padded): the header's `#datapoints_in_file`
    /// disagrees with the samples read. `None` when they agree or the header says nothing.
    /// Meant for a scan as read, before any hemisphere is taken from it.
    pub fn count_warning(&self) -> Option<String> {
        let announced = self.announced_points()?;
        let held = self.samples.len();
        (announced != held).then(|| {
            format!(
                "{}: the header announces {announced} point{} (#datapoints_in_file), the file \
                 holds {held}",
                self.file,
                if announced == 1 { "" } else { "s" }
            )
        })
    }

    /// Number of samples with a negative value (offset noise in raw data).
    pub fn negatives(&self) -> usize {
        self.samples.iter().filter(|s| s.value < 0.0).count()
    }

    /// The DSF (BSDF·|cos θout|, 1/sr) of `sample`; `None` for raw detector data.
    pub fn dsf_of(&self, sample: &Sample) -> Option<f64> {
        match self.kind {
            Kind::Dsf => Some(sample.value),
            Kind::Bsdf | Kind::Brdf | Kind::Btdf => {
                Some(sample.value * sample.theta.to_radians().cos().abs())
            }
            Kind::Raw { .. } => None,
        }
    }

    /// The DSF of sample `i` (panics if `i` is out of range, like indexing).
    pub fn dsf(&self, i: usize) -> Option<f64> {
        self.dsf_of(&self.samples[i])
    }

    /// The same scan with DSF values (`kind` = [`Kind::Dsf`]); an error for raw data.
    pub fn to_dsf(&self) -> Result<Scan, DataError> {
        if self.kind.is_raw() {
            return Err(DataError::new(
                &self.file,
                0,
                None,
                format!(
                    "{} data has no DSF: it needs a beam-flux normalisation first",
                    self.kind
                ),
            ));
        }
        let mut out = self.clone();
        for s in &mut out.samples {
            s.value = self.dsf_of(s).unwrap_or(s.value);
        }
        out.kind = Kind::Dsf;
        Ok(out)
    }
}

/// A problem with a data file. Displayed as `file:line:col: message` (`file:line: message`
/// without a column, `file: message` when `line` is 0, e.g. for I/O errors).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DataError {
    /// The file's name, as given.
    pub file: String,
    /// 1-based line, 0 when the error concerns the whole file.
    pub line: usize,
    /// 1-based column (in characters).
    pub column: Option<usize>,
    /// What is wrong.
    pub message: String,
}

impl DataError {
    /// An error in `file` at `line` (0: the whole file) and, if given, `column`.
    pub fn new(file: &str, line: usize, column: Option<usize>, message: impl Into<String>) -> Self {
        DataError {
            file: file.to_string(),
            line,
            column,
            message: message.into(),
        }
    }
}

impl fmt::Display for DataError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.line, self.column) {
            (0, _) => write!(f, "{}: {}", self.file, self.message),
            (l, Some(c)) => write!(f, "{}:{}:{}: {}", self.file, l, c, self.message),
            (l, None) => write!(f, "{}:{}: {}", self.file, l, self.message),
        }
    }
}

impl std::error::Error for DataError {}
