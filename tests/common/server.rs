//! The one in-process server of the tests (and of `examples/stream_bench.rs`, which includes
//! this file by path): `pbf_server::serve` on 127.0.0.1 port 0, with a real HTTP client
//! (reqwest) and WebSocket client (tokio-tungstenite) for it. This file uses no other module of
//! tests/common, so that the example can include it alone.

use std::net::SocketAddr;
use std::path::Path;
use std::time::{Duration, Instant};

use pbf_server::ServerConfig;
use reqwest::{Method, StatusCode};
use serde_json::{json, Value};
use tokio::sync::oneshot;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// A client WebSocket to the server.
pub type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// How long [`TestServer::stop`] waits for the server to finish.
pub const STOP_WITHIN: Duration = Duration::from_secs(5);

/// Where the server runs.
enum Serving {
    /// A task on the caller's tokio runtime (the tests).
    Task(tokio::task::JoinHandle<std::io::Result<()>>),
    /// Its own thread and runtime, as `pbf-server serve` runs it (the benchmark, whose clients
    /// must not share the server's scheduler).
    Thread(std::thread::JoinHandle<std::io::Result<()>>),
}

/// A real server on 127.0.0.1 port 0, stopped by [`TestServer::stop`].
pub struct TestServer {
    /// Where it listens: 127.0.0.1 and a free port.
    pub address: SocketAddr,
    /// `http://ADDR`, no trailing slash: for the routes outside the API (`/metrics`, `/`).
    pub origin: String,
    /// `http://ADDR/api/v1`.
    pub base: String,
    /// `ws://ADDR/api/v1`.
    pub ws_base: String,
    /// One keep-alive HTTP client.
    pub http: reqwest::Client,
    /// Resolves the server's shutdown future; taken by `stop`.
    stop: Option<oneshot::Sender<()>>,
    /// The running server; it returns what `serve` returned.
    serving: Option<Serving>,
}

impl TestServer {
    /// Serves `config` on a task of the caller's tokio runtime.
    pub async fn start(config: ServerConfig) -> TestServer {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let address = listener.local_addr().unwrap();
        let (stop, stopped) = oneshot::channel::<()>();
        let done = tokio::spawn(pbf_server::serve(listener, config, async move {
            let _ = stopped.await;
        }));
        Self::new(address, stop, Serving::Task(done))
    }

    /// Serves `config` on a thread of its own with a tokio runtime of its own (all cores), as
    /// `pbf-server serve` does, so that the caller's runtime holds the clients alone.
    pub fn start_on_own_thread(config: ServerConfig) -> TestServer {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        listener.set_nonblocking(true).unwrap();
        let address = listener.local_addr().unwrap();
        let (stop, stopped) = oneshot::channel::<()>();
        let thread = std::thread::Builder::new()
            .name("server".into())
            .spawn(move || {
                let runtime = tokio::runtime::Runtime::new()?;
                runtime.block_on(async move {
                    let listener = tokio::net::TcpListener::from_std(listener)?;
                    pbf_server::serve(listener, config, async move {
                        let _ = stopped.await;
                    })
                    .await
                })
            })
            .unwrap();
        Self::new(address, stop, Serving::Thread(thread))
    }

    /// Serves the default configuration.
    pub async fn plain() -> TestServer {
        Self::start(ServerConfig::default()).await
    }

    /// Serves the default configuration with `dir` as the data directory (recordings).
    pub async fn in_dir(dir: &Path) -> TestServer {
        Self::start(ServerConfig {
            data_dir: dir.to_path_buf(),
            ..ServerConfig::default()
        })
        .await
    }

    /// The addresses and the client for a server started at `address`.
    fn new(address: SocketAddr, stop: oneshot::Sender<()>, serving: Serving) -> TestServer {
        TestServer {
            address,
            origin: format!("http://{address}"),
            base: format!("http://{address}/api/v1"),
            ws_base: format!("ws://{address}/api/v1"),
            http: reqwest::Client::new(),
            stop: Some(stop),
            serving: Some(serving),
        }
    }

    /// `method` on `path` under the origin (`/healthz`, `/api/v1/sessions`) with `body` as
    /// JSON (none when `None`); the status and the body, parsed when JSON, else as a string.
    pub async fn request(
        &self,
        method: Method,
        path: &str,
        body: Option<Value>,
    ) -> (StatusCode, Value) {
        let mut request = self.http.request(method, format!("{}{path}", self.origin));
        if let Some(body) = body {
            request = request.json(&body);
        }
        read(request.send().await.unwrap()).await
    }

    /// As [`TestServer::request`], with `path` under the API (`/sessions`).
    pub async fn call(
        &self,
        method: Method,
        path: &str,
        body: Option<Value>,
    ) -> (StatusCode, Value) {
        self.request(method, &format!("/api/v1{path}"), body).await
    }

    /// `POST /api/v1{path}` with `body`.
    pub async fn post(&self, path: &str, body: Value) -> (StatusCode, Value) {
        self.call(Method::POST, path, Some(body)).await
    }

    /// `GET /api/v1{path}`.
    pub async fn get(&self, path: &str) -> (StatusCode, Value) {
        self.call(Method::GET, path, None).await
    }

    /// `PATCH /api/v1{path}` with `body`.
    pub async fn patch(&self, path: &str, body: Value) -> (StatusCode, Value) {
        self.call(Method::PATCH, path, Some(body)).await
    }

    /// `DELETE /api/v1{path}`; the status.
    pub async fn delete(&self, path: &str) -> StatusCode {
        let response = self.http.delete(format!("{}{path}", self.base));
        response.send().await.unwrap().status()
    }

    /// The `/metrics` page.
    pub async fn metrics(&self) -> String {
        let url = format!("{}/metrics", self.origin);
        let response = self.http.get(url).send().await.unwrap();
        response.text().await.unwrap()
    }

    /// A report2018 session at max pace, with the fields of `extra` added to (or replacing
    /// those of) the request; its id.
    pub async fn session(&self, extra: Value) -> String {
        let mut body = json!({"scene": "report2018", "pace": "max"});
        for (k, v) in extra.as_object().unwrap() {
            body[k] = v.clone();
        }
        let (status, session) = self.post("/sessions", body).await;
        assert_eq!(status, StatusCode::CREATED, "{session}");
        session["id"].as_str().unwrap().to_string()
    }

    /// Opens a viewer's stream of session `id` with `query` (`""` or `?encoding=q16...`) and
    /// subprotocol `pbf.v1`, which the server must confirm.
    pub async fn connect(&self, id: &str, query: &str) -> Socket {
        let mut request = format!("{}/sessions/{id}/stream{query}", self.ws_base)
            .into_client_request()
            .unwrap();
        request
            .headers_mut()
            .insert("Sec-WebSocket-Protocol", "pbf.v1".parse().unwrap());
        let (socket, response) = tokio_tungstenite::connect_async(request).await.unwrap();
        assert_eq!(
            response.headers().get("sec-websocket-protocol").unwrap(),
            "pbf.v1"
        );
        socket
    }

    /// Waits (at most 20 s) until session `id`'s recording has `state`; the session then.
    pub async fn recording_state(&self, id: &str, state: &str) -> Value {
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let (_, session) = self.get(&format!("/sessions/{id}")).await;
            if session["recording"]["state"] == state {
                return session;
            }
            assert!(
                Instant::now() < deadline,
                "recording never {state}: {session}"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// Shuts the server down and waits for it, at most [`STOP_WITHIN`]; how long it took.
    pub async fn stop(self) -> Duration {
        self.stop_within(STOP_WITHIN).await
    }

    /// Shuts the server down and waits for it, at most `limit` (it must return `Ok`); how
    /// long it took.
    pub async fn stop_within(mut self, limit: Duration) -> Duration {
        let started = Instant::now();
        self.stop.take().unwrap().send(()).unwrap();
        let served = match self.serving.take().unwrap() {
            Serving::Task(task) => tokio::time::timeout(limit, task).await.map(Result::unwrap),
            Serving::Thread(thread) => {
                let joined = tokio::task::spawn_blocking(move || thread.join());
                tokio::time::timeout(limit, joined)
                    .await
                    .map(|joined| joined.unwrap().expect("the server thread panicked"))
            }
        };
        served
            .unwrap_or_else(|_| panic!("the server stops within {limit:?}"))
            .unwrap();
        started.elapsed()
    }
}

/// The status and the body of `response`, parsed when JSON, else as a string.
pub async fn read(response: reqwest::Response) -> (StatusCode, Value) {
    let status = response.status();
    let text = response.text().await.unwrap();
    (
        status,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}
