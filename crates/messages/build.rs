//! Generates the message layer from the bench's DBC into OUT_DIR (`dct_bench.rs`), and,
//! for this crate's tests, from `tests/fixtures/next.dbc` (`fixture.rs`): the DBC with
//! what a new signal or an event-sent message brings, through the same generator.

use std::path::{Path, PathBuf};
use std::process::exit;

fn generate(manifest: &Path, dbc: &str, out: &Path) {
    let path = manifest.join(dbc);
    println!("cargo::rerun-if-changed={}", path.display());
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: cannot read {}: {e}", path.display());
            exit(1);
        }
    };
    let source = dbc.trim_start_matches("../../");
    match dct_messages_gen::generate(&text, source) {
        Ok(code) => {
            if let Err(e) = std::fs::write(out, code) {
                eprintln!("error: cannot write {}: {e}", out.display());
                exit(1);
            }
        }
        Err(e) => {
            eprintln!("error: {source}: {e}");
            exit(1);
        }
    }
}

fn main() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let out = PathBuf::from(std::env::var_os("OUT_DIR").unwrap_or_default());
    generate(
        &manifest,
        "../../dbc/dct_bench.dbc",
        &out.join("dct_bench.rs"),
    );
    generate(
        &manifest,
        "tests/fixtures/next.dbc",
        &out.join("fixture.rs"),
    );
}
