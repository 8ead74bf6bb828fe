//! The bench's integration tests, one module per subject, built as one test binary: each
//! `tests/*.rs` file used to be a binary of its own, linked at opt-level 3 against the whole
//! bench, and building them was most of CI's wall time. nextest still runs every test in a
//! process of its own; filter a subject by its module, e.g.
//! `cargo nextest run --test integration -E 'test(/^virtual_time::/)'`.

// Counts allocations on the threads a test watches (bus_exchange, tcu_node): a per-thread
// count, so the other modules' tests are not affected by it.
#[global_allocator]
static GLOBAL: dct_testkit::CountingAlloc = dct_testkit::CountingAlloc;

mod common;

mod bench_fault;
mod bench_frames;
mod bus_exchange;
mod campaign;
mod cli_errors;
mod deploy;
mod drive_cycle;
mod golden;
mod paper_report;
mod paper_results;
mod realtime;
mod replay;
mod scenarios;
mod signals;
mod streaming;
mod tcu_node;
mod tune_restore;
mod vcan_e2e;
mod verdicts;
mod virtual_time;
mod virtual_time_pair;
