//! The classic ABRDF of a reference texel (`Reader::read_classic_abrdf_linear`) agrees value for
//! value with the classic images rebuilt through the VDIM (`ClassicView::rebuild`, eq. 5.1).

use fbtf::{Reader, SampleEncoding};
use fbtf_testkit::synthetic::{SyntheticOptions, synthetic};

#[test]
fn classic_abrdf_equals_the_rebuilt_images_texel_for_texel() {
    for encoding in [SampleEncoding::U8Srgb, SampleEncoding::F16Linear] {
        let o = SyntheticOptions {
            encoding,
            ..SyntheticOptions::default()
        };
        let r = Reader::from_bytes(synthetic(&o).unwrap()).unwrap();
        let s = r.reflectance_shape(0).unwrap();
        let (nv, nl, c) = (s[0] as usize, s[1] as usize, s[4] as usize);
        let n = o.size as usize;
        let views: Vec<_> = (0..nv)
            .map(|v| r.classic_view(v as u64, 0).unwrap())
            .collect();
        let images: Vec<Vec<Vec<f32>>> = (0..nv)
            .map(|v| {
                (0..nl)
                    .map(|l| views[v].rebuild(&r.read_image_linear(v as u64, l as u64, 0).unwrap()))
                    .collect()
            })
            .collect();
        // every texel of the border (where the 2 x 2 cells wrap) and a few inside
        let texels = (0..n)
            .flat_map(|k| [(k, 0), (0, k), (k, n - 1), (n - 1, k)])
            .chain([(3, 5), (7, 7), (11, 2)]);
        for (i, j) in texels {
            let a = r.read_classic_abrdf_linear(i as u64, j as u64, 0).unwrap();
            assert_eq!(a.len(), nv * nl * c);
            for v in 0..nv {
                for l in 0..nl {
                    let img = &images[v][l];
                    let want = &img[(j * n + i) * c..(j * n + i + 1) * c];
                    let got = &a[(v * nl + l) * c..(v * nl + l + 1) * c];
                    assert_eq!(
                        got, want,
                        "{encoding:?} texel ({i}, {j}) view {v} light {l}"
                    );
                }
            }
        }
        let e = r.read_classic_abrdf_linear(n as u64, 0, 0).unwrap_err();
        assert!(e.to_string().contains("outside"), "{e}");
    }
    // without a VDIM there is no classic ABRDF
    let o = SyntheticOptions {
        vdim: false,
        grid: None,
        ..SyntheticOptions::default()
    };
    let r = Reader::from_bytes(synthetic(&o).unwrap()).unwrap();
    assert!(r.read_classic_abrdf_linear(0, 0, 0).is_err());
}
