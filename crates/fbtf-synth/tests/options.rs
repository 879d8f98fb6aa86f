//! Push-pull filling and one-bounce indirect light.

use fbtf_meso::SplitMix64;
use fbtf_synth::{Direction, Material, MaterialKind, Scene, SynthOptions, push_pull};

#[test]
fn push_pull_fills_every_undefined_texel_and_keeps_defined_ones() {
    let mut rng = SplitMix64(3);
    for (w, h, c, p_defined) in [(16, 16, 3, 0.5), (13, 7, 3, 0.1), (32, 8, 1, 0.02)] {
        let n_img = 3;
        let mask: Vec<u8> = (0..w * h)
            .map(|_| u8::from(rng.next_f64() < p_defined))
            .collect();
        assert!(mask.contains(&1) && mask.contains(&0));
        let mut images: Vec<f32> = (0..n_img * w * h * c)
            .map(|_| rng.next_f64() as f32)
            .collect();
        // undefined texels start as NaN: whatever is left unfilled shows
        for img in images.chunks_mut(w * h * c) {
            for (k, m) in mask.iter().enumerate() {
                if *m == 0 {
                    img[k * c..(k + 1) * c].fill(f32::NAN);
                }
            }
        }
        let before = images.clone();
        push_pull(&mut images, &mask, w, h, c);
        for (img, orig) in images.chunks(w * h * c).zip(before.chunks(w * h * c)) {
            let defined: Vec<f32> = (0..w * h)
                .filter(|&k| mask[k] == 1)
                .flat_map(|k| orig[k * c..(k + 1) * c].iter().copied())
                .collect();
            let lo = defined.iter().copied().fold(f32::INFINITY, f32::min);
            let hi = defined.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            for k in 0..w * h {
                for ch in 0..c {
                    let (a, b) = (img[k * c + ch], orig[k * c + ch]);
                    if mask[k] == 1 {
                        assert_eq!(a.to_bits(), b.to_bits(), "defined texel {k} changed");
                    } else {
                        // a mean of defined values
                        assert!(
                            a.is_finite() && a >= lo - 1e-6 && a <= hi + 1e-6,
                            "texel {k}: {a}"
                        );
                    }
                }
            }
        }
    }
    // a single defined texel gives its value to every other one
    let (w, h) = (9, 5);
    let mut mask = vec![0u8; w * h];
    mask[17] = 1;
    let mut img = vec![0.0f32; w * h];
    img[17] = 0.625;
    push_pull(&mut img, &mask, w, h, 1);
    assert!(img.iter().all(|&v| v == 0.625), "{img:?}");
    // an undefined texel next to defined ones takes values from its neighbourhood, not far away
    let (w, h) = (16, 16);
    let mut mask = vec![1u8; w * h];
    let mut img: Vec<f32> = (0..w * h)
        .map(|k| if k % w < w / 2 { 0.0 } else { 1.0 })
        .collect();
    mask[5 * w + 2] = 0;
    img[5 * w + 2] = f32::NAN;
    push_pull(&mut img, &mask, w, h, 1);
    assert_eq!(img[5 * w + 2], 0.0);
}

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
