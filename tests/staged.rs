//! The compiled fitting path against the interpreted one: for each shipped model, the staged
//! (JIT) BTDF equals `CalModel::bsdf` bit for bit at every sample, and its forward-mode
//! derivatives agree with central differences of the interpreted model.

use radcal::model::{CalModel, Geometry, direction};
use radcal::staged::Staged;

fn geometry() -> Vec<Geometry> {
    let mut out = Vec::new();
    for ti in [0.0, 20.0, 45.0, 70.0] {
        // Both hemispheres: θo < 90° is reflection.
        for to in (0..=36).map(|k| 5.0 * f64::from(k)) {
            for po in [0.0, 45.0, 170.0, 180.0, 300.0] {
                out.push(Geometry {
                    normal: [0.0, 0.0, 1.0],
                    light: direction(ti, 0.0),
                    view: direction(to, po).map(|c| -c),
                    omega: 1e-5,
                });
            }
        }
    }
    out
}

fn model(file: &str) -> String {
    let path = format!("{}/calfiles/{file}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(path).unwrap()
}

fn check(file: &str, reals: &[f64], free: &[usize]) {
    let text = model(file);
    let geo = geometry();
    let mut staged = Staged::new(file, &text, "brtd", reals.len(), &geo, free)
        .unwrap_or_else(|e| panic!("{file}: {e}"));
    let ev = staged.evaluate(reals, free).unwrap();
    let mut interp = CalModel::new(file, &text, "brtd", reals.to_vec()).unwrap();
    let grey = |m: &mut CalModel, g: &Geometry| {
        let v = m.bsdf(g).unwrap();
        (v[0] + v[1] + v[2]) / 3.0
    };
    let mut lit = 0;
    for (k, g) in geo.iter().enumerate() {
        let want = grey(&mut interp, g);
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
            let fd = (grey(&mut mu, g) - grey(&mut md, g)) / (2.0 * h);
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
fn trans_as_cal_compiled_matches_interpreted() {
    let reals = [1.0, 1.0, 1.0, 0.0348859, 0.8385432, 0.6247525, 0.2070709];
    check("trans_head.cal", &reals, &[4, 5, 6]);
    check("trans_40.cal", &reals, &[4, 5, 6]);
}
