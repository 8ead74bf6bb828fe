//! The bench's fallback state machine (Waiting -> Live -> Holding -> Safe -> Live), driven
//! through `BenchFrames`' public API only, with TCU frames built through the codec by a
//! `Transmitter` on the TCU's schedule (alive counters and CRCs as a TCU sends them; every
//! signal zero, which is valid for each TCU message). Times are simulated µs, 100 µs ticks.

use dct_bench::frames::{BenchFrames, CommandSource, FallbackConfig};
use dct_can::{FaultConfig, SupervisionConfig, Transmitter};
use dct_signals::{Codec, NODE_TCU};
use std::sync::Arc;

const TICK_US: u64 = 100;

struct Rig {
    bench: BenchFrames,
    tcu: Transmitter,
    codec: Arc<Codec>,
    now_us: u64,
    /// Frames of this message never reach the bench.
    lost: Option<&'static str>,
}

impl Rig {
    fn new() -> Rig {
        let codec = Arc::new(Codec::embedded().expect("the embedded DBC"));
        let bench = BenchFrames::new(
            codec.clone(),
            FaultConfig::default(),
            SupervisionConfig::default(),
        )
        .expect("bench frames");
        let tcu =
            Transmitter::new(codec.clone(), NODE_TCU, &FaultConfig::default()).expect("TCU tx");
        Rig {
            bench,
            tcu,
            codec,
            now_us: 0,
            lost: None,
        }
    }

    /// One tick: the TCU's frames due (when `talking`) reach the bench, then the commands.
    fn tick(&mut self, talking: bool) -> CommandSource {
        let now = self.now_us;
        if talking {
            let (bench, codec, lost) = (&mut self.bench, &self.codec, self.lost);
            self.tcu.tick(
                now,
                |_, _| {},
                |f| {
                    let name = codec
                        .lookup(f.id, f.extended)
                        .and_then(|m| codec.message_ref(m))
                        .map(|m| m.name());
                    if name.is_none() || name != lost {
                        bench.on_rx(now, &f);
                    }
                },
            );
        }
        self.now_us += TICK_US;
        self.bench.commands(now).source
    }

    /// Ticks for `ms`; the simulated µs at which each source was first in force.
    fn run(&mut self, ms: u64, talking: bool) -> Vec<(CommandSource, u64)> {
        let mut seen: Vec<(CommandSource, u64)> = Vec::new();
        for _ in 0..ms * 1000 / TICK_US {
            let t = self.now_us;
            let s = self.tick(talking);
            if seen.last().map(|(last, _)| *last) != Some(s) {
                seen.push((s, t));
            }
        }
        seen
    }
}

fn sources(seen: &[(CommandSource, u64)]) -> Vec<CommandSource> {
    seen.iter().map(|(s, _)| *s).collect()
}

#[test]
fn waiting_until_every_command_arrives_then_live() {
    let mut rig = Rig::new();
    assert_eq!(
        rig.tick(false),
        CommandSource::Waiting,
        "nothing arrived yet"
    );
    let seen = rig.run(50, true);
    assert_eq!(sources(&seen), [CommandSource::Live], "{seen:?}");
    assert_eq!(seen[0].1, TICK_US, "live with the TCU's first frames");
    let s = rig.bench.summary();
    assert!(
        s.rx.applied > 0 && s.rx.rejected == 0 && s.rx.invalid == 0,
        "{s:?}"
    );

    // Without one of the three command messages the bench keeps waiting.
    let mut rig = Rig::new();
    rig.lost = Some("TCU_EngineTorqueReq");
    let seen = rig.run(5, true);
    assert_eq!(sources(&seen), [CommandSource::Waiting], "{seen:?}");
}

#[test]
fn a_silent_tcu_is_held_for_hold_ms_then_safe_and_live_again_when_it_talks() {
    let mut rig = Rig::new();
    rig.run(50, true);
    let silent_from_us = rig.now_us;
    let seen = rig.run(100, false);
    assert_eq!(
        sources(&seen),
        [
            CommandSource::Live,
            CommandSource::Holding,
            CommandSource::Safe
        ],
        "{seen:?}"
    );
    let hold_at = seen[1].1 - silent_from_us;
    let safe_after_hold = seen[2].1 - seen[1].1;
    // Holding once the first TCU message times out (3 cycles of the 2 ms clutch command),
    // safe after the default hold of 20 ms.
    assert!((4_000..=8_000).contains(&hold_at), "{seen:?}");
    let hold_us = (FallbackConfig::default().hold_ms * 1000.0) as u64;
    assert!(safe_after_hold.abs_diff(hold_us) <= TICK_US, "{seen:?}");
    let s = rig.bench.summary();
    assert_eq!((s.fallback.hold_events, s.fallback.safe_events), (1, 1));
    // The TCU talks again: live once each of its messages is valid again.
    let seen = rig.run(100, true);
    assert_eq!(
        sources(&seen).last(),
        Some(&CommandSource::Live),
        "{seen:?}"
    );
    assert_eq!(rig.bench.summary().source_at_end, CommandSource::Live);
}

#[test]
fn the_watchdog_forces_the_safe_state_whatever_the_tcu_sends() {
    let mut rig = Rig::new();
    rig.run(50, true);
    rig.bench.set_forced_safe(true);
    let seen = rig.run(20, true);
    assert_eq!(sources(&seen), [CommandSource::Safe], "{seen:?}");
    let c = rig.bench.commands(rig.now_us);
    assert_eq!(c.actuators.clutch_force_cmd_n, [0.0; 2], "clutches open");
    assert!(
        c.actuators.synchro.iter().all(|s| s.target_gear == 0),
        "forks to neutral"
    );
    rig.bench.set_forced_safe(false);
    assert_eq!(sources(&rig.run(5, true)), [CommandSource::Live]);
}

#[test]
fn a_hold_of_zero_goes_safe_at_once_and_a_bad_fallback_is_refused() {
    let codec = Arc::new(Codec::embedded().unwrap());
    let make = || {
        BenchFrames::new(
            codec.clone(),
            FaultConfig::default(),
            SupervisionConfig::default(),
        )
        .unwrap()
    };
    let bad = FallbackConfig {
        hold_ms: -1.0,
        ..FallbackConfig::default()
    };
    assert!(make().with_fallback(bad).is_err());
    let mut rig = Rig::new();
    rig.bench = make()
        .with_fallback(FallbackConfig {
            hold_ms: 0.0,
            ..FallbackConfig::default()
        })
        .unwrap();
    rig.run(50, true);
    let seen = rig.run(30, false);
    assert_eq!(
        sources(&seen),
        [CommandSource::Live, CommandSource::Safe],
        "no holding with hold_ms = 0: {seen:?}"
    );
}
