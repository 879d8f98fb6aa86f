//! The ground truth is consistent: VDIM, masks, shadows and the two renderings agree.

use fbtf_meso::{DirectionVec, Mesostructure, Ray, build_vdim, wrap_half};
use fbtf_synth::{Direction, Material, MaterialKind, Scene, SynthOptions, ubo_name, vdim_options};
use glam::DVec2;

fn small_opts(size: usize, views: Vec<Direction>, lights: Vec<Direction>) -> SynthOptions {
    let mut o = SynthOptions::new(size);
    o.views = views;
    o.lights = lights;
    o
}

#[test]
fn flat_heightfield_vdim_is_identity_and_nothing_is_masked() {
    let m = Material::flat(16, 0.0);
    let views = fbtf::preset_directions("ubo2003-81").expect("the Bonn preset");
    let opts = small_opts(16, views.clone(), vec![Direction::new(30.0, 60.0)]);
    let scene = Scene::new(&m, &opts).unwrap();
    let vdim = build_vdim(&scene.tracer, &views, &vdim_options(&opts));
    for j in 0..16 {
        for i in 0..16 {
            let r = vdim.reference[j * 16 + i];
            let want = DVec2::new((i as f64 + 0.5) / 16.0, (j as f64 + 0.5) / 16.0);
            assert!(
                wrap_half(f64::from(r[0]) - want.x).abs() < 1e-6
                    && wrap_half(f64::from(r[1]) - want.y).abs() < 1e-6,
                "R({i},{j}) = {r:?}"
            );
            for v in 0..views.len() {
                let o = vdim.offset(v, i, j);
                assert!(o[0].abs() < 1e-6 && o[1].abs() < 1e-6, "Δ = {o:?}");
            }
        }
    }
    let points = scene.flat_points();
    let prep = scene.prepare_flat(&points, &opts.lights);
    for v in &views {
        let (_, mask) = scene.render_flat(*v, &points, &prep, 16);
        assert!(
            mask.iter().all(|&b| b == 1),
            "view {v:?} masks a flat texel"
        );
    }
}

#[test]
fn zenith_vdim_inverts_the_parameterization() {
    for kind in [MaterialKind::Tricot, MaterialKind::Isba] {
        let m = Material::new(kind, 48, 1);
        let n = 32;
        let opts = small_opts(
            n,
            vec![Direction::new(0.0, 0.0)],
            vec![Direction::new(0.0, 0.0)],
        );
        let scene = Scene::new(&m, &opts).unwrap();
        let vdim = build_vdim(
            &scene.tracer,
            &[Direction::new(0.0, 0.0)],
            &vdim_options(&opts),
        );
        let g = &scene.geometry;
        let mut worst: f64 = 0.0;
        for j in 0..n {
            for i in 0..n {
                // the geometry image (the parameterization's inverse) at R(i, j) is the surface
                // point above the texel centre
                let r = vdim.reference[j * n + i];
                let a = ((f64::from(r[0]) * g.width as f64).floor() as usize).min(g.width - 1);
                let b = ((f64::from(r[1]) * g.height as f64).floor() as usize).min(g.height - 1);
                let p = g.positions[b * g.width + a];
                let dx = wrap_half(f64::from(p[0]) - (i as f64 + 0.5) / n as f64);
                let dy = wrap_half(f64::from(p[1]) - (j as f64 + 0.5) / n as f64);
                worst = worst.max(dx.hypot(dy) * n as f64);
            }
        }
        // nearest-texel lookup: within about one texel (plus the slope stretch of the relief)
        assert!(worst < 1.5, "{kind}: worst distance {worst} texels");
    }
}

/// Bilinear periodic lookup of channel `ch` of one flat image `[H, W, 3]` at flat `(u, v)`, and
/// whether its four texels are all defined.
fn bilinear(img: &[f32], mask: &[u8], n: usize, u: f64, v: f64, ch: usize) -> (f64, bool) {
    let (x, y) = (u * n as f64 - 0.5, v * n as f64 - 0.5);
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let idx = |a: f64, b: f64| {
        let a = (a as i64).rem_euclid(n as i64) as usize;
        let b = (b as i64).rem_euclid(n as i64) as usize;
        b * n + a
    };
    let ks = [
        idx(x0, y0),
        idx(x0 + 1.0, y0),
        idx(x0, y0 + 1.0),
        idx(x0 + 1.0, y0 + 1.0),
    ];
    let ws = [
        (1.0 - fx) * (1.0 - fy),
        fx * (1.0 - fy),
        (1.0 - fx) * fy,
        fx * fy,
    ];
    let val = ks
        .iter()
        .zip(ws)
        .map(|(k, w)| w * f64::from(img[k * 3 + ch]).min(1.0))
        .sum();
    (val, ks.iter().all(|k| mask[*k] == 1))
}

#[test]
fn classic_images_equal_the_flat_btf_through_the_vdim() {
    let n = 32;
    let views = vec![
        Direction::new(0.0, 0.0),
        Direction::new(30.0, 60.0),
        Direction::new(60.0, 200.0),
    ];
    let lights = vec![Direction::new(15.0, 0.0), Direction::new(45.0, 120.0)];
    // (material, median tolerance, mean tolerance). The errors are sampling limits: they shrink
    // with the resolution (bouton at 30°, mean 0.053 / 0.033 / 0.018 at 32 / 64 / 128 texels;
    // isba 0.031 / 0.033 / 0.021). Eponge's steep pit walls blur more under bilinear lookup;
    // bouton's stud walls (slope ≈ 3) get few flat samples, since the mean value
    // parameterization, close to conformal, gives steep walls little flat area, and its Phong
    // highlights (exponent 60) change faster than one texel; isba's granite speckles are finer
    // than a texel at 32 texels.
    for (kind, median_tol, mean_tol) in [
        (MaterialKind::Tricot, 0.02, 0.03),
        (MaterialKind::Eponge, 0.02, 0.05),
        (MaterialKind::Bouton, 0.02, 0.08),
        (MaterialKind::Isba, 0.03, 0.07),
    ] {
        let m = Material::new(kind, 64, 1);
        let opts = small_opts(n, views.clone(), lights.clone());
        let scene = Scene::new(&m, &opts).unwrap();
        let vdim = build_vdim(&scene.tracer, &views, &vdim_options(&opts));
        let points = scene.flat_points();
        let prep = scene.prepare_flat(&points, &lights);
        for (v, view) in views.iter().enumerate() {
            let (classic, _) = scene.render_classic(*view, &lights, n);
            let (flat, mask) = scene.render_flat(*view, &points, &prep, n);
            let (mut sum, mut count) = (0.0, 0);
            let mut errs = Vec::new();
            for l in 0..lights.len() {
                let img = &flat[l * n * n * 3..(l + 1) * n * n * 3];
                for j in 0..n {
                    for i in 0..n {
                        let p = vdim.lookup(v, i, j);
                        for ch in 0..3 {
                            let (f, ok) = bilinear(img, &mask, n, p.x, p.y, ch);
                            if ok {
                                // compared as stored: clamped to [0, 1]
                                let c = f64::from(classic[((l * n + j) * n + i) * 3 + ch]);
                                let e = (c.min(1.0) - f.min(1.0)).abs();
                                sum += e;
                                errs.push(e);
                                count += 1;
                            }
                        }
                    }
                }
            }
            let mean = sum / count as f64;
            errs.sort_by(f64::total_cmp);
            let median = errs[errs.len() / 2];
            let p90 = errs[errs.len() * 9 / 10];
            println!(
                "{kind} view {view:?}: mean {mean:.4} median {median:.4} p90 {p90:.4} ({count} values)"
            );
            // tolerance (values in [0, 1]): the two renderings sample the surface at different
            // points (reference texel centres vs flat texel centres) and bilinear lookup blurs
            // shadow edges
            assert!(
                count > 3 * n * n,
                "{kind} view {view:?}: only {count} samples compared"
            );
            assert!(
                median < median_tol && mean < mean_tol,
                "{kind} view {view:?}: |classic − flat∘VDIM| mean {mean}, median {median}"
            );
        }
    }
}

#[test]
fn texels_facing_away_from_the_light_are_black_and_hidden_texels_masked() {
    let n = 32;
    let m = Material::new(MaterialKind::Eponge, 64, 2);
    let light = Direction::new(80.0, 0.0);
    let view = Direction::new(75.0, 90.0);
    let opts = small_opts(n, vec![view], vec![light]);
    let scene = Scene::new(&m, &opts).unwrap();
    let points = scene.flat_points();
    let prep = scene.prepare_flat(&points, &opts.lights);
    let (flat, mask) = scene.render_flat(view, &points, &prep, n);
    let (l, v) = (light.to_dvec3(), view.to_dvec3());
    let (mut away, mut hidden) = (0, 0);
    for (k, sp) in points.iter().enumerate() {
        let sp = sp
            .as_ref()
            .expect("heightfield geometry images cover flat space");
        if sp.shading.dot(l) <= 0.0 && mask[k] == 1 {
            away += 1;
            assert!(
                flat[k * 3..k * 3 + 3].iter().all(|&c| c == 0.0),
                "texel {k} lit"
            );
        }
        if mask[k] == 0 {
            hidden += 1;
            // independent check: the nearest hit towards the viewer, or the texel faces away
            let ray = Ray::new(sp.position + sp.geometric * 1e-6, v);
            assert!(
                sp.geometric.dot(v) <= 0.0
                    || scene.tracer.intersect(&ray, 0.0, f64::INFINITY).is_some(),
                "texel {k} masked but visible"
            );
        } else {
            let ray = Ray::new(sp.position + sp.geometric * 1e-6, v);
            assert!(scene.tracer.intersect(&ray, 0.0, f64::INFINITY).is_none());
        }
    }
    assert!(
        away > 0 && hidden > 0,
        "the test saw {away} texels facing away, {hidden} hidden"
    );
}

/// `tlTTT plPPP tvTTT pvPPP.EXT` → (light θ, light φ, view θ, view φ, extension).
fn parse_ubo(name: &str) -> Option<(u32, u32, u32, u32, String)> {
    let (stem, ext) = name.rsplit_once('.')?;
    let parts: Vec<&str> = stem.split(' ').collect();
    if parts.len() != 4 {
        return None;
    }
    let mut v = [0u32; 4];
    for (k, (p, pre)) in parts.iter().zip(["tl", "pl", "tv", "pv"]).enumerate() {
        let digits = p.strip_prefix(pre)?;
        if digits.len() != 3 || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        v[k] = digits.parse().ok()?;
    }
    Some((v[0], v[1], v[2], v[3], ext.to_string()))
}

#[test]
fn names_follow_the_ubo2003_convention() {
    let dirs = fbtf::preset_directions("ubo2003-81").expect("the Bonn preset");
    let mut seen = std::collections::HashSet::new();
    for l in &dirs {
        for v in &dirs {
            let name = ubo_name(*l, *v, "png");
            let (tl, pl, tv, pv, ext) = parse_ubo(&name).unwrap_or_else(|| panic!("{name}"));
            assert_eq!(ext, "png");
            assert_eq!(
                (f64::from(tl), f64::from(pl), f64::from(tv), f64::from(pv)),
                (
                    l.theta.round(),
                    l.phi.round(),
                    v.theta.round(),
                    v.phi.round()
                )
            );
            assert!(seen.insert(name));
        }
    }
    assert_eq!(
        ubo_name(
            Direction::new(15.0, 60.0),
            Direction::new(30.0, 90.0),
            "jpg"
        ),
        "tl015 pl060 tv030 pv090.jpg"
    );
    assert!(parse_ubo("tl15 pl060 tv030 pv090.png").is_none());
}

#[test]
fn reused_shadows_match_shadow_rays() {
    // The classic render decides shadows from the Flat-BTF's samples where the four samples
    // around a hit agree and casts a ray elsewhere; compare with one ray per hit and light.
    let n = 32;
    let views = vec![
        Direction::new(0.0, 0.0),
        Direction::new(45.0, 100.0),
        Direction::new(75.0, 300.0),
    ];
    let lights: Vec<Direction> = fbtf::preset_directions("ubo2003-81")
        .expect("the Bonn preset")
        .into_iter()
        .step_by(7)
        .collect();
    for kind in MaterialKind::ALL {
        let m = Material::new(kind, 64, 1);
        let opts = small_opts(n, views.clone(), lights.clone());
        let scene = Scene::new(&m, &opts).unwrap();
        let points = scene.flat_points();
        let prep = scene.prepare_flat(&points, &lights);
        let (mut differ, mut total, mut sum) = (0usize, 0usize, 0.0f64);
        let (mut tests, mut rays) = (0, 0);
        for view in &views {
            let (exact, m0) = scene.render_classic(*view, &lights, n);
            let (reused, st) = scene.render_classic_prepared(*view, &prep, n);
            assert_eq!(m0, st.misses);
            tests += st.shadow_tests;
            rays += st.shadow_rays;
            for (a, b) in exact.iter().zip(&reused) {
                let e = f64::from((a.min(1.0) - b.min(1.0)).abs());
                sum += e;
                total += 1;
                if e > 1.0 / 255.0 {
                    differ += 1;
                }
            }
        }
        let frac = differ as f64 / total as f64;
        let mean = sum / total as f64;
        println!(
            "{kind}: {:.2}% of values differ, mean |Δ| {mean:.5}; {:.1}% of {tests} shadow tests cast rays",
            100.0 * frac,
            100.0 * rays as f64 / tests as f64
        );
        assert!(
            tests > 0 && rays > 0 && rays < tests / 2,
            "{kind}: {rays} of {tests}"
        );
        assert!(
            frac < 0.01 && mean < 0.002,
            "{kind}: {frac} differ, mean {mean}"
        );
    }
}
