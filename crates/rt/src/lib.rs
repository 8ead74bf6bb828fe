//! dct-rt: see ../shared/design.md for this layer's job.
