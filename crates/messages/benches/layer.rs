//! Encode + decode cost per frame through the generated layer, next to the runtime codec
//! doing the same work in the same process: every message of the bench DBC in turn, every
//! value signal written, sealed (counter + CRC), decoded (identifier, length, CRC), every
//! value read back. Prints the median per frame of 51 batches of 20,000 frames, each way.
//!
//! ```text
//! cargo bench -p dct-messages --bench layer
//! ```

use std::hint::black_box;
use std::time::Instant;

use dct_messages::BusMessage;
use dct_signals::{Codec, MessageHandle, SignalHandle};

/// Every message with its value signals at 37 % of their range (table entries: the first).
fn generated() -> Vec<BusMessage> {
    let mut all = BusMessage::defaults();
    for m in &mut all {
        let meta = m.meta();
        for (i, s) in meta.signals.iter().enumerate() {
            let v = match s.values.first() {
                Some(&(raw, _)) => raw as f64,
                None => s.layout.min + 0.37 * (s.layout.max - s.layout.min),
            };
            // The E2E fields refuse; flags take 0.
            if !m.set_signal_value(i, v) {
                let _ = m.set_signal_value(i, 0.0);
            }
        }
    }
    all.to_vec()
}

type Prepared = Vec<(MessageHandle, Vec<(SignalHandle, f64)>)>;

fn runtime(codec: &Codec, messages: &[BusMessage]) -> Prepared {
    messages
        .iter()
        .map(|m| {
            let r = codec.message(m.meta().name).expect("same DBC");
            let sigs = (0..m.meta().signals.len())
                .filter_map(|i| Some((r.signals().nth(i)?.0, m.signal_value(i)?)))
                .collect();
            (r.handle(), sigs)
        })
        .collect()
}

fn generated_round_trip(messages: &[BusMessage], i: usize) -> f64 {
    let m = &messages[i % messages.len()];
    let frame = black_box(m).encode((i & 15) as u8);
    match BusMessage::decode(black_box(&frame)) {
        Ok(d) => (0..d.value.meta().signals.len())
            .filter_map(|k| d.value.signal_value(k))
            .sum(),
        Err(_) => 0.0,
    }
}

fn runtime_round_trip(
    codec: &Codec,
    p: &[(MessageHandle, Vec<(SignalHandle, f64)>)],
    i: usize,
) -> f64 {
    let (msg, sigs) = &p[i % p.len()];
    let mut payload = codec.payload(*msg);
    for &(s, v) in sigs {
        let _ = codec.set(&mut payload, s, black_box(v));
    }
    let frame = codec.seal(&payload, (i & 15) as u8);
    let mut sum = 0.0;
    if codec.decode(black_box(&frame)).is_ok() {
        for &(s, _) in sigs {
            sum += codec.get(frame.data(), s);
        }
    }
    sum
}

fn median_ns(mut f: impl FnMut(usize) -> f64) -> (f64, f64, f64) {
    let mut per_frame: Vec<f64> = (0..51)
        .map(|_| {
            let start = Instant::now();
            let mut acc = 0.0;
            for i in 0..20_000 {
                acc += f(i);
            }
            black_box(acc);
            start.elapsed().as_nanos() as f64 / 20_000.0
        })
        .collect();
    per_frame.sort_by(f64::total_cmp);
    (per_frame[25], per_frame[0], per_frame[50])
}

fn main() {
    let codec = Codec::embedded().expect("embedded DBC");
    let messages = generated();
    let prepared = runtime(&codec, &messages);
    for (a, b) in messages.iter().zip(&prepared) {
        let sent = generated_round_trip(std::slice::from_ref(a), 0);
        let rt = runtime_round_trip(&codec, std::slice::from_ref(b), 0);
        assert!(
            (sent - rt).abs() < 1e-6,
            "{}: {sent} vs {rt}",
            a.meta().name
        );
    }
    let (g, g_min, g_max) = median_ns(|i| generated_round_trip(&messages, i));
    let (r, r_min, r_max) = median_ns(|i| runtime_round_trip(&codec, &prepared, i));
    println!(
        "median encode+decode per frame over {} messages: generated {g:.1} ns \
         (min {g_min:.1}, max {g_max:.1}), runtime codec {r:.1} ns (min {r_min:.1}, max {r_max:.1})",
        messages.len()
    );
}
