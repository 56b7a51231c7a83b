//! Recording, reading back, replay and their mistakes, end to end: a real server on
//! 127.0.0.1 port 0 with a temporary data directory, real HTTP and WebSocket clients, the
//! crate's own reader and an independent one (Python `mcap` with `mcap-protobuf-support`,
//! `tests/mcap_read.py`, installed by `scripts/test.sh`).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use pbf_proto::frame;
use pbf_record::reader::Topic;
use pbf_record::{Entry, Recording};
use pbf_server::{ServerConfig, ServerLimits};
use reqwest::StatusCode;
use serde_json::{json, Value};
use tokio_tungstenite::tungstenite::Message;

mod common;

use common::server::{Socket, TestServer};
use common::Scratch;

/// How long a stop may take: the server finishes its recordings' files as it stops.
const STOP_WITHIN: Duration = Duration::from_secs(10);

enum Received {
    Text(Value),
    Frame(frame::DecodedFrame),
}

async fn receive(socket: &mut Socket, within: Duration) -> Option<Received> {
    let deadline = Instant::now() + within;
    loop {
        let message = tokio::time::timeout_at(deadline.into(), socket.next())
            .await
            .ok()??;
        match message.ok()? {
            Message::Text(text) => {
                return Some(Received::Text(serde_json::from_str(&text).unwrap()))
            }
            Message::Binary(bytes) => return Some(Received::Frame(frame::decode(&bytes).unwrap())),
            Message::Close(_) => return None,
            _ => {}
        }
    }
}

/// The positions the stream sends, by step, until the session says it finished (or nothing
/// comes for `within`).
async fn streamed_until_finished(
    socket: &mut Socket,
    within: Duration,
) -> BTreeMap<u64, Vec<[f32; 3]>> {
    let mut streamed = BTreeMap::new();
    while let Some(received) = receive(socket, within).await {
        match received {
            Received::Frame(f) => {
                streamed.insert(f.header.step, f.positions);
            }
            Received::Text(t) if t["type"] == "state" && t["state"] == "finished" => break,
            Received::Text(_) => {}
        }
    }
    streamed
}

/// Every frame of a recording, by step, read with the crate's reader.
fn recorded_frames(path: &Path) -> BTreeMap<u64, (u64, Vec<[f32; 3]>)> {
    let recording = Recording::open(path).unwrap();
    let mut frames = BTreeMap::new();
    for message in recording.messages_from(0).unwrap() {
        let message = message.unwrap();
        if message.topic != Topic::Particles {
            continue;
        }
        let Entry::Frame {
            step,
            time_ns,
            cloud,
        } = message.decode().unwrap()
        else {
            unreachable!()
        };
        let positions = cloud.positions.iter().map(|p| p.to_array()).collect();
        assert!(
            frames.insert(step, (time_ns, positions)).is_none(),
            "step {step} twice"
        );
    }
    frames
}

fn python_read(path: &Path) -> Option<Value> {
    common::python_json("mcap_read.py", &[path])
}

const STEPS: u64 = 40;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recording_reads_back_with_both_readers_as_the_stream_sent_it() {
    let dir = Scratch::new("record-read");
    let server = TestServer::in_dir(&dir.0).await;
    let (status, session) = server
        .post(
            "/sessions",
            json!({"scene": "report2018", "pace": "realtime", "max_steps": STEPS,
                   "record": {"name": "honey"}}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{session}");
    assert_eq!(session["recording"]["name"], "honey.mcap");
    assert_eq!(session["recording"]["state"], "recording");
    assert_eq!(session["kind"], "live");
    let id = session["id"].as_str().unwrap().to_string();

    // What the stream sends, by step, until the session finishes.
    let mut socket = server.connect(&id, "").await;
    let streamed = streamed_until_finished(&mut socket, Duration::from_secs(10)).await;
    let session = server.recording_state(&id, "finished").await;
    let recording = &session["recording"];
    assert_eq!(recording["frames"], STEPS + 1, "{recording}");
    assert_eq!(recording["first_step"], 0);
    assert_eq!(recording["last_step"], STEPS);

    let path = dir.0.join("honey.mcap");
    let opened = Recording::open(&path).unwrap();
    assert!(opened.finished());
    assert_eq!(opened.frames, STEPS + 1);
    assert_eq!(opened.meta.scene.name, "report2018");
    assert_eq!(opened.meta.session, id);
    let frames = recorded_frames(&path);
    assert_eq!(
        frames.keys().copied().collect::<Vec<_>>(),
        (0..=STEPS).collect::<Vec<_>>()
    );
    let mut compared = 0;
    for (step, positions) in &streamed {
        if let Some((_, recorded)) = frames.get(step) {
            assert_eq!(recorded, positions, "step {step}: recorded != streamed");
            compared += 1;
        }
    }
    assert!(compared >= 10, "only {compared} streamed frames to compare");
    let times: Vec<u64> = frames.values().map(|(t, _)| *t).collect();
    assert!(times.windows(2).all(|w| w[0] < w[1]), "log times increase");

    // The listing and the download.
    let (status, list) = server.get("/recordings").await;
    assert_eq!(status, StatusCode::OK);
    let listed = &list[0];
    assert_eq!(listed["name"], "honey.mcap", "{list}");
    assert_eq!(listed["finished"], true);
    assert_eq!(listed["in_progress"], false);
    assert_eq!(listed["frames"], STEPS + 1);
    assert_eq!(listed["session"], id.as_str());
    assert!(listed["duration_s"].as_f64().unwrap() > 0.5);
    let response = server
        .http
        .get(format!("{}/recordings/honey.mcap", server.base))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
    assert_eq!(
        response.headers()["content-disposition"],
        "attachment; filename=\"honey.mcap\""
    );
    let body = response.bytes().await.unwrap();
    assert_eq!(&body[..], &std::fs::read(&path).unwrap()[..]);

    // The independent reader.
    if let Some(read) = python_read(&path) {
        assert_eq!(
            read["schemas"]["foxglove.PointCloud"], "protobuf",
            "{}",
            read["schemas"]
        );
        assert_eq!(
            read["channels"]["/particles"]["message_encoding"],
            "protobuf"
        );
        assert_eq!(read["channels"]["/stats"]["message_encoding"], "json");
        assert!(
            read["channels"].get("/conformation").is_none(),
            "a Newtonian run has no tensors to record: {}",
            read["channels"]
        );
        assert_eq!(read["counts"]["/particles"], STEPS + 1);
        assert_eq!(read["counts"]["/stats"], STEPS + 1);
        assert!(read["counts"]["/params"].as_u64().unwrap() >= 1);
        let metadata = &read["metadata"]["pbf-server"];
        for key in ["scene", "params", "server_version", "started", "session"] {
            assert!(
                metadata[key].as_str().is_some_and(|v| !v.is_empty()),
                "{key}: {metadata}"
            );
        }
        assert_eq!(metadata["server_version"], env!("CARGO_PKG_VERSION"));
        let python_frames = read["frames"].as_array().unwrap();
        let mut last = None;
        for f in python_frames {
            assert_eq!(f["points"], 512);
            assert_eq!(f["fields"], json!(["x", "y", "z", "speed"]));
            assert_eq!(f["float32"], true);
            assert_eq!(f["frame_id"], "world");
            let log_time = f["log_time"].as_u64().unwrap();
            assert_eq!(f["timestamp_ns"].as_u64().unwrap(), log_time);
            assert!(last.is_none_or(|l| l < log_time), "log times increase");
            last = Some(log_time);
            let step = f["sequence"].as_u64().unwrap();
            let (time, positions) = &frames[&step];
            assert_eq!(*time, log_time);
            let decoded: Vec<[f32; 3]> = serde_json::from_value(f["positions"].clone()).unwrap();
            assert_eq!(&decoded, positions, "step {step}: Python != Rust");
            if let Some(sent) = streamed.get(&step) {
                assert_eq!(&decoded, sent, "step {step}: Python != stream");
            }
        }
        assert_eq!(python_frames.len() as u64, STEPS + 1);
    }
    server.stop_within(STOP_WITHIN).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replay_streams_the_recorded_frames_seeks_and_follows_its_speed() {
    let dir = Scratch::new("record-replay");
    let server = TestServer::in_dir(&dir.0).await;
    let steps = 120;
    let (status, session) = server
        .post(
            "/sessions",
            json!({"scene": "report2018", "pace": "max", "max_steps": steps,
                   "record": {"name": "r"}}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{session}");
    let id = session["id"].as_str().unwrap();
    server.recording_state(id, "finished").await;
    let frames = recorded_frames(&dir.0.join("r.mcap"));

    let (status, replay) = server
        .post("/replays", json!({"recording": "r.mcap", "paused": true}))
        .await;
    assert_eq!(status, StatusCode::CREATED, "{replay}");
    assert_eq!(replay["kind"], "replay");
    assert_eq!(replay["state"], "paused");
    assert_eq!(replay["step"], 0);
    assert_eq!(replay["replay"]["frames"], steps + 1);
    assert_eq!(replay["replay"]["first_step"], 0);
    assert_eq!(replay["replay"]["last_step"], steps);
    assert_eq!(replay["replay"]["indexed"], true);
    assert_eq!(replay["replay"]["speed"], 1.0);
    let rid = replay["id"].as_str().unwrap().to_string();
    let (_, sessions) = server.get("/sessions").await;
    assert!(sessions
        .as_array()
        .unwrap()
        .iter()
        .any(|s| s["id"] == rid.as_str() && s["kind"] == "replay"));

    let mut socket = server.connect(&rid, "").await;
    let Some(Received::Text(hello)) = receive(&mut socket, Duration::from_secs(5)).await else {
        panic!("no hello")
    };
    assert_eq!(hello["type"], "hello");
    assert_eq!(hello["particles"], 512);
    assert_eq!(
        hello["params"]["iterations"],
        session["params"]["iterations"]
    );
    let first = loop {
        match receive(&mut socket, Duration::from_secs(5)).await {
            Some(Received::Frame(f)) => break f,
            Some(_) => {}
            None => panic!("no first frame"),
        }
    };
    assert_eq!(first.header.step, 0);
    assert_eq!(first.positions, frames[&0].1);

    // Seek by step, and by time: the frame shown is the one asked for, as recorded.
    for (body, step) in [
        (json!({"step": 77}), 77u64),
        (json!({"time": frames[&30].0 as f64 * 1e-9}), 30),
    ] {
        let (status, sought) = server.post(&format!("/replays/{rid}/seek"), body).await;
        assert_eq!(status, StatusCode::OK, "{sought}");
        assert_eq!(sought["step"], step);
        let shown = loop {
            match receive(&mut socket, Duration::from_secs(5)).await {
                Some(Received::Frame(f)) if f.header.step == step => break f,
                Some(_) => {}
                None => panic!("no frame after the seek"),
            }
        };
        assert_eq!(shown.positions, frames[&step].1, "seek to {step}");
    }

    // The surface route meshes the frame the replay shows (step 30, after the last seek).
    let response = server
        .http
        .get(format!("{}/sessions/{rid}/surface?format=obj", server.base))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), StatusCode::OK);
    assert_eq!(response.headers()["x-pbf-step"], "30");
    let obj = response.text().await.unwrap();
    assert!(obj.lines().filter(|l| l.starts_with("f ")).count() > 100);

    // Playing: every frame as recorded; the rate follows the speed.
    let rate = |speed: f64| {
        let server = &server;
        let rid = rid.clone();
        async move {
            let (status, _) = server
                .call(
                    reqwest::Method::PATCH,
                    &format!("/replays/{rid}"),
                    Some(json!({"speed": speed})),
                )
                .await;
            assert_eq!(status, StatusCode::OK);
            server
                .post(&format!("/replays/{rid}/seek"), json!({"step": 0}))
                .await;
            let (_, before) = server.get(&format!("/sessions/{rid}")).await;
            server
                .post(&format!("/sessions/{rid}/resume"), json!({}))
                .await;
            let started = Instant::now();
            tokio::time::sleep(Duration::from_millis(500)).await;
            let (_, after) = server
                .post(&format!("/sessions/{rid}/pause"), json!({}))
                .await;
            let advanced = after["step"].as_u64().unwrap() - before["step"].as_u64().unwrap();
            advanced as f64 / started.elapsed().as_secs_f64()
        }
    };
    let slow = rate(0.5).await;
    let fast = rate(2.0).await;
    assert!(
        fast > 2.0 * slow,
        "speed 2 gave {fast:.1} steps/s, speed 0.5 {slow:.1}"
    );
    // Recorded at 0.016 s a step: speed 1/2 is about 31 steps/s.
    assert!((15.0..45.0).contains(&slow), "speed 0.5: {slow:.1} steps/s");

    // Loop, then every frame streamed while playing to the end equals the recorded one.
    let (_, patched) = server
        .call(
            reqwest::Method::PATCH,
            &format!("/replays/{rid}"),
            Some(json!({"speed": 10, "loop": false})),
        )
        .await;
    assert_eq!(patched["replay"]["speed"], 10.0);
    assert_eq!(patched["replay"]["loop"], false);
    server
        .post(&format!("/replays/{rid}/seek"), json!({"step": 0}))
        .await;
    server
        .post(&format!("/sessions/{rid}/resume"), json!({}))
        .await;
    let mut played = 0;
    while let Some(received) = receive(&mut socket, Duration::from_secs(10)).await {
        match received {
            Received::Frame(f) => {
                assert_eq!(
                    f.positions, frames[&f.header.step].1,
                    "step {}",
                    f.header.step
                );
                played += 1;
            }
            Received::Text(t) if t["type"] == "state" && t["state"] == "finished" => break,
            Received::Text(_) => {}
        }
    }
    assert!(played > 20, "{played} frames played");
    let (_, ended) = server.get(&format!("/sessions/{rid}")).await;
    assert_eq!(ended["state"], "finished");
    assert_eq!(ended["step"], steps);
    let (status, looped) = server
        .call(
            reqwest::Method::PATCH,
            &format!("/replays/{rid}"),
            Some(json!({"loop": true})),
        )
        .await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(looped["replay"]["loop"], true);
    let (status, resumed) = server
        .post(&format!("/sessions/{rid}/resume"), json!({}))
        .await;
    assert_eq!(status, StatusCode::OK, "{resumed}");
    tokio::time::sleep(Duration::from_millis(600)).await;
    let (_, running) = server.get(&format!("/sessions/{rid}")).await;
    assert_eq!(
        running["state"], "running",
        "a looping replay never finishes"
    );

    let (status, _) = server
        .call(reqwest::Method::DELETE, &format!("/sessions/{rid}"), None)
        .await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    server.stop_within(STOP_WITHIN).await;
}

fn code(body: &Value) -> (&str, Option<&str>) {
    (
        body["error"]["code"]
            .as_str()
            .unwrap_or_else(|| panic!("no error code: {body}")),
        body["error"]["field"].as_str(),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mistakes_get_404_422_409_and_a_failed_recording_leaves_the_session_running() {
    let dir = Scratch::new("record-bad");
    std::fs::write(dir.0.join("junk.mcap"), b"this is not an MCAP file").unwrap();
    let server = TestServer::start(ServerConfig {
        data_dir: dir.0.clone(),
        limits: ServerLimits {
            max_recording_bytes: 150_000,
            ..ServerLimits::default()
        },
        ..ServerConfig::default()
    })
    .await;
    use reqwest::Method;
    let (status, body) = server.get("/recordings/nope.mcap").await;
    assert_eq!(
        (status, code(&body).0),
        (StatusCode::NOT_FOUND, "not_found")
    );
    let (status, body) = server.get("/recordings/..%2Fsecret").await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(code(&body), ("invalid_name", Some("name")));
    let (status, body) = server.post("/replays", json!({"recording": "nope"})).await;
    assert_eq!(
        (status, code(&body).0),
        (StatusCode::NOT_FOUND, "not_found")
    );
    let (status, body) = server
        .post("/replays", json!({"recording": "junk.mcap"}))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(code(&body), ("not_a_recording", Some("recording")));
    assert!(
        body["error"]["message"].as_str().unwrap().contains("MCAP"),
        "{body}"
    );
    let (status, body) = server
        .post("/replays", json!({"recording": "../../etc/passwd"}))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    let (_, list) = server.get("/recordings").await;
    assert_eq!(list[0]["name"], "junk.mcap");
    assert!(list[0]["error"].as_str().is_some(), "{list}");

    let (status, body) = server
        .post(
            "/sessions",
            json!({"scene": "report2018", "record": {"name": "a/b"}}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(code(&body), ("invalid_name", Some("record.name")));
    let (_, sessions) = server.get("/sessions").await;
    assert_eq!(
        sessions,
        json!([]),
        "a refused recording creates no session"
    );

    let (_, session) = server
        .post("/sessions", json!({"scene": "report2018", "pace": "max"}))
        .await;
    let id = session["id"].as_str().unwrap().to_string();
    for (body, field) in [
        (json!({"name": "../up"}), "name"),
        (json!({"every": 0}), "every"),
        (json!({"every": 1001}), "every"),
    ] {
        let (status, answer) = server
            .post(&format!("/sessions/{id}/recording"), body)
            .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{answer}");
        assert_eq!(code(&answer).1, Some(field));
    }
    let (status, body) = server
        .post(
            &format!("/sessions/{id}/recording"),
            json!({"name": "junk"}),
        )
        .await;
    assert_eq!(
        (status, code(&body).0),
        (StatusCode::CONFLICT, "name_taken")
    );
    let (status, _) = server
        .call(Method::DELETE, &format!("/sessions/{id}/recording"), None)
        .await;
    assert_eq!(status, StatusCode::CONFLICT, "not recording");
    let (status, body) = server
        .post(&format!("/replays/{id}/seek"), json!({"step": 1}))
        .await;
    assert_eq!(
        (status, code(&body).0),
        (StatusCode::CONFLICT, "invalid_transition")
    );

    // The size limit: the recording fails, the session steps on.
    let (status, started) = server
        .post(&format!("/sessions/{id}/recording"), json!({"name": "big"}))
        .await;
    assert_eq!(status, StatusCode::CREATED, "{started}");
    let (status, body) = server
        .call(Method::DELETE, "/recordings/big.mcap", None)
        .await;
    assert_eq!(
        status,
        StatusCode::CONFLICT,
        "deleting a recording in progress: {body}"
    );
    let failed = server.recording_state(&id, "failed").await;
    assert!(
        failed["recording"]["error"]
            .as_str()
            .unwrap()
            .contains("size limit"),
        "{failed}"
    );
    let step = failed["step"].as_u64().unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    let (_, later) = server.get(&format!("/sessions/{id}")).await;
    assert_eq!(later["state"], "running");
    assert!(
        later["step"].as_u64().unwrap() > step,
        "the session goes on"
    );
    // The file is whole, and replays.
    let opened = Recording::open(&dir.0.join("big.mcap")).unwrap();
    assert!(opened.finished() && opened.frames > 0);
    let (status, replay) = server
        .post("/replays", json!({"recording": "big", "speed": 20}))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{replay}");
    assert_eq!(code(&replay), ("invalid_parameter", Some("speed")));
    let (status, replay) = server
        .post("/replays", json!({"recording": "big", "paused": true}))
        .await;
    assert_eq!(status, StatusCode::CREATED, "{replay}");
    let rid = replay["id"].as_str().unwrap();
    let last = opened.last_step;
    for body in [
        json!({"step": last + 1}),
        json!({"time": -1.0}),
        json!({}),
        json!({"step": 1, "time": 0.1}),
    ] {
        let (status, answer) = server
            .post(&format!("/replays/{rid}/seek"), body.clone())
            .await;
        assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}: {answer}");
    }
    let (status, _) = server
        .call(
            Method::PATCH,
            &format!("/sessions/{rid}/params"),
            Some(json!({"iterations": 3})),
        )
        .await;
    assert_eq!(
        status,
        StatusCode::CONFLICT,
        "a replay's parameters are recorded"
    );
    let (status, _) = server
        .post(&format!("/sessions/{rid}/recording"), json!({}))
        .await;
    assert_eq!(status, StatusCode::CONFLICT, "a replay is not recorded");
    let (status, _) = server
        .call(Method::DELETE, "/recordings/big.mcap", None)
        .await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    let (status, _) = server
        .call(Method::DELETE, "/recordings/big.mcap", None)
        .await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    server.stop_within(STOP_WITHIN).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_and_deletion_finish_the_files() {
    let dir = Scratch::new("record-finish");
    let server = TestServer::in_dir(&dir.0).await;
    let mut ids = Vec::new();
    for name in ["deleted", "shutdown"] {
        let (status, session) = server
            .post(
                "/sessions",
                json!({"scene": "report2018", "record": {"name": name, "every": 2}}),
            )
            .await;
        assert_eq!(status, StatusCode::CREATED, "{session}");
        assert_eq!(session["recording"]["every"], 2);
        ids.push(session["id"].as_str().unwrap().to_string());
    }
    tokio::time::sleep(Duration::from_millis(400)).await;
    let (_, list) = server.get("/recordings").await;
    assert!(
        list.as_array()
            .unwrap()
            .iter()
            .all(|r| r["in_progress"] == true),
        "{list}"
    );
    let (status, _) = server
        .call(
            reqwest::Method::DELETE,
            &format!("/sessions/{}", ids[0]),
            None,
        )
        .await;
    assert_eq!(status, StatusCode::NO_CONTENT);
    server.stop_within(STOP_WITHIN).await;
    for name in ["deleted.mcap", "shutdown.mcap"] {
        let opened = Recording::open(&dir.0.join(name)).unwrap();
        assert!(opened.finished(), "{name} is finished");
        assert!(opened.frames > 3, "{name}: {} frames", opened.frames);
        let steps: Vec<u64> = recorded_frames(&dir.0.join(name)).into_keys().collect();
        assert!(steps.iter().all(|s| s % 2 == 0), "every 2: {steps:?}");
        assert!(
            steps.windows(2).all(|w| w[1] == w[0] + 2),
            "no frame dropped: {steps:?}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replay_shows_the_parameters_recorded_where_it_seeks() {
    let dir = Scratch::new("record-params");
    let server = TestServer::in_dir(&dir.0).await;
    let (_, session) = server
        .post("/sessions", json!({"scene": "report2018"}))
        .await;
    let id = session["id"].as_str().unwrap().to_string();
    let initial = session["params"]["iterations"].as_u64().unwrap();
    let (_, paused) = server
        .post(&format!("/sessions/{id}/pause"), json!({}))
        .await;
    let start = paused["step"].as_u64().unwrap();
    let (status, _) = server
        .post(&format!("/sessions/{id}/recording"), json!({"name": "p"}))
        .await;
    assert_eq!(status, StatusCode::CREATED);
    server
        .post(&format!("/sessions/{id}/step"), json!({"count": 30}))
        .await;
    let (status, _) = server
        .call(
            reqwest::Method::PATCH,
            &format!("/sessions/{id}/params"),
            Some(json!({"iterations": 3})),
        )
        .await;
    assert_eq!(status, StatusCode::OK);
    server
        .post(&format!("/sessions/{id}/step"), json!({"count": 30}))
        .await;
    let (status, stopped) = server
        .call(
            reqwest::Method::DELETE,
            &format!("/sessions/{id}/recording"),
            None,
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{stopped}");
    assert_eq!(stopped["recording"]["state"], "finished");
    assert_eq!(stopped["recording"]["frames"], 61);

    let (_, replay) = server
        .post("/replays", json!({"recording": "p", "paused": true}))
        .await;
    let rid = replay["id"].as_str().unwrap();
    assert_eq!(replay["step"], start);
    assert_eq!(replay["params"]["iterations"], initial);
    let (_, later) = server
        .post(&format!("/replays/{rid}/seek"), json!({"step": start + 45}))
        .await;
    assert_eq!(later["params"]["iterations"], 3, "{later}");
    let (_, back) = server
        .post(&format!("/replays/{rid}/seek"), json!({"step": start + 10}))
        .await;
    assert_eq!(back["params"]["iterations"], initial, "{back}");
    // Frame by frame across the change: the recorded parameters come with it.
    let (_, near) = server
        .post(&format!("/replays/{rid}/seek"), json!({"step": start + 29}))
        .await;
    assert_eq!(near["params"]["iterations"], initial);
    let (_, stepped) = server
        .post(&format!("/sessions/{rid}/step"), json!({"count": 2}))
        .await;
    assert_eq!(stepped["step"], start + 31);
    assert_eq!(stepped["params"]["iterations"], 3, "{stepped}");
    server.stop_within(STOP_WITHIN).await;
}

/// Every `/conformation` message of a recording, by step: its points and the stretch and
/// tensors, read with the crate's reader.
type Tensors = BTreeMap<u64, (Vec<[f32; 3]>, Vec<f32>, Vec<[f32; 6]>)>;

fn recorded_tensors(path: &Path) -> Tensors {
    let recording = Recording::open(path).unwrap();
    let mut tensors = BTreeMap::new();
    let mut last_topic = None;
    for message in recording.messages_from(0).unwrap() {
        let message = message.unwrap();
        if message.topic == Topic::Particles && last_topic == Some(Topic::Conformation) {
            // The frame follows its tensors directly.
            assert!(tensors.contains_key(&u64::from(message.sequence)));
        }
        last_topic = Some(message.topic);
        let Entry::Conformation { step, cloud } = message.decode().unwrap() else {
            continue;
        };
        let points = cloud.positions.iter().map(|p| p.to_array()).collect();
        assert!(
            tensors
                .insert(step, (points, cloud.stretch, cloud.tensors))
                .is_none(),
            "step {step} twice"
        );
    }
    tensors
}

/// The stretch channel's values a frame of these points and stretches carries (what a viewer
/// decodes): the server's encoding of them, decoded.
fn as_streamed(positions: &[[f32; 3]], stretch: &[f32]) -> Vec<f32> {
    let points: Vec<glam::Vec3A> = positions.iter().map(|&p| p.into()).collect();
    let bytes = frame::encode(
        0,
        0.0,
        &points,
        Some((frame::Channel::Stretch, stretch)),
        frame::Encoding::F32,
    );
    frame::decode(&bytes).unwrap().values.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_viscoelastic_recording_carries_its_tensors_and_a_replay_streams_their_stretch() {
    let dir = Scratch::new("record-conformation");
    let server = TestServer::in_dir(&dir.0).await;
    let steps = 60;
    let (status, session) = server
        .post(
            "/sessions",
            json!({"scene": "report2018", "pace": "realtime", "max_steps": steps,
                   "params": {"rheology": "conformation", "elastic_modulus": 2000,
                              "relaxation_time": 0.5},
                   "record": {"name": "gel"}}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{session}");
    let id = session["id"].as_str().unwrap().to_string();

    // The live stream's stretch channel, by step.
    let mut socket = server.connect(&id, "?channel=stretch").await;
    let mut streamed = BTreeMap::new();
    while let Some(received) = receive(&mut socket, Duration::from_secs(10)).await {
        match received {
            Received::Frame(f) => {
                assert_eq!(f.header.channel, Some(frame::Channel::Stretch));
                streamed.insert(f.header.step, (f.positions, f.values.unwrap()));
            }
            Received::Text(t) if t["type"] == "state" && t["state"] == "finished" => break,
            Received::Text(_) => {}
        }
    }
    server.recording_state(&id, "finished").await;
    let path = dir.0.join("gel.mcap");
    let frames = recorded_frames(&path);
    let tensors = recorded_tensors(&path);

    // Every frame has its tensors, at its points; the stretch is tr(c) - 3, and the drop's
    // fall and splash strain it.
    assert_eq!(
        tensors.keys().collect::<Vec<_>>(),
        frames.keys().collect::<Vec<_>>()
    );
    for (step, (points, stretch, c)) in &tensors {
        assert_eq!(
            points, &frames[step].1,
            "step {step}: tensors at other points"
        );
        assert_eq!(stretch.len(), c.len());
        for (s, c) in stretch.iter().zip(c) {
            assert_eq!(*s, c[0] + c[1] + c[2] - 3.0, "step {step}");
        }
    }
    assert!(tensors[&0].1.iter().all(|&s| s == 0.0), "at rest at first");
    let most = tensors[&steps].1.iter().copied().fold(0.0, f32::max);
    assert!(most > 1e-3, "the splash left a stretch of at most {most}");

    // The live stream sent what the recording holds.
    let mut compared = 0;
    for (step, (positions, values)) in &streamed {
        if let Some((points, stretch, _)) = tensors.get(step) {
            assert_eq!(positions, points, "step {step}");
            assert_eq!(values, &as_streamed(points, stretch), "step {step}");
            compared += 1;
        }
    }
    assert!(compared >= 10, "only {compared} streamed frames to compare");

    // The independent reader sees a point cloud with the tensor's fields.
    if let Some(read) = python_read(&path) {
        assert_eq!(
            read["channels"]["/conformation"]["schema"],
            "foxglove.PointCloud"
        );
        assert_eq!(read["counts"]["/conformation"], steps + 1);
        for c in read["conformation"].as_array().unwrap() {
            assert_eq!(
                c["fields"],
                json!(["x", "y", "z", "stretch", "c_xx", "c_yy", "c_zz", "c_xy", "c_xz", "c_yz"])
            );
            assert_eq!(c["stride"], 40);
            assert_eq!(c["float32"], true);
            let step = c["sequence"].as_u64().unwrap();
            let points: Vec<[f32; 3]> = serde_json::from_value(c["positions"].clone()).unwrap();
            assert_eq!(points, tensors[&step].0, "step {step}: Python != Rust");
            let most = tensors[&step].1.iter().copied().fold(0.0, f32::max);
            assert_eq!(c["stretch_max"].as_f64().unwrap() as f32, most);
            // In f64 here, in f32 in the recorder: a few units in the last place apart.
            assert!(
                c["trace_error"].as_f64().unwrap() < 1e-5,
                "{}",
                c["trace_error"]
            );
        }
    }

    // A replay streams the recorded stretch: each frame as the live session sent it.
    let (status, replay) = server
        .post("/replays", json!({"recording": "gel.mcap", "paused": true}))
        .await;
    assert_eq!(status, StatusCode::CREATED, "{replay}");
    let rid = replay["id"].as_str().unwrap().to_string();
    let mut socket = server.connect(&rid, "?channel=stretch").await;
    let mut replayed = 0;
    for seek in [steps, 0, 37] {
        let (status, sought) = server
            .post(&format!("/replays/{rid}/seek"), json!({ "step": seek }))
            .await;
        assert_eq!(status, StatusCode::OK, "{sought}");
        let shown = loop {
            match receive(&mut socket, Duration::from_secs(5)).await {
                Some(Received::Frame(f)) if f.header.step == seek => break f,
                Some(_) => {}
                None => panic!("no frame after the seek to {seek}"),
            }
        };
        let (points, stretch, _) = &tensors[&seek];
        assert_eq!(shown.header.channel, Some(frame::Channel::Stretch));
        assert_eq!(&shown.positions, points);
        assert_eq!(
            shown.values.unwrap(),
            as_streamed(points, stretch),
            "step {seek}"
        );
        replayed += 1;
    }
    // Playing through: every frame carries its own step's stretch.
    server
        .post(&format!("/replays/{rid}/seek"), json!({"step": 0}))
        .await;
    server
        .call(
            reqwest::Method::PATCH,
            &format!("/replays/{rid}"),
            Some(json!({"speed": 10})),
        )
        .await;
    server
        .post(&format!("/sessions/{rid}/resume"), json!({}))
        .await;
    while let Some(received) = receive(&mut socket, Duration::from_secs(10)).await {
        match received {
            Received::Frame(f) => {
                let (points, stretch, _) = &tensors[&f.header.step];
                assert_eq!(f.values.unwrap(), as_streamed(points, stretch));
                replayed += 1;
            }
            Received::Text(t) if t["type"] == "state" && t["state"] == "finished" => break,
            Received::Text(_) => {}
        }
    }
    assert!(replayed > 10, "{replayed} replayed frames compared");
    server.stop_within(STOP_WITHIN).await;
}

/// A session on the GPU backend streams, records and replays as a CPU session does: the same
/// frames on the wire, in the file (both readers) and in its replay (lavapipe in CI). It is a
/// gel, so its conformation tensors are recorded too, read back from the GPU.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gpu_session_streams_records_and_replays_like_a_cpu_session() {
    let dir = Scratch::new("record-gpu");
    let server = TestServer::start(ServerConfig {
        data_dir: dir.0.clone(),
        gpu: true,
        gpu_adapter: std::env::var("PBF_GPU_ADAPTER").ok(),
        ..ServerConfig::default()
    })
    .await;
    let steps = 30u64;
    let (status, session) = server
        .post(
            "/sessions",
            json!({"scene": "report2018", "pace": "max", "max_steps": steps, "backend": "gpu",
                   "params": {"rheology": "conformation", "elastic_modulus": 2000,
                              "relaxation_time": 0.5},
                   "record": {"name": "g"}}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{session}");
    assert_eq!(session["backend"], "gpu");
    let id = session["id"].as_str().unwrap().to_string();
    let mut socket = server.connect(&id, "").await;
    let streamed = streamed_until_finished(&mut socket, Duration::from_secs(30)).await;
    let session = server.recording_state(&id, "finished").await;
    assert_eq!(session["recording"]["frames"], steps + 1, "{session}");
    let path = dir.0.join("g.mcap");
    let frames = recorded_frames(&path);
    assert_eq!(
        frames.keys().copied().collect::<Vec<_>>(),
        (0..=steps).collect::<Vec<_>>()
    );
    for (step, (_, positions)) in &frames {
        assert_eq!(positions.len(), 512, "step {step}");
        assert!(
            positions.iter().all(|p| p[1] >= 0.0),
            "step {step}: below the floor"
        );
    }
    // The block falls: the GPU moved it.
    let lowest = |positions: &[[f32; 3]]| positions.iter().map(|p| p[1]).fold(f32::MAX, f32::min);
    assert!(lowest(&frames[&steps].1) < lowest(&frames[&0].1));
    let mut compared = 0;
    for (step, positions) in &streamed {
        if let Some((_, recorded)) = frames.get(step) {
            assert_eq!(recorded, positions, "step {step}: recorded != streamed");
            compared += 1;
        }
    }
    assert!(compared >= 1, "no streamed frame to compare");
    // Every frame's tensors, at its points; the stretch is tr(c) - 3, and the fall and the
    // landing strain the gel.
    let tensors = recorded_tensors(&path);
    assert_eq!(
        tensors.keys().collect::<Vec<_>>(),
        frames.keys().collect::<Vec<_>>()
    );
    for (step, (points, stretch, c)) in &tensors {
        assert_eq!(points, &frames[step].1, "step {step}");
        assert_eq!(stretch.len(), 512, "step {step}");
        for (s, c) in stretch.iter().zip(c) {
            assert_eq!(*s, c[0] + c[1] + c[2] - 3.0, "step {step}");
        }
    }
    assert!(tensors[&0].1.iter().all(|&s| s == 0.0), "at rest at first");
    let most = tensors[&steps].1.iter().copied().fold(0.0, f32::max);
    assert!(most > 1e-3, "the landing left a stretch of at most {most}");
    if let Some(read) = python_read(&path) {
        assert_eq!(read["frames"].as_array().unwrap().len() as u64, steps + 1);
        assert_eq!(read["counts"]["/conformation"], steps + 1);
    }

    let (status, replay) = server
        .post("/replays", json!({"recording": "g.mcap", "paused": true}))
        .await;
    assert_eq!(status, StatusCode::CREATED, "{replay}");
    let rid = replay["id"].as_str().unwrap().to_string();
    let mut socket = server.connect(&rid, "").await;
    let (status, sought) = server
        .post(&format!("/replays/{rid}/seek"), json!({"step": 20}))
        .await;
    assert_eq!(status, StatusCode::OK, "{sought}");
    let shown = loop {
        match receive(&mut socket, Duration::from_secs(5)).await {
            Some(Received::Frame(f)) if f.header.step == 20 => break f,
            Some(_) => {}
            None => panic!("no frame after the seek"),
        }
    };
    assert_eq!(shown.positions, frames[&20].1);
    server.stop_within(STOP_WITHIN).await;
}
