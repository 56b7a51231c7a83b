//! `GET /api/v1/sessions/{id}/surface`: the surface mesh of the frame a session shows now,
//! reconstructed by marching cubes (`pbf_surface`), as a PLY, OBJ or VTK file.
//!
//! The runner only copies its positions (a memcpy between two steps); the reconstruction runs
//! on a blocking thread with the rayon pool, never on a tokio worker, and at most
//! `--max-surface-jobs` at once: each one uses every core for a fraction of a second.

use axum::extract::{Path, RawQuery, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};

use super::error::{ApiError, ErrorBody, ErrorCode};
use super::state::AppState;
use pbf_surface::formats::write_mesh;
use pbf_surface::{reconstruct, MeshFormat, SurfaceError, SurfaceOverrides, SurfaceParams};

/// The `format` query parameter in the document: the names of [`MeshFormat::ALL`].
struct FormatName;

impl utoipa::PartialSchema for FormatName {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        utoipa::openapi::ObjectBuilder::new()
            .schema_type(utoipa::openapi::Type::String)
            .enum_values(Some(MeshFormat::ALL.iter().map(|f| f.name())))
            .default(Some(MeshFormat::Ply.name().into()))
            .into()
    }
}

impl utoipa::ToSchema for FormatName {}

/// The query's keys.
const KEYS: &str = "format, particle_radius, smoothing_length, cube_size, iso_level";

fn invalid(field: &str, message: String) -> ApiError {
    ApiError::new(
        StatusCode::UNPROCESSABLE_ENTITY,
        ErrorCode::InvalidParameter,
        message,
    )
    .with_field(field)
}

impl From<SurfaceError> for ApiError {
    fn from(e: SurfaceError) -> Self {
        match e.field() {
            Some(field) => invalid(field, e.to_string()),
            // The library's own failure, not the client's.
            None => ApiError::internal(e.to_string()),
        }
    }
}

/// The format and the overrides of the query string, each bad key or value refused with its
/// own field.
fn parse_query(query: Option<&str>) -> Result<(MeshFormat, SurfaceOverrides), ApiError> {
    let pairs: Vec<(String, String)> =
        serde_urlencoded::from_str(query.unwrap_or("")).map_err(|e| {
            ApiError::new(
                StatusCode::BAD_REQUEST,
                ErrorCode::InvalidParameter,
                format!("the query string is not key=value pairs: {e}"),
            )
        })?;
    let mut format = MeshFormat::Ply;
    let mut overrides = SurfaceOverrides::default();
    for (key, value) in pairs {
        if key == "format" {
            format = MeshFormat::from_name(&value)?;
            continue;
        }
        let slot = match key.as_str() {
            "particle_radius" => &mut overrides.particle_radius,
            "smoothing_length" => &mut overrides.smoothing_length,
            "cube_size" => &mut overrides.cube_size,
            "iso_level" => &mut overrides.iso_level,
            _ => {
                return Err(ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    ErrorCode::UnknownParameter,
                    format!("unknown query parameter {key:?}: known are {KEYS}"),
                )
                .with_field(key))
            }
        };
        let number: f32 = value
            .parse()
            .map_err(|_| invalid(&key, format!("{key} = {value:?} is not a number")))?;
        *slot = Some(number);
    }
    Ok((format, overrides))
}

/// `GET /api/v1/sessions/{id}/surface`.
#[utoipa::path(
    get,
    path = "/api/v1/sessions/{id}/surface",
    tag = "sessions",
    summary = "The surface mesh of a session's frame",
    description = "Reconstructs the fluid's surface from the particles the session shows now \
                   (a live session's last step, a replay's frame) by marching cubes over an \
                   SPH level set (splashsurf_lib), and answers it as a file: binary \
                   little-endian PLY with vertex normals (default), OBJ with normals, or \
                   legacy binary VTK. The mesh is closed and oriented outward. The \
                   reconstruction's parameters default from the session's (particle radius \
                   half the spacing, smoothing length half of h, cube 0.75 x the radius, iso \
                   level 0.6) and each can be given. A session without particles gives an \
                   empty mesh. At most `--max-surface-jobs` run at once.",
    params(
        ("id" = String, Path, description = "Session id", example = "s1"),
        ("format" = inline(Option<FormatName>), Query,
            description = "`ply` (default), `obj` or `vtk`"),
        ("particle_radius" = Option<f32>, Query,
            description = "Particle radius r, m: each particle stands for (2 r)³. Default half \
                           the particle spacing; range [1e-5, 10]"),
        ("smoothing_length" = Option<f32>, Query,
            description = "Smoothing length, m; the kernel reaches twice it. Default half the \
                           smoothing radius h; range [1, 8] x particle_radius"),
        ("cube_size" = Option<f32>, Query,
            description = "Marching-cubes cell edge, m. Default 0.75 x particle_radius; range \
                           [0.25, 8] x particle_radius, and the kernel at most 16 cells wide"),
        ("iso_level" = Option<f32>, Query,
            description = "Surface density over the rest density. Default 0.6; range \
                           [0.01, 1.5]")
    ),
    responses(
        (status = 200, description = "The mesh file, as an attachment; `X-Pbf-Step`, \
                                      `X-Pbf-Triangles` and `X-Pbf-Vertices` say what it \
                                      holds. PLY and VTK come as application/octet-stream, \
                                      OBJ as model/obj",
            content(
                ("application/octet-stream"),
                ("model/obj")
            ),
            headers(
                ("Content-Disposition" = String,
                    description = "`attachment; filename=\"{id}-step{step}.{format}\"`"),
                ("X-Pbf-Step" = u64, description = "The step of the frame meshed"),
                ("X-Pbf-Triangles" = usize, description = "Triangles in the mesh"),
                ("X-Pbf-Vertices" = usize, description = "Vertices in the mesh")
            )),
        (status = 400, description = "The query string is not key=value pairs \
                                      (`invalid_parameter`)", body = ErrorBody),
        (status = 404, description = "No session with that id (`not_found`)", body = ErrorBody),
        (status = 409, description = "The session's runner has stopped (`invalid_transition`)",
            body = ErrorBody),
        (status = 422, description = "An unknown format or query key, or a parameter out of \
                                      range (`invalid_parameter`, `unknown_parameter`); \
                                      `field` names it", body = ErrorBody),
        (status = 429, description = "`--max-surface-jobs` reconstructions run already \
                                      (`limit_reached`); retry when one is done",
            body = ErrorBody),
        (status = 500, description = "The reconstruction failed inside the library \
                                      (`internal`)", body = ErrorBody)
    )
)]
pub async fn surface(
    State(state): State<AppState>,
    Path(id): Path<String>,
    RawQuery(query): RawQuery,
) -> Result<Response, ApiError> {
    let session = state.manager.get(&id)?;
    let (format, overrides) = parse_query(query.as_deref())?;
    let frame = session.frame_copy().await?;
    let params = SurfaceParams::for_fluid(&frame.params).with(&overrides)?;
    let permit = state
        .surface_jobs
        .clone()
        .try_acquire_owned()
        .map_err(|_| {
            ApiError::limit(format!(
            "{} surface reconstruction(s) run already (--max-surface-jobs); retry when one is done",
            state.config.limits.max_surface_jobs
        ))
        })?;
    let step = frame.step;
    let comment = format!(
        "pbf-server {}: session {id}, step {step}, t = {:.6} s",
        env!("CARGO_PKG_VERSION"),
        frame.time
    );
    let (bytes, triangles, vertices) = tokio::task::spawn_blocking(move || {
        let _permit = permit;
        let mesh = reconstruct(&frame.positions, &params)?;
        let mut bytes = Vec::new();
        write_mesh(&mut bytes, &mesh, format, &comment)?;
        Ok::<_, SurfaceError>((bytes, mesh.triangles.len(), mesh.vertices.len()))
    })
    .await??;
    let content_type = match format {
        // IANA registered model/obj (2020); PLY and legacy VTK have no registered type.
        MeshFormat::Obj => "model/obj",
        MeshFormat::Ply | MeshFormat::Vtk => "application/octet-stream",
    };
    let disposition = format!(
        "attachment; filename=\"{id}-step{step:06}.{}\"",
        format.name()
    );
    let header = |value: String| {
        HeaderValue::from_str(&value).unwrap_or_else(|_| HeaderValue::from_static("attachment"))
    };
    Ok((
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(content_type)),
            (header::CONTENT_DISPOSITION, header(disposition)),
            (
                header::HeaderName::from_static("x-pbf-step"),
                header(step.to_string()),
            ),
            (
                header::HeaderName::from_static("x-pbf-triangles"),
                header(triangles.to_string()),
            ),
            (
                header::HeaderName::from_static("x-pbf-vertices"),
                header(vertices.to_string()),
            ),
        ],
        bytes,
    )
        .into_response())
}
