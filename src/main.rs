//! The `pbf-server` command line: `serve` (the default), `run` (headless), `bench` (the solver
//! benchmark), `recover` (an unfinished recording into a finished one), `validate` (a
//! published law, run and fitted), `export` (a recording's frames as meshes or particle files).

use std::process::ExitCode;

use anyhow::{Context as _, Result};
use clap::{Parser, Subcommand};

mod cli;

use cli::bench::BenchArgs;
use cli::export::ExportArgs;
use cli::recover::RecoverArgs;
use cli::run::RunArgs;
use cli::serve::ServeArgs;
use cli::validate::ValidateArgs;
use pbf_sim::Simd;

#[derive(Parser)]
#[command(
    name = "pbf-server",
    version,
    about = "Position Based Fluids simulation, honey above all"
)]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// `serve`'s flags also work without the subcommand (`pbf-server --bind 0.0.0.0:8080`).
    #[command(flatten)]
    serve: ServeArgs,
}

#[derive(Subcommand)]
enum Command {
    /// Serve the API (and the demo honey sessions) until SIGINT or SIGTERM. The default.
    Serve(ServeArgs),
    /// Run a scene headless with a progress bar and print a summary.
    Run(RunArgs),
    /// Benchmark the solver: the dam break at several sizes (a 1 m water column, spacing
    /// 0.05 m, h 0.1 m, 4 iterations per sub-step), one scene from its start with --scene, or
    /// the surface reconstruction with --mesh.
    Bench(BenchArgs),
    /// Rewrite an unfinished recording (a crash, a kill) into a finished, indexed one: every
    /// frame up to its last flush.
    Recover(RecoverArgs),
    /// Run a validation against a published law and print the fit: `huppert` (a viscous
    /// puddle spreading on a no-slip floor, r_N ~ t^(1/8)).
    Validate(ValidateArgs),
    /// Write a recording's frames as surface meshes (marching cubes) or particle files, one
    /// file per frame (`frame_000042.ply`, by step), for Blender, Houdini or ParaView.
    Export(ExportArgs),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => e.exit(), // --help, --version
        Err(e) => {
            // One readable line, like every other error of this command.
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("invalid arguments");
            eprintln!("{first} (see --help)");
            return ExitCode::from(2);
        }
    };
    if !matches!(cli.command, None | Some(Command::Serve(_))) {
        end_quietly_on_a_closed_pipe();
    }
    if let Err(e) = choose_simd() {
        eprintln!("error: {e:#}");
        return ExitCode::from(2);
    }
    let outcome = match cli.command {
        Some(Command::Run(args)) => cli::run::run(args),
        Some(Command::Bench(args)) => cli::bench::bench_cmd(args),
        Some(Command::Recover(args)) => cli::recover::recover(args),
        Some(Command::Validate(args)) => cli::validate::validate(args),
        Some(Command::Export(args)) => cli::export::export(args),
        Some(Command::Serve(args)) => cli::serve::serve(args),
        None => cli::serve::serve(cli.serve),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One readable line: the error and its causes.
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// `PBF_SIMD=scalar|sse2|avx2|avx512` forces the solver's SIMD path for every world of this
/// process; unset (or empty), each uses the best this CPU runs (`Simd::best`).
fn choose_simd() -> Result<()> {
    let Some(name) = std::env::var_os("PBF_SIMD") else {
        return Ok(());
    };
    let name = name.to_string_lossy();
    if name.trim().is_empty() {
        return Ok(());
    }
    let simd: Simd = name.parse().context("PBF_SIMD")?;
    Simd::set_default(simd);
    Ok(())
}

/// Rust ignores SIGPIPE, so a print to a closed pipe (`pbf-server bench | head`) panics. The
/// commands that print take the signal's default back, and end as `cat` does. Not the server:
/// it must outlive any one peer, and its sockets and logs keep their errors as errors.
fn end_quietly_on_a_closed_pipe() {
    #[cfg(unix)]
    // SAFETY: called once at start, before any thread exists; SIG_DFL is a valid disposition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
