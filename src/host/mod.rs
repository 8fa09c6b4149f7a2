//! The programs that host the `.cal` language (cal-language.md §0): what each supports, and
//! where they look for files.

pub mod raypath;

/// Which parts of the language a host supports (calcomp.h `esupport`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Features {
    pub variables: bool,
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

/// The hosts of cal-language.md §0, with their feature sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Host {
    Rcalc,
    Icalc,
    Ev,
    Rtrace,
    Pcomb,
}

impl Host {
    pub fn features(self) -> Features {
        let all = Features {
            variables: true,
            functions: true,
            inchan: true,
            outchan: false,
            rconst: true,
            redefw: false,
        };
        match self {
            Host::Rcalc => Features {
                outchan: true,
                ..all
            },
            Host::Icalc => Features {
                rconst: false,
                ..all
            },
            Host::Ev => Features {
                variables: false,
                inchan: false,
                rconst: false,
                ..all
            },
            Host::Rtrace => Features {
                redefw: true,
                ..all
            },
            Host::Pcomb => Features {
                inchan: false,
                ..all
            },
        }
    }
}
