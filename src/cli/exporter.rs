//! The export behind `pbf-server export`: the frames of a recording as surface meshes or
//! particle files, one file per recorded frame, named by its step (`frame_000042.ply`), for
//! Blender, Houdini, Maya and ParaView.
//!
//! Everything a user can get wrong is checked before anything is written ([`Export::plan`]):
//! the file is a recording with frames, the time range lies inside it and holds a frame, the
//! format exists for what is exported, the reconstruction parameters are in range, and no file
//! would be overwritten without `force`. Then [`Export::run`] writes each frame under a hidden
//! temporary name and renames it, so a file of the final name is always whole. This module
//! computes and writes; the CLI prints.

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use thiserror::Error;

use pbf_record::reader::Topic;
use pbf_record::{Entry, RecordError, Recording};
use pbf_surface::formats::{write_mesh, write_particles};
use pbf_surface::{
    reconstruct, MeshFormat, ParticleFormat, SurfaceError, SurfaceOverrides, SurfaceParams,
};

/// What each exported file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum What {
    /// The fluid's surface, reconstructed by marching cubes.
    Mesh,
    /// The particles as recorded (positions, and speeds when the recording has them).
    Particles,
}

/// The format of the files, by what they hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Meshes.
    Mesh(MeshFormat),
    /// Particle clouds.
    Particles(ParticleFormat),
}

impl Format {
    /// The format named `name` for `what` (`ply`, `obj`, `vtk` for meshes; `ply`, `vtk`,
    /// `bgeo` for particles).
    pub fn new(what: What, name: &str) -> Result<Format, SurfaceError> {
        Ok(match what {
            What::Mesh => Format::Mesh(MeshFormat::from_name(name)?),
            What::Particles => Format::Particles(ParticleFormat::from_name(name)?),
        })
    }

    /// The files' extension.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Mesh(f) => f.name(),
            Format::Particles(f) => f.name(),
        }
    }
}

/// What to export, as `pbf-server export` takes it.
#[derive(Clone, Debug)]
pub struct ExportRequest {
    /// The recording (an MCAP file this server wrote, finished or not).
    pub recording: PathBuf,
    /// The directory the files go to (created when missing).
    pub out: PathBuf,
    /// Meshes or particles.
    pub what: What,
    /// The format's name (`ply` when none).
    pub format: Option<String>,
    /// Export every this many recorded frames of the range (at least 1).
    pub every: u32,
    /// The first simulated time to export, s (the first frame when none).
    pub from: Option<f64>,
    /// The last simulated time to export, s (the last frame when none).
    pub to: Option<f64>,
    /// Overwrite files of the same names.
    pub force: bool,
    /// Reconstruction parameters over the defaults from the recording's parameters.
    pub surface: SurfaceOverrides,
}

/// Why an export was refused or stopped.
#[derive(Debug, Error)]
pub enum ExportError {
    /// The recording cannot be read (not MCAP, not this server's, unreadable).
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The recording holds no frame.
    #[error("{0} holds no frames")]
    NoFrames(String),
    /// `--from` or `--to` lies outside the recording.
    #[error("{field} {value} s is outside the recording: allowed [{first}, {last}] s (its first and last frames)")]
    OutOfRange {
        /// `--from` or `--to`.
        field: &'static str,
        /// The value given, s.
        value: f64,
        /// Time of the first frame, s.
        first: f64,
        /// Time of the last frame, s.
        last: f64,
    },
    /// The range is inside the recording but holds no frame, or is reversed.
    #[error("no recorded frame between --from {from} s and --to {to} s")]
    EmptyRange {
        /// Start, s.
        from: f64,
        /// End, s.
        to: f64,
    },
    /// `--every` is 0.
    #[error("--every must be at least 1")]
    ZeroEvery,
    /// Files of the names the export would write exist already.
    #[error("{dir} already holds {count} of the files this export writes ({first} first); --force overwrites them")]
    Exists {
        /// The output directory.
        dir: String,
        /// How many of the files exist.
        count: usize,
        /// The first of them.
        first: String,
    },
    /// The output path exists and is not a directory.
    #[error("{0} exists and is not a directory")]
    NotADirectory(String),
    /// A format, a parameter or a reconstruction was refused.
    #[error(transparent)]
    Surface(#[from] SurfaceError),
    /// Writing a file failed (full disk, permissions).
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file or directory.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

fn io_error(path: &Path) -> impl Fn(std::io::Error) -> ExportError + '_ {
    move |source| ExportError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// A frame chosen for export.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Chosen {
    /// Its step (the recorded message sequence).
    pub step: u64,
    /// Its simulated time, ns.
    pub time_ns: u64,
}

/// A checked export, ready to run.
pub struct Export {
    recording: Recording,
    out: PathBuf,
    format: Format,
    /// The reconstruction's parameters (meshes only).
    surface: Option<SurfaceParams>,
    frames: Vec<Chosen>,
}

/// What an export wrote.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ExportSummary {
    /// Files written (one per frame).
    pub frames: usize,
    /// Triangles in all meshes (0 for particles).
    pub triangles: u64,
    /// Vertices in all meshes, or particles in all particle files.
    pub vertices: u64,
    /// Bytes written.
    pub bytes: u64,
    /// Wall time, s.
    pub seconds: f64,
    /// The directory.
    pub out: String,
    /// The format's name.
    pub format: &'static str,
    /// The reconstruction's parameters (meshes only).
    pub surface: Option<SurfaceParams>,
}

/// The name of the file of the frame at `step`.
pub fn file_name(step: u64, format: Format) -> String {
    format!("frame_{step:06}.{}", format.extension())
}

/// Seconds to the recording's nanoseconds.
fn to_ns(seconds: f64) -> u64 {
    pbf_record::writer::time_ns(seconds)
}

/// The recording's nanoseconds to seconds, rounded to the microsecond for people: the
/// recorded times are sums of f32 time steps, so step 30 of 1/60 s is 0.500000015 s.
fn to_seconds(ns: u64) -> f64 {
    (ns as f64 * 1e-3).round() * 1e-6
}

/// How far outside a time given in seconds a frame may lie and still count as at it, s: more
/// than the rounding of summed f32 time steps, far less than any time step.
const TOLERANCE: f64 = 1e-6;

impl Export {
    /// Checks the request against the recording and the output directory; writes nothing.
    pub fn plan(request: &ExportRequest) -> Result<Export, ExportError> {
        if request.every == 0 {
            return Err(ExportError::ZeroEvery);
        }
        let format = Format::new(request.what, request.format.as_deref().unwrap_or("ply"))?;
        let recording = Recording::open(&request.recording)?;
        if recording.frames == 0 {
            return Err(ExportError::NoFrames(
                request.recording.display().to_string(),
            ));
        }
        let surface = match request.what {
            What::Mesh => {
                Some(SurfaceParams::for_fluid(&recording.meta.params).with(&request.surface)?)
            }
            What::Particles => None,
        };
        let (first, last) = (
            to_seconds(recording.first_time_ns),
            to_seconds(recording.last_time_ns),
        );
        let inside = |field: &'static str, value: Option<f64>| -> Result<(), ExportError> {
            match value {
                Some(v) if !(v >= first - TOLERANCE && v <= last + TOLERANCE) => {
                    Err(ExportError::OutOfRange {
                        field,
                        value: v,
                        first,
                        last,
                    })
                }
                _ => Ok(()),
            }
        };
        inside("--from", request.from)?;
        inside("--to", request.to)?;
        let slack = to_ns(TOLERANCE);
        let from_ns = request
            .from
            .map_or(recording.first_time_ns, |t| to_ns(t).saturating_sub(slack));
        let to_ns = request
            .to
            .map_or(recording.last_time_ns, |t| to_ns(t).saturating_add(slack));
        let mut frames = Vec::new();
        if from_ns <= to_ns {
            let mut index = 0u64;
            for message in recording.messages_from(from_ns)? {
                let message = message?;
                if message.topic != Topic::Particles || message.log_time < from_ns {
                    continue;
                }
                if message.log_time > to_ns {
                    break;
                }
                if index.is_multiple_of(u64::from(request.every)) {
                    frames.push(Chosen {
                        step: u64::from(message.sequence),
                        time_ns: message.log_time,
                    });
                }
                index += 1;
            }
        }
        if frames.is_empty() {
            return Err(ExportError::EmptyRange {
                from: request.from.unwrap_or(first),
                to: request.to.unwrap_or(last),
            });
        }
        let out = request.out.clone();
        if out.exists() && !out.is_dir() {
            return Err(ExportError::NotADirectory(out.display().to_string()));
        }
        if !request.force {
            let existing: Vec<String> = frames
                .iter()
                .map(|f| file_name(f.step, format))
                .filter(|name| out.join(name).exists())
                .collect();
            if let Some(first) = existing.first() {
                return Err(ExportError::Exists {
                    dir: out.display().to_string(),
                    count: existing.len(),
                    first: first.clone(),
                });
            }
        }
        Ok(Export {
            recording,
            out,
            format,
            surface,
            frames,
        })
    }

    /// The frames it will write, in order.
    pub fn frames(&self) -> &[Chosen] {
        &self.frames
    }

    /// Writes every frame. `progress` is told after each file: files done, and the file's
    /// triangles (meshes) or particles. The reconstruction runs on the caller's rayon pool.
    pub fn run(&self, progress: &mut dyn FnMut(usize, u64)) -> Result<ExportSummary, ExportError> {
        let started = Instant::now();
        fs::create_dir_all(&self.out).map_err(io_error(&self.out))?;
        let mut summary = ExportSummary {
            frames: 0,
            triangles: 0,
            vertices: 0,
            bytes: 0,
            seconds: 0.0,
            out: self.out.display().to_string(),
            format: self.format.extension(),
            surface: self.surface,
        };
        let source = self
            .recording
            .path()
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut wanted = self.frames.iter().peekable();
        for message in self.recording.messages_from(self.frames[0].time_ns)? {
            let Some(&next) = wanted.peek() else {
                break;
            };
            let message = message?;
            if message.topic != Topic::Particles
                || message.log_time != next.time_ns
                || u64::from(message.sequence) != next.step
            {
                continue;
            }
            wanted.next();
            let chosen = next;
            let Entry::Frame { cloud, .. } = message.decode()? else {
                continue;
            };
            let comment = format!(
                "pbf-server {}: {source}, step {}, t = {} s",
                env!("CARGO_PKG_VERSION"),
                chosen.step,
                chosen.time_ns as f64 * 1e-9
            );
            let path = self.out.join(file_name(chosen.step, self.format));
            let (bytes, count) = match (self.format, &self.surface) {
                (Format::Mesh(format), Some(surface)) => {
                    let mesh = reconstruct(&cloud.positions, surface)?;
                    summary.triangles += mesh.triangles.len() as u64;
                    summary.vertices += mesh.vertices.len() as u64;
                    let bytes = write_whole(&path, |w| write_mesh(w, &mesh, format, &comment))?;
                    (bytes, mesh.triangles.len() as u64)
                }
                (Format::Particles(format), _) => {
                    summary.vertices += cloud.positions.len() as u64;
                    let bytes = write_whole(&path, |w| {
                        write_particles(
                            w,
                            &cloud.positions,
                            cloud.speeds.as_deref(),
                            format,
                            &comment,
                        )
                    })?;
                    (bytes, cloud.positions.len() as u64)
                }
                (Format::Mesh(_), None) => unreachable!("a mesh export has surface parameters"),
            };
            summary.bytes += bytes;
            summary.frames += 1;
            progress(summary.frames, count);
        }
        summary.seconds = started.elapsed().as_secs_f64();
        Ok(summary)
    }
}

/// Writes a file under a hidden temporary name beside it, then renames it into place, so the
/// final name never holds a partial file. Returns the bytes written.
fn write_whole(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<&mut Counted>) -> Result<(), SurfaceError>,
) -> Result<u64, ExportError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy())
        .unwrap_or_default();
    let partial = path.with_file_name(format!(".{name}.partial"));
    let outcome = (|| {
        let file = fs::File::create(&partial).map_err(io_error(&partial))?;
        let mut counted = Counted { file, bytes: 0 };
        let mut writer = BufWriter::with_capacity(1 << 20, &mut counted);
        write(&mut writer)?;
        writer.flush().map_err(io_error(&partial))?;
        drop(writer);
        fs::rename(&partial, path).map_err(io_error(path))?;
        Ok(counted.bytes)
    })();
    if outcome.is_err() {
        let _ = fs::remove_file(&partial);
    }
    outcome
}

/// A file that counts what goes through it.
struct Counted {
    file: fs::File,
    bytes: u64,
}

impl Write for Counted {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}
