//! No panic on any input: configs (TOML and JSON), fault parameters, received frames.

use std::sync::Arc;

use dct_can::fault::{FaultConfig, FaultInjector, FaultKind, FaultSpec};
use dct_can::{LinkConfig, RxSupervisor, SupervisionConfig, Transmitter};
use dct_signals::{Codec, Frame};
use proptest::prelude::*;

fn codec() -> Arc<Codec> {
    Arc::new(Codec::embedded().unwrap())
}

fn kind() -> impl Strategy<Value = FaultKind> {
    let name = prop_oneof![
        Just("EngineSpeed".to_string()),
        Just("Engine_CRC".to_string()),
        ".{0,12}"
    ];
    let num = prop_oneof![
        any::<f64>(),
        -1e3f64..1e3,
        Just(f64::NAN),
        Just(f64::INFINITY)
    ];
    prop_oneof![
        Just(FaultKind::Drop),
        num.clone()
            .prop_map(|delay_ms| FaultKind::Delay { delay_ms }),
        any::<u32>().prop_map(|copies| FaultKind::Repeat { copies }),
        Just(FaultKind::CounterFreeze),
        Just(FaultKind::CrcCorrupt),
        (name.clone(), proptest::option::of(num.clone()))
            .prop_map(|(signal, value)| FaultKind::SignalStuck { signal, value }),
        (name, num).prop_map(|(signal, offset)| FaultKind::SignalOffset { signal, offset }),
    ]
}

fn spec() -> impl Strategy<Value = FaultSpec> {
    let msg = prop_oneof![
        Just("BENCH_Engine".to_string()),
        Just("TCU_Status".to_string()),
        ".{0,12}"
    ];
    let t = prop_oneof![0.0f64..0.05, any::<f64>()];
    (msg, t.clone(), t, kind()).prop_map(|(message, start_s, end_s, fault)| FaultSpec {
        message,
        start_s,
        end_s,
        fault,
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn config_text_never_panics(text in ".{0,300}") {
        let _ = toml::from_str::<FaultConfig>(&text);
        let _ = toml::from_str::<SupervisionConfig>(&text);
        let _ = toml::from_str::<LinkConfig>(&text);
        let _ = serde_json::from_str::<FaultConfig>(&text);
    }

    /// Any fault parameters: rejected with an error, or accepted and run without panic.
    #[test]
    fn any_fault_parameters_are_rejected_or_run(faults in prop::collection::vec(spec(), 0..4)) {
        let codec = codec();
        let cfg = FaultConfig { faults };
        // Round trip through TOML as the scenario layer would write it (NaN aside).
        if let Ok(text) = toml::to_string(&cfg) {
            let _ = toml::from_str::<FaultConfig>(&text);
        }
        let _ = FaultInjector::new(&codec, "BENCH", &cfg);
        if let Ok(mut tx) = Transmitter::new(codec.clone(), "BENCH", &cfg) {
            for tick in 0..1000u64 {
                tx.tick(tick * 100, |_, _| {}, |_| {});
            }
        }
    }

    /// Any received frame: accepted or counted, never a panic.
    #[test]
    fn any_frame_is_decoded_or_counted(id in 0u32..0x2000_0000, ext in any::<bool>(), fd in any::<bool>(),
                                       len in 0u8..=255, data in prop::array::uniform32(any::<u8>())) {
        let mut frame = Frame { id, extended: ext, fd, len, ..Frame::default() };
        frame.data[..32].copy_from_slice(&data);
        let mut sup = RxSupervisor::new(codec(), "TCU", SupervisionConfig::default());
        let _ = sup.on_frame(0, &frame);
        sup.poll(1_000_000);
        let _ = sup.summary();
    }
}
