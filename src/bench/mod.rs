//! `pargcn bench`: the time of each pipeline stage at m = 264, the whole pipeline at
//! n = 200, 2k, 20k and 100k interior points (r = 0.2·√(200/n), about 25 neighbours), the two
//! linear solvers side by side, and the peak memory of each size.
//!
//! Each size runs in a child process (`pargcn bench --one N`) so that its peak resident set
//! (VmHWM from /proc) is its own. Times are medians over repetitions after one warm-up run.
//! Nothing here asserts a time: it prints a table (or JSON) for people and CI logs.

use crate::fit::FitSpec;
use crate::geometry::{Cloud, ParameterSystem, RadiusGraph, Solver, WeightMethod, Weights};
use crate::pipeline::{Method, Options, run};
use crate::synth::{CloudSpec, bezier_cloud};
use serde::{Deserialize, Serialize};

pub mod correction;
pub mod kernels;
pub mod load;
pub mod network;
pub mod soak;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug, Clone)]
pub struct BenchArgs {
    /// Interior point counts for the end-to-end rows.
    #[arg(long, num_args = 1.., default_values_t = [200usize, 2_000, 20_000, 100_000])]
    pub sizes: Vec<usize>,
    /// Repetitions at up to 1,000 interior points (larger sizes scale this down); default 200
    /// end to end, 20 with --network, 10 with --correction and --kernels.
    #[arg(long)]
    pub reps: Option<usize>,
    /// Print JSON instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Run one size in this process and print its JSON row (used by the parent run).
    #[arg(long, hide = true)]
    pub one: Option<usize>,
    /// Benchmark the PARGCN network (forward, forward + backward, `pargcn` end to end)
    /// instead of the closed-form pipeline.
    #[arg(long)]
    pub network: bool,
    /// Benchmark the HTTP service under load (requests/s, p50/p99 latency, overhead over the
    /// library call) on this case file instead.
    #[arg(long, visible_alias = "server")]
    pub load: Option<PathBuf>,
    /// Requests per measurement with --load.
    #[arg(long, default_value_t = 400)]
    pub requests: usize,
    /// Run the server at saturation for this many seconds with valid and invalid requests
    /// mixed: requests/s, p50/p99, statuses, any 5xx, the server's RSS over time.
    #[arg(long)]
    pub soak: Option<f64>,
    /// Time 20 parameter corrections (sliding boundary) of the 4 × 4 and 19 × 19 fits on the
    /// real clouds of --cases instead.
    #[arg(long)]
    pub correction: bool,
    /// Time the choices that code comments justify (the SIMD line-graph kernels,
    /// thread pools, orderings), each against the alternative its comment names.
    #[arg(long)]
    pub kernels: bool,
    /// The directory of the case files, for --soak and --correction.
    #[arg(long, default_value = "../shared/cases/real")]
    pub cases: PathBuf,
    /// Only the lpsp pipeline and the first-solve comparison: skips the uniform and recd
    /// rows, whose dense systems take most of the time from 100k points on, and above 200k
    /// unknowns (the 1M row) every solver comparison but the two LUs and the multigrid.
    #[arg(long)]
    pub lpsp_only: bool,
}

/// One size's measurements, milliseconds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SizeRow {
    pub interior: usize,
    pub points: usize,
    pub radius: f64,
    pub edges: usize,
    pub reps: usize,
    /// Median stage times of `lpsp` + post-processing + bicubic Bézier.
    pub graph: f64,
    pub weights: f64,
    pub solve: f64,
    pub postprocess: f64,
    pub fit: f64,
    pub total: f64,
    /// Median end-to-end times of the other methods (with post-processing, bicubic fit).
    /// (`None` with --lpsp-only.)
    pub uniform_total: Option<f64>,
    pub recd_total: Option<f64>,
    /// The first (lpsp) solve with each solver: time and relative residual ‖b − Mx‖/‖b‖.
    pub lu_ms: f64,
    pub lu_residual: f64,
    pub faer_lu_ms: f64,
    pub faer_lu_residual: f64,
    /// (`None` with --lpsp-only above 200k unknowns.)
    pub bicgstab_ms: Option<f64>,
    pub bicgstab_residual: Option<f64>,
    /// The solver that `Solver::Auto` picks for this system.
    pub auto: String,
    /// The first lpsp solve with ILU(0)-BiCGSTAB from the right-hand side.
    #[serde(default)]
    pub ilu_ms: Option<f64>,
    #[serde(default)]
    pub ilu_residual: Option<f64>,
    /// A first solve on the radius graph's whole pattern (the network's and uniform
    /// weights'): what Auto factors, and ILU(0)-BiCGSTAB.
    #[serde(default)]
    pub dense_factor_ms: Option<f64>,
    #[serde(default)]
    pub dense_ilu_ms: Option<f64>,
    /// The post-processing solve (after the first lpsp solve), with what `Solver::Auto`
    /// factors and with ILU(0)-BiCGSTAB started from the first solve's parameters: ms and
    /// relative residual.
    #[serde(default)]
    pub post_factor_ms: f64,
    #[serde(default)]
    pub post_ilu_ms: Option<f64>,
    #[serde(default)]
    pub post_ilu_residual: Option<f64>,
    /// The multigrid-preconditioned BiCGSTAB on the same three systems: the first lpsp solve
    /// (ms, residual), the post-processing one from the first solve's parameters (ms,
    /// residual) and the radius graph's pattern (ms).
    #[serde(default)]
    pub amg_ms: f64,
    #[serde(default)]
    pub amg_residual: f64,
    #[serde(default)]
    pub post_amg_ms: f64,
    #[serde(default)]
    pub post_amg_residual: f64,
    #[serde(default)]
    pub dense_amg_ms: Option<f64>,
    /// Peak resident memory of the child process after the lpsp runs, MiB.
    pub peak_mib: f64,
}

pub(crate) fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median ms of `reps` calls of `f`, after one untimed warm-up call.
pub(crate) fn median_ms(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    median(
        (0..reps)
            .map(|_| {
                let t = std::time::Instant::now();
                f();
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    )
}

pub(crate) fn peak_mib() -> f64 {
    crate::service::metrics::proc_status_kib("self", "VmHWM")
        .map_or(f64::NAN, |kib| kib as f64 / 1024.0)
}

/// Relative residual of the parameter system for `x` (n × 2).
fn residual(system: &ParameterSystem, cloud: &Cloud, weights: &Weights, x: &[[f64; 2]]) -> f64 {
    let m = system.matrix(weights);
    let b = system.rhs(cloud, weights);
    let xm = faer::Mat::from_fn(x.len(), 2, |k, c| x[k][c]);
    let r = &b - &m * &xm;
    r.norm_l2() / b.norm_l2()
}

/// The synthetic cloud of every `pargcn bench` table: a Bézier patch of `degree` (3 for the
/// closed-form methods, 2 for the network's), `interior` interior points, seed 42, no noise.
pub(crate) fn bench_cloud(
    degree: usize,
    interior: usize,
) -> Result<crate::geometry::Cloud, String> {
    bezier_cloud(
        &CloudSpec {
            degree,
            interior,
            noise: 0.0,
        },
        42,
    )
    .to_cloud()
    .map_err(|e| e.to_string())
}

/// Measures one size in this process.
pub fn measure(interior: usize, reps: usize, lpsp_only: bool) -> Result<SizeRow, String> {
    let radius = crate::pipeline::scaled_radius(interior);
    let cloud = bench_cloud(3, interior)?;
    let options = Options {
        method: Method::Closed(WeightMethod::Lpsp),
        radius,
        postprocess: true,
        fit: Some(FitSpec::Bezier { degree: [3, 3] }),
        closest: false,
        ..Options::default()
    };
    let reps = if interior <= 1_000 {
        reps
    } else if interior <= 5_000 {
        (reps / 10).max(5)
    } else if interior <= 200_000 {
        3
    } else {
        1
    };
    let time_method = |method: Method| -> Result<(Vec<crate::pipeline::Timings>, usize), String> {
        let opts = Options {
            method,
            ..options.clone()
        };
        let warm = run(&cloud, &opts).map_err(|e| e.to_string())?;
        let mut t = Vec::with_capacity(reps);
        for _ in 0..reps {
            t.push(run(&cloud, &opts).map_err(|e| e.to_string())?.timings);
        }
        Ok((t, warm.diagnostics.edges))
    };
    let (lpsp, edges) = time_method(options.method)?;
    // The peak of the lpsp pipeline alone, before the denser uniform/recd systems run.
    let peak_lpsp = peak_mib();
    let pick = |f: fn(&crate::pipeline::Timings) -> f64| median(lpsp.iter().map(f).collect());
    let total_of = |method: WeightMethod| -> Result<Option<f64>, String> {
        if lpsp_only {
            return Ok(None);
        }
        let (t, _) = time_method(Method::Closed(method))?;
        Ok(Some(median(t.iter().map(|t| t.total).collect())))
    };
    let uniform_total = total_of(WeightMethod::Uniform)?;
    let recd_total = total_of(WeightMethod::Recd)?;

    // The two solvers on the first lpsp system.
    let graph = RadiusGraph::build(&cloud, radius).map_err(|e| e.to_string())?;
    let weights = Weights::compute(WeightMethod::Lpsp, &cloud, &graph);
    let solver_reps = reps.min(if interior <= 1_000 { reps } else { 3 });
    let compare = !(lpsp_only && interior > 200_000);
    // One solve of the system of `w` with `solver` from `guess`, timed (system set-up
    // included): the median ms and the relative residual of the last answer.
    let time_solve =
        |w: &Weights, solver: Solver, guess: Option<&[[f64; 2]]>| -> Result<(f64, f64), String> {
            let mut times = Vec::new();
            let mut last = Vec::new();
            for _ in 0..solver_reps {
                let t = Instant::now();
                let system = ParameterSystem::new(&cloud, w);
                last = system
                    .solve(&cloud, w, solver, guess)
                    .map_err(|e| e.to_string())?;
                times.push(t.elapsed().as_secs_f64() * 1e3);
            }
            let system = ParameterSystem::new(&cloud, w);
            Ok((median(times), residual(&system, &cloud, w, &last)))
        };
    let (lu_ms, lu_residual) = time_solve(&weights, Solver::Lu, None)?;
    let (faer_lu_ms, faer_lu_residual) = time_solve(&weights, Solver::FaerLu, None)?;
    let compared = |solver: Solver, w: &Weights, guess: Option<&[[f64; 2]]>| {
        compare.then(|| time_solve(w, solver, guess)).transpose()
    };
    let bicgstab = compared(Solver::Bicgstab, &weights, None)?;
    let ilu = compared(Solver::Ilu, &weights, None)?;
    let amg = time_solve(&weights, Solver::Amg, None)?;
    // The post-processing system at the first solve's parameters, warm start or not.
    let first =
        crate::geometry::solve_params(&cloud, &weights, Solver::Auto).map_err(|e| e.to_string())?;
    let post = crate::geometry::postprocess::postprocess_weights(&cloud, &first)
        .map_err(|e| e.to_string())?;
    let guess: Vec<[f64; 2]> = cloud.interior.iter().map(|&i| first[i as usize]).collect();
    let (post_factor_ms, _) = time_solve(&post, Solver::Auto, Some(&guess))?;
    let post_ilu = compared(Solver::Ilu, &post, Some(&guess))?;
    let post_amg = time_solve(&post, Solver::Amg, Some(&guess))?;
    // The network's pattern: every edge of the radius graph (uniform weights on it).
    let dense = Weights::compute(WeightMethod::Uniform, &cloud, &graph);
    let dense_factor = compared(Solver::Auto, &dense, None)?;
    let dense_ilu = compared(Solver::Ilu, &dense, None)?;
    let dense_amg = compared(Solver::Amg, &dense, None)?;
    let auto = match ParameterSystem::new(&cloud, &weights).auto_choice() {
        Solver::Lu => "M-LU",
        Solver::Dense => "dense LU",
        Solver::Ilu => "ILU(0)-BiCGSTAB",
        Solver::Amg => "AMG-BiCGSTAB",
        _ => "faer LU",
    };
    Ok(SizeRow {
        interior,
        points: cloud.len(),
        radius,
        edges,
        reps,
        graph: pick(|t| t.graph),
        weights: pick(|t| t.weights),
        solve: pick(|t| t.solve),
        postprocess: pick(|t| t.postprocess),
        fit: pick(|t| t.fit),
        total: pick(|t| t.total),
        uniform_total,
        recd_total,
        lu_ms,
        lu_residual,
        faer_lu_ms,
        faer_lu_residual,
        bicgstab_ms: bicgstab.map(|b| b.0),
        bicgstab_residual: bicgstab.map(|b| b.1),
        auto: auto.into(),
        ilu_ms: ilu.map(|i| i.0),
        ilu_residual: ilu.map(|i| i.1),
        dense_factor_ms: dense_factor.map(|d| d.0),
        dense_ilu_ms: dense_ilu.map(|d| d.0),
        post_factor_ms,
        post_ilu_ms: post_ilu.map(|p| p.0),
        post_ilu_residual: post_ilu.map(|p| p.1),
        amg_ms: amg.0,
        amg_residual: amg.1,
        post_amg_ms: post_amg.0,
        post_amg_residual: post_amg.1,
        dense_amg_ms: dense_amg.map(|d| d.0),
        peak_mib: peak_lpsp,
    })
}

/// Prints `rows` as pretty JSON with --json, else as `table` prints them.
fn show<T: Serialize + ?Sized>(json: bool, rows: &T, table: impl FnOnce(&T)) -> Result<(), String> {
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(rows).map_err(|e| e.to_string())?
        );
    } else {
        table(rows);
    }
    Ok(())
}

pub fn main(args: &BenchArgs) -> Result<(), String> {
    if let Some(seconds) = args.soak {
        let report = soak::run(seconds, &args.cases)?;
        show(args.json, &report, soak::print)?;
        return if report.server_errors == 0 && report.unexpected.is_empty() {
            Ok(())
        } else {
            Err("the soak saw unexpected answers (see above)".into())
        };
    }
    if let Some(case) = &args.load {
        let rows = load::run(case, args.requests)?;
        return show(args.json, &rows, |rows| load::print(rows, case));
    }
    if args.network {
        return network_main(args);
    }
    if args.kernels {
        let rows = kernels::run(args.reps.unwrap_or(10))?;
        return show(args.json, &rows, |rows| kernels::print(rows));
    }
    if args.correction {
        let rows = correction::run(&args.cases, args.reps.unwrap_or(10))?;
        return show(args.json, &rows, |rows| correction::print(rows));
    }
    if let Some(n) = args.one {
        let row = measure(n, args.reps.unwrap_or(200), args.lpsp_only)?;
        println!(
            "{}",
            serde_json::to_string(&row).map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    let reps = args.reps.unwrap_or(200).to_string();
    let mut extra = vec!["--reps", reps.as_str()];
    if args.lpsp_only {
        extra.push("--lpsp-only");
    }
    let rows: Vec<SizeRow> = in_children(&args.sizes, &extra)?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&rows).map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    let or_dash = |x: Option<f64>, precision: usize| {
        x.map_or("–".to_string(), |x| format!("{x:.precision$}"))
    };
    let or_dash_e = |x: Option<f64>| x.map_or("–".to_string(), |x| format!("{x:.2e}"));
    println!(
        "lpsp + post-processing + bicubic Bézier, median ms per stage (synthetic d = 3 cloud, r = 0.2·√(200/n))"
    );
    println!(
        "{:>8} {:>8} {:>9} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10} {:>10} {:>10} {:>9}",
        "n",
        "m",
        "edges",
        "reps",
        "graph",
        "weights",
        "solve",
        "post",
        "fit",
        "total",
        "uniform",
        "recd",
        "peak MiB"
    );
    for r in &rows {
        println!(
            "{:>8} {:>8} {:>9} {:>6} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>10.3} {:>10} {:>10} {:>9.1}",
            r.interior,
            r.points,
            r.edges,
            r.reps,
            r.graph,
            r.weights,
            r.solve,
            r.postprocess,
            r.fit,
            r.total,
            or_dash(r.uniform_total, 3),
            or_dash(r.recd_total, 3),
            r.peak_mib
        );
    }
    println!("\nfirst (lpsp) solve, median ms and relative residual ‖b − Mx‖/‖b‖");
    println!(
        "{:>8} {:>10} {:>10} {:>11} {:>11} {:>12} {:>12}  auto picks",
        "n", "M-LU ms", "M-LU res", "faer LU ms", "faer res", "BiCGSTAB ms", "BiCGSTAB res"
    );
    for r in &rows {
        println!(
            "{:>8} {:>10.3} {:>10.2e} {:>11.3} {:>11.2e} {:>12} {:>12}  {}",
            r.interior,
            r.lu_ms,
            r.lu_residual,
            r.faer_lu_ms,
            r.faer_lu_residual,
            or_dash(r.bicgstab_ms, 3),
            or_dash_e(r.bicgstab_residual),
            r.auto
        );
    }
    println!("\npost-processing solve (started from the first solve's parameters), median ms");
    println!(
        "{:>8} {:>14} {:>14} {:>12} {:>12} {:>12}",
        "n", "Auto", "ILU(0) BiCG", "ILU res", "AMG BiCG", "AMG res"
    );
    for r in &rows {
        println!(
            "{:>8} {:>14.3} {:>14} {:>12} {:>12.3} {:>12.2e}",
            r.interior,
            r.post_factor_ms,
            or_dash(r.post_ilu_ms, 3),
            or_dash_e(r.post_ilu_residual),
            r.post_amg_ms,
            r.post_amg_residual
        );
    }
    println!("\nfirst solve with preconditioned BiCGSTAB from the right-hand side, median ms");
    println!(
        "{:>8} {:>12} {:>12} {:>12} {:>12} {:>18} {:>18} {:>18}",
        "n",
        "lpsp ILU",
        "ILU res",
        "lpsp AMG",
        "AMG res",
        "radius graph Auto",
        "radius graph ILU",
        "radius graph AMG"
    );
    for r in &rows {
        println!(
            "{:>8} {:>12} {:>12} {:>12.3} {:>12.2e} {:>18} {:>18} {:>18}",
            r.interior,
            or_dash(r.ilu_ms, 3),
            or_dash_e(r.ilu_residual),
            r.amg_ms,
            r.amg_residual,
            or_dash(r.dense_factor_ms, 3),
            or_dash(r.dense_ilu_ms, 3),
            or_dash(r.dense_amg_ms, 3)
        );
    }
    Ok(())
}

fn network_main(args: &BenchArgs) -> Result<(), String> {
    if let Some(n) = args.one {
        let row = network::measure_network(n, args.reps.unwrap_or(20))?;
        println!(
            "{}",
            serde_json::to_string(&row).map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    let reps = args.reps.unwrap_or(20).to_string();
    let rows: Vec<network::NetworkRow> = in_children(&args.sizes, &["--network", "--reps", &reps])?;
    show(args.json, &rows, |rows| network::print(rows))
}

/// Runs `pargcn bench --one N <extra>` in a child process for each size and parses the JSON
/// row it prints, so that each size's peak memory is its own.
fn in_children<T: serde::de::DeserializeOwned>(
    sizes: &[usize],
    extra: &[&str],
) -> Result<Vec<T>, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut rows = Vec::new();
    for &n in sizes {
        eprintln!("bench {}: n = {n} ...", extra.join(" "));
        let out = std::process::Command::new(&exe)
            .args(["bench", "--one", &n.to_string()])
            .args(extra)
            .output()
            .map_err(|e| e.to_string())?;
        if !out.status.success() {
            return Err(format!(
                "bench at n = {n} failed: {}",
                String::from_utf8_lossy(&out.stderr)
            ));
        }
        rows.push(serde_json::from_slice(&out.stdout).map_err(|e| e.to_string())?);
    }
    Ok(rows)
}
