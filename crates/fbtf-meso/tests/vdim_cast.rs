//! `build_vdim` on a heightfield against the normative cast of `fbtf::vdim_cast` (spec §9.3):
//! the same surface, rays and flat map, so the offsets agree once rounded onto the grid.

use fbtf::vdim_cast::{CastGrid, CastSurface, cast_map, cast_offsets, round_to_grid};
use fbtf_meso::{
    FlatMap, Heightfield, HeightfieldTracer, MvcOptions, SubTexel, VdimOptions, build_vdim,
};

/// A heightfield whose heights and flat coordinates are `f32` numbers, as a file stores them.
fn stored_surface(w: usize, h: usize, amp: f64) -> (Heightfield, Vec<[f32; 2]>) {
    let hf = Heightfield::random_sines(w, h, 6, 4, amp, 11);
    let hf = Heightfield::new(
        w,
        h,
        hf.heights().iter().map(|&z| f64::from(z as f32)).collect(),
    );
    let uv = hf
        .mvc_uvs(&MvcOptions::default())
        .expect("a heightfield mesh parameterizes")
        .uvs
        .iter()
        .map(|p| [p.x as f32, p.y as f32])
        .collect();
    (hf, uv)
}

/// `build_vdim`'s offsets against the normative cast of `surface` on the same 24 × 18 grid with
/// `k` rays per axis: equal once rounded onto the grid, except at a rounding tie (one grid step,
/// crossed by the `f32` of the meso offset), for at most 1 in 10 000 components; the relief
/// moves most offsets.
fn assert_cast_agrees(
    what: &str,
    surface: &CastSurface,
    tracer: &impl fbtf_meso::Mesostructure,
    views: &[fbtf::Direction],
    k: u32,
) {
    let opts = VdimOptions {
        samples: SubTexel::Stratified(k),
        ..VdimOptions::new(24, 18)
    };
    let vdim = build_vdim(tracer, views, &opts);
    assert_eq!(vdim.misses, 0, "{what}: the surface covers the plane");
    let grid = CastGrid {
        width: 24,
        height: 18,
        rays: k,
        reference_z: 0.0,
        steps: [16.0 * 24.0, 16.0 * 18.0],
    };
    let zenith = cast_map(surface, fbtf::Direction::new(0.0, 0.0), &grid).unwrap();
    let (mut differ, mut total, mut nonzero) = (0usize, 0usize, 0usize);
    for (v, dir) in views.iter().enumerate() {
        let cast = cast_offsets(surface, *dir, &zenith, &grid).unwrap();
        let n = 24 * 18;
        for (q, c) in cast.iter().enumerate() {
            let m = f64::from(vdim.offsets[v * n + q / 2][q % 2]);
            let want = round_to_grid(m, grid.steps[q % 2]) as f32;
            total += 1;
            nonzero += usize::from(*c != 0.0);
            if *c != want {
                differ += 1;
                assert!(
                    (f64::from(*c) - f64::from(want)).abs() * grid.steps[q % 2] <= 1.0 + 1e-9,
                    "{what}, {k}² rays, view {dir:?}, component {q}: cast {c} against {want} \
                     (meso {m})"
                );
            }
        }
    }
    assert!(nonzero > total / 2, "{what}: the relief moves most offsets");
    assert!(
        differ * 10_000 <= total,
        "{what}, {k}² rays: {differ} of {total} components differ"
    );
}

#[test]
fn build_vdim_agrees_with_the_normative_cast_on_the_grid() {
    let views = fbtf::preset_directions("ubo2003-81").expect("the Bonn preset");
    let (w, h) = (20, 16);
    let (hf, uv) = stored_surface(w, h, 0.15);
    let file_hf = fbtf::layers::Heightfield {
        width: w,
        height: h,
        values: hf.heights().iter().map(|&z| z as f32).collect(),
    };
    for flat in [false, true] {
        let uv_in = flat.then_some(uv.as_slice());
        let tracer = if flat {
            HeightfieldTracer::with_flat_map(
                hf.clone(),
                FlatMap::PerVertex(
                    uv.iter()
                        .map(|p| glam::DVec2::new(f64::from(p[0]), f64::from(p[1])))
                        .collect(),
                ),
            )
        } else {
            HeightfieldTracer::new(hf.clone())
        };
        let surface = CastSurface::new(&file_hf, uv_in).expect("a valid heightfield");
        for k in [1u32, 2] {
            assert_cast_agrees(&format!("flat map {flat}"), &surface, &tracer, &views, k);
        }
    }
}

/// A sheared sheet that folds over, with its mean value parameterization, as `f32` (as a file
/// stores them).
fn stored_folded_mesh(n: usize) -> (fbtf_meso::TileMesh, Vec<[f32; 2]>) {
    let mesh = fbtf_meso::TileMesh::sheared_heightfield(n, n, 2.5, |x, y| {
        0.08 * (1.0
            + (std::f64::consts::TAU * x).sin()
            + 0.4 * (std::f64::consts::TAU * (x + 2.0 * y)).cos())
    });
    let mesh = fbtf_meso::TileMesh {
        positions: mesh
            .positions
            .iter()
            .map(|p| glam::DVec3::new(p.x as f32 as f64, p.y as f32 as f64, p.z as f32 as f64))
            .collect(),
        ..mesh
    };
    let uv: Vec<[f32; 2]> = fbtf_meso::mvc_parameterize(&mesh, &MvcOptions::default())
        .expect("a tile mesh parameterizes")
        .uvs
        .iter()
        .map(|p| [p.x as f32, p.y as f32])
        .collect();
    (mesh, uv)
}

#[test]
fn build_vdim_on_a_folded_mesh_agrees_with_the_normative_mesh_cast() {
    let views = fbtf::preset_directions("ubo2003-81").expect("the Bonn preset");
    let (mesh, uv) = stored_folded_mesh(20);
    let file_mesh = fbtf::layers::Mesh {
        positions: mesh
            .positions
            .iter()
            .map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect(),
        uv: uv.clone(),
        triangles: mesh.triangles.clone(),
    };
    let uv64: Vec<glam::DVec2> = uv
        .iter()
        .map(|p| glam::DVec2::new(f64::from(p[0]), f64::from(p[1])))
        .collect();
    let tracer = fbtf_meso::MeshTracer::new(mesh, Some(uv64));
    let surface = CastSurface::mesh(&file_mesh, true).expect("a valid mesh");
    for k in [1u32, 2] {
        assert_cast_agrees("folded mesh", &surface, &tracer, &views, k);
    }
}
