//! DBC loader: clear errors for bad files, Motorola signals, no panic on any input.

use dct_signals::{Codec, LoadError, Range};
use proptest::prelude::*;

const HEADER: &str = "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: A B\n\n";

fn load(body: &str) -> Result<Codec, LoadError> {
    Codec::from_dbc_str(&format!("{HEADER}{body}"))
}

#[test]
fn motorola_signals_round_trip() {
    let codec = load(
        "BO_ 100 M: 8 A\n SG_ Big : 7|16@0- (0.5,-10) [0|0] \"x\" B\n SG_ Odd : 19|12@0+ (1,0) [0|4095] \"\" B\n",
    )
    .unwrap();
    let m = codec.message("M").unwrap();
    let big = m.signal("Big").unwrap();
    let odd = m.signal("Odd").unwrap();
    let mut p = codec.payload(m.handle());
    assert_eq!(codec.set(&mut p, big, -1000.5), Range::InRange);
    assert_eq!(codec.set(&mut p, odd, 0xABC as f64), Range::InRange);
    // (-1000.5 + 10) / 0.5 = -1981 = 0xF843 big-endian in bytes 0..2.
    assert_eq!(p.data()[..2], [0xF8, 0x43]);
    // 12 bits from bit 19 (byte 2, bit 3): 4 bits in byte 2, 8 in byte 3.
    assert_eq!(p.data()[2..4], [0x0A, 0xBC]);
    assert_eq!(codec.get(p.data(), big), -1000.5);
    assert_eq!(codec.get(p.data(), odd), 0xABC as f64);
    // [0|0] means the raw range: -32768 * 0.5 - 10 .. 32767 * 0.5 - 10.
    let d = codec.signal_def(big).unwrap();
    assert_eq!((d.min, d.max), (-16394.0, 16373.5));
}

#[test]
fn bad_files_get_errors_that_say_where() {
    let cases = [
        ("BO_ 1 M: 8 A\n SG_ S : 60|8@1+ (1,0) [0|0] \"\" B\n", "does not fit"),
        (
            "BO_ 1 M: 8 A\n SG_ S : 0|8@1+ (1,0) [0|0] \"\" B\n SG_ T : 4|8@1+ (1,0) [0|0] \"\" B\n",
            "overlaps",
        ),
        ("BO_ 1 M: 8 A\n SG_ S : 0|8@1+ (0,0) [0|0] \"\" B\n", "factor"),
        ("BO_ 1 M: 8 A\n SG_ S : 0|8@1+ (1,0) [5|1] \"\" B\n", "range"),
        ("BO_ 1 M: 9 A\n", "length"),
        ("BO_ 1 M: 8 A\nBO_ 1 N: 8 A\n", "two messages"),
        ("BO_ 1 M: 8 A\nBO_ 2 M: 8 A\n", "twice"),
        (
            "BO_ 1 M: 8 A\n SG_ S : 0|8@1+ (1,0) [0|0] \"\" B\n\nBA_DEF_ BO_ \"E2E_DataID\" INT 0 65535;\nBA_ \"E2E_DataID\" BO_ 1 7;\n",
            "E2E_CounterSignal",
        ),
        ("this is not a DBC", "parse"),
    ];
    for (body, want) in cases {
        match load(body) {
            Ok(_) => panic!("accepted: {body}"),
            Err(e) => {
                let text = e.to_string();
                assert!(text.contains(want), "error {text:?} lacks {want:?}");
            }
        }
    }
}

#[test]
fn network_attributes_and_event_messages_come_through() {
    let codec = load(concat!(
        "BO_ 1 Cyc: 8 A\n SG_ S : 0|8@1+ (1,0) [0|0] \"\" B\n",
        "BO_ 2 Evt: 8 A\n SG_ T : 0|40@1+ (1,0) [0|0] \"us\" B\n\n",
        "CM_ BO_ 2 \"Sent on request.\";\n",
        "CM_ SG_ 2 T \"Simulated time.\";\n",
        "BA_DEF_ \"StepLength\" INT 1 100000;\n",
        "BA_DEF_ \"Ratio\" FLOAT 0 10;\n",
        "BA_DEF_ \"Mode\" ENUM \"Off\",\"On\";\n",
        "BA_DEF_ \"Unset\" STRING ;\n",
        "BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;\n",
        "BA_DEF_ BO_ \"GenMsgSendType\" ENUM \"Cyclic\",\"Spontaneous\";\n",
        "BA_DEF_DEF_ \"Ratio\" 2.5;\n",
        "BA_DEF_DEF_ \"Mode\" 0;\n",
        "BA_DEF_DEF_ \"GenMsgCycleTime\" 0;\n",
        "BA_ \"StepLength\" 1000;\n",
        "BA_ \"Mode\" 1;\n",
        "BA_ \"GenMsgCycleTime\" BO_ 1 10;\n",
        "BA_ \"GenMsgSendType\" BO_ 1 0;\n",
        "BA_ \"GenMsgCycleTime\" BO_ 2 0;\n",
        "BA_ \"GenMsgSendType\" BO_ 2 1;\n",
    ))
    .unwrap();
    use dct_signals::{AttrValue, SendType};
    assert_eq!(
        codec.network_attributes(),
        [
            ("StepLength".to_string(), AttrValue::Int(1000)),
            ("Ratio".to_string(), AttrValue::Float(2.5)),
            ("Mode".to_string(), AttrValue::Str("On".into())),
        ]
    );
    assert_eq!(codec.network_attribute("Unset"), None);
    let cyc = codec.message("Cyc").unwrap().def();
    assert_eq!(
        (cyc.cycle_time_ms, &cyc.send_type),
        (Some(10), &SendType::Cyclic)
    );
    let evt = codec.message("Evt").unwrap();
    let d = evt.def();
    // Cycle time 0 means none.
    assert_eq!(d.cycle_time_ms, None);
    assert_eq!(d.send_type, SendType::Other("Spontaneous".into()));
    assert_eq!(d.comment.as_deref(), Some("Sent on request."));
    let t = codec.signal_def(evt.signal("T").unwrap()).unwrap();
    assert_eq!(t.comment.as_deref(), Some("Simulated time."));
    assert_eq!(t.max, (1u64 << 40) as f64 - 1.0);
}

#[test]
fn missing_file_is_an_io_error() {
    let err = Codec::from_path("/nonexistent/dir/x.dbc").unwrap_err();
    assert!(matches!(err, LoadError::Io { .. }), "{err}");
}

#[test]
fn the_repo_file_loads_from_its_path() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../dbc/dct_bench.dbc");
    let codec = Codec::from_path(path).unwrap();
    assert_eq!(codec.len(), Codec::embedded().unwrap().len());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// Arbitrary text never panics the loader.
    #[test]
    fn arbitrary_text_never_panics(text in ".{0,400}") {
        let _ = Codec::from_dbc_str(&text);
    }

    /// The real file, damaged anywhere (a cut, a byte replaced, a stretch deleted), loads
    /// or fails with an error, never panics.
    #[test]
    fn damaged_real_file_never_panics(at in 0usize..usize::MAX, len in 0usize..40, byte in any::<u8>(), mode in 0u8..3) {
        let mut bytes = dct_signals::DEFAULT_DBC.as_bytes().to_vec();
        let at = at % bytes.len();
        match mode {
            0 => bytes.truncate(at),
            1 => bytes[at] = byte,
            _ => { let end = (at + len).min(bytes.len()); bytes.drain(at..end); }
        }
        let text = String::from_utf8_lossy(&bytes);
        let _ = Codec::from_dbc_str(&text);
    }
}
