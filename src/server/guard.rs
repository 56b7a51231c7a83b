//! Who may talk to the server, checked before any route: the host a request names (so that a
//! DNS-rebinding page cannot read the API through a name of its own), the origin a browser
//! says it comes from (so that any site a user visits cannot drive their local server), and
//! the token.
//!
//! - `Host` must be one of `--allowed-host` (by default the bind address, `localhost`,
//!   `127.0.0.1` and `::1`; any host when bound to all interfaces, as in a container).
//! - An `Origin` header must be the request's own origin (`http://` + its `Host`) or one of
//!   `--cors-origin`. Browsers send it on every cross-site request that could change
//!   something (and on every WebSocket); other clients send none.
//! - With `--token`, every API route but the health check and the OpenAPI document needs it,
//!   reads too (`--public-read` leaves GETs open, but for the Foxglove endpoint, which also
//!   changes parameters), and `/metrics` too. It comes as
//!   `Authorization: Bearer <token>`, or on a GET as `?token=` (a download link, a WebSocket).

use axum::extract::{Request, State};
use axum::http::{header, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

pub use super::config::ANY_HOST;
use super::error::{ApiError, ErrorCode};
use super::state::AppState;

/// The host part of a `Host` header, lowercase, without its port or IPv6 brackets.
fn host_name(host: &str) -> String {
    let host = host.trim();
    let name = if let Some(rest) = host.strip_prefix('[') {
        rest.split(']').next().unwrap_or_default()
    } else if host.matches(':').count() > 1 {
        // A bare IPv6 address (as `--allowed-host ::1` writes it): its colons are not a port.
        host
    } else {
        host.rsplit_once(':')
            .filter(|(_, port)| port.chars().all(|c| c.is_ascii_digit()))
            .map_or(host, |(name, _)| name)
    };
    name.to_ascii_lowercase()
}

/// Whether `host` (a `Host` header) names one of `allowed`.
pub fn host_allowed(allowed: &[String], host: &str) -> bool {
    let name = host_name(host);
    allowed
        .iter()
        .any(|a| a == ANY_HOST || host_name(a) == name)
}

/// Compares in time that depends on the lengths only, not on where they differ.
pub fn same_secret(given: &str, expected: &str) -> bool {
    given.len() == expected.len()
        && given
            .bytes()
            .zip(expected.bytes())
            .fold(0u8, |acc, (a, b)| acc | (a ^ b))
            == 0
}

/// The token a request carries: the bearer header, or on a GET `?token=`.
fn token_of(request: &Request) -> Option<String> {
    let header = request
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::to_string);
    let reads = matches!(*request.method(), Method::GET | Method::HEAD);
    header.or_else(|| {
        reads
            .then(|| request.uri().query())
            .flatten()
            .and_then(|q| serde_urlencoded::from_str::<Vec<(String, String)>>(q).ok())
            .and_then(|pairs| {
                pairs
                    .into_iter()
                    .find(|(k, _)| k == "token")
                    .map(|(_, v)| v)
            })
    })
}

/// The Foxglove endpoint's path: a WebSocket that writes as well as reads.
pub const FOXGLOVE_PATH: &str = "/api/v1/foxglove";

/// Whether the route at `path` needs the token for `method` under this configuration.
fn needs_token(state: &AppState, method: &Method, path: &str) -> bool {
    if state.config.token.is_none() || *method == Method::OPTIONS {
        return false;
    }
    let api = path.starts_with("/api/v1/");
    let open = matches!(path, "/api/v1/healthz" | "/api/v1/openapi.json");
    // The Foxglove endpoint is a GET that changes parameters (`setParameters`): never open.
    let reads = matches!(*method, Method::GET | Method::HEAD) && path != FOXGLOVE_PATH;
    if reads && state.config.public_read {
        return false;
    }
    (api && !open) || path == "/metrics"
}

/// The middleware: host, then origin, then token.
pub async fn layer(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let host = request
        .headers()
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .unwrap_or_default()
        .to_string();
    if !host_allowed(&state.config.allowed_hosts, &host) {
        return ApiError::new(
            StatusCode::FORBIDDEN,
            ErrorCode::HostNotAllowed,
            format!(
                "this server does not answer to the host {:?}: allowed are {} (--allowed-host)",
                host_name(&host),
                state.config.allowed_hosts.join(", ")
            ),
        )
        .into_response();
    }
    if let Some(origin) = request.headers().get(header::ORIGIN) {
        let origin = origin.to_str().unwrap_or_default();
        let own = format!("http://{host}");
        let configured = state.config.cors_origins.iter().any(|o| o == origin);
        if !origin.eq_ignore_ascii_case(&own) && !configured {
            return ApiError::new(
                StatusCode::FORBIDDEN,
                ErrorCode::OriginNotAllowed,
                format!(
                    "requests from pages of {origin:?} are refused: only this server's own \
                     pages and --cors-origin may call it"
                ),
            )
            .into_response();
        }
    }
    if needs_token(&state, request.method(), request.uri().path()) {
        let expected = state.config.token.as_deref().unwrap_or_default();
        let given = token_of(&request);
        if !given.as_deref().is_some_and(|g| same_secret(g, expected)) {
            return ApiError::new(
                StatusCode::UNAUTHORIZED,
                ErrorCode::Unauthorized,
                "this server requires its token: Authorization: Bearer <token> (or ?token= on \
                 a GET)",
            )
            .into_response();
        }
    }
    next.run(request).await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn host_names_lose_their_port_and_brackets() {
        let allowed = ["127.0.0.1".to_string(), "localhost".into(), "::1".into()];
        for host in [
            "127.0.0.1:8080",
            "localhost",
            "LOCALHOST:1",
            "[::1]:8080",
            "[::1]",
        ] {
            assert!(host_allowed(&allowed, host), "{host}");
        }
        for host in [
            "evil.example",
            "evil.example:8080",
            "127.0.0.2:8080",
            "",
            "localhost.evil",
        ] {
            assert!(!host_allowed(&allowed, host), "{host}");
        }
        assert!(host_allowed(&[ANY_HOST.into()], "anything:1"));
    }

    #[test]
    fn secrets_compare_by_value() {
        assert!(same_secret("secret", "secret"));
        assert!(!same_secret("secreT", "secret"));
        assert!(!same_secret("secret1", "secret"));
        assert!(!same_secret("", "secret"));
    }
}
