//! The `qpstack` command-line program; see [`qpstack_specs::cli`].

use std::process::ExitCode;

fn main() -> ExitCode {
    let (stdout, stderr) = (std::io::stdout(), std::io::stderr());
    qpstack_specs::cli::run(std::env::args_os(), &mut stdout.lock(), &mut stderr.lock())
}
