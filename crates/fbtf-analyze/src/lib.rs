//! Analyses of BTFs and Flat-BTFs, after the thesis's Chapters 4 and 7 (BTFInspect): appearance
//! coherence (Table 7.1, Fig. 7.2), reconstruction error (Table 7.3), spiral-ordered ABRDF images
//! and their compressed sizes (§4.3.1, Table 7.2), the ambient-occlusion estimate (eq. 4.3,
//! Fig. 4.3) and the VDIM-grid sampling experiment (Fig. 8.4).
//!
//! Colour differences are CIE76 ΔE in CIE L\*a\*b\* (D65 white) of linear sRGB values, see
//! [`lab`].

#![forbid(unsafe_code)]

pub mod abrdf;
pub mod ao;
pub mod coherence;
mod error;
pub mod lab;
pub mod orientation;
pub mod plot;
pub mod rate_distortion;
pub mod reconstruction;
pub mod report;
pub mod source;
pub mod storage;
pub mod vdim_sampling;

pub use error::{BoxError, Error, Result};
