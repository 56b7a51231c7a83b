//! Prints the OpenAPI document of the REST API, pretty, for `proto/openapi.json`:
//!
//! ```sh
//! cargo run --release --example openapi > proto/openapi.json
//! ```
//!
//! `tests/openapi.rs` fails when the committed file and the served document differ.

fn main() {
    let document = pbf_server::openapi::document();
    let text = serde_json::to_string_pretty(&document).expect("the document is JSON");
    println!("{text}");
}
