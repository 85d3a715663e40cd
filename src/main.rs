//! hipso's binary: it only launches the command-line front.
fn main() -> std::process::ExitCode {
    hipso::cli::main()
}
