//! Where everything sits: body and mesh indices and names, and which gears each shaft carries.

pub const BODY_COUNT: usize = 19;
pub const MESH_COUNT: usize = 8;
/// Engine and flywheel.
pub const F: usize = 0;
pub const CL1: usize = 1;
pub const CL2: usize = 2;
pub const WO: usize = 15;
pub const WE: usize = 16;
/// The differential wheel (with the paper's rigid vehicle, the vehicle reduced to it).
pub const D: usize = 17;
/// The vehicle reduced to D behind the half-shafts and tyres (`[axle]`); without an axle it turns
/// with D and its speed is D's.
pub const V: usize = 18;
/// Body index of the pinion of gear `g` (1..=6).
pub const fn pinion(g: usize) -> usize {
    2 + g
}
/// Body index of the wheel of gear `g` (1..=6).
pub const fn wheel(g: usize) -> usize {
    8 + g
}
pub const BODY_NAMES: [&str; BODY_COUNT] = [
    "f", "cl1", "cl2", "1p", "2p", "3p", "4p", "5p", "6p", "1s", "2s", "3s", "4s", "5s", "6s",
    "wo", "we", "d", "v",
];
pub const MESH_NAMES: [&str; MESH_COUNT] = ["g1", "g2", "g3", "g4", "g5", "g6", "wo_d", "we_d"];
/// Gears per shaft: odd (clutch 1, Wo) and even (clutch 2, We).
pub const SHAFT_GEARS: [[u8; 3]; 2] = [[1, 3, 5], [2, 4, 6]];
/// Final-drive pinion of each secondary shaft (odd, even).
pub(crate) const SHAFT_OUTPUT: [usize; 2] = [WO, WE];
/// Clutch hub (input end of the primary shaft) of each shaft (odd, even).
pub(crate) const CLUTCH_HUB: [usize; 2] = [CL1, CL2];
