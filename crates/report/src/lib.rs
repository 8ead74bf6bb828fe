//! dct-report: everything a run writes for people and CI systems to read:
//! plots (PNG), the timing-report plot, wavelet scalograms, JUnit XML.
//! It reads finished data; it never touches the live loop.

#![forbid(unsafe_code)]

/// JUnit XML verdicts for CI systems.
pub mod junit;
/// Plots of the plant's time series: speeds, relative mesh motion, rattle map, scalograms.
pub mod plots;
/// The timing report's histogram and latency-over-run picture (`timing.png`).
pub mod timing_plot;
/// Morlet wavelet scalograms of mesh relative motion.
pub mod wavelet;
