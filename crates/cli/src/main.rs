//! The `ptswarm` binary; everything lives in the `ptswarm-cli` library.
fn main() -> std::process::ExitCode {
    ptswarm_cli::main()
}
