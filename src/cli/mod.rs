//! The `pbf-server` binary's commands, one file each; `main.rs` parses the command line and
//! calls them.

pub mod export;
