//! The programs that host the `.cal` language (cal-language.md §0): one profile each (the
//! parts of the language it supports, the names it defines beside the library, which of them
//! change from record to record), and where they look for files.
//!
//! The rtrace ray state itself (channels, `arg()`, the prelude) is in `material`, which
//! evaluates models with it: a profile here only names what a host provides, so that the
//! calculator below and lint beside it can both read it.

pub mod raypath;

/// Which parts of the language a host supports (calcomp.h `esupport`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Features {
    /// Variables (`ev` has none: `PI` is a syntax error there).
    pub variables: bool,
    /// User-defined functions.
    pub functions: bool,
    /// `$N` in expressions.
    pub inchan: bool,
    /// `$N = e` statements.
    pub outchan: bool,
    /// Parse-time rewrites (constant folding and the rest of cal-language.md §3.3).
    pub rconst: bool,
    /// `NAME: redefined` warnings.
    pub redefw: bool,
}

/// A Radiance program that loads `.cal` files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Host {
    /// rcalc: `$N` are input and output columns.
    #[default]
    Rcalc,
    /// icalc, the interactive calculator: `$N` are earlier results.
    Icalc,
    /// ev: expressions of the library only.
    Ev,
    /// rtrace, rpict, rvu, rcontrib: `$N` are ray channels, rayinit.cal is loaded first.
    Rtrace,
    /// pcomb: pixels of pictures.
    Pcomb,
    /// gensurf, genrev and genworm: PI and the spline functions.
    Gensurf,
    /// rcomb: `ci(p,c)`, `wl()`, the matrix sizes, R G B and the row and column.
    Rcomb,
}

/// What one host provides: the rows of [`Host::profile`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Profile {
    /// The parts of the language it supports.
    pub features: Features,
    /// Variables it defines.
    pub variables: &'static [&'static str],
    /// Functions it defines, beside the core library.
    pub functions: &'static [&'static str],
    /// Variables it sets anew for each record, ray or pixel: a `:` constant reading them is
    /// frozen at the first one.
    pub data_variables: &'static [&'static str],
    /// Functions whose values change from record to record (ray, pixel).
    pub data_functions: &'static [&'static str],
}

const ALL: Features = Features {
    variables: true,
    functions: true,
    inchan: true,
    outchan: false,
    rconst: true,
    redefw: false,
};

/// pcomb, gensurf and rcomb (`esupport &= ~(E_OUTCHAN|E_INCHAN)`).
const NO_CHANNELS: Features = Features {
    inchan: false,
    ..ALL
};

const RCALC: Profile = Profile {
    features: Features {
        outchan: true,
        ..ALL
    },
    variables: &["PI", "recno", "outno"],
    functions: &["in"],
    data_variables: &["recno", "outno"],
    data_functions: &["in"],
};

const ICALC: Profile = Profile {
    features: Features {
        rconst: false,
        ..ALL
    },
    variables: &["PI"],
    functions: &[],
    data_variables: &[],
    data_functions: &[],
};

const EV: Profile = Profile {
    features: Features {
        variables: false,
        inchan: false,
        rconst: false,
        ..ALL
    },
    variables: &[],
    functions: &[],
    data_variables: &[],
    data_functions: &[],
};

const RTRACE: Profile = Profile {
    features: Features {
        redefw: true,
        ..ALL
    },
    variables: RTRACE_VARIABLES,
    functions: RTRACE_FUNCTIONS,
    data_variables: RAY_DATA,
    data_functions: &["arg"],
};

const PCOMB: Profile = Profile {
    features: NO_CHANNELS,
    variables: &[
        "PI", "nfiles", "xmax", "ymax", "xres", "yres", "x", "y", "WE",
    ],
    functions: &[
        "ri", "gi", "bi", "li", "re", "ge", "be", "le", "pa", "Ox", "Oy", "Oz", "Dx", "Dy", "Dz",
        "T", "S",
    ],
    data_variables: &["x", "y"],
    // (not the exposures re() ge() be() le() nor the aspect pa(): pcomb declares those with
    // `:`, fixed per picture)
    data_functions: &[
        "ri", "gi", "bi", "li", "Ox", "Oy", "Oz", "Dx", "Dy", "Dz", "T", "S",
    ],
};

const GENSURF: Profile = Profile {
    features: NO_CHANNELS,
    variables: &["PI"],
    functions: &["hermite", "bezier", "bspline"],
    data_variables: &[],
    data_functions: &[],
};

const RCOMB: Profile = Profile {
    features: NO_CHANNELS,
    variables: &[
        "PI", "nfiles", "nrows", "ncols", "ncomp", "R", "G", "B", "r", "c",
    ],
    functions: &["ci", "wl"],
    data_variables: &["r", "c"],
    data_functions: &["ci"],
};

impl Host {
    /// The host of a program name (`genrev` and `genworm` are [`Host::Gensurf`]).
    pub fn parse(s: &str) -> Option<Host> {
        match s {
            "rcalc" => Some(Host::Rcalc),
            "icalc" => Some(Host::Icalc),
            "ev" => Some(Host::Ev),
            "rtrace" => Some(Host::Rtrace),
            "pcomb" => Some(Host::Pcomb),
            "gensurf" | "genrev" | "genworm" => Some(Host::Gensurf),
            "rcomb" => Some(Host::Rcomb),
            _ => None,
        }
    }

    /// Its profile.
    pub fn profile(self) -> &'static Profile {
        match self {
            Host::Rcalc => &RCALC,
            Host::Icalc => &ICALC,
            Host::Ev => &EV,
            Host::Rtrace => &RTRACE,
            Host::Pcomb => &PCOMB,
            Host::Gensurf => &GENSURF,
            Host::Rcomb => &RCOMB,
        }
    }

    /// The parts of the language it supports.
    pub fn features(self) -> Features {
        self.profile().features
    }

    /// Variables it defines.
    pub fn variables(self) -> &'static [&'static str] {
        self.profile().variables
    }

    /// Functions it defines, beside the core library.
    pub fn functions(self) -> &'static [&'static str] {
        self.profile().functions
    }

    /// Variables it sets anew for each record, ray or pixel.
    pub fn data_variables(self) -> &'static [&'static str] {
        self.profile().data_variables
    }

    /// Functions whose values change from record to record (ray, pixel).
    pub fn data_functions(self) -> &'static [&'static str] {
        self.profile().data_functions
    }

    /// Whether `$N` reads data in this host.
    pub fn has_channels(self) -> bool {
        self.features().inchan
    }
}

/// rtrace's ray variables (func.c) and the variables of rayinit.cal.
const RTRACE_VARIABLES: &[&str] = &[
    "Dx", "Dy", "Dz", "Nx", "Ny", "Nz", "Px", "Py", "Pz", "T", "Rdot", "S", "Tx", "Ty", "Tz", "Ix",
    "Iy", "Iz", "Jx", "Jy", "Jz", "Kx", "Ky", "Kz", "Ts", "Lu", "Lv", "NxP", "NyP", "NzP", "RdotP",
    "CrP", "CgP", "CbP", "DxA", "DyA", "DzA", "PI", "DEGREE", "FTINY", "AC", "A1", "A2", "A3",
    "A4", "A5", "A6", "A7", "A8", "A9", "A10", "U", "V", "Idx", "Idy", "Idz",
];

/// rtrace's functions (func.c) and the functions of rayinit.cal.
const RTRACE_FUNCTIONS: &[&str] = &[
    "arg",
    "erf",
    "erfc",
    "noise3",
    "noise3x",
    "noise3y",
    "noise3z",
    "fnoise3",
    "fprism_val",
    "source_corr",
    "source_theta",
    "source_phi",
    "noise3a",
    "noise3b",
    "noise3c",
    "noise3d",
    "D",
    "N",
    "P",
    "bound",
    "Acos",
    "Asin",
    "Atan2",
    "Exp",
    "Sqrt",
    "and",
    "or",
    "not",
    "xor",
    "abs",
    "sgn",
    "sq",
    "inside",
    "frac",
    "mod",
    "tri",
    "linterp",
    "noop",
    "clip",
    "noneg",
    "red",
    "green",
    "blue",
    "grey",
    "clip_r",
    "clip_g",
    "clip_b",
    "clipgrey",
    "dot",
    "cross",
    "fade",
    "hermite",
    "bezier",
    "bspline",
    "turbulence",
    "turbulencex",
    "turbulencey",
    "turbulencez",
    "unif2norm",
    "nrand",
    "Ldx",
    "Ldy",
    "Ldz",
];

/// Variables that change from ray to ray (or record to record) in rtrace.
const RAY_DATA: &[&str] = &[
    "Dx", "Dy", "Dz", "Nx", "Ny", "Nz", "Px", "Py", "Pz", "T", "Rdot", "S", "Tx", "Ty", "Tz", "Ix",
    "Iy", "Iz", "Jx", "Jy", "Jz", "Kx", "Ky", "Kz", "Ts", "Lu", "Lv", "NxP", "NyP", "NzP", "RdotP",
    "CrP", "CgP", "CbP", "DxA", "DyA", "DzA", "AC", "A1", "A2", "A3", "A4", "A5", "A6", "A7", "A8",
    "A9", "A10", "U", "V", "Idx", "Idy", "Idz",
];
