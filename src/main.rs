//! The `pargcn` command line: parameterize a cloud, evaluate the methods in the paper's
//! Table-1 layout, benchmark the stages. Every subcommand calls the library; nothing here
//! computes.

use clap::{Parser, Subcommand};
use pargcn::formats::{AnswerFormat, PointFormat, request_from_file, write_answer};
use pargcn::model::checkpoint::{ModelInfo, load, save};
use pargcn::model::{Models, PargcnConfig};
use pargcn::pipeline::MethodName;
use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;

/// jemalloc, tuned in .cargo/config.toml (see `pargcn::allocator` for why and how).
#[cfg(not(feature = "mimalloc"))]
#[global_allocator]
static ALLOCATOR: pargcn::allocator::Jemalloc = pargcn::allocator::Jemalloc;
/// mimalloc instead, only to rerun the allocator comparison.
#[cfg(feature = "mimalloc")]
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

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

/// How long one LAZ file may take to decompress (a valid 10-million-point file takes a few
/// seconds).
const LAZ_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(60);

#[derive(Subcommand)]
enum Command {
    /// Decompress the LAS/LAZ file on stdin for a parent pargcn (`formats::laz_child`): its
    /// points on stdout as f64 triples, or its error as JSON on stderr.
    #[command(hide = true)]
    LazChild {
        /// The most points to read.
        max_points: usize,
    },
    /// Parameterize one cloud: read a request (DESIGN §5, JSON) or a point file (PLY, XYZ,
    /// PTS, TXT, CSV, OBJ, PCD, LAS, LAZ, E57) from FILE or `-` (stdin, JSON), print the
    /// response as JSON on stdout, and with --output write the surface as a file too.
    Parameterize {
        /// The request or point file, or `-` for a request on standard input.
        file: String,
        /// A JSON object of request fields (`fit`, `correction`, `method`, `boundary`, ...)
        /// without `points`: the options for a point file, or overrides of a request's fields.
        #[arg(long)]
        options: Option<PathBuf>,
        /// Also write the answer to this file, in the format its extension names: .step/.stp,
        /// .igs/.iges, .obj, .stl (a triangulation of the surface) or .csv (the parameters).
        #[arg(long)]
        output: Option<PathBuf>,
        /// The grid of the .obj and .stl triangulations: resolution² cells, two triangles each.
        #[arg(long)]
        resolution: Option<usize>,
        /// Override the request's `method`.
        #[arg(long, value_enum)]
        method: Option<MethodName>,
        /// Override the request's `radius`.
        #[arg(long)]
        radius: Option<f64>,
        /// Override the request's `postprocess`.
        #[arg(long)]
        postprocess: Option<bool>,
        /// Pretty-print the response.
        #[arg(long)]
        pretty: bool,
        /// Directory of models (`<name>/<version>/model.json` + `model.mpk`) for
        /// `"method": "pargcn"`, beside the embedded default; the request's `model` picks one.
        #[arg(long, env = "PARGCN_MODELS")]
        models: Option<PathBuf>,
    },
    /// Create or inspect model checkpoints.
    #[command(subcommand)]
    Model(ModelCommand),
    /// Mean Bézier MSE of each method, with and without post-processing, on synthetic clouds
    /// of degree 2..5 (exact and noisy: the paper's Table 1, rows a and b) or on case files.
    Eval(pargcn::eval::EvalArgs),
    /// Time each stage and the whole pipeline at several sizes, with peak memory.
    Bench(pargcn::bench::BenchArgs),
    /// Serve the HTTP API (DESIGN §5) with the embedded default model and any under --models.
    Serve(pargcn::service::ServeArgs),
    /// Exit 0 if a server answers GET /healthz with 200 (for container health checks).
    Healthcheck {
        /// The server's address.
        #[arg(long, env = "PARGCN_ADDR", default_value = "127.0.0.1:8080")]
        addr: String,
        /// Seconds to wait for the answer.
        #[arg(long, default_value_t = 2.0)]
        timeout: f64,
    },
    /// Train the PARGCN network on synthetic clouds made on the fly (a separate process: the
    /// server never trains); writes a checkpoint per epoch and keeps the best.
    Train(pargcn::train::TrainArgs),
}

#[derive(Subcommand)]
enum ModelCommand {
    /// Write a freshly initialised (untrained) network as a checkpoint.
    Init {
        /// The training degree d (K = 2d + 1 Chebyshev terms).
        #[arg(long, default_value_t = 2)]
        degree: usize,
        /// The checkpoint directory, e.g. models/pargcn-d2/0.
        #[arg(long)]
        out: PathBuf,
        /// Replace a checkpoint that is already in --out.
        #[arg(long)]
        force: bool,
        /// Name recorded in model.json (default: the directory's parent's name).
        #[arg(long)]
        name: Option<String>,
        /// Version recorded in model.json (default: the directory's name).
        #[arg(long)]
        version: Option<String>,
        /// Logits added before the softmax: `none` (the paper's network) or `lpsp` (with a
        /// zero output layer, so the untrained model gives LPSP's weights).
        #[arg(long, value_enum, default_value_t = pargcn::train::PriorArg::None)]
        prior: pargcn::train::PriorArg,
    },
    /// Print a checkpoint's metadata (after verifying it).
    Info {
        /// The checkpoint directory.
        dir: PathBuf,
    },
    /// Make a model of a models directory its default (writes `DIR/DEFAULT`, which a server
    /// serving DIR reloads), after verifying that it loads.
    Promote {
        /// The model, `name@version`.
        model: String,
        /// The models directory (`<name>/<version>/`).
        #[arg(long, env = "PARGCN_MODELS")]
        models: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("PARGCN_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    // The pipeline parallelizes over points itself; faer's own threads would only add their
    // wake-up latency to the small dense fits and did not speed up the sparse LU (`pargcn
    // bench --kernels`, 20k unknowns: one thread 1.2–1.6× faster than two).
    faer::set_global_parallelism(faer::Par::Seq);
    if let Command::LazChild { max_points } = cli.command {
        return pargcn::formats::laz_child::child_main(max_points);
    }
    // A corrupt LAZ stream can overflow the decompressor's stack, which aborts the process
    // that runs it: this one reads point files from others, so it decompresses in a child.
    if let Some(isolation) = pargcn::formats::laz_child::own_child(LAZ_TIMEOUT) {
        pargcn::formats::laz_child::isolate(isolation);
    }
    let result = match cli.command {
        Command::LazChild { .. } => unreachable!("answered above"),
        Command::Parameterize {
            file,
            options,
            output,
            resolution,
            method,
            radius,
            postprocess,
            pretty,
            models,
        } => run_parameterize(
            &file,
            options,
            output,
            resolution,
            method,
            radius,
            postprocess,
            pretty,
            models,
        ),
        Command::Model(command) => run_model(command),
        Command::Eval(args) => pargcn::eval::main(&args),
        Command::Bench(args) => pargcn::bench::main(&args),
        Command::Train(args) => pargcn::train::main(&args),
        Command::Serve(args) => pargcn::service::main(&args),
        Command::Healthcheck { addr, timeout } => pargcn::service::healthcheck(
            &addr,
            std::time::Duration::from_secs_f64(timeout.max(0.01)),
        ),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn run_parameterize(
    file: &str,
    options: Option<PathBuf>,
    output: Option<PathBuf>,
    resolution: Option<usize>,
    method: Option<MethodName>,
    radius: Option<f64>,
    postprocess: Option<bool>,
    pretty: bool,
    models: Option<PathBuf>,
) -> Result<(), String> {
    let bytes = if file == "-" {
        let mut s = Vec::new();
        std::io::stdin()
            .read_to_end(&mut s)
            .map_err(|e| format!("reading stdin: {e}"))?;
        s
    } else {
        std::fs::read(PathBuf::from(file)).map_err(|e| format!("reading {file}: {e}"))?
    };
    let format = if file == "-" || file.to_ascii_lowercase().ends_with(".json") {
        None
    } else {
        Some(PointFormat::from_name(file).ok_or_else(|| {
            pargcn::Error::UnknownFormat {
                name: file.to_string(),
                known: pargcn::formats::POINT_EXTENSIONS,
            }
            .to_string()
        })?)
    };
    let answer = match &output {
        Some(path) => Some(
            AnswerFormat::from_name(&path.to_string_lossy()).ok_or_else(|| {
                format!(
                    "--output {}: the extension names no format; use one of {}",
                    path.display(),
                    pargcn::formats::ANSWER_EXTENSIONS
                )
            })?,
        ),
        None => None,
    };
    let options = match &options {
        Some(path) => {
            std::fs::read(path).map_err(|e| format!("reading {}: {e}", path.display()))?
        }
        None => Vec::new(),
    };
    let mut request =
        request_from_file(&bytes, format, &options, usize::MAX).map_err(|e| match e {
            pargcn::pipeline::request::JsonError::Malformed(e) => format!("malformed request: {e}"),
            pargcn::pipeline::request::JsonError::Invalid(e) => e.to_string(),
        })?;
    if let Some(m) = method {
        request.method = m;
    }
    if radius.is_some() {
        request.radius = radius;
    }
    if postprocess.is_some() {
        request.postprocess = postprocess;
    }
    let (models, broken) =
        Models::with_embedded(models.as_deref(), &pargcn::model::inference_device());
    for (path, e) in broken {
        eprintln!("warning: skipping {}: {e}", path.display());
    }
    let pargcn::pipeline::Answer { shape, response } =
        pargcn::pipeline::answer(&request, &pargcn::Context::with_models(&models))
            .map_err(|e| format!("{} ({}, at {})", e, e.kind(), e.field()))?;
    let out = if pretty {
        serde_json::to_string_pretty(&response)
    } else {
        serde_json::to_string(&response)
    };
    emit(&out.map_err(|e| e.to_string())?);
    if let (Some(path), Some(answer)) = (output, answer) {
        let file = write_answer(
            answer,
            &shape,
            &response.params,
            &request.points,
            resolution,
        )
        .map_err(|e| format!("{} ({}, at {})", e, e.kind(), e.field()))?;
        std::fs::write(&path, file).map_err(|e| format!("writing {}: {e}", path.display()))?;
    }
    Ok(())
}

/// Prints `text` and a newline on stdout. A reader that went away (`pargcn model info | head`)
/// ends the program quietly with success, as `cat` and `grep` do, instead of a panic.
fn emit(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = writeln!(out, "{text}").and_then(|_| out.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: writing standard output: {e}");
        std::process::exit(1);
    }
}

fn run_model(command: ModelCommand) -> Result<(), String> {
    let device = pargcn::model::inference_device();
    match command {
        ModelCommand::Init {
            degree,
            out,
            name,
            version,
            prior,
            force,
        } => {
            if !force && (out.join("model.json").exists() || out.join("model.mpk").exists()) {
                return Err(format!(
                    "{} already holds a checkpoint; pass --force to replace it",
                    out.display()
                ));
            }
            if !(1..=10).contains(&degree) {
                return Err(format!("--degree must be in 1..=10, got {degree}"));
            }
            let config = PargcnConfig::new().with_degree(degree);
            let prior = pargcn::model::Prior::from(prior);
            let model = match prior {
                pargcn::model::Prior::None => config.init(&device),
                pargcn::model::Prior::Lpsp => config.init(&device).with_zero_output(),
            };
            let info = ModelInfo {
                train: serde_json::json!({ "trained": false, "note": "freshly initialised by `pargcn model init`" }),
                ..ModelInfo::for_directory(
                    &out,
                    name,
                    version,
                    &config,
                    pargcn::pipeline::DEFAULT_RADIUS,
                    prior,
                    pargcn::model::pargcn::PRIOR_FLOOR,
                )
            };
            let info = save(&out, &model, &config, info).map_err(|e| e.to_string())?;
            emit(&serde_json::to_string_pretty(&info).map_err(|e| e.to_string())?);
            Ok(())
        }
        ModelCommand::Promote { model, models } => {
            pargcn::model::registry::promote(&models, &model, &device)?;
            emit(&format!(
                "{model} is the default model of {}",
                models.display()
            ));
            Ok(())
        }
        ModelCommand::Info { dir } => {
            let checkpoint = load(&dir, &device).map_err(|e| e.to_string())?;
            emit(&serde_json::to_string_pretty(&checkpoint.info).map_err(|e| e.to_string())?);
            Ok(())
        }
    }
}
