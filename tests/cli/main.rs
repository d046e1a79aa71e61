//! The `volslice` command line: inspect, render --stats, compare, its error messages and exit
//! codes, and the sweep.
//!
//! One binary with a module per area (tests/common/harness.rs): it builds and links once,
//! and its trials share one context per backend.

#[path = "../common/mod.rs"]
mod common;

mod cli_inspect;
mod cli_stats;
mod compare;
mod reliability;
mod sweep_smoke;

fn main() -> std::process::ExitCode {
    common::harness::run_groups(vec![
        ("cli_inspect", cli_inspect::tests()),
        ("cli_stats", cli_stats::tests()),
        ("compare", compare::tests()),
        ("reliability", reliability::tests()),
        ("sweep_smoke", sweep_smoke::tests()),
    ])
}
