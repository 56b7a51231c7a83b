//! The server end to end: a real server on 127.0.0.1 port 0, real HTTP (reqwest) and
//! WebSocket (tokio-tungstenite) clients.

use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use pbf_proto::frame::{self, Channel};
use pbf_server::{ServerConfig, ServerLimits};
use reqwest::StatusCode;
use serde_json::{json, Value};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

mod common;

use common::server::{read, TestServer};

/// The next text message (skipping binary frames), parsed.
async fn next_text<S>(socket: &mut S, wanted: &str) -> Value
where
    S: StreamExt<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin,
{
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let message = tokio::time::timeout_at(deadline.into(), socket.next())
            .await
            .unwrap_or_else(|_| panic!("no {wanted} message within 10 s"))
            .expect("stream open")
            .unwrap();
        if let Message::Text(text) = message {
            let value: Value = serde_json::from_str(&text).unwrap();
            if value["type"] == wanted {
                return value;
            }
        }
    }
}

async fn next_frame<S>(socket: &mut S) -> frame::DecodedFrame
where
    S: StreamExt<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin,
{
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let message = tokio::time::timeout_at(deadline.into(), socket.next())
            .await
            .expect("a frame within 10 s")
            .expect("stream open")
            .unwrap();
        if let Message::Binary(bytes) = message {
            return frame::decode(&bytes).expect("a valid frame");
        }
    }
}

/// The binary frames `socket` receives within `window`, decoded (text messages skipped).
async fn frames_within<S>(socket: &mut S, window: Duration) -> Vec<frame::DecodedFrame>
where
    S: StreamExt<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin,
{
    let deadline = tokio::time::Instant::now() + window;
    let mut frames = Vec::new();
    while let Ok(message) = tokio::time::timeout_at(deadline, socket.next()).await {
        if let Message::Binary(bytes) = message.expect("stream open").unwrap() {
            frames.push(frame::decode(&bytes).expect("a valid frame"));
        }
    }
    frames
}

/// A viewer that acknowledges frames is sent at most FRAMES_IN_FLIGHT beyond its last ack,
/// then, at its next ack, the latest frame (the ones between skipped): a page that draws
/// slowly sees the present instead of a backlog. One that never acknowledges is sent
/// frames as before, and a wrong ack is answered, not obeyed.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_viewer_that_acknowledges_frames_is_paced_and_sent_the_latest() {
    let server = TestServer::plain().await;
    let id = server.session(json!({})).await;
    let mut paced = server.connect(&id, "?encoding=q16").await;
    let mut unpaced = server.connect(&id, "?encoding=q16").await;
    next_text(&mut paced, "hello").await;
    let ack =
        |frames: u64| Message::Text(json!({"type": "ack", "frames": frames}).to_string().into());
    paced.send(ack(0)).await.unwrap();
    let window = Duration::from_millis(600);
    let (first, others) = tokio::join!(
        frames_within(&mut paced, window),
        frames_within(&mut unpaced, window)
    );
    let in_flight = pbf_proto::FRAMES_IN_FLIGHT as usize;
    // (Frames may have been on their way before the first ack arrived.)
    assert!(
        first.len() >= in_flight && others.len() > 4 * first.len(),
        "{} frames to a viewer that acknowledged none, {} to one that never acknowledges",
        first.len(),
        others.len()
    );
    let last_step = first.last().unwrap().header.step;
    tokio::time::sleep(Duration::from_millis(200)).await;
    // All taken: exactly FRAMES_IN_FLIGHT more, the first of them the latest.
    paced.send(ack(first.len() as u64)).await.unwrap();
    let second = frames_within(&mut paced, window).await;
    assert_eq!(second.len(), in_flight, "frames after an ack of all");
    assert!(
        second[0].header.step > last_step + 5,
        "after the ack, the latest frame (step {}), not the next after step {last_step}",
        second[0].header.step
    );
    paced.send(ack(1000)).await.unwrap();
    let error = next_text(&mut paced, "error").await;
    assert_eq!(error["code"], "bad_ack", "{error}");
    server.stop().await;
}

fn error_shape(body: &Value) -> (&str, Option<&str>) {
    let error = &body["error"];
    assert!(
        error["message"].as_str().is_some_and(|m| !m.is_empty()),
        "{body}"
    );
    (error["code"].as_str().unwrap(), error["field"].as_str())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn create_stream_and_decode_frames_inside_the_container() {
    let server = TestServer::plain().await;
    let response = server
        .http
        .post(format!("{}/sessions", server.base))
        .json(&json!({"scene": "report2018", "pace": "max"}))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::CREATED);
    let location = response.headers()["location"].to_str().unwrap().to_string();
    let session: Value = response.json().await.unwrap();
    let id = session["id"].as_str().unwrap();
    assert_eq!(location, format!("/api/v1/sessions/{id}"));
    assert_eq!(session["particles"], 512);

    let mut socket = server.connect(id, "?encoding=q16&speed=1").await;
    let hello = next_text(&mut socket, "hello").await;
    assert_eq!(hello["protocol"], 1);
    assert_eq!(hello["particles"], 512);
    assert_eq!(hello["session"], id);
    let container = &hello["container"];
    for _ in 0..3 {
        let decoded = next_frame(&mut socket).await;
        assert_eq!(decoded.positions.len(), 512);
        assert!(decoded.values.as_ref().is_some_and(|s| s.len() == 512));
        let (lo, hi) = (&container["min"], &container["max"]);
        for p in &decoded.positions {
            for a in [0, 2] {
                let (l, h) = (lo[a].as_f64().unwrap(), hi[a].as_f64().unwrap());
                // q16 rounds within the frame's box: allow its quantum.
                assert!(
                    f64::from(p[a]) >= l - 1e-3 && f64::from(p[a]) <= h + 1e-3,
                    "{p:?}"
                );
            }
            assert!(f64::from(p[1]) >= lo[1].as_f64().unwrap() - 1e-3);
        }
    }
    let (status, list) = server.get("/sessions").await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(list.as_array().unwrap().len(), 1);
    assert_eq!(list[0]["viewers"], 1);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn patch_pause_step_resume_reset_delete() {
    let server = TestServer::plain().await;
    let id = server.session(json!({})).await;
    let mut socket = server.connect(&id, "").await;
    next_text(&mut socket, "hello").await;

    let (status, body) = server
        .patch(&format!("/sessions/{id}/params"), json!({"vorticity": 0.5}))
        .await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let message = next_text(&mut socket, "params").await;
    assert_eq!(message["params"]["vorticity"], 0.5);
    let (_, got) = server.get(&format!("/sessions/{id}")).await;
    assert_eq!(got["params"]["vorticity"], 0.5);

    let (status, paused) = server
        .post(&format!("/sessions/{id}/pause"), json!({}))
        .await;
    assert_eq!(status, StatusCode::OK, "{paused}");
    assert_eq!(paused["state"], "paused");
    let at_pause = paused["step"].as_u64().unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    let (_, later) = server.get(&format!("/sessions/{id}")).await;
    assert_eq!(
        later["step"].as_u64().unwrap(),
        at_pause,
        "a paused session stands still"
    );

    let (status, stepped) = server
        .post(&format!("/sessions/{id}/step"), json!({"count": 7}))
        .await;
    assert_eq!(status, StatusCode::OK, "{stepped}");
    assert_eq!(stepped["step"].as_u64().unwrap(), at_pause + 7);
    assert_eq!(stepped["state"], "paused");

    let (status, _) = server
        .post(&format!("/sessions/{id}/resume"), json!({}))
        .await;
    assert_eq!(status, StatusCode::OK);
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (_, running) = server.get(&format!("/sessions/{id}")).await;
    assert!(
        running["step"].as_u64().unwrap() > at_pause + 7,
        "{running}"
    );

    server
        .post(&format!("/sessions/{id}/pause"), json!({}))
        .await;
    let (status, reset) = server
        .post(&format!("/sessions/{id}/reset"), json!({}))
        .await;
    assert_eq!(status, StatusCode::OK, "{reset}");
    assert_eq!(reset["step"], 0);

    let status = server.delete(&format!("/sessions/{id}")).await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    // The stream closes with a close frame.
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        match tokio::time::timeout_at(deadline.into(), socket.next()).await {
            Ok(Some(Ok(Message::Close(frame)))) => {
                assert!(frame.is_some_and(|f| f.reason.contains("deleted")));
                break;
            }
            Ok(Some(Ok(_))) => continue,
            Ok(None) | Ok(Some(Err(_))) => break,
            Err(_) => panic!("the stream did not close"),
        }
    }
    let (status, body) = server.get(&format!("/sessions/{id}")).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    assert_eq!(error_shape(&body).0, "not_found");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn client_mistakes_get_their_status_and_the_error_shape() {
    let config = ServerConfig {
        limits: ServerLimits {
            max_sessions: 1,
            max_body_bytes: 4096,
            ..ServerLimits::default()
        },
        ..ServerConfig::default()
    };
    let server = TestServer::start(config).await;
    let id = server.session(json!({})).await;

    let (status, body) = server.get("/sessions/nope").await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    assert_eq!(error_shape(&body).0, "not_found");

    let response = server
        .http
        .post(format!("{}/sessions", server.base))
        .header("content-type", "application/json")
        .body("{not json")
        .send()
        .await
        .unwrap();
    let (status, body) = read(response).await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    assert_eq!(error_shape(&body).0, "malformed_json");

    let (status, body) = server
        .patch(
            &format!("/sessions/{id}/params"),
            json!({"smoothing_radius": -1}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    let (code, field) = error_shape(&body);
    assert_eq!(
        (code, field),
        ("invalid_parameter", Some("smoothing_radius"))
    );
    assert!(
        body["error"]["message"]
            .as_str()
            .unwrap()
            .contains("[0.1, 0.5]"),
        "{body}"
    );

    let (status, body) = server
        .patch(&format!("/sessions/{id}/params"), json!({"viscosityy": 1}))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(
        error_shape(&body),
        ("unknown_parameter", Some("viscosityy"))
    );

    let (status, body) = server
        .patch(
            &format!("/sessions/{id}/params"),
            json!({"particle_spacing": 0.2}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(error_shape(&body).1, Some("particle_spacing"));
    assert!(body["error"]["message"].as_str().unwrap().contains("reset"));

    let (status, body) = server
        .post(&format!("/sessions/{id}/resume"), json!({}))
        .await;
    assert_eq!(status, StatusCode::CONFLICT);
    assert_eq!(error_shape(&body).0, "invalid_transition");

    let (status, body) = server
        .post(&format!("/sessions/{id}/step"), json!({"count": 0}))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");

    let big = json!({"scene": "report2018", "pad": "x".repeat(10_000)});
    let (status, body) = server.post("/sessions", big).await;
    assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE, "{body}");
    assert_eq!(error_shape(&body).0, "body_too_large");

    let (status, body) = server
        .post("/sessions", json!({"scene": "report2018"}))
        .await;
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS);
    assert_eq!(error_shape(&body).0, "limit_reached");

    let (status, body) = server.post("/sessions", json!({"scene": "nope"})).await;
    assert!(status.is_client_error(), "{status}");
    let (status, body2) = server
        .post(
            "/sessions",
            json!({"scene": "report2018", "params": {"iterations": 0}}),
        )
        .await;
    assert!(status.is_client_error());
    let _ = (body, body2);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_token_guards_every_route_but_the_health_check_and_the_document() {
    let config = ServerConfig {
        token: Some("sesame".into()),
        ..ServerConfig::default()
    };
    let server = TestServer::start(config).await;
    let (status, body) = server
        .post("/sessions", json!({"scene": "report2018"}))
        .await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    assert_eq!(error_shape(&body).0, "unauthorized");
    // The token is checked before the body is read: no token, bad JSON, still 401.
    let response = server
        .http
        .post(format!("{}/sessions", server.base))
        .body("{not json")
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::UNAUTHORIZED);
    let response = server
        .http
        .post(format!("{}/sessions", server.base))
        .bearer_auth("sesame")
        .json(&json!({"scene": "report2018", "pace": "max"}))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::CREATED);
    let id = response.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    // Reads need it too: as a header, or as `?token=` (a download link cannot send one).
    for path in [
        format!("/sessions/{id}"),
        "/sessions".into(),
        "/recordings".into(),
        "/presets".into(),
        format!("/sessions/{id}/surface"),
    ] {
        assert_eq!(
            server.get(&path).await.0,
            StatusCode::UNAUTHORIZED,
            "{path}"
        );
        let with = server
            .http
            .get(format!("{}{path}", server.base))
            .bearer_auth("sesame")
            .send()
            .await
            .unwrap();
        assert_eq!(with.status(), StatusCode::OK, "{path}");
    }
    let (status, _) = server.get(&format!("/sessions/{id}?token=sesame")).await;
    assert_eq!(status, StatusCode::OK);
    let (status, _) = server.get(&format!("/sessions/{id}?token=sesamE")).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    let metrics = server.base.replace("/api/v1", "/metrics");
    let status = server.http.get(&metrics).send().await.unwrap().status();
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    // A token in the query is for GETs only.
    let (status, _) = server
        .post(&format!("/sessions/{id}/pause?token=sesame"), json!({}))
        .await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    for open in ["/healthz", "/openapi.json"] {
        assert_eq!(server.get(open).await.0, StatusCode::OK, "{open}");
    }
    for path in ["pause", "resume", "step", "reset"] {
        let (status, _) = server
            .post(&format!("/sessions/{id}/{path}"), json!({}))
            .await;
        assert_eq!(status, StatusCode::UNAUTHORIZED, "{path}");
    }
    let (status, _) = server
        .patch(&format!("/sessions/{id}/params"), json!({"xsph": 0.1}))
        .await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    let (status, _) = server
        .patch(
            &format!("/sessions/{id}/options"),
            json!({"pace": "realtime"}),
        )
        .await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    let status = server.delete(&format!("/sessions/{id}")).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    // The stream: refused without the token, accepted with ?token=.
    let url = format!("{}/sessions/{id}/stream", server.ws_base);
    assert!(tokio_tungstenite::connect_async(url.clone()).await.is_err());
    let mut socket = server.connect(&id, "?token=sesame").await;
    next_text(&mut socket, "hello").await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn public_read_opens_the_gets_and_keeps_the_token_on_changes() {
    let config = ServerConfig {
        token: Some("sesame".into()),
        public_read: true,
        ..ServerConfig::default()
    };
    let server = TestServer::start(config).await;
    assert_eq!(server.get("/sessions").await.0, StatusCode::OK);
    assert_eq!(server.get("/recordings").await.0, StatusCode::OK);
    let (status, _) = server.post("/sessions", json!({})).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    // The Foxglove endpoint is a GET, but it changes parameters: it keeps the token.
    let mut request = format!("{}/foxglove", server.ws_base)
        .into_client_request()
        .unwrap();
    request.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.websocket.v1".parse().unwrap(),
    );
    let refused = tokio_tungstenite::connect_async(request).await.unwrap_err();
    let tokio_tungstenite::tungstenite::Error::Http(response) = refused else {
        panic!("{refused}")
    };
    assert_eq!(response.status(), StatusCode::UNAUTHORIZED);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_viewer_that_never_reads_does_not_stop_the_others_and_shutdown_closes_sockets() {
    let server = TestServer::plain().await;
    let id = server.session(json!({})).await;
    // One viewer that never reads, and 16 that do.
    let _stalled = server.connect(&id, "").await;
    let mut viewers = Vec::new();
    for _ in 0..16 {
        viewers.push(server.connect(&id, "?encoding=q16").await);
    }
    for socket in &mut viewers {
        let decoded = next_frame(socket).await;
        assert_eq!(decoded.positions.len(), 512);
    }
    let (_, first) = server.get(&format!("/sessions/{id}")).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (_, second) = server.get(&format!("/sessions/{id}")).await;
    assert!(
        second["step"].as_u64() > first["step"].as_u64(),
        "the solver keeps stepping"
    );
    assert_eq!(second["viewers"], 17);
    // A malformed message gets an error message back, not a closed stream.
    viewers[0]
        .send(Message::Text("hello?".into()))
        .await
        .unwrap();
    let error = next_text(&mut viewers[0], "error").await;
    assert_eq!(error["code"], "unexpected_message");
    next_frame(&mut viewers[0]).await;

    // The counters saw the frames.
    let metrics = server.metrics().await;
    let value = |name: &str| series(&metrics, name);
    assert_eq!(value("pbf_sessions"), 1.0);
    assert_eq!(value("pbf_viewers"), 17.0);
    assert!(value("pbf_frames_sent_total") >= 16.0);
    assert!(value("pbf_bytes_sent_total") >= 16.0 * 512.0 * 6.0);
    assert!(value("pbf_steps_total") > 0.0);
    assert_eq!(value("pbf_step_seconds_count"), value("pbf_steps_total"));

    let took = server.stop().await;
    assert!(took < Duration::from_secs(5));
    for socket in &mut viewers {
        let mut closed = false;
        while let Ok(Some(message)) =
            tokio::time::timeout(Duration::from_secs(2), socket.next()).await
        {
            match message {
                Ok(Message::Close(frame)) => {
                    assert!(frame.is_some_and(|f| f.reason.contains("shutting down")));
                    closed = true;
                    break;
                }
                Ok(_) => continue,
                Err(_) => break,
            }
        }
        assert!(closed, "each viewer gets a close frame");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_step_limit_finishes_the_session_and_reset_restarts_it() {
    let server = TestServer::plain().await;
    let id = server.session(json!({"max_steps": 5})).await;
    let deadline = Instant::now() + Duration::from_secs(10);
    let finished = loop {
        let (_, s) = server.get(&format!("/sessions/{id}")).await;
        if s["state"] == "finished" {
            break s;
        }
        assert!(Instant::now() < deadline, "not finished: {s}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    assert_eq!(finished["step"], 5);
    let (status, body) = server
        .post(&format!("/sessions/{id}/pause"), json!({}))
        .await;
    assert_eq!(status, StatusCode::CONFLICT, "{body}");
    let (status, reset) = server
        .post(
            &format!("/sessions/{id}/reset"),
            json!({"scene": "dam_break", "particles": 1000}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{reset}");
    assert_eq!(reset["particles"], 1000);
    assert_eq!(reset["scene"], "dam_break");
    // A count without a scene says what it needs instead of being ignored.
    let (status, body) = server
        .post(&format!("/sessions/{id}/reset"), json!({"particles": 2000}))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(error_shape(&body).1, Some("particles"));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cors_headers_only_for_configured_origins() {
    let config = ServerConfig {
        cors_origins: vec!["http://tuner.example".into()],
        ..ServerConfig::default()
    };
    let server = TestServer::start(config).await;
    let preflight = server
        .http
        .request(
            reqwest::Method::OPTIONS,
            format!("{}/sessions", server.base),
        )
        .header("Origin", "http://tuner.example")
        .header("Access-Control-Request-Method", "POST")
        .send()
        .await
        .unwrap();
    assert_eq!(
        preflight.headers()["access-control-allow-origin"],
        "http://tuner.example"
    );
    let other = server
        .http
        .get(format!("{}/sessions", server.base))
        .header("Origin", "http://elsewhere.example")
        .send()
        .await
        .unwrap();
    assert!(other.headers().get("access-control-allow-origin").is_none());
    server.stop().await;
    // Unconfigured: never a CORS header.
    let server = TestServer::plain().await;
    let response = server
        .http
        .get(format!("{}/sessions", server.base))
        .header("Origin", "http://tuner.example")
        .send()
        .await
        .unwrap();
    assert!(response
        .headers()
        .get("access-control-allow-origin")
        .is_none());
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_viewer_is_served_from_the_binary_with_a_same_origin_policy() {
    let server = TestServer::plain().await;
    let origin = server.base.trim_end_matches("/api/v1").to_string();
    let page = server.http.get(format!("{origin}/")).send().await.unwrap();
    assert_eq!(page.status(), StatusCode::OK);
    assert_eq!(page.headers()["content-type"], "text/html; charset=utf-8");
    let policy = page.headers()["content-security-policy"]
        .to_str()
        .unwrap()
        .to_string();
    assert!(policy.contains("default-src 'self'"), "{policy}");
    let html = page.text().await.unwrap();
    assert!(html.contains(r#"<script type="module" src="/js/main.js">"#));
    // Every embedded file is served with its type; the page's modules are among them.
    for asset in pbf_server::web::ASSETS {
        let response = server
            .http
            .get(format!("{origin}/{}", asset.path))
            .send()
            .await
            .unwrap();
        assert_eq!(response.status(), StatusCode::OK, "{}", asset.path);
        assert_eq!(response.headers()["content-type"], asset.content_type);
        assert_eq!(response.bytes().await.unwrap().len(), asset.bytes.len());
    }
    // Anything else is the API's JSON 404, a write to a file too.
    for path in ["/js/nope.js", "/../Cargo.toml", "/api/v2/sessions"] {
        let response = server
            .http
            .get(format!("{origin}{path}"))
            .send()
            .await
            .unwrap();
        let (status, body) = read(response).await;
        assert_eq!(status, StatusCode::NOT_FOUND, "{path}");
        assert_eq!(error_shape(&body).0, "not_found");
    }
    let response = server
        .http
        .post(format!("{origin}/js/main.js"))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::NOT_FOUND);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn presets_are_listed_with_their_parameters() {
    let server = TestServer::plain().await;
    let (status, presets) = server.get("/presets").await;
    assert_eq!(status, StatusCode::OK);
    let names: Vec<&str> = presets
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "report2018",
            "dam_break",
            "honey_drop",
            "honey_pour",
            "honey_coil",
            "viscoelastic_drop"
        ]
    );
    let drop = &presets[5];
    assert_eq!(drop["params"]["rheology"], "conformation", "{drop}");
    let report = &presets[0];
    assert_eq!(report["particles"], 512);
    assert_eq!(report["params"]["iterations"], 10);
    assert!(!report["description"].as_str().unwrap().is_empty());
    // A session created from a preset starts with the listed parameters.
    let id = server.session(json!({"scene": "dam_break"})).await;
    let (_, session) = server.get(&format!("/sessions/{id}")).await;
    assert_eq!(session["params"], presets[1]["params"]);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn materials_are_listed_and_chosen_by_name_wherever_params_are_given() {
    let server = TestServer::plain().await;
    let (status, materials) = server.get("/materials").await;
    assert_eq!(status, StatusCode::OK, "{materials}");
    let listed: Vec<(&str, f64, f64)> = materials
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            assert!(!m["description"].as_str().unwrap().is_empty(), "{m}");
            (
                m["name"].as_str().unwrap(),
                m["rest_density"].as_f64().unwrap(),
                m["viscosity"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        listed,
        [
            ("honey_20c", 1420.0, 19.0),
            ("honey_30c", 1415.0, 6.5),
            ("honey_40c", 1410.0, 2.0),
            ("water", 998.0, 0.001),
            ("bouncy_gel", 1000.0, 0.5),
            ("polymer_honey", 1420.0, 10.0),
            ("modelling_dough", 1200.0, 1.0),
        ]
    );
    let gel = &materials[4];
    assert_eq!(gel["rheology"], "conformation", "{gel}");
    assert_eq!(gel["elastic_modulus"], 4000.0, "{gel}");
    assert_eq!(gel["relaxation_time"], 20.0, "{gel}");
    assert_eq!(gel["zero_shear_viscosity"], 80000.5, "{gel}");
    assert_eq!(materials[0]["rheology"], "newtonian");
    assert!(materials[0].get("elastic_modulus").is_none());

    // A viscoelastic material sets the rheology; a Newtonian one sets it back, live.
    let gel_session = server
        .session(json!({"params": {"material": "modelling_dough"}}))
        .await;
    let (_, session) = server.get(&format!("/sessions/{gel_session}")).await;
    assert_eq!(session["params"]["rheology"], "conformation", "{session}");
    assert_eq!(session["params"]["yield_stress"], 800.0, "{session}");
    let (status, patched) = server
        .patch(
            &format!("/sessions/{gel_session}/params"),
            json!({"elastic_modulus": 2000, "relaxation_time": 5}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{patched}");
    assert_eq!(patched["params"]["elastic_modulus"], 2000.0);
    let (status, body) = server
        .patch(
            &format!("/sessions/{gel_session}/params"),
            json!({"relaxation_time": 0}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(
        error_shape(&body),
        ("invalid_parameter", Some("relaxation_time"))
    );
    let (status, body) = server
        .patch(
            &format!("/sessions/{gel_session}/params"),
            json!({"rheology": "maxwell"}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(error_shape(&body), ("invalid_parameter", Some("rheology")));
    let (status, patched) = server
        .patch(
            &format!("/sessions/{gel_session}/params"),
            json!({"material": "honey_20c"}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{patched}");
    assert_eq!(patched["params"]["rheology"], "newtonian");

    // Created with a material: the session shows the resolved values, the rest the preset's.
    let id = server
        .session(json!({"params": {"material": "honey_30c"}}))
        .await;
    let (_, session) = server.get(&format!("/sessions/{id}")).await;
    assert_eq!(session["params"]["rest_density"], 1415.0);
    assert_eq!(session["params"]["viscosity"], 6.5);
    assert_eq!(session["params"]["iterations"], 10, "{session}");

    // A field given beside the material overrides it.
    let id2 = server
        .session(json!({"params": {"viscosity": 40, "material": "honey_20c"}}))
        .await;
    let (_, session) = server.get(&format!("/sessions/{id2}")).await;
    assert_eq!(session["params"]["rest_density"], 1420.0);
    assert_eq!(session["params"]["viscosity"], 40.0);

    // PATCH switches material; every viewer hears it.
    let mut socket = server.connect(&id, "").await;
    next_text(&mut socket, "hello").await;
    let (status, patched) = server
        .patch(
            &format!("/sessions/{id}/params"),
            json!({"material": "water"}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{patched}");
    assert_eq!(patched["params"]["rest_density"], 998.0);
    let message = next_text(&mut socket, "params").await;
    assert_eq!(message["params"]["rest_density"], 998.0);
    let (_, session) = server.get(&format!("/sessions/{id}")).await;
    assert_eq!(session["params"]["rest_density"], 998.0);
    assert_eq!(session["params"]["viscosity"], 0.001);

    // Reset with a material.
    let (status, reset) = server
        .post(
            &format!("/sessions/{id}/reset"),
            json!({"params": {"material": "honey_40c"}}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{reset}");
    assert_eq!(reset["params"]["rest_density"], 1410.0);
    assert_eq!(reset["params"]["viscosity"], 2.0);

    // Unknown names: 422 naming the field and the known materials, and nothing changes.
    let unknown = json!({"material": "treacle"});
    for (status, body) in [
        server
            .patch(&format!("/sessions/{id}/params"), unknown.clone())
            .await,
        server
            .post(
                "/sessions",
                json!({"scene": "report2018", "params": unknown}),
            )
            .await,
        server
            .post(&format!("/sessions/{id}/reset"), json!({"params": unknown}))
            .await,
    ] {
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        assert_eq!(error_shape(&body), ("unknown_material", Some("material")));
        let message = body["error"]["message"].as_str().unwrap();
        for name in ["treacle", "honey_20c", "honey_30c", "honey_40c", "water"] {
            assert!(message.contains(name), "{name} missing from {message}");
        }
    }
    let (status, body) = server
        .patch(&format!("/sessions/{id}/params"), json!({"material": 20}))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(error_shape(&body), ("invalid_parameter", Some("material")));
    let (_, session) = server.get(&format!("/sessions/{id}")).await;
    assert_eq!(session["params"]["rest_density"], 1410.0);
    let (_, sessions) = server.get("/sessions").await;
    assert_eq!(sessions.as_array().unwrap().len(), 3);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn options_change_the_pace_and_the_step_limit_of_a_running_session() {
    let server = TestServer::plain().await;
    let id = server.session(json!({})).await;
    let path = format!("/sessions/{id}/options");
    let (status, session) = server
        .patch(&path, json!({"pace": "realtime", "publish_every": 3}))
        .await;
    assert_eq!(status, StatusCode::OK, "{session}");
    assert_eq!(session["options"]["pace"], "realtime");
    assert_eq!(session["options"]["publish_every"], 3);
    assert_eq!(session["options"]["max_steps"], Value::Null);
    // Realtime: about 60 steps per second of wall time, not thousands.
    let (_, before) = server.get(&format!("/sessions/{id}")).await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let (_, after) = server.get(&format!("/sessions/{id}")).await;
    let advanced = after["step"].as_u64().unwrap() - before["step"].as_u64().unwrap();
    assert!(advanced <= 60, "{advanced} steps in 0.5 s at realtime pace");
    // A limit below the step taken finishes the session at once; null removes it.
    let (status, session) = server.patch(&path, json!({"max_steps": 1})).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(session["state"], "finished");
    assert_eq!(session["options"]["max_steps"], 1);
    assert_eq!(
        session["options"]["publish_every"], 3,
        "untouched fields stay"
    );
    let (_, session) = server.patch(&path, json!({"max_steps": null})).await;
    assert_eq!(session["options"]["max_steps"], Value::Null);
    // Mistakes name their field.
    for (body, field) in [
        (json!({"publish_every": 0}), "publish_every"),
        (json!({"pace": "warp"}), "pace"),
        (json!({"speed": 2}), "speed"),
    ] {
        let (status, error) = server.patch(&path, body.clone()).await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        assert_eq!(error_shape(&error).1, Some(field), "{body}: {error}");
    }
    let (status, _) = server
        .patch("/sessions/nope/options", json!({"pace": "max"}))
        .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_settled_session_with_loop_when_settled_starts_again_unless_it_records() {
    let dir = common::Scratch::new("settle");
    let server = TestServer::start(ServerConfig {
        data_dir: dir.0.clone(),
        ..ServerConfig::default()
    })
    .await;
    // The honey drop at 512 particles falls, spreads and is still about 3 s in; at max pace
    // its 3 s of stillness pass in well under a second of wall time.
    let create = |extra: Value| {
        let mut body = json!({"scene": "honey_drop", "particles": 512, "pace": "max"});
        for (k, v) in extra.as_object().unwrap() {
            body[k] = v.clone();
        }
        body
    };
    let (status, looping) = server
        .post("/sessions", create(json!({"loop_when_settled": true})))
        .await;
    assert_eq!(status, StatusCode::CREATED, "{looping}");
    assert_eq!(looping["options"]["loop_when_settled"], true);
    assert_eq!(looping["restarts"], 0);
    let looping = looping["id"].as_str().unwrap().to_string();
    // The same, recording: a restart would end the recording, so it never restarts.
    let (status, recorded) = server
        .post(
            "/sessions",
            create(json!({"loop_when_settled": true, "record": {"name": "settle", "every": 50}})),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{recorded}");
    let recorded = recorded["id"].as_str().unwrap().to_string();
    // Off by default.
    let plain = server.session(json!({})).await;
    let (_, session) = server.get(&format!("/sessions/{plain}")).await;
    assert_eq!(session["options"]["loop_when_settled"], false, "{session}");

    let deadline = Instant::now() + Duration::from_secs(60);
    let restarted = loop {
        let (_, s) = server.get(&format!("/sessions/{looping}")).await;
        if s["restarts"].as_u64().unwrap() >= 1 {
            break s;
        }
        assert!(Instant::now() < deadline, "no restart: {s}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    // It started again from the top: the time began again at 0.
    assert!(restarted["time"].as_f64().unwrap() < 3.0, "{restarted}");
    // The recorded session, well past the point where it would have settled (10 s), has
    // not started again, and still records.
    loop {
        let (_, s) = server.get(&format!("/sessions/{recorded}")).await;
        if s["step"].as_u64().unwrap() >= 600 {
            assert_eq!(s["restarts"], 0, "{s}");
            assert_eq!(s["recording"]["state"], "recording", "{s}");
            break;
        }
        assert!(Instant::now() < deadline, "too slow: {s}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // The option is switched off (and on) through the options route; off, it stays.
    let path = format!("/sessions/{looping}/options");
    let (status, session) = server
        .patch(&path, json!({"loop_when_settled": false}))
        .await;
    assert_eq!(status, StatusCode::OK, "{session}");
    assert_eq!(session["options"]["loop_when_settled"], false);
    let restarts = session["restarts"].as_u64().unwrap();
    let step = session["step"].as_u64().unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let (_, s) = server.get(&format!("/sessions/{looping}")).await;
        if s["step"].as_u64().unwrap() > step + 600 {
            assert_eq!(s["restarts"].as_u64().unwrap(), restarts, "{s}");
            break;
        }
        assert!(Instant::now() < deadline, "too slow: {s}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let (status, error) = server
        .patch(&path, json!({"loop_when_settled": "yes"}))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{error}");
    assert_eq!(error_shape(&error).1, Some("loop_when_settled"), "{error}");
    server.stop().await;
}

/// The counts a PLY header declares: (vertices, faces).
fn ply_counts(bytes: &[u8]) -> (u64, u64) {
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .expect("a PLY header");
    let header = std::str::from_utf8(&bytes[..end]).unwrap();
    let count = |element: &str| {
        header
            .lines()
            .find_map(|l| l.strip_prefix(&format!("element {element} ")))
            .and_then(|n| n.parse().ok())
            .unwrap()
    };
    (count("vertex"), count("face"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sessions_surface_comes_as_ply_obj_or_vtk_and_bad_queries_name_their_field() {
    let server = TestServer::plain().await;
    let id = server
        .session(json!({"scene": "dam_break", "particles": 2000}))
        .await;
    let url = format!("{}/sessions/{id}/surface", server.base);
    let response = server.http.get(&url).send().await.unwrap();
    assert_eq!(response.status(), StatusCode::OK);
    let header = |name: &str| response.headers()[name].to_str().unwrap().to_string();
    assert_eq!(header("content-type"), "application/octet-stream");
    let step: u64 = header("x-pbf-step").parse().unwrap();
    assert_eq!(
        header("content-disposition"),
        format!("attachment; filename=\"{id}-step{step:06}.ply\"")
    );
    let (triangles, vertices): (u64, u64) = (
        header("x-pbf-triangles").parse().unwrap(),
        header("x-pbf-vertices").parse().unwrap(),
    );
    let ply = response.bytes().await.unwrap();
    assert!(ply.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
    assert_eq!(ply_counts(&ply), (vertices, triangles));
    assert!(triangles > 1000, "{triangles} triangles");
    // Read back by an independent reader.
    let dir = common::Scratch::new("server-surface");
    let path = dir.join("surface.ply");
    std::fs::write(&path, &ply).unwrap();
    if let Some(read) = common::python_json("mesh_read.py", &[&path]) {
        let r = &read[path.to_str().unwrap()];
        assert_eq!(
            (r["vertices"].as_u64(), r["faces"].as_u64()),
            (Some(vertices), Some(triangles)),
            "{r}"
        );
    }

    // OBJ and VTK, with a parameter given.
    let response = server
        .http
        .get(format!("{url}?format=obj&iso_level=0.5"))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
    assert_eq!(response.headers()["content-type"], "model/obj");
    let obj = response.text().await.unwrap();
    assert!(obj.lines().filter(|l| l.starts_with("f ")).count() > 1000);
    let response = server
        .http
        .get(format!("{url}?format=vtk"))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
    assert!(response
        .bytes()
        .await
        .unwrap()
        .starts_with(b"# vtk DataFile Version 3.0\n"));

    // Bad input: each refusal names its field (and the range).
    for (query, status, code, field) in [
        ("format=stl", 422, "invalid_parameter", "format"),
        ("cube_size=abc", 422, "invalid_parameter", "cube_size"),
        ("cube_size=0.000001", 422, "invalid_parameter", "cube_size"),
        ("iso_level=2", 422, "invalid_parameter", "iso_level"),
        (
            "smoothing_length=NaN",
            422,
            "invalid_parameter",
            "smoothing_length",
        ),
        ("colour=red", 422, "unknown_parameter", "colour"),
    ] {
        let (got, body) = server.get(&format!("/sessions/{id}/surface?{query}")).await;
        assert_eq!(got.as_u16(), status, "{query}: {body}");
        assert_eq!(error_shape(&body), (code, Some(field)), "{query}: {body}");
    }
    let (status, body) = server.get("/sessions/nope/surface").await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    assert_eq!(error_shape(&body).0, "not_found");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn surfaces_beyond_the_job_limit_are_refused_with_429() {
    let config = ServerConfig {
        limits: ServerLimits {
            max_surface_jobs: 0,
            ..ServerLimits::default()
        },
        ..ServerConfig::default()
    };
    let server = TestServer::start(config).await;
    let id = server.session(json!({})).await;
    let (status, body) = server.get(&format!("/sessions/{id}/surface")).await;
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS, "{body}");
    assert_eq!(error_shape(&body).0, "limit_reached");
    assert!(body["error"]["message"]
        .as_str()
        .unwrap()
        .contains("--max-surface-jobs"));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_viewer_who_opens_a_paused_session_gets_its_frame_in_every_variant() {
    let server = TestServer::plain().await;
    let id = server.session(json!({})).await;
    let (status, paused) = server
        .post(&format!("/sessions/{id}/pause"), json!({}))
        .await;
    assert_eq!(status, StatusCode::OK, "{paused}");
    let at_pause = paused["step"].as_u64().unwrap();
    // Nobody watched while it ran: no variant was encoded. Each one asked for now gets the
    // paused step, without a step being taken.
    for (query, channel) in [
        ("", None),
        ("?encoding=q16", None),
        ("?speed=1", Some(Channel::Speed)),
        ("?encoding=q16&speed=1", Some(Channel::Speed)),
        ("?channel=speed", Some(Channel::Speed)),
        ("?encoding=q16&channel=stretch", Some(Channel::Stretch)),
        ("?channel=stretch", Some(Channel::Stretch)),
    ] {
        let mut socket = server.connect(&id, query).await;
        next_text(&mut socket, "hello").await;
        let frame = next_frame(&mut socket).await;
        assert_eq!(frame.header.step, at_pause, "{query}");
        assert_eq!(frame.positions.len(), 512, "{query}");
        assert_eq!(frame.header.channel, channel, "{query}");
        if channel == Some(Channel::Stretch) {
            // A Newtonian fluid is unstretched everywhere.
            assert_eq!(frame.values.unwrap(), vec![0.0; 512], "{query}");
        }
    }
    // A channel the protocol does not know, or two at once, is refused before the upgrade.
    for (query, named) in [
        ("?channel=density", "density"),
        ("?channel=stretch&speed=1", "speed = 1"),
    ] {
        let request = format!("{}/sessions/{id}/stream{query}", server.ws_base)
            .into_client_request()
            .unwrap();
        let refused = tokio_tungstenite::connect_async(request).await.unwrap_err();
        let tokio_tungstenite::tungstenite::Error::Http(response) = refused else {
            panic!("{query}: {refused}")
        };
        assert_eq!(
            response.status(),
            StatusCode::UNPROCESSABLE_ENTITY,
            "{query}"
        );
        let body: Value = serde_json::from_slice(response.body().as_deref().unwrap()).unwrap();
        assert_eq!(
            error_shape(&body),
            ("invalid_parameter", Some("channel")),
            "{body}"
        );
        assert!(
            body["error"]["message"].as_str().unwrap().contains(named),
            "{body}"
        );
    }
    server.stop().await;
}

/// A step can take minutes at the top of the parameters' ranges. A command sent meanwhile
/// interrupts it: the step is undone (the session still shows step 0), the command answered
/// at once, and the step taken again afterwards. Deletion and a step batch's 202 too: the API
/// fuzzer's 10 s timeout found each of them waiting for a step.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn commands_and_deletion_are_answered_while_a_long_step_computes() {
    let server = TestServer::plain().await;
    // honey_drop (8,000 particles) at 64 sub-steps of 100 constraint iterations over about
    // 500 neighbours each (a smoothing radius of 5 spacings): a step of about a minute on
    // 2 cores, and an iteration of about 10 ms.
    let heavy = json!({"substeps": 64, "iterations": 100, "smoothing_radius": 0.25,
                       "viscosity": 100000, "viscosity_tolerance": 1e-6,
                       "viscosity_max_iterations": 1000});
    let id = server
        .session(json!({"scene": "honey_drop", "params": heavy}))
        .await;
    let answered_soon = Duration::from_secs(5);
    tokio::time::sleep(Duration::from_secs(1)).await;

    let asked = Instant::now();
    let (status, paused) = server
        .post(&format!("/sessions/{id}/pause"), json!({}))
        .await;
    assert_eq!(status, StatusCode::OK, "{paused}");
    assert!(asked.elapsed() < answered_soon, "{:?}", asked.elapsed());
    assert_eq!(paused["step"], 0, "the first step was undone: {paused}");

    // Light parameters: the steps taken again finish.
    let (status, _) = server
        .post(&format!("/sessions/{id}/resume"), json!({}))
        .await;
    assert_eq!(status, StatusCode::OK);
    tokio::time::sleep(Duration::from_millis(500)).await;
    let asked = Instant::now();
    let light = json!({"substeps": 1, "iterations": 2, "viscosity_max_iterations": 5});
    let (status, body) = server.patch(&format!("/sessions/{id}/params"), light).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert!(asked.elapsed() < answered_soon, "{:?}", asked.elapsed());
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let (_, got) = server.get(&format!("/sessions/{id}")).await;
        if got["step"].as_u64().unwrap() >= 3 {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the session did not go on: {got}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    // Heavy again, then a reset and a deletion in the middle of a step.
    let (status, body) = server.patch(&format!("/sessions/{id}/params"), heavy).await;
    assert_eq!(status, StatusCode::OK, "{body}");
    tokio::time::sleep(Duration::from_secs(1)).await;
    let asked = Instant::now();
    let (status, reset) = server
        .post(&format!("/sessions/{id}/reset"), json!({}))
        .await;
    assert_eq!(status, StatusCode::OK, "{reset}");
    assert!(asked.elapsed() < answered_soon, "{:?}", asked.elapsed());
    assert_eq!(reset["step"], 0);
    // A step batch answers after 2 s (202), in the middle of its first step.
    let (status, _) = server
        .post(&format!("/sessions/{id}/pause"), json!({}))
        .await;
    assert_eq!(status, StatusCode::OK);
    let asked = Instant::now();
    let (status, batch) = server
        .post(&format!("/sessions/{id}/step"), json!({"count": 2}))
        .await;
    assert_eq!(status, StatusCode::ACCEPTED, "{batch}");
    assert!(asked.elapsed() < answered_soon, "{:?}", asked.elapsed());
    assert_eq!(batch["batch"]["steps_left"], 2, "{batch}");
    tokio::time::sleep(Duration::from_secs(1)).await;
    let asked = Instant::now();
    let status = server.delete(&format!("/sessions/{id}")).await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    assert!(asked.elapsed() < answered_soon, "{:?}", asked.elapsed());

    let undone = series(&server.metrics().await, "pbf_steps_undone_total");
    assert!(undone >= 2.0, "{undone} steps undone");
    server.stop().await;
}

/// The value of the series `name` on a `/metrics` page.
fn series(metrics: &str, name: &str) -> f64 {
    metrics
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{name} ")))
        .unwrap_or_else(|| panic!("{name} missing:\n{metrics}"))
        .parse()
        .unwrap()
}
