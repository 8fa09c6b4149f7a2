//! The compiled fitting path against the interpreted one: for each shipped model, the staged
//! (JIT) BTDF equals `CalModel::bsdf` bit for bit at every sample, and its forward-mode
//! derivatives agree with central differences of the interpreted model.

use crate::support::{self, cal_source, calfile_text, grey, plan};
use radcal::fit::compiled::Staged;
use radcal::material::{CalModel, Geometry};

fn geometry() -> Vec<Geometry> {
    let mut out = Vec::new();
    for ti in [0.0, 20.0, 45.0, 70.0] {
        // Both hemispheres: θo < 90° is reflection.
        for to in (0..=36).map(|k| 5.0 * f64::from(k)) {
            for po in [0.0, 45.0, 170.0, 180.0, 300.0] {
                out.push(support::geometry(ti, 0.0, to, po, 1e-5));
            }
        }
    }
    out
}

/// Noise-free transmission samples of the `.cal` model `text` (at 0° and 30°, a 10° grid).
fn samples(name: &str, text: &str, truth: &[f64]) -> Vec<radcal::fit::Point> {
    let plan = plan(cal_source(name, text), truth, &[0.0, 30.0], 10.0);
    radcal::fit::points(&radcal::material::synth::synth(&plan).unwrap()).unwrap()
}

/// Fits A7 alone (below `upper`) of the `.cal` model `text`, from `start`.
fn fit_a7(
    name: &str,
    text: &str,
    pts: &[radcal::fit::Point],
    (start, upper, starts): (&[f64], f64, usize),
) -> radcal::fit::Outcome {
    use radcal::fit::{Objective, Setup, fit};
    use radcal::material::Model;
    let setup = Setup {
        start: start.to_vec(),
        free: vec![false, false, false, false, false, false, true],
        lower: vec![0.0; 7],
        upper: vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0, upper],
        omega: 1e-5,
        max_iterations: 50,
        objective: Objective::Seed,
        starts,
        tied: Vec::new(),
        notes: Vec::new(),
        gain: radcal::fit::Gain::Fixed(1.0),
    };
    let m = CalModel::new(name, text, "brtd", setup.start.clone()).unwrap();
    fit(&mut Model::Cal(Box::new(m)), pts, &setup, &mut |_, _| {}).unwrap()
}

/// `values` are, bit for bit, the grey BSDF the interpreted model `text` gives at `geo`.
fn assert_interpreted(file: &str, text: &str, reals: &[f64], geo: &[Geometry], values: &[f64]) {
    let mut interp = CalModel::new(file, text, "brtd", reals.to_vec()).unwrap();
    assert_eq!(values.len(), geo.len());
    for (k, g) in geo.iter().enumerate() {
        let want = grey(interp.bsdf(g).unwrap());
        assert_eq!(values[k].to_bits(), want.to_bits(), "{file}: sample {k}");
    }
}

fn check(file: &str, reals: &[f64], free: &[usize]) {
    check_text(file, &calfile_text(file), reals, free);
}

/// [`check`] of the model `text`, named `file`.
fn check_text(file: &str, text: &str, reals: &[f64], free: &[usize]) {
    let text = text.to_owned();
    let geo = geometry();
    let mut staged = Staged::new(file, &text, "brtd", reals.len(), &geo, free, true)
        .unwrap_or_else(|e| panic!("{file}: {e}"));
    let ev = staged.evaluate(reals, free).unwrap();
    let mut interp = CalModel::new(file, &text, "brtd", reals.to_vec()).unwrap();
    let grey_of = |m: &mut CalModel, g: &Geometry| grey(m.bsdf(g).unwrap());
    let mut lit = 0;
    for (k, g) in geo.iter().enumerate() {
        let want = grey_of(&mut interp, g);
        assert_eq!(
            ev.values[k].to_bits(),
            want.to_bits(),
            "{file}: sample {k}: staged {} vs interpreted {want}",
            ev.values[k]
        );
        if want > 0.0 {
            lit += 1;
        }
    }
    assert!(lit > geo.len() / 4, "{file}: only {lit} samples lit");
    // The transmission samples alone (a BTDF's data: the transfunc arithmetic takes a path
    // without branches): the same bits, values and derivatives.
    let through: Vec<usize> = (0..geo.len())
        .filter(|&k| {
            let g = &geo[k];
            let flip = if g.view[2] > 0.0 { -1.0 } else { 1.0 };
            flip * g.light[2] < -1e-7
        })
        .collect();
    let sub: Vec<Geometry> = through.iter().map(|&k| geo[k]).collect();
    let mut alone = Staged::new(file, &text, "brtd", reals.len(), &sub, free, true).unwrap();
    let sev = alone.evaluate(reals, free).unwrap();
    for (i, &k) in through.iter().enumerate() {
        assert_eq!(
            sev.values[i].to_bits(),
            ev.values[k].to_bits(),
            "{file}: {k}"
        );
        for (w, &j) in free.iter().enumerate() {
            assert_eq!(
                sev.jacobian[w][i].to_bits(),
                ev.jacobian[w][k].to_bits(),
                "{file}: d/dA{} at sample {k}",
                j + 1
            );
        }
    }
    // Central differences of the interpreted model.
    for (w, &j) in free.iter().enumerate() {
        let h = 1e-6 * reals[j].abs().max(1e-3);
        let (mut up, mut dn) = (reals.to_vec(), reals.to_vec());
        up[j] += h;
        dn[j] -= h;
        let mut mu = CalModel::new(file, &text, "brtd", up).unwrap();
        let mut md = CalModel::new(file, &text, "brtd", dn).unwrap();
        let scale = ev.values.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (k, g) in geo.iter().enumerate() {
            let fd = (grey_of(&mut mu, g) - grey_of(&mut md, g)) / (2.0 * h);
            let ad = ev.jacobian[w][k];
            let tol = 1e-5 * (fd.abs().max(ad.abs()) + scale * 1e-3);
            assert!(
                (fd - ad).abs() <= tol,
                "{file}: d/dA{} at sample {k}: forward mode {ad} vs central difference {fd}",
                j + 1
            );
        }
    }
}

#[test]
fn phong_compiled_matches_interpreted() {
    check(
        "phong.cal",
        &[1.0, 1.0, 1.0, 0.04, 0.85, 0.6, 30.0],
        &[3, 4, 5, 6],
    );
}

#[test]
fn new_model_compiled_matches_interpreted() {
    check(
        "newTrans_brtd.cal",
        &[0.9, 1.0, 1.1, 0.03, 0.82, 0.656, 0.2],
        &[0, 3, 4, 5, 6],
    );
}

#[test]
fn a_lobe_on_both_sides_compiled_matches_interpreted() {
    // Reflection and transmission lobes, every real free (the shipped models light one side).
    let both = "brtd(x,y,z) = A7 * exp(-A7 * (1 - abs(x*Dx + y*Dy + z*Dz)));\n";
    let reals = [0.9, 1.0, 1.1, 0.03, 0.82, 0.656, 2.0];
    check_text("both.cal", both, &reals, &[0, 1, 2, 3, 4, 5, 6]);
}

/// Calls nested in arguments read more than once (in both arms of an `if`, several times in
/// one, in a product): the expansion shares each argument, and the derivatives and the
/// staging keep it shared (a memoised variable's body too, and a large repeated tree of
/// arithmetic gets a variable), so models 24 levels deep are staged, differentiated and
/// compiled as the plain ones. Walked as trees they made 2^24 copies (out of memory), and
/// what repeated them was too large to compile (interpreted: minutes for a fit 5 to 10
/// levels deep).
#[test]
fn calls_nested_in_arguments_read_twice_are_staged() {
    let mut calls = "alpha2 * Dz".to_owned();
    for _ in 0..24 {
        calls = format!("g({calls})");
    }
    for g in [
        "if(Dz + 2, a * 1.25, a - 1)",
        "if(Dz + 2, a * (a + 1) / (a * a + 1.5), a - 1)",
        "a * a * 0.5 + 0.1",
    ] {
        let text = format!(
            "alpha2 = A7 * A7;\ng(a) = {g};\n\
             brtd(x,y,z) = A5 * exp(-{calls} * (1 - (x*Dx + y*Dy + z*Dz)));\n"
        );
        let reals = [0.9, 1.0, 1.1, 0.03, 0.82, 0.656, 0.2];
        let staged = Staged::new("nested.cal", &text, "brtd", 7, &geometry(), &[4, 6], true)
            .unwrap_or_else(|e| panic!("{g}: {e}"));
        assert!(
            staged.fallbacks().is_empty(),
            "{g}: {:?}",
            staged.fallbacks()
        );
        check_text("nested.cal", &text, &reals, &[4, 6]);
    }
}

#[test]
fn trans_as_cal_compiled_matches_interpreted() {
    let reals = [1.0, 1.0, 1.0, 0.0348859, 0.8385432, 0.6247525, 0.2070709];
    check("trans_head.cal", &reals, &[4, 5, 6]);
    check("trans_40.cal", &reals, &[4, 5, 6]);
}

#[test]
fn staging_that_would_change_an_error_flag_is_caught() {
    // exp() overflows (a range error) for the ray along the normal: calcomp returns 0 and sets the flag,
    // and rtrace drops the value; a staged exp() computed once per sample loses the flag.
    let text = "brtd(x,y,z) = A7 + exp(1e7*(Dz*Dz - 0.9999));\n";
    let geo = geometry();
    let reals = [1.0, 1.0, 1.0, 0.0, 0.8, 0.6, 0.5];
    let mut staged = Staged::new("steep.cal", text, "brtd", 7, &geo, &[6], true).unwrap();
    assert!(staged.staged_columns() > 0);
    assert!(
        !staged.check(&reals, &geo).unwrap(),
        "the staged values should differ"
    );
    let mut whole = Staged::new("steep.cal", text, "brtd", 7, &geo, &[6], false).unwrap();
    assert_eq!(whole.staged_columns(), 0);
    assert!(whole.check(&reals, &geo).unwrap());
    // And the whole program renders as the interpreter does.
    let ev = whole.evaluate(&reals, &[6]).unwrap();
    assert_interpreted("steep.cal", text, &reals, &geo, &ev.values);
}

#[test]
fn a_shared_value_that_changes_an_error_flag_is_caught() {
    // exp() overflows where Dz*Dz > 0.14 (a range error, the value 0): in the program the
    // second exp() raises the flag again after cos() cleared it, and rtrace drops the lobe;
    // the staged code computes the exp() once (one variable for both, and the derivative),
    // so cos() leaves the flag clear. The check must look at those samples.
    let text = "brtd(x,y,z) = exp(A7*1e4*Dz*Dz) + cos(A7*Dz) + exp(A7*1e4*Dz*Dz);\n";
    let geo = geometry();
    let reals = [1.0, 1.0, 1.0, 0.0, 0.8, 0.6, 0.5];
    let mut staged = Staged::new("shared.cal", text, "brtd", 7, &geo, &[6], true).unwrap();
    assert!(
        !staged.check(&reals, &geo).unwrap(),
        "the staged values should differ"
    );
    // Where A7 keeps exp() in range, no flag is raised, and the check passes.
    assert!(
        staged
            .check(&[1.0, 1.0, 1.0, 0.0, 0.8, 0.6, 0.01], &geo)
            .unwrap()
    );
    let mut whole = Staged::new("shared.cal", text, "brtd", 7, &geo, &[6], false).unwrap();
    assert!(whole.check(&reals, &geo).unwrap());
    let ev = whole.evaluate(&reals, &[6]).unwrap();
    assert_interpreted("shared.cal", text, &reals, &geo, &ev.values);
}

#[test]
fn a_select_whose_item_overflows_is_caught() {
    // select() flags a result that is not finite (a range error: the value 0, the flag set,
    // and rtrace drops the lobe); the item alone, an overflowing product, raises no flag.
    // Staging keeps the call (only a channel or a number takes its place), so the samples
    // where it overflows are checked, and differ.
    let text = "brtd(x,y,z) = A7 + 1/(1 + select(1, exp(700*Dz*Dz)*1e10));\n";
    let geo = geometry();
    let reals = [1.0, 1.0, 1.0, 0.0, 0.8, 0.6, 0.5];
    let mut staged = Staged::new("sel.cal", text, "brtd", 7, &geo, &[6], true).unwrap();
    assert!(
        !staged.check(&reals, &geo).unwrap(),
        "the staged values should differ"
    );
    let mut whole = Staged::new("sel.cal", text, "brtd", 7, &geo, &[6], false).unwrap();
    let ev = whole.evaluate(&reals, &[6]).unwrap();
    assert_interpreted("sel.cal", text, &reals, &geo, &ev.values);
    // A real that is not finite: arg(7) flags it (the lobe is dropped); the check sees it.
    let text = "brtd(x,y,z) = 1 + A7 * Dz;\n";
    let mut staged = Staged::new("inf.cal", text, "brtd", 7, &geo, &[6], true).unwrap();
    let inf = [1.0, 1.0, 1.0, 0.0, 0.8, 0.6, f64::INFINITY];
    assert!(!staged.check(&inf, &geo).unwrap(), "an infinite real");
    assert!(staged.check(&reals, &geo).unwrap());
}

#[test]
fn a_fit_falls_back_to_the_whole_program_when_staging_changes_it() {
    let text = "brtd(x,y,z) = A7 + exp(1e7*(Dz*Dz - 0.9999));\n";
    let truth = vec![1.0, 1.0, 1.0, 0.0, 0.8, 0.6, 0.5];
    let mut pts = samples("steep.cal", text, &truth);
    // The sample along the normal, where exp() overflows and rtrace drops the lobe.
    let mut truth_model = CalModel::new("steep.cal", text, "brtd", truth.clone()).unwrap();
    let g = support::geometry(0.0, 0.0, 180.0, 0.0, 1e-5);
    let v = truth_model.bsdf(&g).unwrap();
    pts.push(radcal::fit::Point {
        theta_in: 0.0,
        phi_in: 0.0,
        theta_out: 180.0,
        phi_out: 0.0,
        btdf: grey(v),
    });
    let out = fit_a7(
        "steep.cal",
        text,
        &pts,
        (&[1.0, 1.0, 1.0, 0.0, 0.8, 0.6, 0.2], 1e6, 1),
    );
    assert!(
        out.derivatives.contains("runs whole"),
        "{}",
        out.derivatives
    );
    assert!(
        (out.params[6].value - 0.5).abs() < 1e-9,
        "{:?}",
        out.params[6]
    );
}

#[test]
fn threaded_evaluations_give_the_same_bits() {
    // Enough samples for the evaluation to be split over threads (8,192 and more).
    let text = calfile_text("newTrans_brtd.cal");
    let mut geo = Vec::new();
    for ti in [0.0, 25.0, 50.0] {
        for k in 0..3000 {
            let to = 90.5 + 89.0 * f64::from(k) / 3000.0;
            geo.push(support::geometry(ti, 0.0, to, f64::from(k % 360), 1e-5));
        }
    }
    let reals = [1.0, 1.0, 1.0, 0.03, 0.82, 0.656, 0.2];
    let mut s = Staged::new("newTrans_brtd.cal", &text, "brtd", 7, &geo, &[6], true).unwrap();
    let ev = s.evaluate(&reals, &[6]).unwrap();
    assert!(s.check(&reals, &geo).unwrap());
    assert_interpreted("newTrans_brtd.cal", &text, &reals, &geo, &ev.values);
    // The values of the least-squares fold, each thread's blocks into its part of the column.
    let (data, weights) = (vec![1.0; geo.len()], vec![1.0; geo.len()]);
    let mut values = vec![f64::NAN; geo.len()];
    s.fold_sums(&reals, &[6], &data, &weights, &mut values)
        .unwrap()
        .expect("one compiled derivative");
    assert_interpreted("newTrans_brtd.cal", &text, &reals, &geo, &values);
}

#[test]
fn reals_past_the_material_or_frozen_constants_are_handled() {
    let geo = geometry();
    // A8 with seven reals: rtrace stops with "missing real argument 8"; not compiled.
    let err = Staged::new("a8.cal", "brtd(x,y,z) = A8;\n", "brtd", 7, &geo, &[6], true);
    assert_eq!(
        err.unwrap_err(),
        radcal::fit::compiled::StageError::RealBeyond(8, 7)
    );
    // A `:` constant of the reals (defined after its use, so computed at run time and then
    // frozen) follows them from one evaluation to the next.
    let text = "brtd(x,y,z) = k;\nk : A7 * 2;\n";
    let mut s = Staged::new("k.cal", text, "brtd", 7, &geo, &[6], true).unwrap();
    let a = [1.0, 1.0, 1.0, 0.0, 0.8, 0.6, 0.5];
    let b = [1.0, 1.0, 1.0, 0.0, 0.8, 0.6, 0.7];
    let (va, vb) = (s.evaluate(&a, &[6]).unwrap(), s.evaluate(&b, &[6]).unwrap());
    let k = geo.iter().position(|g| g.view[2] > 0.5).unwrap();
    assert!(
        va.values[k] > 0.0 && vb.values[k] > va.values[k],
        "{} {}",
        va.values[k],
        vb.values[k]
    );
    assert!(s.check(&b, &geo).unwrap());
}

#[test]
fn a_model_the_jit_cannot_take_is_fitted_interpreted() {
    // arg() with a computed index: not compiled, fitted by the interpreter.
    let text = "n = arg(A1 * 7);\nbrtd(x,y,z) = if(x*NxP + y*NyP + z*NzP, 0, (n + 2)/(2*PI) * if(x*Dx + y*Dy + z*Dz, (x*Dx + y*Dy + z*Dz)^n, 0));\n";
    let truth = vec![1.0, 1.0, 1.0, 0.0, 0.8, 0.6, 20.0];
    let pts = samples("computed.cal", text, &truth);
    let out = fit_a7(
        "computed.cal",
        text,
        &pts,
        (&[1.0, 1.0, 1.0, 0.0, 0.8, 0.6, 12.0], 1e3, 2),
    );
    assert!(
        out.derivatives.contains("central differences"),
        "{}",
        out.derivatives
    );
    assert!(
        (out.params[6].value - 20.0).abs() < 1e-4,
        "{:?}",
        out.params[6]
    );
}

#[test]
fn values_alone_are_the_values_with_derivatives() {
    let text = calfile_text("phong.cal");
    let geo = geometry();
    let reals = [1.0, 1.0, 1.0, 0.04, 0.85, 0.6, 30.0];
    let mut s = Staged::new("phong.cal", &text, "brtd", 7, &geo, &[4, 5, 6], true).unwrap();
    let with = s.evaluate(&reals, &[4, 5, 6]).unwrap().values;
    let alone = s.values(&reals).unwrap();
    assert_eq!(with.len(), alone.len());
    assert!(
        with.iter()
            .zip(&alone)
            .all(|(a, b)| a.to_bits() == b.to_bits())
    );
}

#[test]
fn what_the_reals_alone_determine_is_computed_once_per_evaluation() {
    // newTrans_brtd.cal's alpha2 = A7*A7 (and its derivative) depend on no sample: they are
    // uniforms of the staged program, not variables computed at every sample.
    let text = calfile_text("newTrans_brtd.cal");
    let geo = geometry();
    let s = Staged::new(
        "newTrans_brtd.cal",
        &text,
        "brtd",
        7,
        &geo,
        &[4, 5, 6],
        true,
    )
    .unwrap();
    let shown = s.show();
    assert!(!shown.contains("alpha2"), "{shown}");
    // A5 and A6 do not enter brtd: only A7's derivative is compiled.
    assert_eq!(s.derivs(), &[6]);
    // And the values are still the interpreter's (see `check` above for the other models).
    check(
        "newTrans_brtd.cal",
        &[1.0, 1.0, 1.0, 0.03, 0.8, 0.6, 0.2],
        &[4, 5, 6],
    );
}

#[test]
fn an_undefined_function_on_a_branch_never_taken_is_not_computed_ahead() {
    // The `if` never takes its second arm (Dx + 2 > 0); rtrace never calls undef().
    let text = "brtd(x,y,z) = if(Dx + 2, 0.1 * A7, undef(A6));\n";
    let geo = geometry();
    let reals = [1.0, 1.0, 1.0, 0.0, 0.8, 0.6, 0.5];
    match Staged::new("undef.cal", text, "brtd", 7, &geo, &[6], true) {
        // Compiled: it evaluates, as the interpreter does.
        Ok(mut s) => {
            let ev = s.evaluate(&reals, &[6]).unwrap();
            assert_interpreted("undef.cal", text, &reals, &geo, &ev.values);
        }
        // Or left to the interpreter, which says why.
        Err(why) => assert!(!why.to_string().is_empty()),
    }
}

#[test]
fn least_squares_sums_from_moments_are_those_of_the_jacobian() {
    // Both sides lit (reflection and transmission samples, lobes on and off), every real
    // free: the sums fold_sums makes from the moments of the lobe are JᵀJ and Jᵀr of the
    // Jacobian that evaluate() gives, and the values are the same bits.
    // A lobe on both sides (newTrans_brtd.cal lights transmission alone).
    let both = "brtd(x,y,z) = A7 * exp(-A7 * (1 - abs(x*Dx + y*Dy + z*Dz)));\n";
    moments_match("both.cal", both);
    moments_match("newTrans_brtd.cal", &calfile_text("newTrans_brtd.cal"));
}

fn moments_match(name: &str, text: &str) {
    let geo = geometry();
    let reals = [0.9, 1.0, 1.1, 0.03, 0.82, 0.656, 0.2];
    let free: Vec<usize> = (0..7).collect();
    let mut s = Staged::new(name, text, "brtd", 7, &geo, &free, true).unwrap();
    let ev = s.evaluate(&reals, &free).unwrap();
    #[allow(clippy::cast_precision_loss)]
    let data: Vec<f64> = (0..geo.len())
        .map(|k| ev.values[k] * (1.0 + 0.1 * ((k as f64) * 0.7).sin()) + 0.01)
        .collect();
    let weights: Vec<f64> = (0..geo.len()).map(|k| 0.5 + (k % 7) as f64 / 7.0).collect();
    let mut values = vec![0.0; geo.len()];
    let sums = s
        .fold_sums(&reals, &free, &data, &weights, &mut values)
        .unwrap()
        .expect("one compiled derivative");
    assert_eq!(
        values.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        ev.values.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    let nk = free.len();
    let (mut jtj, mut jtr, mut cost) = (vec![0.0; nk * nk], vec![0.0; nk], 0.0);
    for k in 0..geo.len() {
        let r = weights[k] * (data[k] - ev.values[k]);
        cost += r * r;
        for i in 0..nk {
            let ji = -weights[k] * ev.jacobian[i][k];
            jtr[i] += ji * r;
            for j in 0..nk {
                jtj[i * nk + j] += ji * -weights[k] * ev.jacobian[j][k];
            }
        }
    }
    let sum = |f: &dyn Fn(&radcal::fit::compiled::Sums) -> f64| f(&sums);
    let close = |a: f64, b: f64, scale: f64| (a - b).abs() <= 1e-10 * scale.max(1e-300);
    assert!(close(sum(&|p| p.cost), cost, cost), "{name}: cost");
    let big = jtj.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for i in 0..nk {
        assert!(
            close(sum(&|p| p.jtr[i]), jtr[i], big.sqrt() * cost.sqrt()),
            "{name}: Jᵀr[{i}]"
        );
        for j in 0..nk {
            let got = sum(&|p| p.jtj[i * nk + j]);
            let want = jtj[i * nk + j];
            assert!(
                close(got, want, big),
                "{name}: JᵀJ[{i},{j}]: {got} vs {want}"
            );
        }
    }
}
