//! dct-report: see ../shared/design.md for this layer's job.
