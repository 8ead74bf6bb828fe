//! Prints the code generated for a DBC: `cargo run -p dct-messages-gen --example print --
//! [PATH]` (default: the bench's DBC, embedded in dct-signals).

use std::process::ExitCode;

fn main() -> ExitCode {
    let path = std::env::args().nth(1);
    let text = match &path {
        Some(p) => match std::fs::read_to_string(p) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("print: cannot read {p}: {e}");
                return ExitCode::FAILURE;
            }
        },
        None => dct_signals::DEFAULT_DBC.to_string(),
    };
    let source = path.as_deref().unwrap_or("dbc/dct_bench.dbc");
    match dct_messages_gen::generate(&text, source) {
        Ok(code) => {
            print!("{code}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("print: {source}: {e}");
            ExitCode::FAILURE
        }
    }
}
