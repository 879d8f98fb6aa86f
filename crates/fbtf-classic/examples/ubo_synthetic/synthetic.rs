//! The synthetic Bonn-sized DFMF of the UBO benchmarks: the UBO dome (151 views × 151
//! lights), `side²` texels, `k` half-float components per channel, colour model 11
//! (`Ylog_UdivY_VdivY`, what Bonn's DFMF files use), factors uniform in `[−0.5, 0.5)` from a
//! fixed linear congruential sequence, so every run writes the same bytes.

use std::path::Path;

use fbtf::Direction;
use fbtf_classic::ubo::{ColorModel, ColorTransform};
use fbtf_classic::ubo_write::{self, DfmfChannel, UboHeader};

/// The UBO dome: 151 directions in 10 rings.
pub fn dome() -> Vec<Direction> {
    let rings = [
        (0.0, 1, 0.0),
        (11.0, 6, 15.0),
        (23.5, 12, 0.0),
        (30.0, 12, 15.0),
        (37.5, 12, 0.0),
        (45.0, 18, 0.0),
        (52.5, 18, 7.5),
        (60.0, 24, 0.0),
        (67.5, 24, 7.5),
        (75.0, 24, 0.0),
    ];
    rings
        .iter()
        .flat_map(|&(t, n, o)| {
            (0..n).map(move |k| Direction::new(t, o + 360.0 * k as f64 / n as f64))
        })
        .collect()
}

/// Writes the synthetic DFMF (`side²` texels, `k` components) to `path`.
pub fn write(
    path: &Path,
    side: usize,
    k: usize,
) -> Result<(), fbtf_classic::ubo_write::WriteError> {
    let d = dome();
    let h = UboHeader::new(&d, &d, side, side);
    let (pairs, texels) = (h.pairs(), side * side);
    let mut state = 1u32;
    let mut rnd = move || {
        state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (state >> 8) as f32 / (1u32 << 24) as f32 - 0.5
    };
    let ch: Vec<DfmfChannel> = (0..3)
        .map(|_| DfmfChannel {
            k,
            s: vec![1.0; k],
            u: (0..pairs * k).map(|_| rnd()).collect(),
            sxv: (0..texels * k).map(|_| rnd()).collect(),
        })
        .collect();
    let t = ColorTransform {
        mean: [0.0; 3],
        matrix: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
    };
    ubo_write::write_dfmf(path, &h, ColorModel::YlogUdivYVdivY, &t, &ch)
}
