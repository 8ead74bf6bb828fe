//! Messages without a cycle time (`GenMsgCycleTime` 0 or absent, `GenMsgSendType` not
//! Cyclic) are sent on events: the transmit schedule leaves them out, `Transmitter::send`
//! sends them with counter and CRC, and receive supervision leaves them to their protocol:
//! it checks their CRC but neither times them out nor counts them as foreign.

use std::sync::Arc;

use dct_can::{FaultConfig, RxSupervisor, SupervisionConfig, Transmitter};
use dct_signals::{Codec, CounterStatus, Frame, SendType};

const DBC: &str = r#"VERSION ""

NS_ :

BS_:

BU_: SIM ECU

BO_ 100 SIM_State: 8 SIM
 SG_ State_CRC : 0|8@1+ (1,0) [0|255] "" ECU
 SG_ State_AliveCounter : 8|4@1+ (1,0) [0|15] "" ECU
 SG_ Speed : 16|16@1+ (1,0) [0|0] "" ECU

BO_ 101 SIM_Step: 8 SIM
 SG_ Step_CRC : 0|8@1+ (1,0) [0|255] "" ECU
 SG_ Step_AliveCounter : 8|4@1+ (1,0) [0|15] "" ECU
 SG_ Time : 24|40@1+ (1,0) [0|0] "us" ECU

BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;
BA_DEF_ BO_ "GenMsgSendType" ENUM "Cyclic","Spontaneous";
BA_DEF_ BO_ "E2E_DataID" INT 0 65535;
BA_DEF_ BO_ "E2E_CounterSignal" STRING ;
BA_DEF_ BO_ "E2E_CrcSignal" STRING ;
BA_DEF_DEF_ "GenMsgCycleTime" 0;
BA_DEF_DEF_ "GenMsgSendType" 1;
BA_ "GenMsgCycleTime" BO_ 100 10;
BA_ "GenMsgSendType" BO_ 100 0;
BA_ "E2E_DataID" BO_ 100 1;
BA_ "E2E_CounterSignal" BO_ 100 "State_AliveCounter";
BA_ "E2E_CrcSignal" BO_ 100 "State_CRC";
BA_ "E2E_DataID" BO_ 101 2;
BA_ "E2E_CounterSignal" BO_ 101 "Step_AliveCounter";
BA_ "E2E_CrcSignal" BO_ 101 "Step_CRC";
"#;

#[test]
fn event_messages_are_sent_on_request_and_never_time_out() {
    let codec = Arc::new(Codec::from_dbc_str(DBC).expect("fixture loads"));
    let state = codec.message("SIM_State").unwrap().handle();
    let step = codec.message("SIM_Step").unwrap();
    assert_eq!(step.def().cycle_time_ms, None);
    assert_eq!(step.def().send_type, SendType::Other("Spontaneous".into()));
    let step = step.handle();

    let mut tx = Transmitter::new(codec.clone(), "SIM", &FaultConfig::default()).unwrap();
    let scheduled: Vec<_> = tx.schedule().entries().collect();
    assert_eq!(
        scheduled,
        [(state, 10_000)],
        "only the cyclic message is scheduled"
    );
    let mut rx = RxSupervisor::new(codec.clone(), "SIM", SupervisionConfig::default());

    let time = codec.message_ref(step).unwrap().signal("Time").unwrap();
    let mut sent: Vec<(u64, Frame)> = Vec::new();
    let mut last_time_us = None;
    let mut steps = 0;
    for k in 0..20_000u64 {
        let now_us = k * 100;
        tx.tick(now_us, |_, _| {}, |f| sent.push((now_us, f)));
        // One step frame every 250 ms, on the event.
        if k % 2500 == 0 {
            let fill = |_, p: &mut _| {
                let _ = codec.set(p, time, now_us as f64);
            };
            tx.send(now_us, step, fill, |f| sent.push((now_us, f)));
        }
        while let Some(&(t, f)) = sent.first() {
            sent.remove(0);
            let a = rx.on_frame(t, &f).expect("valid frame");
            assert_ne!(a.counter, Some(CounterStatus::Repeated));
            if a.msg == step {
                steps += 1;
            }
            if a.msg == step {
                last_time_us = Some(codec.get(f.data(), time));
            }
        }
        rx.poll(now_us);
        assert!(rx.health().is_healthy(), "at {now_us} µs");
    }
    assert_eq!(steps, 8);
    assert_eq!(rx.counts(step).unwrap().timeouts, 0);
    assert_eq!(rx.counts(state).unwrap().received, 200);
    assert_eq!(last_time_us, Some(1_750_000.0));
    let s = rx.summary();
    assert_eq!(s.foreign, 0);
    let names: Vec<_> = s.messages.iter().map(|m| m.message.as_str()).collect();
    assert_eq!(
        names,
        ["SIM_State"],
        "only the cyclic message is supervised"
    );
    // A damaged step frame is still refused.
    let mut bad = Frame::default();
    tx.send(0, step, |_, _| {}, |f| bad = f);
    bad.data[3] ^= 1;
    assert!(rx.on_frame(2_000_000, &bad).is_err());
}
