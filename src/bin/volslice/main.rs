//! The `volslice` command: render a scene with one method, compare every method, sweep the
//! speed-accuracy trade.

mod args;
mod compare_cmd;
mod convert_cmd;
#[cfg(feature = "mpi")]
mod distributed_cmd;
mod inspect_cmd;
mod render_cmd;
mod sweep_cmd;
#[cfg(feature = "viewer")]
mod view_cmd;

use clap::{Parser, Subcommand};

/// Texture-slicing direct volume rendering, measured against a ray-cast reference.
#[derive(Parser, Debug)]
#[command(name = "volslice", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render one scene with one method into a PNG or EXR.
    // A negative number is a value (and its flag's parser names the flag), not a flag.
    #[command(allow_negative_numbers = true)]
    Render(Box<render_cmd::RenderArgs>),
    /// Render one scene with every method side by side, with error maps against the CPU
    /// reference and a metrics table (the default scene when no volume is given).
    // A negative number is a value (and its flag's parser names the flag), not a flag.
    #[command(allow_negative_numbers = true)]
    Compare(Box<compare_cmd::CompareArgs>),
    /// Benchmark every method x sample distance x framebuffer format: GPU time, geometry CPU
    /// time, memory, error against the reference, fill-rate ratios; CSV, Pareto chart, report.
    // A negative number is a value (and its flag's parser names the flag), not a flag.
    #[command(allow_negative_numbers = true)]
    Sweep(Box<sweep_cmd::SweepArgs>),
    /// Open the interactive viewer (trackball, method switching, transfer-function editor).
    #[cfg(feature = "viewer")]
    // A negative number is a value (and its flag's parser names the flag), not a flag.
    #[command(allow_negative_numbers = true)]
    View(Box<view_cmd::ViewArgs>),
    /// Describe a volume file: dims, type, values, spacing, orientation in the patient frame
    /// (world-from-voxel matrix), histogram percentiles, the default transfer function.
    Inspect(inspect_cmd::InspectArgs),
    /// Convert a volume file into a multiscale OME-Zarr store (NGFF v0.5).
    Convert(convert_cmd::ConvertArgs),
    /// Print the GPU adapter volslice picks and what it can do.
    Info,
}

fn main() {
    env_logger_init();
    // A decoder's panic on a damaged file is reported as one error line, not panic text.
    volslice::io::quiet_guarded_panics();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(a) if a.distributed => distributed(*a),
        Command::Render(a) => render_cmd::run(*a),
        Command::Compare(a) => compare_cmd::run(*a),
        Command::Sweep(a) => sweep_cmd::run(*a),
        #[cfg(feature = "viewer")]
        Command::View(a) => view_cmd::run(*a),
        Command::Inspect(a) => inspect_cmd::run(a),
        Command::Convert(a) => convert_cmd::run(a),
        Command::Info => info(),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

/// `volslice render --distributed`: one rank of an MPI job, where volslice is built with MPI.
fn distributed(a: render_cmd::RenderArgs) -> anyhow::Result<()> {
    #[cfg(feature = "mpi")]
    return distributed_cmd::run(a);
    #[cfg(not(feature = "mpi"))]
    {
        let _ = a;
        anyhow::bail!(
            "--distributed needs a volslice built with MPI: cargo build --release --features \
             mpi (OpenMPI: apt-get install libopenmpi-dev openmpi-bin libclang-dev), then \
             mpirun -np N target/release/volslice render --distributed ..."
        )
    }
}

fn info() -> anyhow::Result<()> {
    use volslice::gpu::{composite, FormatChoice};
    let ctx = volslice::gpu::GpuContext::new(&Default::default())?;
    println!("{}", ctx.describe());
    let f = FormatChoice::Auto.resolve(&ctx);
    let path = f.composite_path(&ctx);
    println!(
        "default framebuffer (--format auto): {}, composited by the {}{}; slices per pass by default: axis {}, view {}",
        f.name(),
        path.name(),
        if path == volslice::gpu::CompositePath::Shader {
            " (two f32 images, \"over\" in the fragment shader: the device cannot blend it)"
        } else {
            " blend unit"
        },
        composite::default_slices_per_pass(volslice::Method::AxisAligned, path, true, false),
        composite::default_slices_per_pass(volslice::Method::ViewAligned, path, true, false),
    );
    println!(
        "volume formats, trilinear error against exact f64 interpolation (max, rms; units of the \
         texture's range; auto picks within {:.2e}):",
        volslice::gpu::FILTER_TOLERANCE
    );
    for p in ctx.format_probes() {
        println!(
            "  {:<9} max {:.2e}  rms {:.2e}{}",
            p.format.wgpu_name(),
            p.max_error,
            p.rms_error,
            if p.max_error <= volslice::gpu::FILTER_TOLERANCE {
                ""
            } else {
                "  (outside the tolerance)"
            }
        );
    }
    Ok(())
}

/// A minimal logger to stderr, honouring `RUST_LOG=warn|info|debug` for volslice's messages.
fn env_logger_init() {
    struct L(log::LevelFilter);
    impl log::Log for L {
        fn enabled(&self, m: &log::Metadata<'_>) -> bool {
            m.level() <= self.0
        }
        fn log(&self, r: &log::Record<'_>) {
            if self.enabled(r.metadata()) && r.target().starts_with("volslice") {
                eprintln!("{}: {}", r.level(), r.args());
            }
        }
        fn flush(&self) {}
    }
    let level = match std::env::var("RUST_LOG").as_deref() {
        Ok("debug") => log::LevelFilter::Debug,
        Ok("info") => log::LevelFilter::Info,
        Ok("error") => log::LevelFilter::Error,
        _ => log::LevelFilter::Warn,
    };
    let _ = log::set_boxed_logger(Box::new(L(level))).map(|()| log::set_max_level(level));
}
