//! `check_codec` refuses a DBC that differs from the one the layer was generated from, in
//! anything encode or decode relies on, and names the difference.

use dct_messages::check_codec;
use dct_signals::{Codec, DEFAULT_DBC};

fn edited(from: &str, to: &str) -> Codec {
    let text = DEFAULT_DBC.replacen(from, to, 1);
    assert_ne!(text, DEFAULT_DBC, "the edit {from:?} applies");
    Codec::from_dbc_str(&text).expect("the edited DBC still loads")
}

#[test]
fn the_embedded_dbc_matches_the_generated_layer() {
    let codec = Codec::embedded().expect("embedded DBC");
    check_codec(&codec).expect("no difference");
    assert_eq!(codec.len(), dct_messages::LAYER.messages.len());
}

#[test]
fn every_kind_of_difference_is_named() {
    let rpm = "SG_ EngineSpeed : 16|16@1+ (0.25,0) [0|10000] \"rpm\"";
    let cases = [
        (rpm, "SG_ EngineSpeed : 16|16@1+ (0.25,0) [0|10000] \"rad/s\"", "EngineSpeed: unit"),
        (rpm, "SG_ EngineSpeed : 16|16@1+ (0.5,0) [0|10000] \"rpm\"", "EngineSpeed: factor"),
        (rpm, "SG_ EngineSpeed : 16|16@1+ (0.25,10) [0|10000] \"rpm\"", "EngineSpeed: offset"),
        (rpm, "SG_ EngineSpeed : 16|16@1+ (0.25,0) [0|8000] \"rpm\"", "EngineSpeed: max"),
        (rpm, "SG_ EngineSpeed : 16|16@1- (0.25,0) [0|10000] \"rpm\"", "EngineSpeed: signed"),
        (rpm, "SG_ EngineSpeed : 16|15@1+ (0.25,0) [0|8000] \"rpm\"", "EngineSpeed: length"),
        (rpm, "SG_ EngineSpeed : 23|16@0+ (0.25,0) [0|10000] \"rpm\"", "EngineSpeed: start bit"),
        (
            "SG_ PedalPosition : 48|8@1+ (0.4,0) [0|100] \"%\" TCU",
            "SG_ PedalPosition : 48|8@1+ (0.4,0) [0|100] \"%\" BENCH",
            "PedalPosition: receivers",
        ),
        (
            "BA_ \"GenMsgCycleTime\" BO_ 288 10;",
            "BA_ \"GenMsgCycleTime\" BO_ 288 20;",
            "BENCH_Engine: cycle time",
        ),
        (
            "BA_ \"GenMsgSendType\" BO_ 288 0;",
            "BA_ \"GenMsgSendType\" BO_ 288 1;",
            "BENCH_Engine: send type",
        ),
        (
            "BA_ \"E2E_DataID\" BO_ 288 4384;",
            "BA_ \"E2E_DataID\" BO_ 288 4385;",
            "BENCH_Engine: E2E",
        ),
        ("BO_ 288 BENCH_Engine: 8 BENCH", "BO_ 289 BENCH_Engine: 8 BENCH", "BENCH_Engine: id"),
        ("BO_ 288 BENCH_Engine: 8 BENCH", "BO_ 288 BENCH_Engine: 8 TCU", "transmitter"),
        ("4 \"Releasing\"", "4 \"Released\"", "SyncStateOdd: value table"),
        (
            "SG_ OilTemperature : 32|8@1+ (1,-40) [-40|200] \"degC\" TCU",
            "SG_ OilTemperature : 32|8@1+ (1,-40) [-40|200] \"degC\" TCU\n SG_ Grade : 40|8@1- (0.5,0) [-30|30] \"%\" TCU",
            "BENCH_Vehicle: signals",
        ),
        ("BO_ 768 BENCH_Status", "BO_ 769 BENCH_Status2", "BENCH_Status is missing"),
        ("BA_ \"Baudrate\" 500000;", "BA_ \"Baudrate\" 250000;", "network attributes"),
        ("BU_: BENCH TCU", "BU_: BENCH TCU GATEWAY", "nodes"),
    ];
    for (from, to, want) in cases {
        let err = check_codec(&edited(from, to)).expect_err(want);
        let text = err.to_string();
        assert!(text.contains(want), "{want:?} not in: {text}");
        assert!(text.contains("dbc/dct_bench.dbc"), "{text}");
    }
}
