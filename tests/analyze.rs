//! End-to-end tests of `fbtf analyze` (being written).
