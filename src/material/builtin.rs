//! Radiance's built-in materials by their own formulas (normal.c): `trans` in its two
//! normalisations, `plastic` and `metal`, as rtrace renders them for direct light, with their
//! derivatives in the reals.

use super::{FTINY, Geometry, Split, dot, facing};

/// Which normalisation of `trans` (cal-language.md §6.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TransVersion {
    /// Releases 4.1 and later: the lobe over sqrt(|cos θi|·cos θo).
    Head,
    /// Releases 3.6 to 4.0: over |cos θi|·cos θo.
    V40,
}

/// Radiance's built-in materials that radcal evaluates by their own formulas (normal.c): the
/// rough forms, as rtrace renders them for direct light (cal-language.md §6.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Builtin {
    /// `trans`: r g b ρs roughness τ τs, in either normalisation.
    Trans(TransVersion),
    /// `plastic`: r g b ρs roughness; a white highlight over a coloured diffuse base.
    Plastic,
    /// `metal`: r g b ρs roughness; the highlight coloured as the base.
    Metal,
}

impl Builtin {
    /// Every built-in, as `--model` names them.
    pub const ALL: [Builtin; 4] = [
        Builtin::Trans(TransVersion::Head),
        Builtin::Trans(TransVersion::V40),
        Builtin::Plastic,
        Builtin::Metal,
    ];

    /// Its name as `--model` takes it (`trans-4.0` for trans's 4.0 normalisation).
    pub fn name(self) -> &'static str {
        match self {
            Builtin::Trans(TransVersion::Head) => "trans",
            Builtin::Trans(TransVersion::V40) => "trans-4.0",
            Builtin::Plastic => "plastic",
            Builtin::Metal => "metal",
        }
    }

    /// The built-in `--model NAME` names.
    pub fn of_name(name: &str) -> Option<Builtin> {
        Builtin::ALL.into_iter().find(|b| b.name() == name)
    }

    /// The type as a `.rad` file names it.
    pub fn rad_type(self) -> &'static str {
        match self {
            Builtin::Trans(_) => "trans",
            Builtin::Plastic => "plastic",
            Builtin::Metal => "metal",
        }
    }

    /// How many reals the type takes (normal.c: exactly 7 for trans, 5 for the others).
    pub fn nreals(self) -> usize {
        match self {
            Builtin::Trans(_) => 7,
            Builtin::Plastic | Builtin::Metal => 5,
        }
    }

    /// Whether the material transmits (only trans does).
    pub fn transmits(self) -> bool {
        matches!(self, Builtin::Trans(_))
    }

    /// The reals a fit starts from when none are given: a grey sample, a few per cent
    /// specular (a metal's most of it), roughness 0.1; trans's the seed's.
    pub fn default_start(self) -> &'static [f64] {
        match self {
            Builtin::Trans(_) => &[1.0, 1.0, 1.0, 0.05, 0.1, 0.8, 0.5],
            Builtin::Plastic => &[0.5, 0.5, 0.5, 0.05, 0.1],
            Builtin::Metal => &[0.5, 0.5, 0.5, 0.8, 0.1],
        }
    }

    /// Whether radcal evaluates the material as rtrace renders it: a roughness whose square
    /// is at most 1e-7 makes a pure mirror (normal.c `SP_PURE`), whose specular part rtrace
    /// traces as rays and whose Fresnel estimate changes the diffuse part; radcal evaluates
    /// the rough forms only.
    pub fn check(self, args: &[f64]) -> Result<(), String> {
        match args.get(4) {
            Some(&r) if r * r <= FTINY => Err(format!(
                "{} with roughness {r} is a pure mirror, whose specular part rtrace traces as \
                 rays: radcal evaluates the rough form (a roughness of 0.001 or more)",
                self.rad_type()
            )),
            _ => Ok(()),
        }
    }

    /// The reals as trans's seven (plastic and metal: no transmission), and the trans
    /// normalisation; `None` with another number of reals than the type takes.
    fn as_trans(self, args: &[f64]) -> Option<([f64; 7], TransVersion)> {
        if args.len() != self.nreals() {
            return None;
        }
        let mut a = [0.0; 7];
        a[..args.len()].copy_from_slice(args);
        Some((
            a,
            match self {
                Builtin::Trans(v) => v,
                Builtin::Plastic | Builtin::Metal => TransVersion::Head,
            },
        ))
    }

    /// The BSDF rtrace applies, per colour channel, for the material's reals `args`
    /// (black where they are not as many as the type takes).
    pub fn bsdf(self, args: &[f64], g: &Geometry) -> [f64; 3] {
        self.as_trans(args).map_or([0.0; 3], |(a, v)| {
            normal_bsdf(&a, v, self == Builtin::Metal, g)
        })
    }

    /// The derivatives of the grey (channel mean) [`Builtin::bsdf`] in each real.
    pub fn gradient(self, args: &[f64], g: &Geometry) -> Vec<f64> {
        let d = self.gradient_of_reals(args, g);
        d.get(..args.len())
            .map_or_else(|| vec![0.0; args.len()], <[f64]>::to_vec)
    }

    /// [`Builtin::gradient`] without an allocation (a fit asks for it at every sample): the
    /// derivative in real k at k, 0 past the type's reals (all 0 where `args` are not as
    /// many as the type takes).
    pub fn gradient_of_reals(self, args: &[f64], g: &Geometry) -> [f64; 7] {
        self.as_trans(args).map_or([0.0; 7], |(a, v)| {
            normal_gradient(&a, v, self == Builtin::Metal, g)
        })
    }
}

/// The BSDF of Radiance's `trans` (real arguments r g b ρs roughness τ τs) for a rough
/// surface, per colour channel (cal-language.md §6.4): with the light beyond the surface, the
/// diffuse transmission and the direct specular transmission lobe; with the light on the
/// viewer's side, the diffuse reflection and the specular reflection lobe (white).
pub fn trans_bsdf(args: &[f64; 7], version: TransVersion, g: &Geometry) -> [f64; 3] {
    normal_bsdf(args, version, false, g)
}

/// normal.c's `dirnorm` as a BSDF, for trans's seven reals (plastic and metal: τ = τs = 0);
/// `metal`: the highlight coloured.
fn normal_bsdf(args: &[f64; 7], version: TransVersion, metal: bool, g: &Geometry) -> [f64; 3] {
    let color = [args[0], args[1], args[2]];
    let Split {
        rspec,
        tau,
        tau_s,
        tau_d,
        rho_d,
    } = Split::new(args[3], args[5], args[6]);
    let alpha2 = args[4] * args[4];
    let n = facing(g);
    let c = dot(n, g.light);
    let pi = std::f64::consts::PI;
    let cos_v = (-dot(g.view, n)).max(0.001);
    if c > FTINY {
        if tau >= 1.0 - FTINY {
            return [0.0; 3];
        }
        let diffuse = if rho_d > FTINY { rho_d / pi } else { 0.0 };
        let spec = if alpha2 > FTINY && rspec > FTINY {
            rspec * reflection_lobe(alpha2, version, g, n, c, cos_v).0
        } else {
            0.0
        };
        if metal {
            return color.map(|k| k * (diffuse + spec));
        }
        return color.map(|k| k * diffuse + spec);
    }
    if c >= -FTINY {
        return [0.0; 3];
    }
    let mut spec = 0.0;
    if alpha2 > FTINY && tau_s > FTINY {
        let beta2 = alpha2 + g.omega / pi;
        let lobe = (-2.0 * (1.0 - dot(g.view, g.light)) / beta2).exp() / (pi * beta2);
        if lobe > FTINY {
            spec = tau_s
                * lobe
                * match version {
                    TransVersion::Head => 1.0 / (c.abs() * cos_v).sqrt(),
                    TransVersion::V40 => 1.0 / (c.abs() * cos_v),
                };
        }
    }
    color.map(|k| k * (tau_d / pi + spec))
}

/// `trans`'s specular reflection lobe as a BRDF (per unit ρs), for a flat untextured surface
/// (α'² = α² + ω/4π, rtrace's `-dj 0`); h = l − v. A lobe at or below 1e-7 is dropped. With
/// its derivative in α².
fn reflection_lobe(
    alpha2: f64,
    version: TransVersion,
    g: &Geometry,
    n: [f64; 3],
    c: f64,
    cos_v: f64,
) -> (f64, f64) {
    let pi = std::f64::consts::PI;
    let a2 = alpha2 + g.omega / (4.0 * pi);
    let h = [
        g.light[0] - g.view[0],
        g.light[1] - g.view[1],
        g.light[2] - g.view[2],
    ];
    let hn = dot(h, n);
    let d2 = hn * hn;
    let hh = dot(h, h);
    let tan2 = (hh - d2) / d2;
    let lobe = match version {
        TransVersion::Head => {
            let d = (-tan2 / a2).exp() * hh / (pi * d2 * d2 * a2);
            if d > FTINY { d } else { 0.0 }
        }
        TransVersion::V40 => {
            let d = (-tan2 / a2).exp() / (4.0 * pi * cos_v * a2);
            if d <= FTINY { 0.0 } else { d / c }
        }
    };
    (lobe, lobe * (tan2 / (a2 * a2) - 1.0 / a2))
}

/// The derivatives of the grey (channel mean) [`trans_bsdf`] in its seven real arguments.
pub fn trans_bsdf_gradient(args: &[f64; 7], version: TransVersion, g: &Geometry) -> [f64; 7] {
    normal_gradient(args, version, false, g)
}

/// The derivatives of the grey [`normal_bsdf`] in trans's seven reals.
fn normal_gradient(args: &[f64; 7], version: TransVersion, metal: bool, g: &Geometry) -> [f64; 7] {
    let (rspec, rough, trans, tspec) = (args[3], args[4], args[5], args[6]);
    let grey = (args[0] + args[1] + args[2]) / 3.0;
    let alpha2 = rough * rough;
    let Split {
        tau,
        tau_s,
        tau_d,
        rho_d,
        ..
    } = Split::new(rspec, trans, tspec);
    let n = facing(g);
    let c = dot(n, g.light);
    let cos_v = (-dot(g.view, n)).max(0.001);
    let pi = std::f64::consts::PI;
    if c > FTINY {
        if tau >= 1.0 - FTINY {
            return [0.0; 7];
        }
        let (diffuse, on) = if rho_d > FTINY {
            (rho_d / pi, 1.0)
        } else {
            (0.0, 0.0)
        };
        let (lobe, dlobe) = if alpha2 > FTINY && rspec > FTINY {
            reflection_lobe(alpha2, version, g, n, c, cos_v)
        } else {
            (0.0, 0.0)
        };
        // The highlight's colour: white, or the material's for metal.
        let (dc, hi) = if metal {
            ((diffuse + rspec * lobe) / 3.0, grey)
        } else {
            (diffuse / 3.0, 1.0)
        };
        return [
            dc,
            dc,
            dc,
            grey * on * (trans - 1.0) / pi + hi * lobe,
            hi * rspec * dlobe * 2.0 * rough,
            -grey * on * (1.0 - rspec) / pi,
            0.0,
        ];
    }
    if c >= -FTINY {
        return [0.0; 7];
    }
    // The lobe times its normalisation, and its derivative in the roughness.
    let (mut s, mut ds) = (0.0, 0.0);
    if alpha2 > FTINY && tau_s > FTINY {
        let beta2 = alpha2 + g.omega / pi;
        let u = 2.0 * (1.0 - dot(g.view, g.light));
        let lobe = (-u / beta2).exp() / (pi * beta2);
        if lobe > FTINY {
            let norm = match version {
                TransVersion::Head => 1.0 / (c.abs() * cos_v).sqrt(),
                TransVersion::V40 => 1.0 / (c.abs() * cos_v),
            };
            s = lobe * norm;
            ds = s * (u / (beta2 * beta2) - 1.0 / beta2) * 2.0 * rough;
        }
    }
    let d = tau_d / pi + tau_s * s;
    [
        d / 3.0,
        d / 3.0,
        d / 3.0,
        grey * (-trans * (1.0 - tspec) / pi - trans * tspec * s),
        grey * tau_s * ds,
        grey * ((1.0 - rspec) * (1.0 - tspec) / pi + (1.0 - rspec) * tspec * s),
        grey * (-tau / pi + tau * s),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::tests::{assert_gradient, geometry};

    #[test]
    fn trans_gradient_agrees_with_central_differences() {
        let args = [0.9, 1.0, 1.1, 0.0348859, 0.2070709, 0.8385432, 0.6247525];
        for version in [TransVersion::Head, TransVersion::V40] {
            for (ti, to, po) in [
                (0.0, 170.0, 0.0),
                (30.0, 150.0, 180.0),
                (60.0, 110.0, 170.0),
            ] {
                let g = geometry(ti, to, po);
                let grad = trans_bsdf_gradient(&args, version, &g);
                let bsdf = |a: &[f64]| trans_bsdf(&a.try_into().unwrap(), version, &g);
                assert_gradient(&args, &grad, &bsdf, &format!("{version:?} {ti} {to} {po}"));
            }
        }
    }

    #[test]
    fn plastic_is_trans_without_transmission_and_metal_colours_its_highlight() {
        let (c, rs, rough) = (0.6, 0.05, 0.12);
        for (ti, to, po) in [(0.0, 10.0, 0.0), (30.0, 30.0, 180.0), (60.0, 50.0, 170.0)] {
            let g = geometry(ti, to, po);
            let p = Builtin::Plastic.bsdf(&[c, c, c, rs, rough], &g)[0];
            let t = trans_bsdf(&[c, c, c, rs, rough, 0.0, 0.0], TransVersion::Head, &g)[0];
            assert_eq!(p.to_bits(), t.to_bits());
            // metal: C·(ρd/π + ρs·lobe), where plastic has C·ρd/π + ρs·lobe.
            let m = Builtin::Metal.bsdf(&[c, c, c, rs, rough], &g)[0];
            let diffuse = c * (1.0 - rs) / std::f64::consts::PI;
            let lobe = (p - diffuse) / rs;
            assert!(
                (m - c * (diffuse / c + rs * lobe)).abs() <= 1e-12 * m,
                "{m}"
            );
            // Opaque: light behind gives nothing.
            let behind = geometry(ti, 180.0 - to, po);
            assert_eq!(
                Builtin::Metal.bsdf(&[c, c, c, rs, rough], &behind),
                [0.0; 3]
            );
        }
    }

    #[test]
    fn plastic_and_metal_gradients_agree_with_central_differences() {
        let args = [0.5, 0.6, 0.7, 0.08, 0.15];
        for b in [Builtin::Plastic, Builtin::Metal] {
            for (ti, to, po) in [(0.0, 12.0, 0.0), (30.0, 28.0, 185.0), (60.0, 40.0, 160.0)] {
                let g = geometry(ti, to, po);
                let grad = b.gradient(&args, &g);
                let what = format!("{b:?} {ti} {to} {po}");
                assert_gradient(&args, &grad, &|a: &[f64]| b.bsdf(a, &g), &what);
            }
        }
    }
}
