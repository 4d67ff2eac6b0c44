//! The `forcetrack` command line: thin glue over the library crates (errors via anyhow here,
//! typed errors below).

mod cli;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// The system allocator, counting allocations, so that `forcetrack bench` can report
/// allocations per step. Each thread counts its own (a thread-local add per allocation): a
/// counter shared by the threads of a sweep cost a third of its parallel speed-up, every
/// allocation bouncing the counter's cache line between the cores.
struct CountingAllocator;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    // A `Cell<u64>` has no destructor: the slot is usable for the thread's whole life.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: defers every call to `System`, only counting.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: the caller's contract is `System`'s.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Heap allocations (and reallocations) made so far by the calling thread.
pub fn allocations() -> u64 {
    ALLOCATIONS.try_with(Cell::get).unwrap_or(0)
}

/// forcetrack: force-tracking impedance control with variable target stiffness.
///
/// Reproduces and extends "Force Tracking Impedance Control with Variable Target Stiffness":
/// an impedance controller whose target stiffness adapts on line so that the contact force
/// tracks a desired value without knowing the environment. SI units throughout.
#[derive(Debug, Parser)]
#[command(
    name = "forcetrack",
    version,
    about,
    long_about,
    propagate_version = true
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
#[allow(clippy::large_enum_variant)] // parsed once; boxing buys nothing
enum Command {
    /// Runs the paper's seven simulations on the 7-DoF arm (and the literal law) in parallel,
    /// with the 1-D reference for each, and prints: scenario | the paper's claim | 1-D
    /// reference | 7-DoF simulation | verdict. Writes each run (CSV, summary, figures) and a
    /// markdown report with the plots into the output folder. This is the main job.
    Reproduce(cli::reproduce::ReproduceArgs),
    /// Runs one scenario under each force law and compares them: a table (max and RMS |e_f|
    /// in motion, e_ss, peak force, settling, recovery after a stiffness step, contact lost,
    /// the stability check's prediction and the outcome), JSON, an overlay plot of f(t) and a
    /// markdown table. Laws: pure impedance, the paper's law as written (literal), its
    /// equivalent-damping and wall-velocity feed-forward realizations, and two published
    /// peers (Jung, Hsia & Bonitz 2004; after Seraji & Colbaugh 1997). Every law runs, even one
    /// the stability check rejects; the watchdog stops a diverging one.
    Compare(cli::compare::Args),
    /// Runs one scenario: writes run.csv, summary.json, figure.png and figure.svg.
    ///
    /// Refuses gains that the stability check rejects, unless the scenario sets
    /// `expect_unstable = true`. A run the watchdog stops keeps its log, and its summary says
    /// `complete: false` with the reason.
    Run(cli::run::RunArgs),
    /// Renders a scenario offscreen (wgpu) into an MP4 and/or PNG frames, with a progress bar.
    ///
    /// Lit geometry of the arm and the wall, the contact force as an arrow coloured by the
    /// force error, markers at the desired (grey), compliant (blue) and actual (red) tool
    /// positions, and a live plot of f and f_d. Needs a graphics adapter (Mesa's lavapipe or
    /// llvmpipe work headless) and, for MP4, ffmpeg on PATH.
    #[cfg(feature = "render")]
    Render(cli::render::RenderArgs),
    /// Validates a scenario file (and everything it names) and runs the stability check,
    /// without simulating.
    Check(cli::check::CheckArgs),
    /// Times a scenario headless (or every bundled one): µs per physics step, split into
    /// physics, contact, control and inner loop, steps per second, the real-time factor, heap
    /// allocations per steady-state step and the peak resident memory. The run streams its
    /// rows into the on-line metrics only (no files), as `run` does.
    Bench(cli::bench::BenchArgs),
    /// Sampled-data stability check of a gain set, before any simulation.
    ///
    /// Builds the exact one-period map of the 1-D loop (impedance filter + realization of the
    /// force law + zero-order hold at the control period + optional one-period measurement
    /// delay + inner position loop + linear wall), reports its spectral radius at k_e, the
    /// dominant time constant, the predicted steady error f_d/(1 + k0·k_f), and the interval
    /// of environment stiffness over which the loop stays stable. Defaults are the paper's:
    /// (m, b, k0, k_f, k_v) = (1, 1e2, 1e3, 1e3, 26), T = 2 ms, k_e = 1e4 N/m, the
    /// wall-velocity feed-forward realization with k̄_e = 1e4 N/m, ideal inner loop. Also
    /// analyses the equivalent damping, the literal law, pure impedance and the two peers.
    ///
    /// Every option can also come from a TOML file (--config) with the same names in
    /// snake_case (e.g. `kf = 1000.0`, `inner_loop_hz = 20.0`); flags override the file.
    #[command(allow_negative_numbers = true)]
    Stability(cli::stability::Args),
    /// Runs the paper's seven simulations (Figs. 5-11) on the exact 1-D continuous-time model.
    ///
    /// Prints: case | the paper's claim | this model | verdict. The model is the paper's
    /// Fig. 2-(a): ideal inner loop, unilateral linear wall with stiffness steps and
    /// triangular burr/indent profiles, the continuous-time law integrated exactly.
    Reference(cli::reference::Args),
    /// Loads a URDF (or the bundled srs7 arm) and lists its bodies, joints and warnings.
    ///
    /// Shows what the simulator will build: URDF links merged into bodies across fixed joints,
    /// the generalized coordinates, limits and efforts, mimic couplings. Use it to check a
    /// third-party URDF (meshes found through --package-path) before writing a scenario.
    Robot(cli::robot::Args),
    /// Runs a parameter sweep: one scenario over a grid and/or a seeded random sample of
    /// overrides (any key of the scenario format, by dotted path), points in parallel.
    ///
    /// Writes one row per point (its values, the summary metrics, complete, stop_reason) to
    /// sweep.csv and sweep.json, prints a table sorted by the sweep's metric, and draws a
    /// heatmap of the metric over exactly two grid keys. A point the stability check rejects,
    /// or whose run fails, is a row with the reason, not a failure of the sweep. --shard I/N
    /// runs every N-th point (a Slurm array task); `forcetrack sweep merge DIR...` joins the
    /// shards. See docs/sweeps.md.
    Sweep(cli::sweep::Args),
    /// Wall files: export a wall's mesh as OBJ, or inspect a wall.
    #[command(subcommand)]
    Wall(cli::wall::Command),
}

/// The exit status of a process whose output pipe closed: 128 + SIGPIPE (13), what a shell
/// reports for a program that SIGPIPE killed, as `seq 1e9 | head -1` does.
const BROKEN_PIPE_STATUS: u8 = 141;

/// Whether `message` is the panic of `print!`/`println!` on a closed stdout (std writes
/// `failed printing to stdout: Broken pipe (os error 32)`).
fn is_broken_pipe_panic(message: &str) -> bool {
    message.starts_with("failed printing to stdout") && message.contains("Broken pipe")
}

/// A closed stdout (`forcetrack reference | head -1`) ends the process quietly with status
/// [`BROKEN_PIPE_STATUS`]: Rust ignores SIGPIPE, so a `println!` into a closed pipe panics,
/// and restoring the signal's default would take `unsafe` (denied in the workspace). This
/// hook exits on that one panic, before the default hook prints it; every other panic is
/// reported as before.
fn end_quietly_on_broken_pipe() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let message = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())
            .unwrap_or("");
        if is_broken_pipe_panic(message) {
            std::process::exit(i32::from(BROKEN_PIPE_STATUS));
        }
        default(info);
    }));
}

fn main() -> ExitCode {
    end_quietly_on_broken_pipe();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Reproduce(args) => cli::reproduce::run(args),
        Command::Run(args) => cli::run::run(args),
        Command::Compare(args) => cli::compare::run(args),
        Command::Check(args) => cli::check::run(args),
        #[cfg(feature = "render")]
        Command::Render(args) => cli::render::run(args),
        Command::Bench(args) => cli::bench::run(args),
        Command::Stability(args) => cli::stability::run(args),
        Command::Reference(args) => cli::reference::run(args),
        Command::Robot(args) => cli::robot::run(args),
        Command::Wall(command) => cli::wall::run(command),
        Command::Sweep(args) => cli::sweep::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // An explicit write into the closed pipe (not a `println!`): as above.
        Err(e)
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) =>
        {
            ExitCode::from(BROKEN_PIPE_STATUS)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
