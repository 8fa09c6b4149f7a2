//! Where the solver starts: the given point, argmin's particle swarm and a Halton sequence in
//! the search box; one descent from each.

use super::problem::{Ls, Problem};
use super::*;

/// Starting points for `starts` runs: the given one, the best of a seeded particle swarm over
/// the search box (argmin's ParticleSwarm), then points of a Halton sequence in the box.
pub(super) fn starting_points(
    problem: &Problem<'_>,
    x0: &[f64],
    (lo, hi): (&[f64], &[f64]),
    starts: usize,
) -> Result<Vec<Vec<f64>>, Fatal> {
    let mut out = vec![x0.to_vec()];
    if starts < 2 {
        return Ok(out);
    }
    let swarm = ParticleSwarm::new((lo.to_vec(), hi.to_vec()), 20)
        .with_rng_generator(rand::rngs::StdRng::seed_from_u64(2010));
    let run = Executor::new(Ls(problem), swarm)
        .configure(|s| s.max_iters(30))
        .run()
        .map_err(|e| Fatal::runtime(format!("particle swarm: {e}")))?;
    if let Some(best) = run.state().get_best_param() {
        out.push(best.position.clone());
    }
    let primes = [2u32, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37];
    let mut k = 1u32;
    while out.len() < starts {
        let x: Vec<f64> = (0..x0.len())
            .map(|d| {
                let (mut f, mut r, mut i) = (1.0, 0.0, k);
                let b = primes[d % primes.len()];
                while i > 0 {
                    f /= f64::from(b);
                    r += f * f64::from(i % b);
                    i /= b;
                }
                lo[d] + r * (hi[d] - lo[d])
            })
            .collect();
        out.push(x);
        k += 1;
    }
    Ok(out)
}

/// The box the global starts search: the bounds, narrowed to a decade either side of the
/// starting value where the bounds are wider.
pub(super) fn search_box(x0: &[f64], lower: &[f64], upper: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let mut lo = Vec::new();
    let mut hi = Vec::new();
    for ((&x, &l), &u) in x0.iter().zip(lower).zip(upper) {
        if u - l <= 10.0 {
            lo.push(l);
            hi.push(u);
        } else {
            let s = x.abs().max(1e-3);
            lo.push((s / 10.0).max(l));
            hi.push((s * 10.0).min(u));
        }
    }
    (lo, hi)
}

/// One Levenberg–Marquardt run from `x` under argmin: the best point, its cost, iterations.
pub(super) fn descend(
    problem: &Problem<'_>,
    x: &[f64],
    (lower, upper): (&[f64], &[f64]),
    max_iterations: usize,
) -> Result<(Vec<f64>, f64, usize), Fatal> {
    let solver = LevenbergMarquardt::new(lower.to_vec(), upper.to_vec());
    let run = Executor::new(Ls(problem), solver)
        .configure(|s| s.param(x.to_vec()).max_iters(max_iterations as u64))
        .run()
        .map_err(|e| Fatal::runtime(e.to_string()))?;
    let state = run.state();
    let p = state
        .get_best_param()
        .cloned()
        .unwrap_or_else(|| x.to_vec());
    Ok((
        p,
        state.get_best_cost(),
        usize::try_from(state.get_iter()).unwrap_or(usize::MAX),
    ))
}
