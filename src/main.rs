//! The `radcal` command.
fn main() -> std::process::ExitCode {
    radcal::cli::run()
}
