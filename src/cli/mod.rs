//! The command line over the library: [`args`] is what the user typed, [`commands`] has one
//! function per command (argument handling plus library calls), [`progress`] shows the
//! library's progress. [`main`] maps every outcome to an exit code: 0 success, 1 failure
//! (reported once, with its cause, on stderr), 2 usage (what clap rejects: an unknown flag, a
//! malformed value); a panic is reported as an internal error with exit code 1, and SIGINT,
//! SIGTERM or SIGHUP remove the run's temporary files before it exits with 1.

pub mod args;
pub mod commands;
pub mod progress;

use args::{Args, Command};
use clap::Parser;
use std::io::Write;

/// Writes a line to stderr, ignoring a closed stream (never a panic).
#[macro_export]
#[doc(hidden)]
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

/// Entry point of the binary: returns the process exit code.
pub fn main() -> i32 {
    let args = match Args::try_parse() {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    let _ = ctrlc::set_handler(|| {
        crate::temp::remove_all();
        let _ = writeln!(std::io::stderr(), "iicurv: interrupted; temporary files removed");
        std::process::exit(1);
    });
    // Panics unwind (so that guards remove temporaries) and are reported once, as an internal
    // error, by the hook; the exit code stays 1.
    std::panic::set_hook(Box::new(|info| {
        let _ = writeln!(std::io::stderr(), "iicurv: internal error: {info}; please report it");
    }));
    // A file-size limit (ulimit -f) then fails the write with EFBIG, a reported error, instead
    // of killing the process.
    // SAFETY: setting a signal's disposition to SIG_IGN has no preconditions.
    unsafe { libc::signal(libc::SIGXFSZ, libc::SIG_IGN) };
    match std::panic::catch_unwind(|| run(args)) {
        Ok(Ok(())) => 0,
        // The reader of standard output (`-o -`, `man`, `completions`) stopped reading: not an
        // error of ours, and nothing to say.
        Ok(Err(e))
            if e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)) =>
        {
            0
        }
        Ok(Err(e)) => {
            say!("iicurv: error: {e:#}");
            1
        }
        Err(_) => 1,
    }
}

/// Runs one command (the binary's dispatch, without its signal and panic handling).
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::Curvature(a) => commands::curvature(&a, None),
        Command::Features(a) => commands::features(&a),
        Command::Curves(a) => commands::curves(&a),
        Command::Merge(a) => commands::merge(&a),
        Command::Demo(a) => commands::demo(&a),
        Command::Render(a) => commands::render(&a),
        Command::Completions { shell } => {
            clap_complete::generate(shell, &mut <args::Args as clap::CommandFactory>::command(), "iicurv", &mut std::io::stdout());
            Ok(())
        }
        Command::Man => {
            clap_mangen::Man::new(<args::Args as clap::CommandFactory>::command()).render(&mut std::io::stdout())?;
            Ok(())
        }
    }
}
