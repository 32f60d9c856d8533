//! The `pargcn` command line: parameterize a cloud, evaluate the methods in the paper's
//! Table-1 layout, benchmark the stages. Every subcommand calls the library; nothing here
//! computes.

use clap::{Parser, Subcommand};
use pargcn::pipeline::{MethodName, Request, parameterize};
use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "pargcn",
    version,
    about = "Meshless parameterization and surface fitting of scattered point clouds"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Parameterize one cloud: read a request (DESIGN §5, JSON) from FILE or `-` (stdin),
    /// print the response as JSON on stdout.
    Parameterize {
        /// The request file, or `-` for standard input.
        file: String,
        /// Override the request's `method`.
        #[arg(long, value_parser = ["pargcn", "lpsp", "recd", "uniform"])]
        method: Option<String>,
        /// Override the request's `radius`.
        #[arg(long)]
        radius: Option<f64>,
        /// Override the request's `postprocess`.
        #[arg(long)]
        postprocess: Option<bool>,
        /// Pretty-print the response.
        #[arg(long)]
        pretty: bool,
    },
    /// Mean Bézier MSE of each method, with and without post-processing, on synthetic clouds
    /// of degree 2..5 (exact and noisy: the paper's Table 1, rows a and b) or on case files.
    Eval(pargcn::eval::EvalArgs),
    /// Time each stage and the whole pipeline at several sizes, with peak memory.
    Bench(pargcn::bench::BenchArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // The pipeline parallelizes over points itself; faer's own threads would only add their
    // wake-up latency to the small dense fits and did not speed up the sparse LU (measured
    // at 20k unknowns: 99 ms on one thread, 142 ms on two).
    faer::set_global_parallelism(faer::Par::Seq);
    let result = match cli.command {
        Command::Parameterize {
            file,
            method,
            radius,
            postprocess,
            pretty,
        } => run_parameterize(&file, method, radius, postprocess, pretty),
        Command::Eval(args) => pargcn::eval::main(&args),
        Command::Bench(args) => pargcn::bench::main(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run_parameterize(
    file: &str,
    method: Option<String>,
    radius: Option<f64>,
    postprocess: Option<bool>,
    pretty: bool,
) -> Result<(), String> {
    let text = if file == "-" {
        let mut s = String::new();
        std::io::stdin()
            .read_to_string(&mut s)
            .map_err(|e| format!("reading stdin: {e}"))?;
        s
    } else {
        std::fs::read_to_string(PathBuf::from(file)).map_err(|e| format!("reading {file}: {e}"))?
    };
    let mut request: Request =
        serde_json::from_str(&text).map_err(|e| format!("malformed request: {e}"))?;
    if let Some(m) = method {
        request.method = serde_json::from_value::<MethodName>(serde_json::Value::String(m))
            .map_err(|e| e.to_string())?;
    }
    if radius.is_some() {
        request.radius = radius;
    }
    if postprocess.is_some() {
        request.postprocess = postprocess;
    }
    let response =
        parameterize(&request).map_err(|e| format!("{} ({}, at {})", e, e.kind(), e.field()))?;
    let out = if pretty {
        serde_json::to_string_pretty(&response)
    } else {
        serde_json::to_string(&response)
    };
    println!("{}", out.map_err(|e| e.to_string())?);
    Ok(())
}
