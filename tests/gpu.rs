//! The GPU backend through the API: refused with a 422 naming `backend` where the server has
//! no GPU (started without `--gpu`, or with an adapter name that matches none: how CI, which
//! has lavapipe, simulates a machine without one), and a GPU session's parameters changed live
//! as on the CPU, its rheology included. Its stream, recording and replay are in
//! tests/record.rs.

use std::time::{Duration, Instant};

use pbf_server::ServerConfig;
use reqwest::StatusCode;
use serde_json::{json, Value};

mod common;

use common::server::TestServer;

/// The session's snapshot once it has finished, or as it is after `within`.
async fn when_finished(server: &TestServer, id: &str, within: Duration) -> Value {
    let deadline = Instant::now() + within;
    loop {
        let (_, s) = server.get(&format!("/sessions/{id}")).await;
        if s["state"] == "finished" || Instant::now() > deadline {
            return s;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

fn error_of(body: &Value) -> (&str, &str, &str) {
    let error = &body["error"];
    (
        error["code"].as_str().unwrap_or_default(),
        error["field"].as_str().unwrap_or_default(),
        error["message"].as_str().unwrap_or_default(),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gpu_session_is_refused_with_a_422_naming_the_backend_where_there_is_no_gpu() {
    // Started without --gpu.
    let server = TestServer::plain().await;
    let (status, body) = server
        .post(
            "/sessions",
            json!({"scene": "report2018", "backend": "gpu"}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    let (code, field, message) = error_of(&body);
    assert_eq!((code, field), ("invalid_parameter", "backend"), "{body}");
    assert!(message.contains("--gpu"), "{message}");
    let (status, body) = server
        .post(
            "/sessions",
            json!({"scene": "report2018", "backend": "tpu"}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    server.stop().await;

    // Started with --gpu, and no adapter is named like the one asked for.
    let server = TestServer::start(ServerConfig {
        gpu: true,
        gpu_adapter: Some("no-such-adapter".into()),
        ..ServerConfig::default()
    })
    .await;
    let (status, body) = server
        .post(
            "/sessions",
            json!({"scene": "report2018", "backend": "gpu"}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    let (code, field, message) = error_of(&body);
    assert_eq!((code, field), ("invalid_parameter", "backend"), "{body}");
    assert!(
        message.contains("no GPU") && message.contains("no-such-adapter"),
        "{message}"
    );
    // The CPU sessions run as ever.
    let (status, body) = server
        .post("/sessions", json!({"scene": "report2018"}))
        .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    assert_eq!(body["backend"], "cpu");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gpu_session_takes_parameters_live_and_refuses_what_it_cannot_step() {
    let server = TestServer::start(ServerConfig {
        gpu: true,
        gpu_adapter: std::env::var("PBF_GPU_ADAPTER").ok(),
        ..ServerConfig::default()
    })
    .await;
    // More pipes than the GPU's uniforms hold are refused, naming the field.
    let emitter = json!({"position": [0.5, 0.8, 0.5], "direction": [0, -1, 0], "radius": 0.02,
                         "speed": 0.5, "max_particles": 100, "tube_length": 0.05});
    let (status, body) = server
        .post(
            "/sessions",
            json!({"scene": {"container": {"min": [0, 0, 0], "max": [1, 1, 1]},
                             "emitters": vec![emitter; 5]},
                   "params": {"particle_spacing": 0.02, "smoothing_radius": 0.04},
                   "backend": "gpu"}),
        )
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(error_of(&body).1, "emitters[4].tube_length", "{body}");
    // The viscoelastic blobs step on the GPU, their polymer stretched as they land.
    let (status, body) = server
        .post(
            "/sessions",
            json!({"scene": "viscoelastic_drop", "particles": 600, "backend": "gpu",
                   "pace": "max", "max_steps": 15}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    let gel = body["id"].as_str().unwrap().to_string();

    let (status, body) = server
        .post(
            "/sessions",
            json!({"scene": "dam_break", "particles": 1000, "backend": "gpu", "pace": "max",
                   "max_steps": 20}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    assert_eq!(body["backend"], "gpu");
    let id = body["id"].as_str().unwrap().to_string();
    let (status, body) = server
        .patch(
            &format!("/sessions/{id}/params"),
            json!({"iterations": 2, "xsph": 0.1}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(body["params"]["iterations"], 2);
    let (status, body) = server
        .patch(
            &format!("/sessions/{id}/params"),
            json!({"rheology": "conformation"}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{body}");
    assert_eq!(body["params"]["rheology"], "conformation");
    let newtonian = json!({"rheology": "newtonian"});
    let (status, body) = server
        .patch(&format!("/sessions/{id}/params"), newtonian)
        .await;
    assert_eq!(status, StatusCode::OK, "{body}");
    // Honey's viscosity is solved on the GPU too.
    let (status, body) = server
        .patch(
            &format!("/sessions/{id}/params"),
            json!({"viscosity": 19.0}),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{body}");
    // It steps to its limit with the new parameters, nothing lost.
    let finished = when_finished(&server, &id, Duration::from_secs(60)).await;
    assert_eq!(finished["state"], "finished", "{finished}");
    assert_eq!(finished["step"], 20);
    assert_eq!(finished["params"]["iterations"], 2);
    assert_eq!(finished["stats"]["outside"], 0);
    assert_eq!(finished["stats"]["particles"], 1000);
    assert!(
        finished["stats"]["viscosity_iterations"].as_u64().unwrap() > 0,
        "{finished}"
    );
    let landed = when_finished(&server, &gel, Duration::from_secs(120)).await;
    assert_eq!(landed["state"], "finished", "{landed}");
    assert_eq!(landed["stats"]["outside"], 0, "{landed}");
    assert!(
        landed["stats"]["mean_stretch"].as_f64().unwrap() > 1e-3,
        "{landed}"
    );
    server.stop().await;
}
