//! The local-PCA family: a BTF whose texels fall into clusters, each of low rank, is recovered to
//! `f16` precision (where the global family with as many components is not), undefined samples
//! take no part, and the stored bytes are those of the arrays as the container encodes them.

use fbtf::factor::FactorTransfer;
use fbtf::inspect::Inspect;
use fbtf::*;
use fbtf_compress::local_pca::{self, LocalPcaOptions};
use fbtf_compress::{Options, factorize};

fn hash01(k: u64) -> f32 {
    let mut z = k.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
}

const V: usize = 4;
const L: usize = 5;
const H: usize = 6;
const W: usize = 8;
const T: usize = H * W;

/// The cluster of texel `t`: a checkerboard of 2 × 2 texel cells.
fn cluster(t: usize) -> usize {
    ((t % W) / 2 + (t / W) / 2) % 2
}

/// View `v` hides texel `t`.
fn hidden(v: usize, t: usize) -> bool {
    v > 0 && (t * 7 + v * 3).is_multiple_of(5)
}

/// A `f32_linear` RGB Flat-BTF whose samples, in YCoCg, are of rank 1 per channel within each
/// cluster, with other angular factors in each cluster (rank 2 over all texels); undefined
/// samples hold unrelated values.
fn clustered_file() -> (Vec<u8>, Vec<f32>, Vec<u8>) {
    let mut samples = vec![0f32; V * L * T * 3];
    for ch in 0..3 {
        for vv in 0..V {
            for ll in 0..L {
                for tt in 0..T {
                    let k = cluster(tt);
                    let a = 0.2 + hash01((((ch * 97 + k) * 89 + vv) * 83 + ll) as u64);
                    let s = 0.5 + 0.5 * hash01(((ch * 71) * 61 + tt) as u64 + (1 << 20));
                    let scale = if ch == 0 { 1.0 } else { 0.02 };
                    samples[((vv * L + ll) * T + tt) * 3 + ch] = scale * a * s;
                }
            }
        }
    }
    for px in samples.chunks_exact_mut(3) {
        let (y, co, cg) = (px[0], px[1], px[2]);
        px[0] = y + co - cg;
        px[1] = y + cg;
        px[2] = y - co - cg;
    }
    let mut mask = vec![1u8; V * T];
    for vv in 0..V {
        for tt in 0..T {
            if hidden(vv, tt) {
                mask[vv * T + tt] = 0;
                for ll in 0..L {
                    for ch in 0..3 {
                        samples[((vv * L + ll) * T + tt) * 3 + ch] =
                            5.0 * hash01((vv * 1000 + tt * 10 + ll + ch) as u64);
                    }
                }
            }
        }
    }
    let meta = Metadata::new(
        "clustered",
        Resolution {
            width: W as u64,
            height: H as u64,
        },
        Resolution {
            width: W as u64,
            height: H as u64,
        },
        DirectionSet::from_list(
            (0..V)
                .map(|k| Direction::new(10.0 * k as f64, 0.0))
                .collect(),
        ),
        DirectionSet::from_list(
            (0..L)
                .map(|k| Direction::new(8.0 * k as f64, 90.0))
                .collect(),
        ),
        Samples::rgb(SampleEncoding::F32Linear),
        Provenance::this_tool("local PCA test", vec![]),
    );
    let mut wr = Writer::in_memory(meta, WriterOptions::default()).unwrap();
    let (v, l, h, w) = (V as u64, L as u64, H as u64, W as u64);
    let id = wr
        .add_array(ArraySpec::new(
            "reflectance",
            0,
            DType::F32,
            &[v, l, h, w, 3],
            &[1, l, h, w, 3],
        ))
        .unwrap();
    let bytes: Vec<u8> = samples.iter().flat_map(|x| x.to_le_bytes()).collect();
    wr.write_array(id, &bytes).unwrap();
    let id = wr
        .add_array(
            ArraySpec::new("mask", 0, DType::Bit, &[v, h, w], &[1, h, w]).with_codecs(vec![]),
        )
        .unwrap();
    wr.write_array(id, &mask).unwrap();
    (wr.finish().unwrap(), samples, mask)
}

fn opts(clusters: usize) -> LocalPcaOptions {
    LocalPcaOptions::default()
        .with_clusters(clusters)
        .with_components(1)
        .with_chroma_components(Some(1))
        .with_seed_components(2)
        .with_transfer(FactorTransfer::Linear)
        .with_iterations(8)
}

/// The largest relative error over the defined samples of `decoded(v, l) -> [T][3]`.
fn worst(samples: &[f32], mask: &[u8], decoded: impl Fn(usize, usize) -> Vec<f32>) -> f32 {
    let mut worst = 0f32;
    for v in 0..V {
        for l in 0..L {
            let img = decoded(v, l);
            for t in (0..T).filter(|&t| mask[v * T + t] != 0) {
                for ch in 0..3 {
                    let want = samples[((v * L + l) * T + t) * 3 + ch];
                    let got = img[t * 3 + ch];
                    worst = worst.max((got - want).abs() / want.abs().max(0.05));
                }
            }
        }
    }
    worst
}

#[test]
fn a_clustered_btf_is_recovered_to_f16_precision_where_the_global_family_is_not() {
    let (bytes, samples, mask) = clustered_file();
    let r = Reader::from_bytes(bytes).unwrap();
    let m = local_pca::fit(&r, &opts(2), &|_, _, _| {}).unwrap();
    assert_eq!(m.model.components, vec![1, 1, 1]);
    // the clusters are found: each label class is one of the checkerboard's two
    let same = (0..T).all(|t| (m.labels[t] == m.labels[0]) == (cluster(t) == cluster(0)));
    assert!(same, "labels {:?}", m.labels);
    let dec = m.decoder();
    let err = worst(&samples, &mask, |v, l| {
        dec.image_linear(v, l, SampleEncoding::F32Linear)
    });
    // f16 factors: 2^-11 relative per factor, one product per channel, three channels mixed
    assert!(err < 4e-3, "worst relative error {err}");

    // The global family with the same components per channel cannot: the data has rank 2.
    let g = factorize(
        &r,
        &Options::default()
            .with_components(1)
            .with_chroma_components(Some(1))
            .with_transfer(FactorTransfer::Linear)
            .with_iterations(8),
        &|_, _, _| {},
    )
    .unwrap();
    let mut meta = r.meta().clone();
    meta.arrays.clear();
    let mut w = Writer::in_memory(meta, WriterOptions::default()).unwrap();
    fbtf_compress::write_factorized(&r, &g, &mut w, 3).unwrap();
    let gr = Reader::from_bytes(w.finish().unwrap()).unwrap();
    let gerr = worst(&samples, &mask, |v, l| {
        gr.read_image_linear(v as u64, l as u64, 0).unwrap()
    });
    assert!(gerr > 50.0 * err, "global {gerr} against local {err}");
}

#[test]
fn undefined_samples_do_not_change_the_fit() {
    // The same clustered data with other values at the undefined samples.
    let (bytes, samples, mask) = clustered_file();
    let mut other = samples.clone();
    for v in 0..V {
        for t in (0..T).filter(|&t| mask[v * T + t] == 0) {
            for l in 0..L {
                for ch in 0..3 {
                    other[((v * L + l) * T + t) * 3 + ch] = 0.01;
                }
            }
        }
    }
    let r = Reader::from_bytes(bytes).unwrap();
    let mut meta = r.meta().clone();
    meta.arrays.clear();
    let mut wr = Writer::in_memory(meta, WriterOptions::default()).unwrap();
    for (id, a) in r.arrays() {
        if a.spec.name == "reflectance" {
            let nid = wr.add_array(a.spec.clone()).unwrap();
            let b: Vec<u8> = other.iter().flat_map(|x| x.to_le_bytes()).collect();
            wr.write_array(nid, &b).unwrap();
        } else {
            wr.copy_array(&r, id).unwrap();
        }
    }
    let r2 = Reader::from_bytes(wr.finish().unwrap()).unwrap();
    let a = local_pca::fit(&r, &opts(2), &|_, _, _| {}).unwrap();
    let b = local_pca::fit(&r2, &opts(2), &|_, _, _| {}).unwrap();
    assert_eq!(a.labels, b.labels);
    let (da, db) = (a.decoder(), b.decoder());
    for v in 0..V {
        for l in 0..L {
            let (x, y) = (da.image(v, l), db.image(v, l));
            for t in (0..T).filter(|&t| mask[v * T + t] != 0) {
                for ch in 0..3 {
                    // both fits reach the data to f16 precision: they agree to twice that
                    let d = (x[t * 3 + ch] - y[t * 3 + ch]).abs();
                    assert!(
                        d < 8e-3 * x[t * 3 + ch].abs().max(0.05),
                        "({v}, {l}, {t}): {d}"
                    );
                }
            }
        }
    }
}

#[test]
fn the_stored_bytes_are_those_of_the_encoded_arrays() {
    let (bytes, _, _) = clustered_file();
    let r = Reader::from_bytes(bytes).unwrap();
    let m = local_pca::fit(&r, &opts(2), &|_, _, _| {}).unwrap();
    let (file, stored) = m.encode(r.meta(), 9).unwrap();
    assert!(stored.angular > 0 && stored.coefficients > 0 && stored.labels > 0);
    // The file holds the three arrays (skipped by readers, tile indexes kept) and the
    // reflectance placeholder without tiles; every stored byte of their tiles is counted.
    let back = Reader::from_bytes(file.clone()).unwrap();
    let placeholder = back.array("reflectance", 0).unwrap();
    assert_eq!(back.info(placeholder).stored_bytes, 0);
    let skipped = back.skipped_arrays();
    let names: Vec<&str> = skipped.iter().map(|a| a.descriptor.name.as_str()).collect();
    assert_eq!(names, ["lpca_angular", "lpca_coefficients", "lpca_labels"]);
    let raw: Vec<u64> = skipped
        .iter()
        .map(|a| a.tiles.iter().map(|t| t.raw_length).sum())
        .collect();
    // raw: C·K·N·V·L and C·N·T halves, T labels
    assert_eq!(
        raw,
        [2 * 3 * 2 * (V * L) as u64, 2 * 3 * T as u64, T as u64]
    );
    let sum: u64 = skipped
        .iter()
        .flat_map(|a| a.tiles.iter().map(|t| t.stored_length))
        .sum();
    assert_eq!(sum, stored.total());
    // in a file they also take tile padding, tile indexes and descriptors
    assert!(stored.in_file > stored.total(), "{stored:?}");
    assert!(
        stored.in_file < stored.total() + 4 * 256 + 4096,
        "{stored:?}"
    );
    // The stored tiles are the encoded arrays: the file holds their zstd frames, and a model
    // whose coefficients are all zero stores them as empty tiles (0 bytes).
    for a in skipped {
        for t in &a.tiles {
            let at = t.offset as usize;
            assert_eq!(
                file[at..at + 4],
                [0x28, 0xB5, 0x2F, 0xFD],
                "{}",
                a.descriptor.name
            );
        }
    }
    let mut zero = m.clone();
    zero.coefficients
        .iter_mut()
        .for_each(|x| *x = half::f16::ZERO);
    let (_, z) = zero.encode(r.meta(), 9).unwrap();
    assert_eq!(z.coefficients, 0);
    assert_eq!((z.angular, z.labels), (stored.angular, stored.labels));
}

#[test]
fn cluster_counts_out_of_range_are_refused() {
    let (bytes, _, _) = clustered_file();
    let r = Reader::from_bytes(bytes).unwrap();
    for k in [0, T + 1, 256] {
        let e = local_pca::fit(&r, &opts(k), &|_, _, _| {}).unwrap_err();
        assert!(e.to_string().contains("clusters"), "{e}");
    }
}
