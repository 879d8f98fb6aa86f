//! End-to-end tests of `fbtf analyze ao` and `fbtf analyze vdim-sampling` (being written).
