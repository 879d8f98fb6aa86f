//! Source frames (spec §2.7): the conventions in which classic BTF data made elsewhere differs
//! from the spec's (image rows, the turning sense of φ), and their mapping into the spec's frame.
//!
//! Which frame a source is in is found from the data by `fbtf_analyze::orientation` (it needs the
//! coherence measure, which lives there); this module only names the frames and applies one.

use fbtf::Direction;
use fbtf_classic::Image;
use fbtf_classic::image_io;

/// A source frame of spec §2.7, relative to the mesostructure given with the images.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(into = "&'static str")]
pub enum Frame {
    /// The spec's own conventions (§2.3, §2.4).
    #[default]
    Spec,
    /// Image row `r` is texel row `r` (the top row is `y = 0`).
    RowsFlipped,
    /// `φ` turns clockwise seen from `+z`: source `φ` is the spec's `360 − φ`.
    PhiClockwise,
    /// Both.
    RowsFlippedPhiClockwise,
}

impl From<Frame> for &'static str {
    fn from(f: Frame) -> Self {
        f.name()
    }
}

impl Frame {
    /// Every frame of spec §2.7, `Spec` first.
    pub const ALL: [Frame; 4] = [
        Frame::Spec,
        Frame::RowsFlipped,
        Frame::PhiClockwise,
        Frame::RowsFlippedPhiClockwise,
    ];

    /// The frame's name in spec §2.7 (`provenance.source_frame`).
    pub fn name(self) -> &'static str {
        match self {
            Frame::Spec => "spec",
            Frame::RowsFlipped => "rows-flipped",
            Frame::PhiClockwise => "phi-clockwise",
            Frame::RowsFlippedPhiClockwise => "rows-flipped-phi-clockwise",
        }
    }

    /// The frame of a name of spec §2.7.
    pub fn from_name(name: &str) -> Option<Frame> {
        Frame::ALL.into_iter().find(|f| f.name() == name)
    }

    /// Whether source image rows run from `y = 0` at the top.
    pub fn flips_rows(self) -> bool {
        matches!(self, Frame::RowsFlipped | Frame::RowsFlippedPhiClockwise)
    }

    /// Whether source `φ` turns clockwise.
    pub fn mirrors_phi(self) -> bool {
        matches!(self, Frame::PhiClockwise | Frame::RowsFlippedPhiClockwise)
    }

    /// A source direction in the spec's frame (§2.7: `φ → (360 − φ) mod 360` where φ is mirrored).
    pub fn direction(self, d: Direction) -> Direction {
        if !self.mirrors_phi() || d.phi == 0.0 {
            return d;
        }
        let p = 360.0 - d.phi;
        Direction::new(d.theta, if p >= 360.0 { p - 360.0 } else { p })
    }

    /// Source directions in the spec's frame.
    pub fn directions(self, ds: &[Direction]) -> Vec<Direction> {
        ds.iter().map(|&d| self.direction(d)).collect()
    }

    /// A decoded source image (rows in the order spec §2.3 reads them) in the spec's frame: its
    /// rows reversed where the source's rows are.
    pub fn image(self, img: &mut Image) {
        if self.flips_rows() {
            img.rgb = image_io::flip_rows(&img.rgb, img.width * 3, img.height);
        }
    }
}

/// Most views and lights of a [`subset`].
pub const SUBSET_VIEWS: usize = 9;
/// See [`SUBSET_VIEWS`].
pub const SUBSET_LIGHTS: usize = 6;

/// Indices of up to `n` of `items`, spread evenly over the list.
fn spread(items: &[usize], n: usize) -> Vec<usize> {
    if items.len() <= n {
        return items.to_vec();
    }
    (0..n).map(|k| items[k * items.len() / n]).collect()
}

/// The subset: the zenith-most view and up to `SUBSET_VIEWS − 1` of the views with θ in
/// [25°, 65°] (the most parallax short of grazing), spread over φ; up to `SUBSET_LIGHTS` lights with
/// θ ≤ 60°, spread over the list.
pub fn subset(views: &[Direction], lights: &[Direction]) -> (Vec<usize>, Vec<usize>) {
    let mut vs = Vec::new();
    if let Some(z) = (0..views.len()).min_by(|&a, &b| views[a].theta.total_cmp(&views[b].theta)) {
        vs.push(z);
    }
    let oblique: Vec<usize> = (0..views.len())
        .filter(|&v| (25.0..=65.0).contains(&views[v].theta) && !vs.contains(&v))
        .collect();
    vs.extend(spread(&oblique, SUBSET_VIEWS - 1));
    let lit: Vec<usize> = (0..lights.len())
        .filter(|&l| lights[l].theta <= 60.0)
        .collect();
    let ls = if lit.is_empty() {
        spread(&(0..lights.len()).collect::<Vec<_>>(), SUBSET_LIGHTS)
    } else {
        spread(&lit, SUBSET_LIGHTS)
    };
    (vs, ls)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_directions_map() {
        for f in Frame::ALL {
            assert_eq!(Frame::from_name(f.name()), Some(f));
        }
        assert_eq!(Frame::from_name("mirror"), None);
        let d = Direction::new(45.0, 30.0);
        assert_eq!(Frame::RowsFlipped.direction(d), d);
        assert_eq!(Frame::PhiClockwise.direction(d).phi, 330.0);
        assert_eq!(
            Frame::PhiClockwise.direction(Direction::new(45.0, 0.0)).phi,
            0.0
        );
        assert_eq!(
            Frame::PhiClockwise
                .direction(Direction::new(45.0, 1e-17))
                .phi,
            0.0
        );
    }

    #[test]
    fn rows_flip_twice_is_the_identity() {
        let mut img = Image {
            width: 2,
            height: 3,
            rgb: (0..18).map(|x| x as f32).collect(),
        };
        let orig = img.rgb.clone();
        Frame::RowsFlipped.image(&mut img);
        assert_eq!(&img.rgb[0..6], &orig[12..18]);
        assert_eq!(&img.rgb[6..12], &orig[6..12]);
        Frame::RowsFlippedPhiClockwise.image(&mut img);
        assert_eq!(img.rgb, orig);
        Frame::PhiClockwise.image(&mut img);
        assert_eq!(img.rgb, orig);
    }

    #[test]
    fn the_subset_has_the_zenith_and_oblique_views() {
        let dirs: Vec<Direction> = [
            (0.0, 0.0),
            (15.0, 0.0),
            (45.0, 0.0),
            (45.0, 90.0),
            (75.0, 0.0),
        ]
        .iter()
        .map(|&(t, p)| Direction::new(t, p))
        .collect();
        let (v, l) = subset(&dirs, &dirs);
        assert_eq!(v, vec![0, 2, 3]);
        assert_eq!(l, vec![0, 1, 2, 3]);
    }
}
