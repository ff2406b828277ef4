//! Stenoscope's binary: parses arguments and hands off to the subcommands.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
