//! hivc-bench: the HIL bench controller's command line. It parses, dispatches and exits:
//! 0 completed, 1 aborted (the reason is printed and in `manifest.json`), 2 bad input
//! (nothing moved, no folder). The commands are in `hivc_bench::cli`, one file each.

use std::process::ExitCode;

use clap::Parser;
use hivc_bench::cli::args::Cli;
use hivc_bench::cli::dispatch::dispatch;
use hivc_bench::output::terminal::say_err;

fn main() -> ExitCode {
    match dispatch(Cli::parse().cmd) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            for line in e.to_string().lines() {
                say_err(&if line.starts_with("aborted") {
                    line.to_string()
                } else {
                    format!("error: {line}")
                });
            }
            e.code()
        }
    }
}
