//! The real binary against what a hostile but fair client does: each test reproduces one
//! defect a Schemathesis run and hand-made clients found, and checks that the server now
//! holds (issue "the server, hardened"). Every server here is the release binary on
//! 127.0.0.1 port 0, driven over real HTTP, WebSocket and TCP.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use reqwest::StatusCode;
use serde_json::{json, Value};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

mod common;
use common::binary::Binary;
use common::Scratch;

fn client() -> reqwest::Client {
    reqwest::Client::builder()
        .timeout(Duration::from_secs(30))
        .build()
        .unwrap()
}

async fn json_of(response: reqwest::Response) -> (StatusCode, Value) {
    let status = response.status();
    let text = response.text().await.unwrap();
    (
        status,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

/// Sends `request` and reads its status and JSON body.
async fn send(request: reqwest::RequestBuilder) -> (StatusCode, Value) {
    json_of(request.send().await.unwrap()).await
}

async fn post(server: &Binary, path: &str, body: Value) -> (StatusCode, Value) {
    send(client().post(server.api(path)).json(&body)).await
}

async fn get(server: &Binary, path: &str) -> (StatusCode, Value) {
    send(client().get(server.api(path))).await
}

/// `/healthz` answers within a second.
async fn healthy(server: &Binary) {
    let response = tokio::time::timeout(
        Duration::from_secs(1),
        client().get(format!("{}/healthz", server.origin)).send(),
    )
    .await
    .expect("/healthz answers within 1 s")
    .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
}

// ------------------------------------------------------------------ 1. corrupt recordings

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn corrupt_files_in_the_data_directory_are_listed_with_their_error_and_never_fatal() {
    let dir = Scratch::new("reliability-corrupt");
    // A record whose length says 2^60: the linear reader tried to allocate it.
    std::fs::write(
        dir.join("boom.mcap"),
        b"\x89MCAP0\r\n\x01\x00\x00\x00\x00\x00\x00\x00\x10",
    )
    .unwrap();
    // Not MCAP at all, and empty.
    std::fs::write(dir.join("notes.mcap"), b"hello").unwrap();
    std::fs::write(dir.join("empty.mcap"), b"").unwrap();
    // The start-up recovery reads them all: the server must come up anyway.
    let server = Binary::start(&["--data-dir", dir.0.to_str().unwrap()]);
    healthy(&server).await;
    let (status, listed) = get(&server, "/recordings").await;
    assert_eq!(status, StatusCode::OK, "{listed}");
    for name in ["boom.mcap", "notes.mcap", "empty.mcap"] {
        let entry = listed
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["name"] == name)
            .unwrap_or_else(|| panic!("{name} is not listed: {listed}"));
        assert!(
            entry["error"].as_str().is_some_and(|e| !e.is_empty()),
            "{entry}"
        );
    }
    let (status, body) = post(&server, "/replays", json!({"recording": "boom.mcap"})).await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    // The message names the file, not the server's directories.
    let message = body["error"]["message"].as_str().unwrap();
    assert!(!message.contains(dir.0.to_str().unwrap()), "{message}");
    healthy(&server).await;
}

// ------------------------------------------------------------------ 2. huge particle counts

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_particle_count_of_u64_max_is_refused_at_once_and_the_server_stays_up() {
    let mut server = Binary::start(&[]);
    for scene in [
        "report2018",
        "honey_drop",
        "dam_break",
        "honey_pour",
        "honey_coil",
    ] {
        let started = Instant::now();
        let (status, body) = post(
            &server,
            "/sessions",
            json!({"scene": scene, "particles": u64::MAX}),
        )
        .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{scene}: {body}");
        assert_eq!(body["error"]["field"], "particles", "{body}");
        assert!(started.elapsed() < Duration::from_secs(2), "{scene}");
    }
    let (status, session) = post(&server, "/sessions", json!({"scene": "report2018"})).await;
    assert_eq!(status, StatusCode::CREATED, "{session}");
    let id = session["id"].as_str().unwrap();
    let (status, body) = post(
        &server,
        &format!("/sessions/{id}/reset"),
        json!({"scene": "honey_drop", "particles": u64::MAX}),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    healthy(&server).await;
    assert!(server.terminate(Duration::from_secs(5)).success());
}

// ------------------------------------------------------------------ 3. the total-particle cap

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn emitter_scenes_count_what_they_will_pour_against_the_total() {
    let server = Binary::start(&["--max-total-particles", "6000"]);
    // honey_pour starts empty and pours 4000: the first fits, the second would make 8000.
    let (status, body) = post(
        &server,
        "/sessions",
        json!({"scene": "honey_pour", "particles": 4000}),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    assert!(
        body["particles"].as_u64() < Some(4000),
        "it has only begun to pour: {body}"
    );
    let (status, body) = post(
        &server,
        "/sessions",
        json!({"scene": "honey_pour", "particles": 4000}),
    )
    .await;
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS, "{body}");
    // A reset to a larger scene is held to what is left as well.
    let (status, small) = post(&server, "/sessions", json!({"scene": "report2018"})).await;
    assert_eq!(status, StatusCode::CREATED, "{small}");
    let id = small["id"].as_str().unwrap();
    let (status, body) = post(
        &server,
        &format!("/sessions/{id}/reset"),
        json!({"scene": "dam_break", "particles": 3000}),
    )
    .await;
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS, "{body}");
    let (status, body) = post(
        &server,
        &format!("/sessions/{id}/reset"),
        json!({"scene": "dam_break", "particles": 2000}),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{body}");
}

// ------------------------------------------------------------------ 4. long step batches

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_long_step_batch_lets_other_commands_through_and_a_delete_ends_it() {
    let server = Binary::start(&[]);
    let (status, session) = post(
        &server,
        "/sessions",
        json!({"scene": "dam_break", "particles": 8000, "pace": "max"}),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{session}");
    let id = session["id"].as_str().unwrap().to_string();
    let (status, _) = post(&server, &format!("/sessions/{id}/pause"), json!({})).await;
    assert_eq!(status, StatusCode::OK);
    let batch = {
        let url = server.api(&format!("/sessions/{id}/step"));
        tokio::spawn(async move {
            let response = reqwest::Client::new()
                .post(url)
                .json(&json!({"count": 10000}))
                .send()
                .await
                .unwrap();
            json_of(response).await
        })
    };
    tokio::time::sleep(Duration::from_millis(500)).await;
    // Served between two steps of the batch, not after it.
    let started = Instant::now();
    let response = client()
        .patch(server.api(&format!("/sessions/{id}/params")))
        .json(&json!({"xsph": 0.1}))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
    assert!(
        started.elapsed() < Duration::from_secs(2),
        "{:?}",
        started.elapsed()
    );
    // Its progress shows.
    let (_, during) = get(&server, &format!("/sessions/{id}")).await;
    assert!(during["step"].as_u64().unwrap() > 0, "{during}");
    // A second batch is refused while one runs.
    let (status, body) = post(
        &server,
        &format!("/sessions/{id}/step"),
        json!({"count": 5}),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    // The batch's own request is answered 2 s in, with its progress; the batch goes on.
    let (status, body) = tokio::time::timeout(Duration::from_secs(5), batch)
        .await
        .expect("the batch's request is answered")
        .unwrap();
    assert_eq!(status, StatusCode::ACCEPTED, "{body}");
    assert_eq!(body["batch"]["count"], 10000, "{body}");
    let left = body["batch"]["steps_left"].as_u64().unwrap();
    assert!(left > 0, "{body}");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (_, later) = get(&server, &format!("/sessions/{id}")).await;
    assert!(
        later["batch"]["steps_left"].as_u64().unwrap() < left,
        "{later}"
    );
    // A delete wins within a step or two.
    let started = Instant::now();
    let response = client()
        .delete(server.api(&format!("/sessions/{id}")))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::NO_CONTENT);
    assert!(
        started.elapsed() < Duration::from_secs(2),
        "{:?}",
        started.elapsed()
    );
    healthy(&server).await;
}

// ------------------------------------------------------------------ 5. other sites and hosts

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn other_sites_pages_and_foreign_host_names_are_refused() {
    let server = Binary::start(&[]);
    let sessions = server.api("/sessions");
    let body = r#"{"scene": "report2018"}"#;
    // A page of another site: its "simple" request (text/plain, no preflight).
    let (status, answer) = send(
        client()
            .post(&sessions)
            .header("origin", "http://evil.example")
            .header("content-type", "text/plain")
            .body(body),
    )
    .await;
    assert_eq!(status, StatusCode::FORBIDDEN, "{answer}");
    assert_eq!(answer["error"]["code"], "origin_not_allowed");
    // The same without an Origin (curl): the body must say it is JSON.
    let (status, answer) = send(
        client()
            .post(&sessions)
            .header("content-type", "text/plain")
            .body(body),
    )
    .await;
    assert_eq!(status, StatusCode::UNSUPPORTED_MEDIA_TYPE, "{answer}");
    // A JSON array is not a body.
    let (status, answer) = send(
        client()
            .post(&sessions)
            .header("content-type", "application/json")
            .body("[]"),
    )
    .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
    // DNS rebinding: a name of the attacker's that resolves to 127.0.0.1.
    let (status, answer) = send(
        client()
            .get(server.api("/sessions"))
            .header("host", "rebound.evil.example:80"),
    )
    .await;
    assert_eq!(status, StatusCode::FORBIDDEN, "{answer}");
    assert_eq!(answer["error"]["code"], "host_not_allowed");
    // The server's own page, and localhost, still work; an integral float is an integer.
    let (status, own) = send(
        client()
            .post(&sessions)
            .header("origin", &server.origin)
            .json(&json!({"scene": "report2018", "publish_every": 2.0})),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{own}");
    let local = client()
        .get(server.api("/sessions"))
        .header("host", server.address.replace("127.0.0.1", "localhost"))
        .send()
        .await
        .unwrap();
    assert_eq!(local.status(), StatusCode::OK);
    // A configured host name is accepted.
    let named = Binary::start(&["--allowed-host", "pbf.lan"]);
    let response = client()
        .get(named.api("/healthz"))
        .header("host", "pbf.lan:8080")
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
}

// ------------------------------------------------------------------ 6 and 8. the stream

async fn viewer(
    server: &Binary,
    id: &str,
) -> tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>> {
    let url = format!(
        "{}/sessions/{id}/stream",
        server.api("").replace("http", "ws")
    );
    let mut request = url.into_client_request().unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "pbf.v1".parse().unwrap());
    tokio_tungstenite::connect_async(request).await.unwrap().0
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_viewer_cannot_make_the_stream_buffer_a_large_message() {
    let server = Binary::start(&[]);
    let (_, session) = post(&server, "/sessions", json!({"scene": "report2018"})).await;
    let id = session["id"].as_str().unwrap();
    let mut socket = viewer(&server, id).await;
    // 64 KiB of text, 16 times the limit: the server closes the stream instead of keeping it.
    let _ = socket
        .send(Message::Text("x".repeat(64 << 10).into()))
        .await;
    let closed = tokio::time::timeout(Duration::from_secs(5), async {
        loop {
            match socket.next().await {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => break,
                Some(Ok(_)) => {}
            }
        }
    })
    .await;
    assert!(closed.is_ok(), "the stream stayed open");
    healthy(&server).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn viewers_that_never_read_are_dropped_and_free_their_places() {
    let server = Binary::start(&["--max-viewers", "2"]);
    // Large frames (32,000 particles, 384 KB each) fill a viewer's socket buffers quickly.
    let (_, session) = post(
        &server,
        "/sessions",
        json!({"scene": "dam_break", "particles": 32000, "pace": "max"}),
    )
    .await;
    let id = session["id"].as_str().unwrap();
    let stalled = [viewer(&server, id).await, viewer(&server, id).await];
    let (status, _) = get(&server, &format!("/sessions/{id}/stream")).await;
    // (A plain GET is no upgrade; what counts is the viewer count.)
    assert_eq!(status, StatusCode::BAD_REQUEST);
    let (_, snapshot) = get(&server, &format!("/sessions/{id}")).await;
    assert_eq!(snapshot["viewers"], 2, "{snapshot}");
    // The send deadline is 10 s: within 30 s both are gone and a reader gets a place.
    let started = Instant::now();
    loop {
        let (_, snapshot) = get(&server, &format!("/sessions/{id}")).await;
        if snapshot["viewers"] == 0 {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "stalled viewers still held: {snapshot}"
        );
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    drop(stalled);
    let mut reader = viewer(&server, id).await;
    let hello = tokio::time::timeout(Duration::from_secs(5), reader.next())
        .await
        .unwrap();
    assert!(matches!(hello, Some(Ok(Message::Text(_)))), "{hello:?}");
}

// ------------------------------------------------------------------ 7. the replay limit

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_replays_stop_at_the_limit() {
    let dir = Scratch::new("reliability-replays");
    let recording = dir.join("r.mcap");
    let status = Binary::command()
        .args(["run", "--scene", "report2018", "--steps", "10", "--record"])
        .arg(&recording)
        .output()
        .unwrap()
        .status;
    assert!(status.success());
    let server = Binary::start(&["--data-dir", dir.0.to_str().unwrap(), "--max-replays", "4"]);
    let url = server.api("/replays");
    let requests = (0..20).map(|_| {
        let url = url.clone();
        tokio::spawn(async move {
            reqwest::Client::new()
                .post(url)
                .json(&json!({"recording": "r.mcap", "paused": true}))
                .send()
                .await
                .unwrap()
                .status()
        })
    });
    let mut created = 0;
    for request in requests {
        match request.await.unwrap() {
            StatusCode::CREATED => created += 1,
            StatusCode::TOO_MANY_REQUESTS => {}
            other => panic!("{other}"),
        }
    }
    assert_eq!(created, 4);
    let (_, sessions) = get(&server, "/sessions").await;
    assert_eq!(sessions.as_array().unwrap().len(), 4, "{sessions}");
}

// ------------------------------------------------------------------ 9. slow and many clients

/// Whether the server closed `stream` (EOF or reset) within `within`.
fn closed_within(stream: &mut TcpStream, within: Duration) -> bool {
    stream.set_read_timeout(Some(within)).unwrap();
    let mut buffer = [0u8; 512];
    loop {
        match stream.read(&mut buffer) {
            Ok(0) => return true,
            Ok(_) => continue, // an error response, then the close
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return false,
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => return false,
            Err(_) => return true,
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_headers_are_cut_off_and_connections_are_capped() {
    let server = Binary::start(&["--header-timeout", "1", "--max-connections", "8"]);
    // Eight clients that each send one byte of a request and nothing more.
    let mut slow: Vec<TcpStream> = (0..8)
        .map(|_| {
            let mut s = TcpStream::connect(&server.address).unwrap();
            s.write_all(b"G").unwrap();
            s
        })
        .collect();
    std::thread::sleep(Duration::from_millis(200));
    // The ninth is over the cap: closed at once.
    let mut ninth = TcpStream::connect(&server.address).unwrap();
    assert!(
        closed_within(&mut ninth, Duration::from_secs(2)),
        "the ninth was kept"
    );
    // The slow ones are closed after the header deadline, and the places are free again.
    for s in &mut slow {
        assert!(
            closed_within(s, Duration::from_secs(5)),
            "a slow client was kept"
        );
    }
    healthy(&server).await;
}

// ------------------------------------------------------------------ 10. reads need the token

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_a_token_recordings_and_metrics_need_it_too() {
    let dir = Scratch::new("reliability-token");
    let recording = dir.join("r.mcap");
    let output = Binary::command()
        .args(["run", "--scene", "report2018", "--steps", "2", "--record"])
        .arg(&recording)
        .output()
        .unwrap();
    assert!(output.status.success());
    // A link out of the data directory is not a recording.
    std::os::unix::fs::symlink("/etc/passwd", dir.join("passwd.mcap")).unwrap();
    let data = dir.0.to_str().unwrap();
    let server = Binary::start(&["--data-dir", data, "--token", "sesame"]);
    for path in ["/recordings", "/recordings/r.mcap", "/sessions"] {
        assert_eq!(
            get(&server, path).await.0,
            StatusCode::UNAUTHORIZED,
            "{path}"
        );
    }
    let metrics = format!("{}/metrics", server.origin);
    let status = client().get(&metrics).send().await.unwrap().status();
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    let download = client()
        .get(server.api("/recordings/r.mcap?token=sesame"))
        .send()
        .await
        .unwrap();
    assert_eq!(download.status(), StatusCode::OK);
    let link = client()
        .get(server.api("/recordings/passwd.mcap?token=sesame"))
        .send()
        .await
        .unwrap();
    assert_eq!(link.status(), StatusCode::NOT_FOUND);
    drop(server);
    let public = Binary::start(&["--data-dir", data, "--token", "sesame", "--public-read"]);
    assert_eq!(get(&public, "/recordings").await.0, StatusCode::OK);
    let (status, _) = post(&public, "/sessions", json!({})).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
}

// ------------------------------------------------------------------ 11. a full disk

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recording_that_cannot_start_leaves_no_file_to_block_its_retry() {
    let dir = Scratch::new("reliability-full-disk");
    // No file may grow past 0 bytes: creating one works, its first write fails.
    let server = Binary::start_with_file_limit(&["--data-dir", dir.0.to_str().unwrap()], 0);
    let (_, session) = post(&server, "/sessions", json!({"scene": "report2018"})).await;
    let id = session["id"].as_str().unwrap();
    for attempt in 0..2 {
        let (status, body) = post(
            &server,
            &format!("/sessions/{id}/recording"),
            json!({"name": "take"}),
        )
        .await;
        assert_eq!(
            status,
            StatusCode::INTERNAL_SERVER_ERROR,
            "attempt {attempt}: {body}"
        );
        assert_eq!(body["error"]["code"], "recording_failed", "{body}");
        assert!(
            !dir.join("take.mcap").exists(),
            "attempt {attempt} left its file"
        );
    }
    healthy(&server).await;
}

/// Reads one HTTP/1.1 response (head and a Content-Length body) from `stream`, or None when
/// the server closed the connection first.
fn read_response(stream: &mut TcpStream) -> Option<String> {
    let mut bytes = Vec::new();
    let mut chunk = [0u8; 4096];
    loop {
        if let Some(end) = bytes.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&bytes[..end]).to_ascii_lowercase();
            let length: usize = head
                .lines()
                .find_map(|l| l.strip_prefix("content-length:"))
                .and_then(|v| v.trim().parse().ok())
                .unwrap_or(0);
            if bytes.len() >= end + 4 + length {
                return Some(String::from_utf8_lossy(&bytes[..end + 4 + length]).into_owned());
            }
        }
        match stream.read(&mut chunk) {
            Ok(0) | Err(_) => return None,
            Ok(k) => bytes.extend_from_slice(&chunk[..k]),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_body_a_command_does_not_need_still_keeps_the_connection_alive() {
    // `POST .../pause {}` as a client may send it: the head, then the body a moment later.
    // Left unread, the body made the server close the connection after its answer, and the
    // client's next request on it got none (the Python sweep's "server disconnected"). The
    // same for every route that takes no body, the DELETEs included, whatever it answers.
    let server = Binary::start(&[]);
    let (_, session) = post(&server, "/sessions", json!({"scene": "report2018"})).await;
    let id = session["id"].as_str().unwrap().to_string();
    let address = server.address.clone();
    tokio::task::spawn_blocking(move || {
        let mut stream = TcpStream::connect(&address).unwrap();
        stream
            .set_read_timeout(Some(Duration::from_secs(10)))
            .unwrap();
        let requests = [
            ("POST", format!("sessions/{id}/pause"), "200"),
            ("POST", format!("sessions/{id}/resume"), "200"),
            ("POST", format!("sessions/{id}/pause"), "200"),
            // Not recording: refused, and the connection still kept.
            ("DELETE", format!("sessions/{id}/recording"), "409"),
            ("DELETE", "recordings/none.mcap".to_string(), "404"),
            ("DELETE", format!("sessions/{id}"), "204"),
            // Its answer shows the DELETE kept the connection.
            ("POST", format!("sessions/{id}/pause"), "404"),
        ];
        for (method, path, status) in requests {
            let command = format!("{method} {path}");
            let head = format!(
                "{method} /api/v1/{path} HTTP/1.1\r\nhost: {address}\r\n\
                 content-type: application/json\r\ncontent-length: 2\r\n\r\n"
            );
            assert!(
                stream.write_all(head.as_bytes()).is_ok(),
                "{command}: the server closed the connection after its last answer"
            );
            std::thread::sleep(Duration::from_millis(100));
            // The server may already have answered; a closed connection fails here or below.
            let _ = stream.write_all(b"{}");
            let answer = read_response(&mut stream);
            assert!(
                answer
                    .as_deref()
                    .is_some_and(|a| a.starts_with(&format!("HTTP/1.1 {status}"))),
                "{command}: {answer:?}"
            );
        }
    })
    .await
    .unwrap();
}
