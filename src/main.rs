//! The `sandhom` command line. Each subcommand lives in `cli/`; this file parses arguments,
//! runs the command and maps errors to exit codes: 2 for bad input (a file, a field, a value),
//! 1 for anything else.

mod cli;
mod huge_pages;

/// Large allocations on transparent huge pages where the kernel gives them only when asked
/// ([`huge_pages`]).
#[global_allocator]
static ALLOCATOR: huge_pages::HugePages = huge_pages::HugePages;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "sandhom",
    version,
    about = "From a grain shape to a continuum sand material"
)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the pipeline on built-in defaults (today: the four built-in grains and their mass
    /// properties, written to out/demo/).
    Demo(cli::demo::DemoArgs),
    /// Mass properties of a grain: volume, centroid, inertia, principal moments.
    Mass(cli::mass::MassArgs),
    /// A periodic packing under an imposed velocity gradient: series.csv, summary.json.
    Dem(cli::dem::DemArgs),
    /// One RVE test: packing, loading path, yield points (series.csv, summary.json).
    Rve(cli::rve::RveArgs),
    /// A grid of RVE tests in parallel, resumable: yield_points.csv, elastic.csv.
    Sweep(cli::sweep::SweepArgs),
    /// Fit a sweep's yield points and elastic moduli: a material card and plots.
    Fit(cli::fit::FitArgs),
    /// Run a material card in an MPM scene (column collapse, tilting slope, drum).
    Mpm(cli::mpm::MpmArgs),
    /// The live viewer: watch an RVE test, move the friction, record to Rerun.
    #[cfg(feature = "viewer")]
    View(cli::view::ViewArgs),
    /// Throughput benchmarks (one JSON line).
    Bench(cli::bench::BenchArgs),
}

fn main() -> ExitCode {
    let args = Args::parse();
    // A cap on the vector builds that is not one of the three is bad input, refused before
    // anything runs (the library would take it as no cap).
    if let Err(message) = sandhom::math::simd_from_env() {
        eprintln!("error: {message}");
        return ExitCode::from(2);
    }
    let result = match args.command {
        Command::Demo(a) => cli::demo::run(a),
        Command::Mass(a) => cli::mass::run(a),
        Command::Dem(a) => cli::dem::run(a),
        Command::Bench(a) => cli::bench::run(a),
        Command::Rve(a) => cli::rve::run(a),
        Command::Sweep(a) => cli::sweep::run(a),
        Command::Fit(a) => cli::fit::run(a),
        Command::Mpm(a) => cli::mpm::run(a),
        #[cfg(feature = "viewer")]
        Command::View(a) => cli::view::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(cli::exit_code(&err))
        }
    }
}
