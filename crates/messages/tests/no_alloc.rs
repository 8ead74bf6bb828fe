//! Encoding and decoding every message allocates nothing.

use dct_messages::BusMessage;

#[global_allocator]
static GLOBAL: dct_testkit::CountingAlloc = dct_testkit::CountingAlloc;

#[test]
fn encode_fill_and_decode_allocate_nothing() {
    let codec = dct_signals::Codec::embedded().expect("embedded DBC");
    let handles: Vec<_> = codec.messages().map(|m| m.handle()).collect();
    let (allocations, decoded) = dct_testkit::allocations_during(|| {
        let mut decoded = 0u32;
        for counter in 0..64u8 {
            for (msg, handle) in BusMessage::defaults().iter_mut().zip(&handles) {
                for i in 0..msg.meta().signals.len() {
                    msg.set_signal_value(i, f64::from(counter) * 7.5);
                }
                let frame = msg.encode(counter & 0x0F);
                let mut payload = codec.payload(*handle);
                msg.fill(&mut payload);
                decoded += u32::from(BusMessage::decode(&frame).is_ok());
            }
        }
        decoded
    });
    assert_eq!(decoded, 64 * handles.len() as u32, "every frame decoded");
    assert_eq!(allocations, 0);
}
