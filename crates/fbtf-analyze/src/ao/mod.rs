//! The thesis's ambient-occlusion estimate (§4.2.1, eq. 4.3, Fig. 4.3), per view.
//!
//! For a fixed view `v` and a texel `x` of that view's classic images,
//!
//! ```text
//! A(x, v) = (1 / l_max) · (1 / K) · Σ_{i=1..K} l_i
//! ```
//!
//! where `l_i` is the CIE L\* (0–100) of the texel under light `i` and `K` the number of lights.
//! Cavities are lit by fewer lights than crests and come out darker, so the images reveal the
//! relief; they also served the thesis to build heightfields (§6.1, here
//! `fbtf convert --estimate-height ao`).
//!
//! Two readings of the thesis are settled here:
//!
//! * The printed eq. 4.3 has no `1/K`, but the text calls the result the *normalized mean*
//!   luminance ("la luminance moyenne normalisée"), so the mean is taken: `A ∈ [0, 1]`.
//! * "`l_max` la valeur maximale de la luminance pour l'ensemble des directions lumineuses K"
//!   does not say whether the maximum is taken per texel or over the whole image.
//!   [`Normalize::Texel`] (the default, and what the height estimator of `fbtf-convert` uses,
//!   [`fbtf_convert::meso::ao_per_texel`]) takes each texel's own maximum over the `K` lights:
//!   albedo cancels out and `A` measures only how many lights reach the texel, in `[1/K, 1]`.
//!   [`Normalize::Image`] takes the maximum over every texel and light of the view: `A` then
//!   keeps the albedo (dark fibres look occluded), as a plain normalized mean image would.
//!
//! Luminance is [`fbtf_convert::meso::texel_lightness`]: L\* of the Rec. 709 luminance of the
//! linear RGB sample (white = 100).
//!
//! Inputs ([`AoInput`]): a `.fbtf` file, whose classic images are rebuilt through its VDIM
//! (thesis eq. 5.1, [`fbtf::rebuild`]); a `.fbtf` without VDIM, whose flat images are used as
//! they are; or a classic BTF (folder, zip or manifest of images named by their angles, read by
//! [`fbtf_classic::scan`]).
//!
//! The module's parts: the estimate ([`AoAccumulator`], [`ao_map`], [`AoMap`]), its pictures
//! ([`GreyScale`], [`contact_sheet`]), its inputs ([`AoInput`]) and the experiment that writes
//! them ([`write_ao`]).

mod estimate;
mod experiment;
mod input;
mod picture;

pub use estimate::{AoAccumulator, AoMap, AoStats, Normalize, ao_map};
pub use experiment::{AoOptions, AoReport, AoRing, AoView, ao_file_name, write_ao};
pub use input::AoInput;
pub use picture::{GreyScale, SheetTile, contact_sheet};
