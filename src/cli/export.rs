//! `pbf-server export`: a recording's frames as surface meshes or particle files.

use std::path::PathBuf;

use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};

use super::exporter::{Export, ExportRequest, What};
use pbf_surface::SurfaceOverrides;

use super::thread_pool;

/// What `export` writes.
#[derive(clap::ValueEnum, Clone, Copy)]
pub(crate) enum ExportWhat {
    /// The fluid's surface, reconstructed by marching cubes over an SPH level set.
    Mesh,
    /// The particles as recorded, with their speeds when recorded.
    Particles,
}

#[derive(clap::Args)]
pub(crate) struct ExportArgs {
    /// The recording (an MCAP file of this server, finished or not).
    recording: PathBuf,
    /// The directory to write into (created when missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Meshes or particles.
    #[arg(long, value_enum, default_value = "mesh")]
    what: ExportWhat,
    /// File format: ply, obj or vtk for meshes; ply, vtk or bgeo for particles.
    #[arg(long, default_value = "ply")]
    format: String,
    /// One file every this many recorded frames.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    every: u32,
    /// First simulated time to export, s (default: the first frame).
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    from: Option<f64>,
    /// Last simulated time to export, s (default: the last frame).
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    to: Option<f64>,
    /// Overwrite files of the same names in DIR.
    #[arg(long)]
    force: bool,
    /// Particle radius r, m: each particle stands for a volume (2 r)³ (default: half the
    /// recording's particle spacing).
    #[arg(long, value_name = "M")]
    particle_radius: Option<f32>,
    /// Smoothing length, m: the kernel reaches twice it (default: half the recording's
    /// smoothing radius h).
    #[arg(long, value_name = "M")]
    smoothing_length: Option<f32>,
    /// Marching-cubes cell edge, m (default: 0.75 x the particle radius).
    #[arg(long, value_name = "M")]
    cube_size: Option<f32>,
    /// Surface density as a fraction of the rest density (default 0.6).
    #[arg(long, value_name = "FRACTION")]
    iso_level: Option<f32>,
    /// Threads for the reconstruction (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
}

/// Runs `export`: plans every file first (nothing is written if the plan fails), then
/// writes them under a progress bar.
pub(crate) fn export(args: ExportArgs) -> Result<()> {
    let request = ExportRequest {
        recording: args.recording.clone(),
        out: args.out.clone(),
        what: match args.what {
            ExportWhat::Mesh => What::Mesh,
            ExportWhat::Particles => What::Particles,
        },
        format: Some(args.format.clone()),
        every: args.every,
        from: args.from,
        to: args.to,
        force: args.force,
        surface: SurfaceOverrides {
            particle_radius: args.particle_radius,
            smoothing_length: args.smoothing_length,
            cube_size: args.cube_size,
            iso_level: args.iso_level,
        },
    };
    let pool = thread_pool(args.threads)?;
    // Everything is checked before the first file is written.
    let plan = Export::plan(&request)?;
    let total = plan.frames().len() as u64;
    let bar = ProgressBar::new(total).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} frames  {per_sec}  eta {eta}  {msg}")
            .expect("a valid template"),
    );
    let unit = match request.what {
        What::Mesh => "triangles",
        What::Particles => "particles",
    };
    let summary = pool.install(|| {
        plan.run(&mut |_, count| {
            bar.set_message(format!("{count} {unit}"));
            bar.inc(1);
        })
    });
    bar.finish_and_clear();
    let summary = summary?;
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
        return Ok(());
    }
    let per_frame = summary.seconds / summary.frames.max(1) as f64;
    match request.what {
        What::Mesh => println!(
            "exported {} meshes ({}) into {}: {} triangles ({} per frame), {:.1} MB, in {:.1} s ({:.0} ms per frame)",
            summary.frames,
            summary.format,
            summary.out,
            summary.triangles,
            summary.triangles / summary.frames.max(1) as u64,
            summary.bytes as f64 / 1e6,
            summary.seconds,
            per_frame * 1e3
        ),
        What::Particles => println!(
            "exported {} particle files ({}) into {}: {} particles ({} per frame), {:.1} MB, in {:.1} s",
            summary.frames,
            summary.format,
            summary.out,
            summary.vertices,
            summary.vertices / summary.frames.max(1) as u64,
            summary.bytes as f64 / 1e6,
            summary.seconds
        ),
    }
    if let Some(s) = &summary.surface {
        println!(
            "surface: particle radius {} m, smoothing length {} m, cube {} m, iso level {}",
            s.particle_radius, s.smoothing_length, s.cube_size, s.iso_level
        );
    }
    Ok(())
}
