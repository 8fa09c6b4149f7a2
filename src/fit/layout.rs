//! What the reals of each material type mean for a fit's defaults: which lie in [0, 1],
//! which are roughnesses, which are free unless said otherwise, what each hemisphere sees.

/// What the reals of a material type mean, for the defaults of a fit: which lie in [0, 1],
/// which is a roughness, which are free unless said otherwise, and what each hemisphere sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// The type, for messages.
    pub ptype: &'static str,
    /// The leading reals that are colours and fractions, in [0, 1] (the model's own reals
    /// after them only need to stay positive).
    pub fractions: usize,
    /// The reals that are roughnesses (bounded away from 0).
    pub roughness: &'static [usize],
    /// Reals free by default (0-based; A1 stands for the grey colour A1..A3).
    pub free: &'static [usize],
    /// Every real from this one on is free by default (the model's own).
    pub free_from: usize,
    /// Whether reflection data free ρs (A4) by default: it is told from the transmittance
    /// only there.
    pub rspec_by_reflection: bool,
    /// Reals (0-based) reflection data do not see, with what they are (fixed by default on
    /// data without transmission).
    pub unseen_in_reflection: &'static [(usize, &'static str)],
    /// Whether the material transmits (else data without reflection have nothing to fit).
    pub transmits: bool,
}

impl Layout {
    /// `trans`: r g b ρs roughness τ τs; A5-A7 free.
    pub const TRANS: Layout = Layout {
        ptype: "trans",
        fractions: 7,
        roughness: &[4],
        free: &[],
        free_from: 4,
        rspec_by_reflection: true,
        unseen_in_reflection: &[(6, "the transmitted specularity")],
        transmits: true,
    };
    /// `transfunc`: r g b ρs trans tspec, then the model's own; A5 on free.
    pub const TRANSFUNC: Layout = Layout {
        ptype: "transfunc",
        fractions: 6,
        roughness: &[],
        free: &[],
        free_from: 4,
        rspec_by_reflection: true,
        unseen_in_reflection: &[(5, "the transmitted specularity")],
        transmits: true,
    };
    /// `plastic` and `metal`: r g b ρs roughness; the grey colour, ρs and the roughness free.
    pub const PLASTIC: Layout = Layout {
        ptype: "plastic",
        fractions: 5,
        roughness: &[4],
        free: &[0, 3],
        free_from: 4,
        rspec_by_reflection: false,
        unseen_in_reflection: &[],
        transmits: false,
    };
    /// `plasfunc` and `metfunc`: r g b ρs, then the model's own; the grey colour, ρs and the
    /// model's own free.
    pub const PLASFUNC: Layout = Layout {
        ptype: "plasfunc",
        fractions: 4,
        roughness: &[],
        free: &[0, 3],
        free_from: 4,
        rspec_by_reflection: false,
        unseen_in_reflection: &[],
        transmits: false,
    };

    /// `plastic2` and `metal2`: r g b ρs αu αv; the grey colour, ρs and both roughnesses
    /// free.
    pub const PLASTIC2: Layout = Layout {
        ptype: "plastic2",
        fractions: 6,
        roughness: &[4, 5],
        free: &[0, 3],
        free_from: 4,
        rspec_by_reflection: false,
        unseen_in_reflection: &[],
        transmits: false,
    };
    /// `trans2`: r g b ρs αu αv τ τs; A5-A8 free.
    pub const TRANS2: Layout = Layout {
        ptype: "trans2",
        fractions: 8,
        roughness: &[4, 5],
        free: &[],
        free_from: 4,
        rspec_by_reflection: true,
        unseen_in_reflection: &[(7, "the transmitted specularity")],
        transmits: true,
    };

    /// The layout of a model's material type.
    pub fn of(source: &crate::material::Source) -> Layout {
        use crate::material::{AnisoKind, Builtin, FuncKind, Source};
        let with = |l: Layout| Layout {
            ptype: source.rad_type(),
            ..l
        };
        match source {
            Source::Builtin(Builtin::Trans(_)) => Layout::TRANS,
            Source::Builtin(_) => with(Layout::PLASTIC),
            Source::Aniso {
                kind: AnisoKind::Trans2,
                ..
            } => Layout::TRANS2,
            Source::Aniso { .. } => with(Layout::PLASTIC2),
            Source::Cal {
                kind: FuncKind::Transfunc,
                ..
            } => Layout::TRANSFUNC,
            Source::Cal { .. } => with(Layout::PLASFUNC),
        }
    }
}
