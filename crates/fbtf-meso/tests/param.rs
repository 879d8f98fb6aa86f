//! Mean value parameterization and geometry images.

use fbtf_meso::{
    Direction, FlatMap, Heightfield, HeightfieldTracer, MeshTracer, Mesostructure, MvcOptions,
    NO_FACE, ParamError, Ray, SubTexel, TileMesh, VdimOptions, build_vdim, geometry_images,
    mvc_parameterize, wrap_half, wrap01,
};
use glam::{DVec2, DVec3};

fn bumpy() -> Heightfield {
    Heightfield::random_sines(24, 24, 6, 3, 0.1, 5)
}

fn folded() -> TileMesh {
    TileMesh::sheared_heightfield(48, 12, 1.5, |x, y| {
        let r = wrap01(x - 0.5).min(wrap01(0.5 - x));
        0.02 + 0.08 * (-(r / 0.06).powi(2)).exp() * (1.0 + 0.3 * (std::f64::consts::TAU * y).sin())
    })
}

fn uv_area(uvs: &[DVec2], t: [u32; 3]) -> f64 {
    let [a, b, c] = t.map(|v| uvs[v as usize]);
    0.5 * (b - a).perp_dot(c - a)
}

/// Seam vertices of opposite edges differ by exactly one period.
fn check_seams(w: usize, h: usize, uvs: &[DVec2]) {
    let v = |i: usize, j: usize| uvs[j * (w + 1) + i];
    for j in 0..=h {
        let d = v(w, j) - v(0, j);
        assert!((d - DVec2::X).length() < 1e-12, "row {j}: {d}");
    }
    for i in 0..=w {
        let d = v(i, h) - v(i, 0);
        assert!((d - DVec2::Y).length() < 1e-12, "column {i}: {d}");
    }
}

#[test]
fn flat_tile_gets_the_identity() {
    let hf = Heightfield::flat(10, 8, 0.03);
    let mesh = hf.to_mesh();
    let p = mvc_parameterize(&mesh, &MvcOptions::default()).unwrap();
    for (uv, pos) in p.uvs.iter().zip(&mesh.positions) {
        assert!((*uv - pos.truncate()).length() < 1e-9, "{uv} vs {pos}");
    }
}

/// Coefficient of variation of (flat area / surface area) over the triangles.
fn area_spread(mesh: &TileMesh, uvs: &[DVec2]) -> f64 {
    let r: Vec<f64> = (0..mesh.triangles.len())
        .map(|f| uv_area(uvs, mesh.triangles[f]) / mesh.face_area(f))
        .collect();
    let m = r.iter().sum::<f64>() / r.len() as f64;
    (r.iter().map(|x| (x - m).powi(2)).sum::<f64>() / r.len() as f64).sqrt() / m
}

#[test]
fn heightfield_mvc_is_bijective_and_tileable() {
    let hf = bumpy();
    let mesh = hf.to_mesh();
    let p = mvc_parameterize(&mesh, &MvcOptions::default()).unwrap();
    assert!(p.residual < 1e-10);
    check_seams(24, 24, &p.uvs);
    assert!(
        mesh.triangles.iter().all(|t| uv_area(&p.uvs, *t) > 0.0),
        "no flipped triangle"
    );
    let total: f64 = mesh.triangles.iter().map(|t| uv_area(&p.uvs, *t)).sum();
    assert!(
        (total - 1.0).abs() < 1e-9,
        "covers the square once: {total}"
    );
    // a different solution of the same system cannot pass: interior vertices are the weighted
    // means of their neighbours
    assert!((p.uvs[13 * 25 + 7] - mesh.positions[13 * 25 + 7].truncate()).length() > 1e-5);
}

#[test]
fn mvc_spreads_a_ridge_uniformly() {
    // a relief varying along x only: MVC follows the arc length, so flat area is proportional to
    // surface area, which the identity cannot do. (For relief varying in both x and y, MVC is
    // closer to conformal than area preserving and its area spread can exceed the identity's.)
    let hf = Heightfield::from_fn(32, 16, |x, _| {
        0.05 + 0.05 * (std::f64::consts::TAU * 3.0 * x).sin()
    });
    let mesh = hf.to_mesh();
    let p = mvc_parameterize(&mesh, &MvcOptions::default()).unwrap();
    let (ci, cm) = (
        area_spread(&mesh, &hf.identity_uvs()),
        area_spread(&mesh, &p.uvs),
    );
    assert!(cm < 1e-6 && ci > 0.05, "MVC {cm}, identity {ci}");
}

#[test]
fn folded_mesh_mvc_unfolds() {
    let mesh = folded();
    // the xy projection folds over: some triangles face down
    assert!((0..mesh.triangles.len()).any(|f| mesh.face_normal(f).z < 0.0));
    let p = mvc_parameterize(&mesh, &MvcOptions::default()).unwrap();
    check_seams(48, 12, &p.uvs);
    assert!(
        mesh.triangles.iter().all(|t| uv_area(&p.uvs, *t) > 0.0),
        "no flipped triangle"
    );
}

#[test]
fn bad_boundaries_are_reported() {
    let mut mesh = Heightfield::flat(4, 4, 0.0).to_mesh();
    mesh.corners.swap(1, 3);
    assert!(matches!(
        mvc_parameterize(&mesh, &MvcOptions::default()),
        Err(ParamError::BadBoundary(_))
    ));
    let mut mesh = Heightfield::flat(4, 4, 0.0).to_mesh();
    mesh.corners[0] = 6; // an interior vertex
    assert!(mvc_parameterize(&mesh, &MvcOptions::default()).is_err());
}

#[test]
fn identity_geometry_images_sample_the_heightfield() {
    let hf = bumpy();
    let mesh = hf.to_mesh();
    let gi = geometry_images(&mesh, &hf.identity_uvs(), 16, 16, 2);
    assert_eq!((gi.width, gi.height), (32, 32));
    for b in 0..32 {
        for a in 0..32 {
            let k = b * 32 + a;
            assert_ne!(gi.faces[k], NO_FACE);
            let (x, y) = ((a as f64 + 0.5) / 32.0, (b as f64 + 0.5) / 32.0);
            let p = gi.positions[k];
            assert!((f64::from(p[0]) - x).abs() < 1e-6 && (f64::from(p[1]) - y).abs() < 1e-6);
            assert!((f64::from(p[2]) - hf.height_at(x, y)).abs() < 1e-6);
            let g = gi.normals[k];
            let n = mesh.face_normal(gi.faces[k] as usize);
            assert!((DVec3::new(g[0].into(), g[1].into(), g[2].into()) - n).length() < 1e-6);
        }
    }
    let down = gi.downsample(2);
    assert_eq!((down.width, down.height), (16, 16));
    for b in 0..16 {
        for a in 0..16 {
            let p = down.positions[b * 16 + a];
            assert!((f64::from(p[0]) - (a as f64 + 0.5) / 16.0).abs() < 1e-6);
            assert!((f64::from(p[1]) - (b as f64 + 0.5) / 16.0).abs() < 1e-6);
        }
    }
}

#[test]
fn mvc_geometry_images_invert_the_parameterization() {
    let hf = bumpy();
    let mesh = hf.to_mesh();
    let p = mvc_parameterize(&mesh, &MvcOptions::default()).unwrap();
    let gi = geometry_images(&mesh, &p.uvs, 20, 20, 2);
    let tracer = HeightfieldTracer::with_flat_map(hf.clone(), FlatMap::PerVertex(p.uvs.clone()));
    for b in 0..40 {
        for a in 0..40 {
            let k = b * 40 + a;
            assert_ne!(gi.faces[k], NO_FACE, "texel ({a},{b}) covered");
            let pos = gi.positions[k];
            let (x, y) = (f64::from(pos[0]), f64::from(pos[1]));
            assert!(
                (f64::from(pos[2]) - hf.height_at(x, y)).abs() < 1e-5,
                "on the surface"
            );
            let ray = Ray::new(DVec3::new(x, y, 1.0), -DVec3::Z);
            let hit = tracer.intersect(&ray, 0.0, f64::INFINITY).unwrap();
            let want = DVec2::new((a as f64 + 0.5) / 40.0, (b as f64 + 0.5) / 40.0);
            let e = DVec2::new(wrap_half(hit.uv.x - want.x), wrap_half(hit.uv.y - want.y));
            assert!(e.length() < 1e-5, "texel ({a},{b}): {} vs {want}", hit.uv);
            let n = gi.normals[k];
            let fnrm = mesh.face_normal(gi.faces[k] as usize);
            assert!((DVec3::new(n[0].into(), n[1].into(), n[2].into()) - fnrm).length() < 1e-6);
        }
    }
    // the zenith VDIM R is the inverse of the geometry image within filtering error: R(i, j) looked
    // up in the (finer) geometry image gives back a point near texel (i, j)'s centre
    let opts = VdimOptions {
        samples: SubTexel::Stratified(1),
        ..VdimOptions::new(12, 12)
    };
    let vdim = build_vdim(&tracer, &[Direction::new(0.0, 0.0)], &opts);
    for j in 0..12 {
        for i in 0..12 {
            let r = vdim.reference[j * 12 + i];
            let a = (f64::from(r[0]) * 40.0).floor() as usize % 40;
            let b = (f64::from(r[1]) * 40.0).floor() as usize % 40;
            let pos = gi.positions[b * 40 + a];
            let d = DVec2::new(
                wrap_half(f64::from(pos[0]) - (i as f64 + 0.5) / 12.0),
                wrap_half(f64::from(pos[1]) - (j as f64 + 0.5) / 12.0),
            );
            // one flat texel (1/40) stretched by the map's Jacobian
            assert!(d.length() < 2.0 / 40.0, "texel ({i},{j}): {d}");
        }
    }
}

#[test]
fn folded_mesh_geometry_images_and_mesh_uvs_agree() {
    let mesh = folded();
    let p = mvc_parameterize(&mesh, &MvcOptions::default()).unwrap();
    let gi = geometry_images(&mesh, &p.uvs, 24, 24, 1);
    let tracer = MeshTracer::new(mesh.clone(), Some(p.uvs.clone()));
    for b in 0..24 {
        for a in 0..24 {
            let k = b * 24 + a;
            let f = gi.faces[k];
            assert_ne!(f, NO_FACE);
            let pos = gi.positions[k];
            let pos = DVec3::new(pos[0].into(), pos[1].into(), pos[2].into());
            let n = mesh.face_normal(f as usize);
            // approach the point along its normal, from its outer side
            let ray = Ray::new(pos + n * 1e-3, -n);
            let hit = tracer
                .intersect(&ray, 0.0, 2e-3)
                .expect("hits the sampled point");
            let want = DVec2::new((a as f64 + 0.5) / 24.0, (b as f64 + 0.5) / 24.0);
            let e = DVec2::new(wrap_half(hit.uv.x - want.x), wrap_half(hit.uv.y - want.y));
            assert!(e.length() < 1e-5, "texel ({a},{b}): {} vs {want}", hit.uv);
        }
    }
}

#[test]
fn only_a_mesh_with_overhangs_has_an_overhang_fraction() {
    // a heightfield's mesh: every triangle faces up seen from above
    let hf = bumpy();
    let flat = TileMesh::from_grid(24, 24, |x, y| DVec3::new(x, y, hf.height_at(x, y)));
    assert_eq!(flat.overhang_fraction(), 0.0);
    // the same ridge without shear does not fold; sheared, its far wall turns over
    let ridge = |x: f64, y: f64| {
        let r = wrap01(x - 0.5).min(wrap01(0.5 - x));
        0.02 + 0.08 * (-(r / 0.06).powi(2)).exp() * (1.0 + 0.3 * (std::f64::consts::TAU * y).sin())
    };
    assert_eq!(
        TileMesh::sheared_heightfield(48, 12, 0.0, ridge).overhang_fraction(),
        0.0
    );
    let f = folded().overhang_fraction();
    assert!(f > 0.01 && f < 0.5, "{f}");
    // the prevailing orientation decides, not the winding: mirrored, the fraction is the same
    let mut mirrored = folded();
    for t in &mut mirrored.triangles {
        t.swap(1, 2);
    }
    assert!((mirrored.overhang_fraction() - f).abs() < 1e-12);
}
