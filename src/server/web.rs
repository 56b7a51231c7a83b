//! The browser viewer: the files of `web/`, embedded in the binary at build time so a released
//! binary serves them without the source tree, from the same origin as the API.
//!
//! Every file of `web/` must be listed in [`ASSETS`]; `tests/tidy.rs` fails when one is missing
//! (a file that is not listed would work from a checkout and 404 from a release).

use axum::http::{header, HeaderValue, Method, StatusCode, Uri};
use axum::response::{IntoResponse, Response};

use super::error::{ApiError, ErrorCode};

/// One embedded file of `web/`.
#[derive(Debug)]
pub struct Asset {
    /// Its path under `web/`, with `/` separators (`js/main.js`); the URL is `/` + this.
    pub path: &'static str,
    /// Its `Content-Type`.
    pub content_type: &'static str,
    /// Its bytes.
    pub bytes: &'static [u8],
}

macro_rules! asset {
    ($path:literal, $type:expr) => {
        Asset {
            path: $path,
            content_type: $type,
            bytes: include_bytes!(concat!("../../web/", $path)),
        }
    };
}

const JS: &str = "text/javascript; charset=utf-8";

/// Every file of the viewer. `/` serves `index.html`.
pub static ASSETS: &[Asset] = &[
    asset!("index.html", "text/html; charset=utf-8"),
    asset!("style.css", "text/css; charset=utf-8"),
    asset!("js/api.js", JS),
    asset!("js/camera.js", JS),
    asset!("js/frame.js", JS),
    asset!("js/gl.js", JS),
    asset!("js/main.js", JS),
    asset!("js/particles.js", JS),
    asset!("js/recording.js", JS),
    asset!("js/renderer.js", JS),
    asset!("js/sessions.js", JS),
    asset!("js/stage.js", JS),
    asset!("js/stats.js", JS),
    asset!("js/stream.js", JS),
    asset!("js/surface.js", JS),
    asset!("js/timeline.js", JS),
    asset!("js/tuning.js", JS),
];

/// The page may load and connect to its own origin only: nothing from outside the server.
/// `ws:`/`wss:` are needed because Chromium's `connect-src 'self'` did not cover WebSocket
/// before CSP level 3; `blob:`/`data:` images are the download links and the favicon.
const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; connect-src 'self' ws: wss:; \
     img-src 'self' data: blob:; style-src 'self'; script-src 'self'; object-src 'none'; \
     base-uri 'none'; frame-ancestors 'none'";

/// `GET /`: the viewer's page.
pub async fn index() -> Response {
    respond(find("index.html").expect("web/index.html is embedded"))
}

/// The router's fallback: `GET /<path>` of a viewer file serves it; anything else is the API's
/// JSON 404.
pub async fn file_or_not_found(method: Method, uri: Uri) -> Response {
    let wanted = uri.path().strip_prefix('/').unwrap_or_default();
    match find(wanted).filter(|_| method == Method::GET || method == Method::HEAD) {
        Some(asset) => respond(asset),
        None => ApiError::new(
            StatusCode::NOT_FOUND,
            ErrorCode::NotFound,
            "no such route or file; the API is under /api/v1, the viewer at /",
        )
        .into_response(),
    }
}

fn find(path: &str) -> Option<&'static Asset> {
    ASSETS.iter().find(|asset| asset.path == path)
}

fn respond(asset: &'static Asset) -> Response {
    (
        [
            (
                header::CONTENT_TYPE,
                HeaderValue::from_static(asset.content_type),
            ),
            // The files change with the binary; revalidating each load keeps a viewer from
            // running old modules against a new server.
            (header::CACHE_CONTROL, HeaderValue::from_static("no-cache")),
            (
                header::CONTENT_SECURITY_POLICY,
                HeaderValue::from_static(CONTENT_SECURITY_POLICY),
            ),
            (
                header::X_CONTENT_TYPE_OPTIONS,
                HeaderValue::from_static("nosniff"),
            ),
        ],
        asset.bytes,
    )
        .into_response()
}
