//! Writes the tiny UBO2014 `.btf` files of `fixtures/ubo/` (the fuzz target's seeds and the
//! CLI tests' inputs), each under 16 KB, in btflib's writer layouts (docs/ubo2014.md):
//!
//! ```text
//! cargo run -p fbtf-classic --example ubo_fixtures -- fixtures/ubo
//! ```

use std::path::{Path, PathBuf};

use fbtf::Direction;
use fbtf_classic::ubo::{ColorModel, ColorTransform, Signature, UboBtf};
use fbtf_classic::ubo_write::{self, DfmfChannel, UboHeader};

const EYE: [f32; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

/// A smooth test value of channel `c` at light `l` of the header's pair list and texel `s`.
fn value(a: usize, s: usize, c: usize) -> f32 {
    0.1 + 0.05 * ((a * 7 + s * 3 + c * 11) % 17) as f32
}

fn dirs(list: &[(f64, f64)]) -> Vec<Direction> {
    list.iter().map(|&(t, p)| Direction::new(t, p)).collect()
}

/// View `v`'s images `[l][j][i][c]` in texel order.
fn view(h: &UboHeader, v: usize) -> Vec<f32> {
    let a0: usize = h.light_radians[..v].iter().map(Vec::len).sum();
    let (w, hh) = (h.width, h.height);
    let mut out = Vec::new();
    for l in 0..h.light_radians[v].len() {
        for j in 0..hh {
            for i in 0..w {
                let s = (hh - 1 - j) * w + i;
                for c in 0..3 {
                    out.push(value(a0 + l, s, c));
                }
            }
        }
    }
    out
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = PathBuf::from(std::env::args().nth(1).unwrap_or("fixtures/ubo".into()));
    std::fs::create_dir_all(&out)?;
    // a 3-view, 4-light corner of the UBO dome: decimal angles included
    let views = dirs(&[(0.0, 0.0), (23.5, 0.0), (37.5, 120.0)]);
    let lights = dirs(&[(0.0, 0.0), (11.0, 15.0), (23.5, 30.0), (37.5, 187.5)]);
    let mut h = UboHeader::new(&views, &lights, 4, 3);
    h.meta.measurement_setup = "fbtf fixtures".into();
    h.meta.xml = "<fixture/>".into();
    h.rotations = vec![EYE];

    // BDI, dense mask, as write_ubo_bdi.m
    ubo_write::write_bdi(&out.join("bdi.btf"), &h, &mut |v| Ok(view(&h, v)))?;

    // DFMF: rank-2 factors of the same values, model 0 (RGB)
    let ch = ubo_write::factorize(&h, 2, &mut |v| Ok(view(&h, v)))?;
    let t = ColorTransform {
        mean: [0.0; 3],
        matrix: EYE,
    };
    ubo_write::write_dfmf(&out.join("dfmf.btf"), &h, ColorModel::Rgb, &t, &ch)?;

    // DFMF with a light set per view and the Ylog_UdivY_VdivY model (log Y, U/Y, V/Y)
    let mut hp = h.clone();
    hp.light_radians[1].truncate(3);
    hp.light_radians[2].truncate(1);
    let pairs = hp.pairs();
    let texels = hp.width * hp.height;
    let ch: Vec<DfmfChannel> = (0..3)
        .map(|c| DfmfChannel {
            k: 1,
            s: vec![1.0],
            u: (0..pairs).map(|a| value(a, 0, c) - 0.3).collect(),
            sxv: (0..texels).map(|s| 1.0 + 0.01 * s as f32).collect(),
        })
        .collect();
    ubo_write::write_dfmf(
        &out.join("dfmf-per-view-lights.btf"),
        &hp,
        ColorModel::YlogUdivYVdivY,
        &t,
        &ch,
    )?;

    // FMF12 with dynamic-range reduction and a height map, as write_ubo_fmf.m
    let k = 2;
    let rows = h.pairs() * 3;
    let u: Vec<f32> = (0..rows * k).map(|i| 0.01 * (i % 13) as f32).collect();
    let sxv: Vec<f32> = (0..texels * k).map(|i| 0.02 * (i % 7) as f32).collect();
    let hm: Vec<f32> = (0..texels).map(|i| 0.125 * i as f32).collect();
    ubo_write::write_fmf(
        &out.join("fmf12.btf"),
        &h,
        1,
        Some((h.width, h.height, &hm)),
        k,
        &[1.0, 0.5],
        &u,
        &sxv,
    )?;

    // PVF (btflib reads it, has no writer): per view slot, light-field orientation
    write_pvf(&out.join("pvf.btf"), &h)?;

    for e in std::fs::read_dir(&out)? {
        let p = e?.path();
        if p.extension().is_some_and(|x| x == "btf") {
            let b = UboBtf::open(&p)?;
            let len = std::fs::metadata(&p)?.len();
            assert!(len < 16 << 10, "{} is {len} bytes", p.display());
            b.read_abrdf(0, 0)?;
            println!("{} ({len} bytes, {})", p.display(), b.info.signature.text());
        }
    }
    Ok(())
}

/// `!PVF06FCR` as `read_ubo_pvf.m` reads it: the common header, `k`, the view slot count, then
/// per view: scalar size, `k`, weights (texels), dimension (channels·lights), eigenvalues, mean,
/// components, weights.
fn write_pvf(path: &Path, h: &UboHeader) -> Result<(), Box<dyn std::error::Error>> {
    let k = 2usize;
    let texels = h.width * h.height;
    let mut b = ubo_write::header_bytes(Signature::Pvf06Fcr, h);
    b.extend((k as u32).to_le_bytes());
    b.extend((h.view_radians.len() as u32).to_le_bytes());
    for (v, ls) in h.light_radians.iter().enumerate() {
        let dim = 3 * ls.len();
        b.push(2);
        for n in [k, texels, dim] {
            b.extend((n as u32).to_le_bytes());
        }
        let mean: Vec<f32> = (0..dim).map(|i| 0.2 + 0.01 * i as f32).collect();
        let cs: Vec<f32> = (0..dim * k).map(|i| 0.03 * ((i + v) % 5) as f32).collect();
        let ws: Vec<f32> = (0..texels * k).map(|i| 0.1 * (i % 3) as f32).collect();
        b.extend(ubo_write::f16_bytes(&[2.0, 1.0]));
        b.extend(ubo_write::f16_bytes(&mean));
        b.extend(ubo_write::f16_bytes(&cs));
        b.extend(ubo_write::f16_bytes(&ws));
    }
    std::fs::write(path, b)?;
    Ok(())
}
