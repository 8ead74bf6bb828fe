//! Encode + decode cost per frame, over every message of the bench DBC: fill every value
//! signal, seal (counter + CRC), decode (lookup, length, CRC), read every signal back.
//! Criterion prints its estimates; the closing line prints the median per frame.

use std::hint::black_box;
use std::time::Instant;

use criterion::{criterion_group, Criterion};
use dct_signals::{Codec, MessageHandle, SignalHandle};

struct Prepared {
    codec: Codec,
    messages: Vec<(MessageHandle, Vec<(SignalHandle, f64)>)>,
}

fn prepare() -> Prepared {
    let codec = match Codec::embedded() {
        Ok(c) => c,
        Err(e) => panic!("embedded DBC: {e}"),
    };
    let messages = codec
        .messages()
        .map(|m| {
            let e2e = m.def().e2e;
            let sigs = m
                .signals()
                .filter(|(h, _)| e2e.is_none_or(|e| *h != e.counter && *h != e.crc))
                .map(|(h, d)| (h, d.min + 0.37 * (d.max - d.min)))
                .collect();
            (m.handle(), sigs)
        })
        .collect();
    Prepared { codec, messages }
}

/// One frame: encode, seal, decode, read back. Returns a checksum so nothing is elided.
fn round_trip(p: &Prepared, i: usize, counter: u8) -> f64 {
    let (msg, sigs) = &p.messages[i % p.messages.len()];
    let mut payload = p.codec.payload(*msg);
    for &(s, v) in sigs {
        let _ = p.codec.set(&mut payload, s, black_box(v));
    }
    let frame = p.codec.seal(&payload, counter);
    let mut sum = 0.0;
    if p.codec.decode(black_box(&frame)).is_ok() {
        for &(s, _) in sigs {
            sum += p.codec.get(frame.data(), s);
        }
    }
    sum
}

fn bench(c: &mut Criterion) {
    let p = prepare();
    let mut i = 0usize;
    c.bench_function("encode+decode one frame (all DBC messages in turn)", |b| {
        b.iter(|| {
            i = i.wrapping_add(1);
            black_box(round_trip(&p, i, (i & 15) as u8))
        })
    });
    let bench_engine = p
        .codec
        .message("BENCH_Engine")
        .map(|m| m.handle().index())
        .unwrap_or(0);
    c.bench_function("encode+decode BENCH_Engine", |b| {
        b.iter(|| black_box(round_trip(&p, bench_engine, 3)))
    });
}

/// Median over 51 batches of 20,000 frames, printed as one line.
fn median_line() {
    let p = prepare();
    let mut per_frame_ns: Vec<f64> = (0..51)
        .map(|_| {
            let start = Instant::now();
            let mut acc = 0.0;
            for i in 0..20_000 {
                acc += round_trip(&p, i, (i & 15) as u8);
            }
            black_box(acc);
            start.elapsed().as_nanos() as f64 / 20_000.0
        })
        .collect();
    per_frame_ns.sort_by(f64::total_cmp);
    println!(
        "median encode+decode per frame: {:.1} ns (over {} messages, min {:.1} ns, max {:.1} ns)",
        per_frame_ns[per_frame_ns.len() / 2],
        p.messages.len(),
        per_frame_ns[0],
        per_frame_ns[per_frame_ns.len() - 1]
    );
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    median_line();
}
