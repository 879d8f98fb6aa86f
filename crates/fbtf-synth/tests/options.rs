//! One-bounce indirect light.

use fbtf_synth::{Direction, Material, MaterialKind, Scene, SynthOptions};

fn flat_total(kind: MaterialKind, indirect: u32, seed: u64) -> (Vec<f32>, f64) {
    let mut opts = SynthOptions::new(16);
    opts.views = vec![Direction::new(0.0, 0.0), Direction::new(45.0, 30.0)];
    opts.lights = vec![Direction::new(30.0, 0.0), Direction::new(60.0, 200.0)];
    opts.indirect_samples = indirect;
    opts.seed = seed;
    let m = Material::new(kind, 32, 1);
    let scene = Scene::new(&m, &opts).unwrap();
    let points = scene.flat_points();
    let prep = scene.prepare_flat(&points, &opts.lights);
    let mut all = Vec::new();
    for v in &opts.views {
        let (flat, _) = scene.render_flat(*v, &points, &prep, 16);
        all.extend(flat);
        let (classic, _) = scene.render_classic_prepared(*v, &prep, 16);
        all.extend(classic);
    }
    let total = all.iter().map(|&x| f64::from(x)).sum();
    (all, total)
}

#[test]
fn indirect_light_adds_light_in_pits_and_is_deterministic() {
    // the sponge's pits reflect light onto each other
    let (direct, d) = flat_total(MaterialKind::Eponge, 0, 1);
    let (ind, i) = flat_total(MaterialKind::Eponge, 8, 1);
    assert!(i > d * 1.02, "indirect {i} vs direct {d}");
    // one bounce only adds (diffuse, non-negative) light
    assert!(direct.iter().zip(&ind).all(|(a, b)| b >= a));
    assert!(direct.iter().zip(&ind).filter(|(a, b)| b > a).count() > direct.len() / 10);
    // the same seed gives the same values, another seed other Monte-Carlo samples
    let (again, _) = flat_total(MaterialKind::Eponge, 8, 1);
    assert!(ind == again);
    let (other, o) = flat_total(MaterialKind::Eponge, 8, 2);
    assert!(other != ind);
    assert!((o - i).abs() < 0.05 * (i - d), "seeds 1 and 2: {i} vs {o}");
}
