//! The real binary: `pbf-server --bind 127.0.0.1:0` starts with its two demo sessions
//! (honey_drop running, honey_pour paused at step 0), prints the URL, and on SIGTERM closes its
//! viewers and exits 0 within 5 s.

use std::time::{Duration, Instant};

use futures_util::StreamExt;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

mod common;

use common::binary::Binary;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_binary_serves_the_demo_and_exits_zero_on_sigterm() {
    let mut server = Binary::start_with_demo(&[]);
    assert!(
        server.origin.starts_with("http://127.0.0.1:"),
        "{}",
        server.origin
    );

    let sessions: serde_json::Value = reqwest::get(server.api("/sessions"))
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(sessions.as_array().map(Vec::len), Some(2), "{sessions}");
    assert_eq!(sessions[0]["scene"], "honey_drop", "{sessions}");
    assert_eq!(sessions[0]["state"], "running", "{sessions}");
    // The second demo waits for Play, so the two do not share the cores.
    assert_eq!(sessions[1]["scene"], "honey_pour", "{sessions}");
    assert_eq!(sessions[1]["state"], "paused", "{sessions}");
    assert_eq!(sessions[1]["step"], 0, "{sessions}");
    // Both demos start again once settled (--demo-loop is on by default).
    for demo in sessions.as_array().unwrap() {
        assert_eq!(demo["options"]["loop_when_settled"], true, "{demo}");
    }
    let id = sessions[0]["id"].as_str().unwrap();

    let mut request = server
        .ws(&format!("/sessions/{id}/stream"))
        .into_client_request()
        .unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "pbf.v1".parse().unwrap());
    let (mut socket, _) = tokio_tungstenite::connect_async(request).await.unwrap();
    // Wait for the first binary frame, so the viewer is fully in.
    loop {
        match tokio::time::timeout(Duration::from_secs(10), socket.next()).await {
            Ok(Some(Ok(Message::Binary(_)))) => break,
            Ok(Some(Ok(_))) => continue,
            other => panic!("no frame: {other:?}"),
        }
    }

    let started = Instant::now();
    server.signal("TERM");
    let mut closed = false;
    while let Ok(Some(message)) = tokio::time::timeout(Duration::from_secs(5), socket.next()).await
    {
        if let Ok(Message::Close(frame)) = message {
            assert!(
                frame
                    .as_ref()
                    .is_some_and(|f| f.reason.contains("shutting down")),
                "{frame:?}"
            );
            closed = true;
            break;
        }
    }
    assert!(closed, "the viewer gets a close frame");
    let exit = server.exit_after_term(started, Duration::from_secs(5));
    assert!(exit.success(), "exit status {exit}");
    // After the URL: the log (one line per demo session), then "stopped" last.
    let rest = server.rest_of_stdout();
    assert!(
        rest.contains("demo session s2 (honey_pour): paused"),
        "{rest:?}"
    );
    assert!(
        rest.lines().last().is_some_and(|l| l.contains("stopped")),
        "{rest:?}"
    );
}
