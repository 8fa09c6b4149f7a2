//! A material's transform (the strings after its function file that start with an `xform`
//! option: `-rz 90`, `-s 2`, `-t x y z`, `-mx`, `-i n`), as xf.c reads it: rtrace maps world
//! coordinates into the function's by its inverse (func.c `getfunc`, `setfunc`), and an
//! anisotropic material's u direction out of them by the forward one.

use super::Geometry;

/// A 4×4 transform in Radiance's convention (row vectors: p' = p·M, the translation in the
/// last row) and its scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Xf {
    /// The matrix.
    pub m: [[f64; 4]; 4],
    /// Its scale (positive).
    pub sca: f64,
}

const IDENT: [[f64; 4]; 4] = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

/// multmat4 (mat4.c): a·b.
fn mul(a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let mut r = [[0.0; 4]; 4];
    for i in (0..4).rev() {
        for j in (0..4).rev() {
            r[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j] + a[i][3] * b[3][j];
        }
    }
    r
}

/// The transform so far `xf` (its matrix, its scale) applied `count` times to `ret`, on the
/// right, or for an inverse on the left (xf.c's `-i` and its end).
fn repeat(ret: &mut Xf, (xf, sca): (&[[f64; 4]; 4], f64), count: i64, inverse: bool) {
    for _ in 0..count.max(0) {
        ret.m = if inverse {
            mul(xf, &ret.m)
        } else {
            mul(&ret.m, xf)
        };
        ret.sca *= sca;
    }
}

/// isxfopt (xf.c): whether a string starts a transform.
pub fn is_option(s: &str) -> bool {
    matches!(
        s,
        "-t" | "-s" | "-i" | "-rx" | "-ry" | "-rz" | "-mx" | "-my" | "-mz"
    )
}

impl Xf {
    /// No transform.
    pub const IDENTITY: Xf = Xf { m: IDENT, sca: 1.0 };

    /// Whether it is no transform at all.
    pub fn is_identity(&self) -> bool {
        *self == Xf::IDENTITY
    }

    /// The transform the options `args` make (xf.c `xf`), or with `inverse` its inverse
    /// (`invxf`); the scale made positive, as getfunc makes it. An error where an option is
    /// malformed or words are left over (rtrace: `bad transform`).
    pub fn parse(args: &[String], inverse: bool) -> Result<Xf, String> {
        let mut ret = Xf::IDENTITY;
        let mut xfmat = IDENT;
        let mut xfsca = 1.0;
        let mut icnt: i64 = 1;
        // The number at `i`, of the option at `at`.
        let number = |at: usize, i: usize| -> Result<f64, String> {
            args.get(i)
                .and_then(|w| w.parse::<f64>().ok())
                .filter(|x| x.is_finite())
                .ok_or_else(|| match args.get(i) {
                    Some(w) => format!("bad transform: `{w}` after `{}` is not a number", args[at]),
                    None => format!("bad transform: `{}` needs a number", args[at]),
                })
        };
        let sign = if inverse { -1.0 } else { 1.0 };
        let mut i = 0;
        while i < args.len() {
            let mut m4 = IDENT;
            match args[i].as_str() {
                "-t" => {
                    for (k, c) in m4[3].iter_mut().take(3).enumerate() {
                        *c = sign * number(i, i + 1 + k)?;
                    }
                    i += 3;
                }
                r @ ("-rx" | "-ry" | "-rz") => {
                    let a = sign * ((std::f64::consts::PI / 180.0) * number(i, i + 1)?);
                    let (s, c) = (a.sin(), a.cos());
                    let (p, q) = match r {
                        "-rx" => (1, 2),
                        "-ry" => (2, 0),
                        _ => (0, 1),
                    };
                    m4[p][p] = c;
                    m4[q][q] = c;
                    m4[p][q] = s;
                    m4[q][p] = -s;
                    i += 1;
                }
                "-s" => {
                    let f = number(i, i + 1)?;
                    if f == 0.0 {
                        return Err("bad transform: `-s 0`".into());
                    }
                    let f = if inverse { 1.0 / f } else { f };
                    xfsca *= f;
                    for (k, row) in m4.iter_mut().take(3).enumerate() {
                        row[k] = f;
                    }
                    i += 1;
                }
                m @ ("-mx" | "-my" | "-mz") => {
                    let k = usize::from(m.as_bytes()[2] - b'x');
                    xfsca *= -1.0;
                    m4[k][k] = -1.0;
                }
                "-i" => {
                    let n = args
                        .get(i + 1)
                        .and_then(|w| w.parse::<i64>().ok())
                        .ok_or_else(|| "bad transform: `-i` needs a count".to_owned())?;
                    repeat(&mut ret, (&xfmat, xfsca), icnt, inverse);
                    icnt = n;
                    xfmat = IDENT;
                    xfsca = 1.0;
                    i += 2;
                    continue;
                }
                w => return Err(format!("bad transform: `{w}` is not an xform option")),
            }
            xfmat = if inverse {
                mul(&m4, &xfmat)
            } else {
                mul(&xfmat, &m4)
            };
            i += 1;
        }
        repeat(&mut ret, (&xfmat, xfsca), icnt, inverse);
        ret.sca = ret.sca.abs();
        Ok(ret)
    }

    /// multv3: a direction transformed (no translation, no division by the scale).
    pub fn vector(&self, v: [f64; 3]) -> [f64; 3] {
        let m = &self.m;
        [
            v[0] * m[0][0] + v[1] * m[1][0] + v[2] * m[2][0],
            v[0] * m[0][1] + v[1] * m[1][1] + v[2] * m[2][1],
            v[0] * m[0][2] + v[1] * m[1][2] + v[2] * m[2][2],
        ]
    }

    /// A unit direction in the transform's frame, as func.c gives rays and light directions
    /// to a function: multv3, then divided by the scale.
    pub fn direction(&self, v: [f64; 3]) -> [f64; 3] {
        self.vector(v).map(|c| c / self.sca)
    }

    /// A sample's geometry as a function seen through this (inverse) transform sees it: the
    /// normal, light and ray directions in its frame (the same for the identity).
    pub fn geometry(&self, g: &Geometry) -> Geometry {
        if self.is_identity() {
            return *g;
        }
        Geometry {
            normal: self.direction(g.normal),
            light: self.direction(g.light),
            view: self.direction(g.view),
            omega: g.omega,
        }
    }

    /// The ray channel `k` (0-based) that does not depend on the sample, for a flat sample
    /// at the origin seen through this (inverse) transform (func.c `chanvalue`): the point
    /// (6-8) and the transform's origin (12-14) its translation, the distances (9, 24) and
    /// the scale (11) its scale, the unit vectors (15-23) its rows over the scale; 0 for the
    /// others (the identity gives [`crate::material`]'s fixed channels).
    pub fn fixed_channel(&self, k: usize) -> f64 {
        let m = &self.m;
        match k {
            6..=8 => m[3][k - 6],
            9 | 11 | 24 => self.sca,
            12..=14 => m[3][k - 12],
            15..=17 => m[0][k - 15] / self.sca,
            18..=20 => m[1][k - 18] / self.sca,
            21..=23 => m[2][k - 21] / self.sca,
            _ => 0.0,
        }
    }
}

/// The channels (0-based) a compiled fit sets the same for every sample: those of
/// [`Xf::fixed_channel`].
pub const FIXED_CHANNELS: [usize; 18] = [
    6, 7, 8, 9, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24,
];

#[cfg(test)]
mod tests {
    use super::*;

    fn words(s: &str) -> Vec<String> {
        s.split_whitespace().map(str::to_owned).collect()
    }

    #[test]
    fn a_rotation_about_z_maps_world_into_the_functions_frame() {
        // The doc's check against rtrace: with -rz 90 the light (0.6, 0, 0.8) arrives as
        // (0, -0.6, 0.8).
        let inv = Xf::parse(&words("-rz 90"), true).unwrap();
        let l = inv.direction([0.6, 0.0, 0.8]);
        assert!(l[0].abs() < 1e-15 && (l[1] + 0.6).abs() < 1e-15 && (l[2] - 0.8).abs() < 1e-15);
        let fwd = Xf::parse(&words("-rz 90"), false).unwrap();
        let back = fwd.direction(l);
        assert!((back[0] - 0.6).abs() < 1e-15 && back[1].abs() < 1e-15);
    }

    #[test]
    fn chains_scales_and_bad_transforms() {
        let xf = Xf::parse(&words("-s 2 -rx 30 -t 1 2 3 -mz"), false).unwrap();
        assert_eq!(xf.sca, 2.0);
        let inv = Xf::parse(&words("-s 2 -rx 30 -t 1 2 3 -mz"), true).unwrap();
        assert_eq!(inv.sca, 0.5);
        let p = mul(&xf.m, &inv.m);
        for (i, row) in p.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((v - want).abs() < 1e-12, "{p:?}");
            }
        }
        assert!(Xf::parse(&words("-rz"), true).is_err());
        assert!(Xf::parse(&words("-rz 90 x"), true).is_err());
        assert!(Xf::parse(&words("-s 0"), true).is_err());
        assert!(is_option("-rz") && !is_option("-r") && !is_option("ux"));
    }

    #[test]
    fn the_identity_gives_the_fixed_channels() {
        for k in 0..27 {
            let want = match crate::material::ray_channel_kind(k) {
                crate::material::RayChannel::Fixed(v) => v,
                _ => continue,
            };
            assert_eq!(Xf::IDENTITY.fixed_channel(k), want, "channel {}", k + 1);
        }
    }
}
