//! VDIM construction and the grid interpolation rule.

use fbtf_meso::{
    Direction, FlatMap, Heightfield, HeightfieldTracer, MeshTracer, SubTexel, VdimGrid,
    VdimGridSpec, VdimOptions, build_vdim, build_vdim_grid, vdim_map,
};
use glam::DVec2;

#[test]
fn flat_heightfield_offsets_are_exact() {
    let views = fbtf::preset_directions("ubo2003-81").expect("the Bonn preset");
    for (h, samples) in [
        (0.05, SubTexel::Stratified(2)),
        (0.05, SubTexel::Jittered { k: 2, seed: 3 }),
        (0.0, SubTexel::Stratified(2)),
    ] {
        let tracer = HeightfieldTracer::new(Heightfield::flat(16, 16, h));
        let opts = VdimOptions {
            samples,
            ..VdimOptions::new(12, 10)
        };
        let vdim = build_vdim(&tracer, &views, &opts);
        assert_eq!(vdim.misses, 0);
        assert_eq!(vdim.offsets.len(), views.len() * 12 * 10);
        for j in 0..10 {
            for i in 0..12 {
                let r = vdim.reference[j * 12 + i];
                if samples == SubTexel::Stratified(2) {
                    // the mean of the stratified sub-texel points is the texel centre
                    assert!((f64::from(r[0]) - (i as f64 + 0.5) / 12.0).abs() < 1e-6);
                    assert!((f64::from(r[1]) - (j as f64 + 0.5) / 10.0).abs() < 1e-6);
                }
                for (v, dir) in views.iter().enumerate() {
                    let t = dir.theta.to_radians().tan() * h;
                    let (s, c) = dir.phi.to_radians().sin_cos();
                    let want = DVec2::new(t * c, t * s);
                    let got = vdim.offset(v, i, j);
                    assert!(
                        (f64::from(got[0]) - want.x).abs() < 1e-6
                            && (f64::from(got[1]) - want.y).abs() < 1e-6,
                        "view {dir:?} texel ({i},{j}): {got:?} vs {want}"
                    );
                }
            }
        }
    }
}

#[test]
fn reference_plane_height_shifts_the_parallax() {
    let h = 0.06;
    let tracer = HeightfieldTracer::new(Heightfield::flat(8, 8, h));
    let views = [Direction::new(40.0, 30.0), Direction::new(70.0, 250.0)];
    for r in [0.0, 0.02, h] {
        let opts = VdimOptions {
            reference_z: r,
            ..VdimOptions::new(6, 6)
        };
        let vdim = build_vdim(&tracer, &views, &opts);
        for (v, dir) in views.iter().enumerate() {
            let t = dir.theta.to_radians().tan() * (h - r);
            let (s, c) = dir.phi.to_radians().sin_cos();
            let got = vdim.offset(v, 2, 3);
            assert!(
                (f64::from(got[0]) - t * c).abs() < 1e-6
                    && (f64::from(got[1]) - t * s).abs() < 1e-6
            );
        }
    }
}

#[test]
fn zenith_offsets_vanish_and_offsets_follow_the_view() {
    let hf = Heightfield::random_sines(32, 32, 6, 3, 0.08, 21);
    let (_, zmax) = hf.min_max();
    let tracer = HeightfieldTracer::new(hf);
    let views: Vec<Direction> = [
        (0.0, 0.0),
        (30.0, 0.0),
        (45.0, 100.0),
        (60.0, 225.0),
        (75.0, 300.0),
    ]
    .into_iter()
    .map(|(t, p)| Direction::new(t, p))
    .collect();
    let opts = VdimOptions {
        samples: SubTexel::Jittered { k: 2, seed: 1 },
        ..VdimOptions::new(24, 24)
    };
    let vdim = build_vdim(&tracer, &views, &opts);
    let n = 24 * 24;
    assert!(
        vdim.offsets[..n].iter().all(|o| *o == [0.0, 0.0]),
        "zenith view gives Δ = 0"
    );
    // the zenith VDIM equals R
    let (zen, _) = vdim_map(&tracer, Direction::new(0.0, 0.0), &opts);
    for (a, b) in zen.iter().zip(&vdim.reference) {
        assert!((a.x as f32 - b[0]).abs() < 1e-7 && (a.y as f32 - b[1]).abs() < 1e-7);
    }
    // identity parameterization: every hit moves by z·tanθ along the projected view direction, so
    // Δ is parallel to it with |Δ| / tanθ a height of the surface
    for (v, dir) in views.iter().enumerate().skip(1) {
        let (s, c) = dir.phi.to_radians().sin_cos();
        let tan = dir.theta.to_radians().tan();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for k in 0..n {
            let o = vdim.offsets[v * n + k];
            let (dx, dy) = (f64::from(o[0]), f64::from(o[1]));
            let along = dx * c + dy * s;
            let across = -dx * s + dy * c;
            assert!(
                across.abs() < 1e-6,
                "view {dir:?}: Δ = {o:?} not along the view"
            );
            assert!(
                along >= -1e-6 && along / tan <= zmax + 1e-6,
                "view {dir:?}: {along}"
            );
            lo = lo.min(along / tan);
            hi = hi.max(along / tan);
        }
        assert!(
            hi - lo > 0.02,
            "parallax varies over the texels: {lo}..{hi}"
        );
    }
}

#[test]
fn interpolation_rule_on_a_hand_made_grid() {
    let spec = VdimGridSpec {
        n_theta: 3,
        n_phi: 4,
        theta_max_deg: 80.0,
    };
    // one texel; d = a + b/10, δ = (cos φ_b, sin φ_b) except at (2, 3) where δ = (0, -1)
    let mut data = Vec::new();
    for a in 0..3 {
        for b in 0..4 {
            let d = if a == 0 {
                0.0
            } else {
                a as f32 + b as f32 / 10.0
            };
            let phi = (b as f32 * 90.0).to_radians();
            let (s, c) = phi.sin_cos();
            data.push(if (a, b) == (2, 3) {
                [d, 0.0, -1.0]
            } else {
                [d, c, s]
            });
        }
    }
    let g = VdimGrid {
        spec,
        width: 1,
        height: 1,
        reference: vec![[0.9, 0.1]],
        data,
    };
    let close = |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).abs() < 1e-5 && (a[1] - b[1]).abs() < 1e-5;
    // nodes
    assert!(close(g.offset(0, 0, 40.0, 90.0), [0.0, 1.1]));
    assert!(close(g.offset(0, 0, 80.0, 270.0), [0.0, -2.3]));
    // θ clamped
    assert!(close(g.offset(0, 0, 89.0, 270.0), [0.0, -2.3]));
    assert!(close(g.offset(0, 0, -5.0, 10.0), [0.0, 0.0]));
    // halfway in θ and φ between (1,0) and (2,1): d = bilinear = (1 + 1.1 + 2 + 2.1)/4,
    // δ = normalize((1,0)+(0,1)) direction 45°
    let o = g.offset(0, 0, 60.0, 45.0);
    let d = (1.0 + 1.1 + 2.0 + 2.1) / 4.0;
    let h = std::f32::consts::FRAC_1_SQRT_2;
    assert!(close(o, [d * h, d * h]), "{o:?}");
    // φ wraps: between b = 3 (270°) and b = 0 (360°)
    let o = g.offset(0, 0, 40.0, 315.0);
    let d = (1.3 + 1.0) / 2.0;
    assert!(close(o, [d * h, -d * h]), "{o:?}");
    let o2 = g.offset(0, 0, 40.0, -45.0);
    assert!(close(o, o2));
    // between the pole row (d = 0) and ring 1, between φ = 90° and 180°
    let o = g.offset(0, 0, 20.0, 135.0);
    let d = 0.5 * (1.1 + 1.2) / 2.0;
    assert!(close(o, [-d * h, d * h]), "{o:?}");
    // lookup adds R and wraps
    let l = g.lookup(0, 0, 40.0, 0.0);
    assert!((l[0] - 0.9).abs() < 1e-6 && (l[1] - 0.1).abs() < 1e-6);
    let l = g.lookup(0, 0, 80.0, 0.0);
    assert!(
        (l[0] - 0.9).abs() < 1e-5 && (l[1] - 0.1).abs() < 1e-5,
        "2.0 + 0.9 wraps to 0.9: {l:?}"
    );
}

#[test]
fn degenerate_delta_falls_back_to_the_view_azimuth() {
    let spec = VdimGridSpec {
        n_theta: 2,
        n_phi: 2,
        theta_max_deg: 60.0,
    };
    // at a = 1 the two azimuths have opposite δ; halfway they cancel
    let data = vec![
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.5, 0.0, 1.0],
        [0.5, 0.0, -1.0],
    ];
    let g = VdimGrid {
        spec,
        width: 1,
        height: 1,
        reference: vec![[0.0, 0.0]],
        data,
    };
    let o = g.offset(0, 0, 60.0, 90.0);
    let (s, c) = 90f32.to_radians().sin_cos();
    assert!(
        (o[0] - 0.5 * c).abs() < 1e-6 && (o[1] - 0.5 * s).abs() < 1e-6,
        "{o:?}"
    );
}

#[test]
fn grid_matches_ray_casting_at_nodes_and_approximates_between() {
    let hf = Heightfield::random_sines(32, 32, 5, 2, 0.06, 4);
    let tracer = HeightfieldTracer::new(hf);
    let spec = VdimGridSpec::new(16, 16);
    let opts = VdimOptions::new(16, 16);
    let grid = build_vdim_grid(&tracer, spec, &opts);
    assert_eq!(grid.data.len(), 16 * 16 * 16 * 16);
    for a in 0..16 {
        for b in 0..16 {
            let s = grid.sample(a, b, 3, 5);
            assert!(s[0] >= 0.0 && ((s[1].hypot(s[2])) - 1.0).abs() < 1e-5);
        }
    }
    // at a node, the rule returns the stored Δ; between nodes it is close to direct ray casting
    let mut worst: f64 = 0.0;
    let mut rng = fbtf_meso::SplitMix64(8);
    for _ in 0..12 {
        let dir = Direction::new(rng.range(0.0, 75.0), rng.range(0.0, 360.0));
        let direct = build_vdim(&tracer, &[dir], &opts);
        for j in 0..16 {
            for i in 0..16 {
                let want = direct.offset(0, i, j);
                let got = grid.offset(i, j, dir.theta as f32, dir.phi as f32);
                let e = f64::from(want[0] - got[0]).hypot(f64::from(want[1] - got[1]));
                worst = worst.max(e);
            }
        }
    }
    // a 16×16 grid reproduces parallax to a fraction of the ≈0.2-unit offsets (a few texels of 256)
    eprintln!("worst interpolation error {worst}");
    assert!(worst < 0.015, "worst interpolation error {worst}");
    let node = build_vdim(
        &tracer,
        &[Direction::new(spec.theta(5), spec.phi(7))],
        &opts,
    );
    let o = grid.offset(2, 9, spec.theta(5) as f32, spec.phi(7) as f32);
    let w = node.offset(0, 2, 9);
    assert!((o[0] - w[0]).abs() < 1e-6 && (o[1] - w[1]).abs() < 1e-6);
}

#[test]
fn offsets_are_unwrapped_displacements_beyond_half_a_tile() {
    // h·tanθ = 0.1·tan 80° ≈ 0.567 > ½: a reduced offset would wrap to ≈ −0.433.
    let h = 0.1;
    let hf = Heightfield::flat(8, 8, h);
    let mvc = hf.mvc_uvs(&fbtf_meso::MvcOptions::default()).unwrap();
    let views = [Direction::new(80.0, 30.0), Direction::new(80.0, 200.0)];
    let opts = VdimOptions::new(6, 6);
    let per_vertex = HeightfieldTracer::with_flat_map(hf.clone(), FlatMap::PerVertex(mvc.uvs));
    let mesh = MeshTracer::new(hf.to_mesh(), None);
    for vdim in [
        build_vdim(&HeightfieldTracer::new(hf.clone()), &views, &opts),
        build_vdim(&per_vertex, &views, &opts),
        build_vdim(&mesh, &views, &opts),
    ] {
        for (v, dir) in views.iter().enumerate() {
            let t = dir.theta.to_radians().tan() * h;
            let (s, c) = dir.phi.to_radians().sin_cos();
            for j in 0..6 {
                for i in 0..6 {
                    let got = vdim.offset(v, i, j);
                    assert!(
                        (f64::from(got[0]) - t * c).abs() < 1e-5
                            && (f64::from(got[1]) - t * s).abs() < 1e-5,
                        "view {dir:?} texel ({i},{j}): {got:?}"
                    );
                    let r = vdim.reference[j * 6 + i];
                    assert!((0.0..1.0).contains(&r[0]) && (0.0..1.0).contains(&r[1]));
                }
            }
        }
    }
}
