//! The `momo-data` binary: parse arguments, run the command, map the outcome to an exit code
//! (0 ok, 1 error, 2 usage). This is the only place that decides exit codes.

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches};
use momo_data::cli::{Cli, Command, Common};
use momo_data::outcome::Outcome;

fn main() -> ExitCode {
    // glibc maps every allocation over its mmap threshold (at most 32 MiB) afresh and unmaps
    // it on free, so each episode's frame buffers (tens of MiB) would be mapped, faulted in and
    // zeroed page by page again. Keeping freed memory below 256 MiB for the next episode takes
    // ~15 % off camera ingests for ~20 % more peak RSS (BENCHMARKS.md).
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only tunes the allocator; called before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 256 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 512 << 20);
    }
    // A signal only asks the work to stop; it unwinds on this thread, removing what it was
    // building, and the exit code is 130 whatever it had reached (src/interrupt.rs).
    momo_data::interrupt::install();
    let matches = Cli::command().get_matches();
    let name = matches.subcommand_name().unwrap_or("momo-data").to_string();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    let common = cli.common;
    let outcome = run(cli.command, &common);
    let code = match outcome {
        _ if momo_data::interrupt::requested() => {
            interrupted(matches!(outcome, Ok(Outcome::Ok(..))))
        }
        Ok(Outcome::Ok(text, json)) => match print_outcome(&common, &text, &json) {
            Ok(()) => ExitCode::SUCCESS,
            // A stdout that cannot take the summary (a full disk under `> file`) is an error,
            // not a panic; what the command wrote is committed all the same.
            Err(e) => {
                eprintln!(
                    "momo-data: error: {name}: stdout: writing the summary failed: {e} (the command itself had completed)"
                );
                ExitCode::from(1)
            }
        },
        Ok(Outcome::Failed(text, json)) => {
            let _ = print_outcome(&common, &text, &json);
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("momo-data: error: {name}: {}", message(&e));
            ExitCode::from(if e.is_usage() { 2 } else { 1 })
        }
    };
    // A signal while the summary was printed still makes it an interrupted run (flushed
    // here, so no write of ours comes after this check).
    let _ = std::io::Write::flush(&mut std::io::stdout());
    if momo_data::interrupt::requested() && code == ExitCode::SUCCESS {
        return interrupted(true);
    }
    code
}

/// The error and its causes, each said once: a library error that shows its source in its
/// own text (an I/O error on a path) does not repeat it.
fn message(e: &momo_data::error::Error) -> String {
    let mut out = String::new();
    let mut cause: Option<&dyn std::error::Error> = Some(e);
    while let Some(c) = cause {
        cause = c.source();
        let text = c.to_string();
        if out.is_empty() {
            out = text;
        } else if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
    }
    out
}

/// Exit code 130, and what the interrupted run left.
fn interrupted(committed: bool) -> ExitCode {
    eprintln!(
        "momo-data: interrupted; {}",
        if committed {
            "the output had been committed complete before the signal was seen"
        } else {
            "nothing was committed and partial outputs were removed"
        }
    );
    ExitCode::from(130)
}

/// Print the summary on stdout. A closed pipe (`| head`) is not a failure: the work is done.
fn print_outcome(common: &Common, text: &str, json: &serde_json::Value) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let written = if common.json {
        writeln!(out, "{}", serde_json::to_string_pretty(json).expect("json"))
    } else {
        out.write_all(text.as_bytes())
    }
    .and_then(|()| out.flush());
    match written {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => other,
    }
}

fn run(command: Command, common: &Common) -> momo_data::error::Result<Outcome> {
    use momo_data::error::Error;
    if let Some(n) = common.jobs {
        if n == 0 {
            return Err(Error::Usage("--jobs must be at least 1".into()));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| Error::io("(worker threads)", std::io::Error::other(e.to_string())))?;
    }
    momo_data::commands::dispatch::dispatch(command)
}
