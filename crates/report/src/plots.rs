//! PNG plots of the plant's time series, in the layout of the paper's figures:
//! speeds of flywheel and clutches (Figs. 9-10), relative motion of each mesh against the
//! backlash band (Figs. 3, 11-12), the rattle map of meshes x shift phases (Figs. 4-7 in
//! one picture) and wavelet scalograms with the mesh-frequency line (Figs. 13-15).
//!
//! Every function takes plain slices, checks them before it creates the file, writes one
//! PNG of a documented size and returns [`PlotError`] on bad input: never a panic, also
//! not on empty, NaN or constant data. NaN samples leave gaps in curves. Long series
//! (10 s at 10 kHz) are reduced per pixel column to their first, minimum, maximum and last
//! sample, so every impact peak stays visible and drawing stays cheap.

mod campaign;
pub(crate) mod common;
mod rattle_map;
mod relative_motion;
mod scalogram;
mod speeds;

pub use campaign::{heatmap_png, metric_png, paired_png, XAxis, CAMPAIGN_PLOT_SIZE_PX};
pub use common::{PlotError, TimeWindow};
pub use rattle_map::{
    rattle_map_png, rattle_map_size_px, rattle_timeline_png, MeshState, RATTLING_RGB,
};
pub use relative_motion::{relative_motion_png, relative_motion_size_px};
pub use scalogram::{scalogram_png, Overlay, SCALOGRAM_DYNAMIC_RANGE_DB, SCALOGRAM_SIZE_PX};
pub use speeds::{speeds_and_panel_png, speeds_png, SPEEDS_SIZE_PX, SPEEDS_WITH_PANEL_SIZE_PX};

#[cfg(test)]
mod test_png;
