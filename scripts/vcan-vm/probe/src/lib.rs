//! Helpers shared by the probe's test and benchmark binaries.

/// Interface the CAN tests use: `DCT_PROBE_IFACE`, else vcan0.
pub fn iface() -> String {
    std::env::var("DCT_PROBE_IFACE").unwrap_or_else(|_| "vcan0".to_string())
}
