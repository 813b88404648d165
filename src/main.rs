//! The `iicurv` binary: parse, dispatch to [`iicurv::cli`], map errors to an exit code.
fn main() {
    std::process::exit(iicurv::cli::main());
}
