//! Ray casting checked against brute force on random rays, including grazing rays that cross many
//! periods.

use fbtf_meso::{
    Direction, DirectionVec, Heightfield, HeightfieldTracer, MeshTracer, Mesostructure, Ray,
    SplitMix64, TileMesh, wrap01,
};
use glam::DVec3;

/// Möller–Trumbore on the full line; returns t.
fn tri_t(o: DVec3, d: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Option<f64> {
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-300 {
        return None;
    }
    let s = o - a;
    let u = s.dot(p) / det;
    let q = s.cross(e1);
    let v = d.dot(q) / det;
    let eps = 1e-12;
    (u >= -eps && v >= -eps && u + v <= 1.0 + eps).then(|| e2.dot(q) / det)
}

/// The two triangles of heightfield cell `(ci, cj)` (unwrapped), in world coordinates.
fn cell_tris(hf: &Heightfield, ci: i64, cj: i64) -> [[DVec3; 3]; 2] {
    let (w, h) = (hf.width() as f64, hf.height() as f64);
    let v = |i: i64, j: i64| DVec3::new((i as f64 + 0.5) / w, (j as f64 + 0.5) / h, hf.get(i, j));
    let (a, b, c, d) = (v(ci, cj), v(ci + 1, cj), v(ci + 1, cj + 1), v(ci, cj + 1));
    [[a, b, c], [a, c, d]]
}

/// Exact brute force: march along the ray in steps of a quarter cell and test every triangle of
/// the 3×3 cells around each step.
fn brute_hf(hf: &Heightfield, ray: &Ray, t_min: f64, t_max: f64) -> Option<(f64, u32)> {
    let (zlo, zhi) = hf.min_max();
    let (o, d) = (ray.origin, ray.dir);
    let (mut a, mut b) = if d.z == 0.0 {
        (t_min, t_max)
    } else {
        let (ta, tb) = ((zlo - o.z) / d.z, (zhi - o.z) / d.z);
        (ta.min(tb).max(t_min), ta.max(tb).min(t_max))
    };
    if a > b {
        return None;
    }
    a -= 1e-9;
    b += 1e-9;
    let (w, h) = (hf.width() as f64, hf.height() as f64);
    let gd = (d.x * w).abs().max((d.y * h).abs());
    let n = if gd == 0.0 {
        1
    } else {
        ((b - a) * gd / 0.25).ceil() as usize + 1
    };
    let mut best: Option<(f64, u32)> = None;
    let mut seen = std::collections::HashSet::new();
    for k in 0..=n {
        let t = a + (b - a) * k as f64 / n as f64;
        let p = ray.at(t);
        let gi = (p.x * w - 0.5).floor() as i64;
        let gj = (p.y * h - 0.5).floor() as i64;
        for cj in gj - 1..=gj + 1 {
            for ci in gi - 1..=gi + 1 {
                if !seen.insert((ci, cj)) {
                    continue;
                }
                for (kk, [ta, tb, tc]) in cell_tris(hf, ci, cj).into_iter().enumerate() {
                    if let Some(th) = tri_t(o, d, ta, tb, tc)
                        && th >= t_min
                        && th <= t_max
                        && best.is_none_or(|bb| th < bb.0)
                    {
                        let ii = ci.rem_euclid(hf.width() as i64) as u32;
                        let jj = cj.rem_euclid(hf.height() as i64) as u32;
                        best = Some((th, 2 * (jj * hf.width() as u32 + ii) + kk as u32));
                    }
                }
            }
        }
    }
    best
}

/// Exact brute force for a tile mesh: every triangle of every copy the ray's segment can reach.
fn brute_mesh(mesh: &TileMesh, ray: &Ray, t_min: f64, t_max: f64) -> Option<(f64, u32)> {
    let (lo, hi) = mesh.bounds();
    let (o, d) = (ray.origin, ray.dir);
    let (a, b) = if d.z == 0.0 {
        (t_min, t_max)
    } else {
        let (ta, tb) = ((lo.z - o.z) / d.z, (hi.z - o.z) / d.z);
        (ta.min(tb).max(t_min), ta.max(tb).min(t_max))
    };
    if a > b {
        return None;
    }
    let (pa, pb) = (ray.at(a), ray.at(b));
    let kx0 = (pa.x.min(pb.x) - hi.x).floor() as i64 - 1;
    let kx1 = (pa.x.max(pb.x) - lo.x).ceil() as i64 + 1;
    let ky0 = (pa.y.min(pb.y) - hi.y).floor() as i64 - 1;
    let ky1 = (pa.y.max(pb.y) - lo.y).ceil() as i64 + 1;
    let mut best: Option<(f64, u32)> = None;
    for f in 0..mesh.triangles.len() {
        let [ta, tb, tc] = mesh.triangle(f);
        for ky in ky0..=ky1 {
            for kx in kx0..=kx1 {
                let s = DVec3::new(kx as f64, ky as f64, 0.0);
                if let Some(th) = tri_t(o, d, ta + s, tb + s, tc + s)
                    && th >= t_min
                    && th <= t_max
                    && best.is_none_or(|bb| th < bb.0)
                {
                    best = Some((th, f as u32));
                }
            }
        }
    }
    best
}

fn random_ray(rng: &mut SplitMix64, kind: usize) -> (Ray, f64, f64) {
    match kind {
        // viewer rays from above, any θ up to 89°
        0 => {
            let dir = Direction::new(rng.range(0.0, 89.0), rng.range(0.0, 360.0)).to_dvec3();
            (
                Ray::from_viewer(rng.range(-2.0, 3.0), rng.range(-2.0, 3.0), dir, 0.12),
                0.0,
                f64::INFINITY,
            )
        }
        // grazing rays crossing many periods
        1 => {
            let dir = Direction::new(rng.range(86.0, 89.8), rng.range(0.0, 360.0)).to_dvec3();
            (
                Ray::from_viewer(rng.range(0.0, 1.0), rng.range(0.0, 1.0), dir, 0.11),
                0.0,
                f64::INFINITY,
            )
        }
        // arbitrary rays, also upward and from below the surface, with a finite range
        _ => {
            let z = rng.range(-1.0, 1.0);
            let a = rng.range(0.0, std::f64::consts::TAU);
            let r = (1.0 - z * z).sqrt();
            let dir = DVec3::new(r * a.cos(), r * a.sin(), z) * rng.range(0.5, 2.0);
            let o = DVec3::new(
                rng.range(-1.0, 2.0),
                rng.range(-1.0, 2.0),
                rng.range(-0.02, 0.14),
            );
            (Ray::new(o, dir), rng.range(0.0, 0.1), rng.range(0.1, 3.0))
        }
    }
}

fn test_heightfield() -> Heightfield {
    // non-power-of-two size, steep and smooth features
    let base = Heightfield::random_sines(24, 20, 8, 4, 0.1, 11);
    Heightfield::from_fn(24, 20, |x, y| {
        let b = if wrap01(x - 0.3).min(wrap01(0.3 - x)) < 0.05 && wrap01(y) < 0.5 {
            0.04
        } else {
            0.0
        };
        0.6 * base.height_at(x, y) + b
    })
}

#[test]
fn heightfield_matches_brute_force() {
    let hf = test_heightfield();
    let tracer = HeightfieldTracer::new(hf.clone());
    let mesh = hf.to_mesh();
    let mut rng = SplitMix64(42);
    let mut hits = 0;
    for n in 0..900 {
        let kind = if n < 100 { 1 } else { n % 3 };
        let (ray, t0, t1) = random_ray(&mut rng, kind);
        let got = tracer.intersect(&ray, t0, t1);
        let want = brute_hf(&hf, &ray, t0, t1);
        match (got, want) {
            (None, None) => {}
            (Some(g), Some((t, face))) => {
                hits += 1;
                let tol = 1e-9 * t.abs().max(1.0);
                assert!((g.t - t).abs() < tol, "ray {n} {ray:?}: t {} vs {t}", g.t);
                if g.face == face {
                    assert!((g.normal - mesh.face_normal(face as usize)).length() < 1e-9);
                }
                let p = g.position;
                assert!(
                    (hf.height_at(p.x, p.y) - p.z).abs() < 1e-9,
                    "hit on the surface"
                );
                assert!((g.uv.x - wrap01(p.x)).abs() < 1e-9 && (g.uv.y - wrap01(p.y)).abs() < 1e-9);
                assert!(g.normal.z > 0.0 && (g.normal.length() - 1.0).abs() < 1e-12);
            }
            (g, w) => panic!("ray {n} {ray:?}: tracer {g:?}, brute force {w:?}"),
        }
    }
    assert!(hits > 600, "most rays hit ({hits})");
}

#[test]
fn viewer_rays_always_hit_and_grazing_rays_travel_far() {
    let hf = test_heightfield();
    let tracer = HeightfieldTracer::new(hf);
    let mut rng = SplitMix64(5);
    let mut far = 0;
    for _ in 0..2000 {
        let dir = Direction::new(rng.range(0.0, 89.9), rng.range(0.0, 360.0)).to_dvec3();
        let ray = Ray::from_viewer(rng.next_f64(), rng.next_f64(), dir, 0.2);
        let h = tracer
            .intersect(&ray, 0.0, f64::INFINITY)
            .expect("a heightfield covers the plane");
        if (h.position.truncate() - ray.origin.truncate()).length() > 3.0 {
            far += 1;
        }
    }
    assert!(far > 0, "some grazing rays crossed several periods");
}

#[test]
fn heightfield_and_its_mesh_agree() {
    let hf = test_heightfield();
    let ht = HeightfieldTracer::new(hf.clone());
    let mt = MeshTracer::new(hf.to_mesh(), None);
    let mut rng = SplitMix64(9);
    for n in 0..3000 {
        let (ray, t0, t1) = random_ray(&mut rng, n % 3);
        let a = ht.intersect(&ray, t0, t1);
        let b = mt.intersect(&ray, t0, t1);
        match (a, b) {
            (None, None) => {}
            (Some(a), Some(b)) => {
                assert!(
                    (a.t - b.t).abs() < 1e-9 * a.t.abs().max(1.0),
                    "ray {n}: {a:?} {b:?}"
                );
                assert!(
                    (a.uv - b.uv).abs().max_element() < 1e-9
                        || (a.uv - b.uv).abs().max_element() > 0.999
                );
                if a.face == b.face {
                    assert!((a.normal - b.normal).length() < 1e-9);
                }
            }
            (a, b) => panic!("ray {n} {ray:?}: heightfield {a:?}, mesh {b:?}"),
        }
    }
}

fn folded_mesh() -> TileMesh {
    // a ridge along y, steep enough that the shear folds it over
    TileMesh::sheared_heightfield(40, 12, 1.5, |x, y| {
        let r = wrap01(x - 0.5).min(wrap01(0.5 - x));
        0.02 + 0.08 * (-(r / 0.06).powi(2)).exp() * (1.0 + 0.3 * (std::f64::consts::TAU * y).sin())
    })
}

#[test]
fn folded_mesh_really_folds() {
    let mesh = folded_mesh();
    // some vertical line crosses the sheet three times
    let mut max_crossings = 0;
    for k in 0..200 {
        let x = k as f64 / 200.0;
        let o = DVec3::new(x, 0.3, 1.0);
        let mut n = 0;
        for f in 0..mesh.triangles.len() {
            let [a, b, c] = mesh.triangle(f);
            for s in [-2.0, -1.0, 0.0, 1.0] {
                let sh = DVec3::new(s, 0.0, 0.0);
                if tri_t(o, -DVec3::Z, a + sh, b + sh, c + sh).is_some_and(|t| t > 0.0) {
                    n += 1;
                }
            }
        }
        max_crossings = max_crossings.max(n);
    }
    assert!(max_crossings >= 3, "{max_crossings}");
}

#[test]
fn mesh_matches_brute_force() {
    let mut shifted = folded_mesh();
    for p in &mut shifted.positions {
        *p += DVec3::new(-0.37, 2.71, 0.0);
    }
    for mesh in [folded_mesh(), shifted] {
        check_mesh(&mesh);
    }
}

fn check_mesh(mesh: &TileMesh) {
    let tracer = MeshTracer::new(mesh.clone(), None);
    let mut rng = SplitMix64(77);
    let mut hits = 0;
    for n in 0..400 {
        let kind = if n < 60 { 1 } else { n % 3 };
        let (ray, t0, t1) = random_ray(&mut rng, kind);
        let got = tracer.intersect(&ray, t0, t1);
        let want = brute_mesh(mesh, &ray, t0, t1);
        match (got, want) {
            (None, None) => {}
            (Some(g), Some((t, face))) => {
                hits += 1;
                assert!(
                    (g.t - t).abs() < 1e-9 * t.abs().max(1.0),
                    "ray {n}: {} vs {t}",
                    g.t
                );
                if g.face == face {
                    assert!((g.normal - mesh.face_normal(face as usize)).length() < 1e-12);
                }
            }
            (g, w) => panic!("ray {n} {ray:?}: tracer {g:?}, brute force {w:?}"),
        }
    }
    assert!(hits > 250, "{hits}");
}

mod prop {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

        /// Any ray, heightfield tracer against brute force.
        #[test]
        fn heightfield_rays(
            ox in -3.0f64..3.0, oy in -3.0f64..3.0, oz in -0.05f64..0.2,
            theta in 0.0f64..180.0, phi in 0.0f64..360.0, t_max in 0.01f64..40.0,
        ) {
            let hf = Heightfield::random_sines(12, 9, 5, 3, 0.1, 3);
            let tracer = HeightfieldTracer::new(hf.clone());
            let (st, ct) = theta.to_radians().sin_cos();
            let (sp, cp) = phi.to_radians().sin_cos();
            let ray = Ray::new(DVec3::new(ox, oy, oz), DVec3::new(st * cp, st * sp, ct));
            let got = tracer.intersect(&ray, 0.0, t_max).map(|h| h.t);
            let want = brute_hf(&hf, &ray, 0.0, t_max).map(|h| h.0);
            match (got, want) {
                (Some(a), Some(b)) => prop_assert!((a - b).abs() < 1e-9 * b.max(1.0), "{a} vs {b}"),
                (a, b) => prop_assert_eq!(a, b),
            }
        }

        /// Wrapping helpers land in their ranges and keep the value modulo 1.
        #[test]
        fn wrapping(x in -1e6f64..1e6) {
            let a = wrap01(x);
            prop_assert!((0.0..1.0).contains(&a));
            let b = fbtf_meso::wrap_half(x);
            prop_assert!(b > -0.5 && b <= 0.5);
            let k = (x - b).round();
            prop_assert!((x - b - k).abs() < 1e-6);
        }
    }
}

#[test]
fn any_hit_occlusion_agrees_with_nearest_hit() {
    let hf = Heightfield::random_sines(32, 32, 6, 3, 0.1, 5);
    let ht = HeightfieldTracer::new(hf.clone());
    let folded = TileMesh::sheared_heightfield(24, 24, 1.5, |x, y| {
        0.03 + 0.06 * (std::f64::consts::TAU * x).sin().max(0.0) * (1.0 + 0.3 * y.sin())
    });
    let mt = MeshTracer::new(folded, None);
    let mut rng = SplitMix64(11);
    let (mut blocked, mut total) = (0, 0);
    for _ in 0..2000 {
        let v = Direction::new(rng.range(0.0, 80.0), rng.range(0.0, 360.0)).to_dvec3();
        let l = Direction::new(rng.range(0.0, 89.0), rng.range(0.0, 360.0)).to_dvec3();
        let prim = Ray::from_viewer(rng.next_f64(), rng.next_f64(), v, 0.2);
        type Query<'a> = &'a dyn Fn(&Ray) -> (bool, bool);
        let tracers: [Query; 2] = [
            &|r| {
                (
                    ht.occluded(r, 1e-7, f64::INFINITY),
                    ht.intersect(r, 1e-7, f64::INFINITY).is_some(),
                )
            },
            &|r| {
                (
                    mt.occluded(r, 1e-7, f64::INFINITY),
                    mt.intersect(r, 1e-7, f64::INFINITY).is_some(),
                )
            },
        ];
        for (k, tr) in tracers.iter().enumerate() {
            let hit = if k == 0 {
                ht.intersect(&prim, 0.0, f64::INFINITY)
            } else {
                mt.intersect(&prim, 0.0, f64::INFINITY)
            };
            let Some(h) = hit else { continue };
            let n = if h.normal.dot(l) >= 0.0 {
                h.normal
            } else {
                -h.normal
            };
            let shadow = Ray::new(h.position + n * 1e-6, l);
            let (any, nearest) = tr(&shadow);
            assert_eq!(any, nearest, "tracer {k}, light {l}");
            total += 1;
            blocked += usize::from(any);
        }
    }
    assert!(blocked > 50 && blocked < total - 50, "{blocked} of {total}");
}

#[test]
fn rays_from_the_viewer_hit_a_flat_base_at_the_lowest_height() {
    // Studs on a base at exactly the minimum height: a hit on the base lies at the end of the
    // ray's clip to the height range, which rounding must not cut off.
    let hf = Heightfield::from_fn(64, 64, |x, y| {
        let r = (x - 0.5).hypot(y - 0.5);
        0.004 + if r < 0.2 { 0.05 } else { 0.0 }
    });
    let ht = HeightfieldTracer::new(hf.clone());
    let mt = MeshTracer::new(hf.to_mesh(), None);
    let z = ht.z_range().1 + 1e-3;
    let mut rng = SplitMix64(5);
    for view in fbtf::preset_directions("ubo2003-81").expect("the Bonn preset") {
        let v = view.to_dvec3();
        for _ in 0..200 {
            let ray = Ray::from_viewer(rng.next_f64(), rng.next_f64(), v, z);
            let a = ht.intersect(&ray, 0.0, f64::INFINITY);
            let b = mt.intersect(&ray, 0.0, f64::INFINITY);
            let (a, b) = (a.expect("heightfield miss"), b.expect("mesh miss"));
            assert!((a.t - b.t).abs() < 1e-9, "{view:?}: {} vs {}", a.t, b.t);
        }
    }
}
