//! The program a compiled fit runs: the model's file in rtrace's context, its reals checked,
//! and the samples' geometry written into the columns its channels read.

use super::*;

/// The model's program: the prelude, the file in its context, the material's variables,
/// and `$1 = func(light, ω)`.
pub(super) fn program(
    name: &str,
    text: &str,
    func: &str,
    nreals: usize,
) -> Result<Calc, StageError> {
    let mut calc = Calc::new(Host::Rtrace);
    calc.features.outchan = true;
    calc.varset(
        "PI",
        crate::syntax::ast::DefKind::Const,
        std::f64::consts::PI,
    );
    let mut env = Channels::default();
    let reals: Vec<String> = (0..nreals)
        .map(|k| format!("${}", REALS + i32::try_from(k).unwrap_or(0)))
        .collect();
    let arg = if reals.is_empty() {
        "arg(n) = 0;".to_owned()
    } else {
        format!("arg(n) = select(n, {});", reals.join(", "))
    };
    let err = StageError::Program;
    calc.load(Some("arg"), &arg, &mut env).map_err(err)?;
    calc.load(Some("prelude.cal"), PRELUDE, &mut env)
        .map_err(err)?;
    calc.optimize();
    let context = context_of(name);
    calc.context.clone_from(&context);
    calc.load(Some(name), text, &mut env).map_err(err)?;
    let real = |k: usize| reals.get(k).cloned().unwrap_or_else(|| "0".into());
    let host = format!(
        "NxP = $4; NyP = $5; NzP = $6; RdotP = $11; CrP = {}; CgP = {}; CbP = {};",
        real(0),
        real(1),
        real(2)
    );
    calc.load(Some("material"), &host, &mut env).map_err(err)?;
    calc.context.clear();
    let call = format!("$1 = {func}{context}($28, $29, $30, $31);");
    calc.load(Some("call"), &call, &mut env).map_err(err)?;
    Ok(calc)
}

/// Whether the function reads only real arguments the material gives, by constant index:
/// `arg(k)` past them is a fatal error in rtrace, which only the interpreter reports in its
/// words, and a computed index cannot be checked here.
pub(super) fn reals_in_range(calc: &Calc, nreals: usize) -> Result<(), StageError> {
    use crate::ir::{Callee, Node};
    let m = &calc.module;
    let arg = m.lookup_exact("arg");
    let mut seen = std::collections::HashSet::new();
    let mut work: Vec<crate::ir::NodeId> = m.outputs.iter().map(|o| o.body).collect();
    while let Some(n) = work.pop() {
        if !seen.insert(n) {
            continue;
        }
        match m.node(n) {
            Node::Call {
                func: Callee::Var(v),
                args,
            } if Some(v) == arg => {
                let k = match m.item(args, 0).map(|a| m.node(a)) {
                    Some(Node::Num(x)) => crate::calc::library::c_int(x + 0.5),
                    _ => return Err(StageError::ComputedArg),
                };
                if usize::try_from(k).map_or(true, |k| k > nreals) {
                    return Err(StageError::RealBeyond(k, nreals));
                }
            }
            Node::Var(v)
            | Node::Call {
                func: Callee::Var(v),
                ..
            } => {
                if let Some(d) = m.top(v) {
                    work.push(m.def(d).body);
                }
            }
            _ => {}
        }
        work.extend(m.kids(n));
    }
    Ok(())
}

/// Makes the geometry columns (`$1..$31`) that `code` reads and `cols` lacks.
pub(super) fn fill_geometry(cols: &mut [Vec<f64>], geometry: &[Geometry], code: &Compiled) {
    let want: Vec<usize> = (0..31)
        .filter(|&k| code.reads(k) && cols[k].len() != geometry.len())
        .collect();
    write_geometry(cols, geometry, &want);
}

/// Writes the geometry columns `want` (0-based, of `$1..$31`) of the samples `geometry`
/// into `cols`, a few samples at a time (so that they stay in the cache while each column
/// takes its values).
pub(super) fn write_geometry(cols: &mut [Vec<f64>], geometry: &[Geometry], want: &[usize]) {
    const CHUNK: usize = 64;
    for &k in want {
        cols[k].clear();
        cols[k].reserve(geometry.len());
    }
    let light = usize::try_from(LIGHT - 1).unwrap_or(27);
    let normal = want.iter().any(|&k| {
        k < light
            && matches!(
                ray_channel_kind(k),
                RayChannel::Normal(_) | RayChannel::RdotP
            )
    });
    // The normals on the viewer's side of a chunk, if a channel needs them.
    let mut normals = [[0.0; 3]; CHUNK];
    for chunk in geometry.chunks(CHUNK) {
        if normal {
            for (n, g) in normals.iter_mut().zip(chunk) {
                *n = facing(g);
            }
        }
        let normals = &normals[..chunk.len()];
        for &k in want {
            let c = &mut cols[k];
            // rtrace's ray channels, then brtd's arguments; one loop per kind of channel,
            // that kind's value inlined in it.
            let kind = match k.checked_sub(light) {
                None => ray_channel_kind(k),
                Some(3) => {
                    c.extend(chunk.iter().map(|g| g.omega));
                    continue;
                }
                Some(i) if i < 3 => {
                    c.extend(chunk.iter().map(|g| g.light[i]));
                    continue;
                }
                Some(_) => RayChannel::Fixed(0.0),
            };
            let along = |c: &mut Vec<f64>, kind| {
                c.extend(
                    chunk
                        .iter()
                        .zip(normals)
                        .map(|(g, &n)| ray_channel_value(kind, g, n)),
                );
            };
            match kind {
                RayChannel::Fixed(v) => c.resize(c.len() + chunk.len(), v),
                RayChannel::View(i) => c.extend(chunk.iter().map(|g| g.view[i])),
                RayChannel::Normal(i) => along(c, RayChannel::Normal(i)),
                RayChannel::RdotP => along(c, RayChannel::RdotP),
            }
        }
    }
}
