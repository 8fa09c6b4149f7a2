//! BTDF models as Radiance renders them: a `transfunc` `.cal` model evaluated with the ray
//! state rtrace gives it (cal-language.md §4.4, §6.2), and the built-in `trans` (§6.4, in its
//! current and its 4.0 normalisation).
//!
//! Directions are unit vectors in the sample's frame: `normal` is the sample's front normal,
//! `light` points toward the light, `view` is the direction of the ray from the viewer into
//! the surface (so for transmission the viewer is on the far side and `view` continues toward
//! the light side).

mod aniso;
mod builtin;
pub mod eval;
pub mod rad;
pub mod start;
pub mod synth;
pub mod xform;

use crate::calc::env::Env;
use crate::calc::library::{Imp, LibFn, c_int};
use crate::calc::{Calc, Errno, Fatal};
use crate::host::Host;
use crate::syntax::ast::DefKind;
use crate::util::num::count_f64;
pub use aniso::{AnisoKind, AnisoModel, Orientation, aniso_bsdf, aniso_gradient, frame};
pub use builtin::{Builtin, TransVersion, trans_bsdf, trans_bsdf_gradient};
pub use xform::Xf;

/// The function file radcal loads before a model, in place of rtrace's rayinit.cal.
pub const PRELUDE: &str = include_str!("../../calfiles/prelude.cal");

/// One evaluation's geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// The sample's front normal.
    pub normal: [f64; 3],
    /// Toward the light.
    pub light: [f64; 3],
    /// The ray from the viewer into the surface.
    pub view: [f64; 3],
    /// Solid angle of the light source (sr).
    pub omega: f64,
}

pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The normal turned toward the viewer, as materials that flip see it.
pub(crate) fn facing(g: &Geometry) -> [f64; 3] {
    let flip = if dot(g.view, g.normal) > 0.0 {
        -1.0
    } else {
        1.0
    };
    g.normal.map(|c| c * flip)
}

/// A unit direction from PAB-Opto angles in degrees (θ from the front normal +z, φ counter-
/// clockwise seen from the front).
pub fn direction(theta: f64, phi: f64) -> [f64; 3] {
    let (t, p) = (theta.to_radians(), phi.to_radians());
    [t.sin() * p.cos(), t.sin() * p.sin(), t.cos()]
}

/// The host state of an evaluation: the ray channels and the material's real arguments.
#[derive(Debug, Clone)]
pub(crate) struct RayEnv {
    /// `$1..$27`, as [`ray_channels`] sets them.
    pub chans: [f64; 27],
    /// The material's real arguments, for `arg(n)`.
    pub reals: Vec<f64>,
}

impl Env for RayEnv {
    fn channel(&mut self, n: i32) -> Result<f64, Fatal> {
        usize::try_from(n)
            .ok()
            .filter(|k| (1..=27).contains(k))
            .map(|k| self.chans[k - 1])
            .ok_or_else(|| Fatal::runtime("illegal channel number"))
    }

    fn as_any(&mut self) -> &mut dyn std::any::Any {
        self
    }
}

/// rtrace's `arg(n)`: the material's real argument n (`arg(0)`: how many there are).
fn l_arg(calc: &mut Calc, env: &mut dyn Env) -> Result<f64, Fatal> {
    let n = c_int(calc.argument(1, env)? + 0.5);
    let Some(ray) = env.as_any().downcast_mut::<RayEnv>() else {
        return Ok(0.0);
    };
    match usize::try_from(n) {
        Ok(0) | Err(_) => Ok(count_f64(ray.reals.len())),
        Ok(k) => ray
            .reals
            .get(k - 1)
            .copied()
            .ok_or_else(|| Fatal::runtime(format!("missing real argument {k}"))),
    }
}

/// rtrace's `arg(n)` as a library function.
pub(crate) fn arg_function() -> LibFn {
    LibFn {
        name: "arg".into(),
        nargs: 1,
        constant: false,
        imp: Imp::Host(l_arg),
    }
}

/// rtrace's context for a function file: its path without `.cal`, non-name characters as `_`.
pub fn context_of(path: &str) -> String {
    let stem = path
        .strip_suffix(".cal")
        .or_else(|| path.strip_suffix(".CAL"))
        .unwrap_or(path);
    let mut c = String::from("`");
    c.extend(stem.chars().map(|ch| {
        if ch.is_ascii_alphanumeric() || "_.`".contains(ch) {
            ch
        } else {
            '_'
        }
    }));
    c
}

/// rtrace's ray channels `$1..$27` (func.c) for a hit seen by a viewer on the far side:
/// D, the normal turned toward the viewer, P at the origin, T = 1, Rdot, S = 1, no
/// texture, the identity frame, Ts = 1, no (Lu, Lv).
pub(crate) fn ray_channels(g: &Geometry) -> [f64; 27] {
    let n = facing(g);
    std::array::from_fn(|k| ray_channel_value(ray_channel_kind(k), g, n))
}

/// [`ray_channels`] of a geometry already in the function's frame (`g`, [`Xf::geometry`]),
/// with the channels that do not depend on the sample as the inverse transform `xf` makes them.
pub(crate) fn ray_channels_in(g: &Geometry, xf: &Xf) -> [f64; 27] {
    let mut c = ray_channels(g);
    if !xf.is_identity() {
        for k in xform::FIXED_CHANNELS {
            c[k] = xf.fixed_channel(k);
        }
    }
    c
}

/// What channel `k` (0-based) of [`ray_channels`] holds.
#[derive(Debug, Clone, Copy)]
pub(crate) enum RayChannel {
    /// A component of the ray direction.
    View(usize),
    /// A component of the normal on the viewer's side.
    Normal(usize),
    /// `RdotP`: the cosine on the viewer's side.
    RdotP,
    /// The same for every ray.
    Fixed(f64),
}

/// The ray direction, the normal on the viewer's side, `Rdot`... as rtrace sets them for a
/// viewer of a flat sample (the unit scale, the identity transform, the rest 0).
pub(crate) fn ray_channel_kind(k: usize) -> RayChannel {
    match k {
        0..=2 => RayChannel::View(k),
        3..=5 => RayChannel::Normal(k - 3),
        10 => RayChannel::RdotP,
        9 | 11 | 15 | 19 | 23 | 24 => RayChannel::Fixed(1.0),
        _ => RayChannel::Fixed(0.0),
    }
}

/// The value of a channel of kind `c` for the ray of `g`, whose normal on the viewer's side
/// is `n` (`facing(g)`).
#[inline(always)]
pub(crate) fn ray_channel_value(c: RayChannel, g: &Geometry, n: [f64; 3]) -> f64 {
    match c {
        RayChannel::View(i) => g.view[i],
        RayChannel::Normal(i) => n[i],
        RayChannel::RdotP => (-dot(g.view, n)).clamp(-1.0, 1.0),
        RayChannel::Fixed(v) => v,
    }
}

/// How a `trans` or `transfunc` material divides the light it does not absorb (m_brdf.c,
/// normal.c), from its specular reflectance ρs, its transmissivity and the specular part of
/// what it transmits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Split {
    /// ρs, the specular reflectance.
    pub rspec: f64,
    /// τ = trans·(1 − ρs), the transmittance.
    pub tau: f64,
    /// τs = τ·tspec, the specular transmittance.
    pub tau_s: f64,
    /// τd = τ − τs, the diffuse transmittance.
    pub tau_d: f64,
    /// ρd = 1 − τ − ρs, the diffuse reflectance (before the colour).
    pub rho_d: f64,
}

impl Split {
    /// The split of ρs, the transmissivity `trans` and the transmitted specularity `tspec`.
    pub fn new(rspec: f64, trans: f64, tspec: f64) -> Split {
        let tau = trans * (1.0 - rspec);
        let tau_s = tau * tspec;
        Split {
            rspec,
            tau,
            tau_s,
            tau_d: tau - tau_s,
            rho_d: 1.0 - tau - rspec,
        }
    }

    /// A transfunc's split: its reals A4 A5 A6 (ρs, trans, tspec; a missing one is 0).
    pub fn transfunc(reals: &[f64]) -> Split {
        Split::of(FuncKind::Transfunc, reals)
    }

    /// The split of a material of `kind` with the reals `reals`: A4 is ρs; transfunc's A5
    /// and A6 are its transmissivity and transmitted specularity, while plasfunc and metfunc
    /// transmit nothing (m_brdf.c: τ = 0, so ρd = 1 − ρs). A missing real is 0.
    pub fn of(kind: FuncKind, reals: &[f64]) -> Split {
        let real = |k: usize| reals.get(k).copied().unwrap_or(0.0);
        match kind {
            FuncKind::Transfunc => Split::new(real(3), real(4), real(5)),
            FuncKind::Plasfunc | FuncKind::Metfunc => Split::new(real(3), 0.0, 0.0),
        }
    }
}

/// The material types whose directional part is a function of a `.cal` file (m_brdf.c's
/// `m_brdf2`, cal-language.md §6.2), which radcal evaluates and fits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FuncKind {
    /// `transfunc`: reals r g b ρs trans tspec A7..; both sides, the lobe coloured in
    /// transmission only.
    Transfunc,
    /// `plasfunc`: reals r g b ρs A5..; reflection, the lobe white.
    Plasfunc,
    /// `metfunc`: reals r g b ρs A5..; reflection, the lobe coloured.
    Metfunc,
}

impl FuncKind {
    /// Every kind, in the order of the table.
    pub const ALL: [FuncKind; 3] = [FuncKind::Plasfunc, FuncKind::Metfunc, FuncKind::Transfunc];

    /// The type's name in a `.rad` file.
    pub fn name(self) -> &'static str {
        match self {
            FuncKind::Transfunc => "transfunc",
            FuncKind::Plasfunc => "plasfunc",
            FuncKind::Metfunc => "metfunc",
        }
    }

    /// The kind a `.rad` type names.
    pub fn of_type(t: &str) -> Option<FuncKind> {
        FuncKind::ALL.into_iter().find(|k| k.name() == t)
    }

    /// How many reals the type needs at least (m_brdf.c: the colour and ρs, and transfunc's
    /// transmissivity and transmitted specularity); the model's own follow.
    pub fn min_reals(self) -> usize {
        match self {
            FuncKind::Transfunc => 6,
            FuncKind::Plasfunc | FuncKind::Metfunc => 4,
        }
    }

    /// Whether the material transmits (only transfunc does).
    pub fn transmits(self) -> bool {
        self == FuncKind::Transfunc
    }
}

/// A `transfunc` model: a `.cal` file, the name of its function, the material's reals.
pub struct CalModel {
    calc: Calc,
    kind: FuncKind,
    /// The inverse of the material's transform: world into the function's frame.
    xf: Xf,
    context: String,
    func: String,
    env: RayEnv,
    /// The file's name and text, to compile it again (see [`crate::fit::compiled`]).
    name: String,
    text: String,
}

impl std::fmt::Debug for CalModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CalModel")
            .field("func", &self.func)
            .field("reals", &self.env.reals)
            .finish()
    }
}

/// transfunc's thresholds (m_brdf.c `FTINY`).
pub(crate) const FTINY: f64 = 1e-7;

impl CalModel {
    /// Loads `text` (the file `name`) after the prelude, as rtrace loads a function file.
    pub fn new(name: &str, text: &str, func: &str, reals: Vec<f64>) -> Result<CalModel, Fatal> {
        let mut calc = Calc::new(Host::Rtrace);
        calc.varset("PI", DefKind::Const, std::f64::consts::PI);
        calc.set_library(arg_function());
        let mut env = RayEnv {
            chans: [0.0; 27],
            reals,
        };
        calc.load(Some("prelude.cal"), PRELUDE, &mut env)?;
        calc.optimize();
        let context = context_of(name);
        calc.context.clone_from(&context);
        calc.load(Some(name), text, &mut env)?;
        calc.context.clear();
        Ok(CalModel {
            calc,
            kind: FuncKind::Transfunc,
            xf: Xf::IDENTITY,
            context,
            func: func.to_owned(),
            env,
            name: name.to_owned(),
            text: text.to_owned(),
        })
    }

    /// The model as a material of `kind` (a new model is a transfunc's).
    pub fn with_kind(mut self, kind: FuncKind) -> CalModel {
        self.kind = kind;
        self
    }

    /// The material type the model is evaluated as.
    pub fn kind(&self) -> FuncKind {
        self.kind
    }

    /// The model with the material's transform, as the inverse that maps world into the
    /// function's frame ([`Xf::parse`] with `inverse`).
    pub fn with_transform(mut self, inverse: Xf) -> CalModel {
        self.xf = inverse;
        self
    }

    /// The inverse of the material's transform.
    pub fn transform(&self) -> Xf {
        self.xf
    }

    /// Whether the file defines the model's function, as the material calls it (in the
    /// file's context, else globally).
    pub fn has_function(&mut self) -> bool {
        self.calc.context.clone_from(&self.context);
        let found = self.calc.fundefined(&self.func);
        self.calc.context.clear();
        found
    }

    /// The file's name, its text and the function's name.
    pub fn source(&self) -> (&str, &str, &str) {
        (&self.name, &self.text, &self.func)
    }

    /// Sets the material's real arguments (A1...); `:` constants computed at run time from
    /// the old ones are computed again (see [`Calc::thaw`]).
    pub fn set_reals(&mut self, reals: &[f64]) {
        self.env.reals.clear();
        self.env.reals.extend_from_slice(reals);
        self.calc.thaw();
    }

    /// Sets the ray state of a hit seen by a viewer on the far side (transfunc flips the
    /// surface toward the viewer, so the normal and Rdot face it).
    fn set_ray(&mut self, g: &Geometry) {
        let n = facing(g);
        let rdot = (-dot(g.view, n)).clamp(-1.0, 1.0);
        self.env.chans = ray_channels_in(g, &self.xf);
        // The material sets these in the function file's context, as rtrace does.
        self.calc.context.clone_from(&self.context);
        for (name, v) in [("NxP", n[0]), ("NyP", n[1]), ("NzP", n[2]), ("RdotP", rdot)] {
            self.calc.varset(name, DefKind::Var, v);
        }
        let real = |k: usize| self.env.reals.get(k).copied().unwrap_or(0.0);
        let (r, gr, b) = (real(0), real(1), real(2));
        for (name, v) in [("CrP", r), ("CgP", gr), ("CbP", b)] {
            self.calc.varset(name, DefKind::Var, v);
        }
        self.calc.context.clear();
    }

    /// The value of the model's function for the light direction and source solid angle
    /// (`brtd(lx, ly, lz, omega)`), and whether calcomp's error flag was set.
    pub fn value(&mut self, g: &Geometry) -> Result<(f64, bool), Fatal> {
        // The function sees the sample in its own frame.
        let g = &self.xf.geometry(g);
        self.set_ray(g);
        self.calc.advance();
        self.calc.context.clone_from(&self.context);
        self.calc.errno = Errno::None;
        let args = [g.light[0], g.light[1], g.light[2], g.omega];
        let r = self.calc.funvalue(&self.func, &args, &mut self.env);
        self.calc.context.clear();
        let v = r?;
        Ok((v, self.calc.errno != Errno::None))
    }

    /// Whether transfunc evaluates the function for `g` (the lit side has a specular part),
    /// and if it does, the error flag that evaluation left (`Errno::None` for none).
    pub fn lobe_errno(&mut self, g: &Geometry) -> Result<Option<Errno>, Fatal> {
        let c = dot(facing(g), g.light);
        if lobe_weight(&Split::of(self.kind, &self.env.reals), c).is_none() {
            return Ok(None);
        }
        self.value(g)?;
        Ok(Some(self.calc.errno))
    }

    /// The lobe `weight`·v for `g` where transfunc evaluates it (`weight` from
    /// [`lobe_weight`]); v dropped at or below 1e-7 and after a compute error.
    fn lobe(&mut self, g: &Geometry, weight: Option<f64>) -> Result<f64, Fatal> {
        let Some(w) = weight else { return Ok(0.0) };
        let (v, error) = self.value(g)?;
        Ok(if !error && v > FTINY { w * v } else { 0.0 })
    }

    /// The BSDF rtrace applies for this geometry, per colour channel: the BTDF when the light
    /// is on the far side of the viewer, the BRDF when it is on the viewer's side. m_brdf.c's
    /// arithmetic: transfunc's τ = A5(1−A4), τs = τ·A6 (plasfunc's and metfunc's τ = 0);
    /// transmission C·(τd/π + τs·v), reflection C·(1−τ−ρs)/π + ρs·v (the reflected lobe
    /// coloured for metfunc only: C·((1−ρs)/π + ρs·v)); v dropped at or below 1e-7 and after
    /// a compute error.
    pub fn bsdf(&mut self, g: &Geometry) -> Result<[f64; 3], Fatal> {
        let real = |k: usize| self.env.reals.get(k).copied().unwrap_or(0.0);
        let color = [real(0), real(1), real(2)];
        let split = Split::of(self.kind, &self.env.reals);
        let c = dot(facing(g), g.light);
        if c.abs() <= FTINY {
            return Ok([0.0; 3]);
        }
        if c > 0.0 {
            if split.tau >= 1.0 - FTINY {
                return Ok([0.0; 3]);
            }
            let spec = self.lobe(g, lobe_weight(&split, c))?;
            if self.kind == FuncKind::Metfunc {
                return Ok(color.map(|k| k * (split.rho_d / std::f64::consts::PI + spec)));
            }
            return Ok(color.map(|k| k * split.rho_d / std::f64::consts::PI + spec));
        }
        if split.tau <= FTINY {
            return Ok([0.0; 3]);
        }
        let spec = self.lobe(g, lobe_weight(&split, c))?;
        Ok(color.map(|k| k * (split.tau_d / std::f64::consts::PI + spec)))
    }
}

/// The weight of transfunc's lobe for a hit whose light lies at cosine `c` on the viewer's
/// side of the surface (m_brdf.c): ρs in reflection, τs in transmission, where the function
/// is evaluated at all (the lit side passes light and its specular part is above 1e-7);
/// `None` where it is not.
fn lobe_weight(s: &Split, c: f64) -> Option<f64> {
    if c > FTINY {
        (s.tau < 1.0 - FTINY && s.rspec > FTINY).then_some(s.rspec)
    } else if c < -FTINY {
        (s.tau > FTINY && s.tau_s > FTINY).then_some(s.tau_s)
    } else {
        None
    }
}

/// A model as the user names it: one of Radiance's built-in materials ([`Builtin`]) or a
/// `.cal` file with the name of its function, for a material of a [`FuncKind`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// A built-in material.
    Builtin(Builtin),
    /// An anisotropic material: its type, the three expressions of its u direction, and its
    /// function file (where they are evaluated; `None` for `.`).
    Aniso {
        /// The type.
        kind: AnisoKind,
        /// The expressions of u's components.
        exprs: [String; 3],
        /// The function file: where it was read, its name and its text.
        file: Option<(String, String, String)>,
        /// The transform's strings (none: no transform).
        transform: Vec<String>,
    },
    /// A `.cal` model.
    Cal {
        /// The material type that calls it.
        kind: FuncKind,
        /// Where it was read, for messages.
        path: String,
        /// Its file name, as a material names it (and rtrace names its context).
        name: String,
        /// Its text.
        text: String,
        /// The function's name.
        func: String,
        /// The transform's strings after the file (none: no transform).
        transform: Vec<String>,
    },
}

/// Why a model's source cannot be had.
#[derive(Debug)]
pub enum SourceError {
    /// No such file in the folder or on RAYPATH.
    NotFound(String),
    /// The file cannot be read.
    Unreadable(String, std::io::Error),
}

impl std::fmt::Display for SourceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SourceError::NotFound(file) => write!(f, "cannot find file '{file}'"),
            SourceError::Unreadable(path, e) => write!(f, "{path}: cannot read: {e}"),
        }
    }
}

impl std::error::Error for SourceError {}

impl Source {
    /// A built-in's name (`trans`, `trans-4.0`, `plastic`, `metal`; `plastic2`, `metal2`,
    /// `trans2` with u along x), or the `.cal` file
    /// `model` found as rtrace finds it (as given, then in each folder of `raypath`), with
    /// the function `func`, for a transfunc.
    pub fn find(model: &str, func: &str, raypath: Option<&str>) -> Result<Source, SourceError> {
        if let Some(b) = Builtin::of_name(model) {
            return Ok(Source::Builtin(b));
        }
        if let Some(kind) = AnisoKind::of_type(model) {
            // By name: u along x, no function file.
            return Ok(Source::Aniso {
                kind,
                exprs: ["1".into(), "0".into(), "0".into()],
                file: None,
                transform: Vec::new(),
            });
        }
        Source::find_cal(FuncKind::Transfunc, model, func, raypath)
    }

    /// The `.cal` file `model` found as rtrace finds it, with the function `func`, for a
    /// material of `kind`.
    pub fn find_cal(
        kind: FuncKind,
        model: &str,
        func: &str,
        raypath: Option<&str>,
    ) -> Result<Source, SourceError> {
        let (shown, name, text) = function_file(model, raypath)?;
        Ok(Source::Cal {
            kind,
            path: shown,
            name,
            text,
            func: func.to_owned(),
            transform: Vec::new(),
        })
    }

    /// The model's name: the built-in's, or the file's name.
    pub fn label(&self) -> &str {
        match self {
            Source::Builtin(b) => b.name(),
            Source::Aniso { kind, .. } => kind.name(),
            Source::Cal { name, .. } => name,
        }
    }

    /// The material type, as a `.rad` file names it.
    pub fn rad_type(&self) -> &'static str {
        match self {
            Source::Builtin(b) => b.rad_type(),
            Source::Aniso { kind, .. } => kind.name(),
            Source::Cal { kind, .. } => kind.name(),
        }
    }

    /// Whether the material transmits light (trans and transfunc).
    pub fn transmits(&self) -> bool {
        match self {
            Source::Builtin(b) => b.transmits(),
            Source::Aniso { kind, .. } => kind.transmits(),
            Source::Cal { kind, .. } => kind.transmits(),
        }
    }

    /// A `.cal` model's file name and text.
    pub fn file(&self) -> Option<(&str, &str)> {
        match self {
            Source::Builtin(_) => None,
            Source::Aniso { file, .. } => file.as_ref().map(|(_, n, t)| (n.as_str(), t.as_str())),
            Source::Cal { name, text, .. } => Some((name, text)),
        }
    }

    /// The model loaded with the material's `reals` (a `.cal` model as rtrace loads it).
    pub fn load(&self, reals: Vec<f64>) -> Result<Model, Fatal> {
        Ok(match self {
            Source::Builtin(b) => Model::Builtin(*b),
            Source::Aniso {
                kind,
                exprs,
                file,
                transform,
            } => {
                let exprs = [exprs[0].as_str(), exprs[1].as_str(), exprs[2].as_str()];
                let file = file.as_ref().map(|(_, n, t)| (n.as_str(), t.as_str()));
                let orient =
                    Orientation::new(exprs, file, reals)?.with_transform(xforms(transform)?);
                Model::Aniso(Box::new(AnisoModel::new(*kind, orient)))
            }
            Source::Cal {
                kind,
                name,
                text,
                func,
                transform,
                ..
            } => Model::Cal(Box::new(
                CalModel::new(name, text, func, reals)?
                    .with_kind(*kind)
                    .with_transform(xforms(transform)?.0),
            )),
        })
    }

    /// An error of loading or evaluating the model, with the file, line and column where
    /// it is in the `.cal` file.
    pub fn locate(&self, e: &Fatal) -> String {
        match self {
            Source::Cal { path, text, .. }
            | Source::Aniso {
                file: Some((path, _, text)),
                ..
            } => e.located(path, text),
            Source::Builtin(_) | Source::Aniso { file: None, .. } => e.to_string(),
        }
    }
}

/// A material's transform strings as (inverse, forward) transforms.
fn xforms(transform: &[String]) -> Result<(Xf, Xf), Fatal> {
    let inverse = Xf::parse(transform, true).map_err(Fatal::runtime)?;
    let forward = Xf::parse(transform, false).map_err(Fatal::runtime)?;
    Ok((inverse, forward))
}

/// A function file found as rtrace finds it (as given, then in each folder of `raypath`):
/// where it was read, its file name (as a material names it beside its fit) and its text.
pub(crate) fn function_file(
    file: &str,
    raypath: Option<&str>,
) -> Result<(String, String, String), SourceError> {
    let path = crate::host::raypath::find_file(file, raypath)
        .ok_or_else(|| SourceError::NotFound(file.to_owned()))?;
    let shown = path.display().to_string();
    let text = match std::fs::read(&path) {
        Ok(b) => String::from_utf8_lossy(&b).into_owned(),
        Err(e) => return Err(SourceError::Unreadable(shown, e)),
    };
    let name = path
        .file_name()
        .map_or_else(|| file.to_owned(), |n| n.to_string_lossy().into_owned());
    Ok((shown, name, text))
}

/// A model loaded for evaluation.
#[derive(Debug)]
pub enum Model {
    /// A built-in material (its reals are the caller's).
    Builtin(Builtin),
    /// An anisotropic material (its reals are the caller's).
    Aniso(Box<AnisoModel>),
    /// A transfunc `.cal` model, with its reals.
    Cal(Box<CalModel>),
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Asserts that `grad` is the derivative of the grey BSDF `bsdf` in each real at `args`
    /// (central differences of step 1e-6·A, agreement 1e-6 relative); `what` names the case.
    pub(crate) fn assert_gradient(
        args: &[f64],
        grad: &[f64],
        bsdf: &dyn Fn(&[f64]) -> [f64; 3],
        what: &str,
    ) {
        let f = |a: &[f64]| {
            let v = bsdf(a);
            (v[0] + v[1] + v[2]) / 3.0
        };
        for j in 0..args.len() {
            let h = 1e-6 * args[j];
            let (mut up, mut dn) = (args.to_vec(), args.to_vec());
            up[j] += h;
            dn[j] -= h;
            let fd = (f(&up) - f(&dn)) / (2.0 * h);
            assert!(
                (fd - grad[j]).abs() <= 1e-6 * fd.abs().max(1e-6),
                "{what} A{}: {} vs {fd}",
                j + 1,
                grad[j]
            );
        }
    }

    /// Light from θi in the plane φ = 0, seen from (θo, φo), a source of 1e-5 sr.
    pub(crate) fn geometry(theta_in: f64, theta_out: f64, phi_out: f64) -> Geometry {
        let light = direction(theta_in, 0.0);
        let out = direction(theta_out, phi_out);
        Geometry {
            normal: [0.0, 0.0, 1.0],
            light,
            view: out.map(|c| -c),
            omega: 1e-5,
        }
    }

    #[test]
    fn the_trans_head_cal_model_renders_as_the_built_in_trans() {
        let text = include_str!("../../calfiles/trans_head.cal");
        let reals = vec![1.0, 1.0, 1.0, 0.0348859, 0.8385432, 0.6247525, 0.2070709];
        let mut m = CalModel::new("trans_head.cal", text, "brtd", reals).unwrap();
        let args = [1.0, 1.0, 1.0, 0.0348859, 0.2070709, 0.8385432, 0.6247525];
        for (ti, to, po) in [
            (0.0, 180.0, 0.0),
            (30.0, 150.0, 180.0),
            (30.0, 160.0, 170.0),
            (60.0, 100.0, 90.0),
        ] {
            let g = geometry(ti, to, po);
            let a = m.bsdf(&g).unwrap()[0];
            let b = trans_bsdf(&args, TransVersion::Head, &g)[0];
            assert!(
                (a - b).abs() <= 1e-12 * b.abs().max(1.0),
                "{ti} {to} {po}: {a} vs {b}"
            );
        }
    }

    #[test]
    fn contexts_are_named_after_the_file() {
        assert_eq!(context_of("lib/my-f.cal"), "`lib_my_f");
        assert_eq!(context_of("phong.cal"), "`phong");
    }
}
