fn main() -> std::process::ExitCode {
    pickcell::cli::run()
}
