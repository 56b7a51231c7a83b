//! Tidy: the architecture's rules that the compiler cannot check.
//!
//! The compiler checks the rest. Each layer is a crate, and a crate can only name what its
//! manifest lists, so `pbf-sim` cannot reach tokio, axum, MCAP or the server; and every library
//! crate has `#![warn(missing_docs)]`, which clippy's `-D warnings` makes an error. What is
//! left is checked here:
//! - (a) each crate's manifest lists only the dependencies ARCHITECTURE.md allows it, so a
//!   layer cannot be widened by one line in a Cargo.toml;
//! - (b) the pure crates use no std I/O: `pbf-sim` (no files, sockets, processes or printing),
//!   `pbf-proto` (no files or sockets), `pbf-surface` and `pbf-validate` (no files, sockets or
//!   printing; their callers write and print);
//! - (c) `anyhow` is the binary's alone (src/main.rs, src/cli): the server library's errors
//!   are typed, though the two share a manifest;
//! - (d) every file of the viewer is embedded;
//! - (e) the project's files stand alone: none points to notes outside the repository.
//!
//! The sources are parsed with `syn`, so a rule matches code (paths, `use` trees, macro calls,
//! also inside macro arguments) and never prose in comments or strings. The `self_check_*`
//! tests run the matcher on sources that hold violations, so a matcher that stops matching
//! fails.

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};

use proc_macro2::{TokenStream, TokenTree};
use syn::visit::Visit;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every file under `dir` whose name ends in one of `extensions`, sorted, skipping build
/// output, installed packages and git's own files.
fn files(dir: &Path, extensions: &[&str]) -> Vec<PathBuf> {
    fn walk(dir: &Path, extensions: &[&str], out: &mut Vec<PathBuf>) {
        let Ok(entries) = fs::read_dir(dir) else {
            return;
        };
        for entry in entries {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            if path.is_dir() {
                if !matches!(name.as_str(), "target" | "node_modules" | ".git") {
                    walk(&path, extensions, out);
                }
            } else if extensions.iter().any(|e| name.ends_with(e)) {
                out.push(path);
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, extensions, &mut out);
    out.sort();
    out
}

/// A path from the repository root with `/` separators.
fn relative(path: &Path) -> String {
    path.strip_prefix(root())
        .unwrap()
        .to_string_lossy()
        .replace('\\', "/")
}

// ---------------------------------------------------------------------------------------------
// What a source file names
// ---------------------------------------------------------------------------------------------

/// Every path a file names, with its line: `std::fs::File` for `use std::{fs::File}`,
/// `std::fs::read` for a call, `println!` for a macro call (a macro's name ends in `!`).
/// Macro arguments are token streams to syn, so paths in them are read as `a :: b` runs.
#[derive(Default)]
struct Names {
    found: Vec<(usize, String)>,
}

impl Names {
    fn of(source: &str) -> Names {
        let file = syn::parse_file(source).expect("tidy parses every source file");
        let mut names = Names::default();
        names.visit_file(&file);
        names
    }

    fn push(&mut self, line: usize, segments: Vec<String>) {
        if !segments.is_empty() {
            self.found.push((line, segments.join("::")));
        }
    }

    /// `a :: b :: c` runs of identifiers in a macro's arguments, nested groups included.
    fn scan(&mut self, tokens: TokenStream) {
        let tokens: Vec<TokenTree> = tokens.into_iter().collect();
        let mut i = 0;
        while i < tokens.len() {
            match &tokens[i] {
                TokenTree::Group(group) => {
                    self.scan(group.stream());
                    i += 1;
                }
                TokenTree::Ident(first) => {
                    let line = first.span().start().line;
                    let mut segments = vec![first.to_string()];
                    let mut j = i + 1;
                    while let (Some(TokenTree::Punct(a)), Some(TokenTree::Punct(b))) =
                        (tokens.get(j), tokens.get(j + 1))
                    {
                        let (Some(TokenTree::Ident(next)), ':', ':') =
                            (tokens.get(j + 2), a.as_char(), b.as_char())
                        else {
                            break;
                        };
                        segments.push(next.to_string());
                        j += 3;
                    }
                    if let Some(TokenTree::Punct(bang)) = tokens.get(j) {
                        if bang.as_char() == '!' && segments.len() == 1 {
                            segments[0].push('!');
                        }
                    }
                    self.push(line, segments);
                    i = j.max(i + 1);
                }
                _ => i += 1,
            }
        }
    }

    /// The lines where a name starting with `forbidden`'s segments occurs: `std::fs` matches
    /// `std::fs` and `std::fs::File`, not `std::fsx`; `tokio` matches every `tokio::` path.
    fn lines_of(&self, forbidden: &str) -> Vec<usize> {
        let forbidden: Vec<&str> = forbidden.split("::").collect();
        self.found
            .iter()
            .filter(|(_, name)| {
                let segments: Vec<&str> = name.split("::").collect();
                segments.len() >= forbidden.len() && segments[..forbidden.len()] == forbidden[..]
            })
            .map(|(line, _)| *line)
            .collect()
    }
}

impl<'ast> Visit<'ast> for Names {
    fn visit_path(&mut self, path: &'ast syn::Path) {
        if let Some(first) = path.segments.first() {
            let line = first.ident.span().start().line;
            let segments = path.segments.iter().map(|s| s.ident.to_string()).collect();
            self.push(line, segments);
        }
        syn::visit::visit_path(self, path);
    }

    fn visit_item_use(&mut self, item: &'ast syn::ItemUse) {
        fn flatten(tree: &syn::UseTree, prefix: &mut Vec<String>, out: &mut Names) {
            match tree {
                syn::UseTree::Path(p) => {
                    prefix.push(p.ident.to_string());
                    flatten(&p.tree, prefix, out);
                    prefix.pop();
                }
                syn::UseTree::Name(n) => {
                    let line = n.ident.span().start().line;
                    let mut segments = prefix.clone();
                    segments.push(n.ident.to_string());
                    out.push(line, segments);
                }
                syn::UseTree::Rename(r) => {
                    let line = r.ident.span().start().line;
                    let mut segments = prefix.clone();
                    segments.push(r.ident.to_string());
                    out.push(line, segments);
                }
                syn::UseTree::Glob(g) => {
                    let line = g.star_token.spans[0].start().line;
                    out.push(line, prefix.clone());
                }
                syn::UseTree::Group(g) => {
                    for tree in &g.items {
                        flatten(tree, prefix, out);
                    }
                }
            }
        }
        flatten(&item.tree, &mut Vec::new(), self);
    }

    fn visit_macro(&mut self, mac: &'ast syn::Macro) {
        let mut segments: Vec<String> = mac
            .path
            .segments
            .iter()
            .map(|s| s.ident.to_string())
            .collect();
        if let Some(last) = segments.last_mut() {
            last.push('!');
        }
        let line = mac.bang_token.span.start().line;
        self.push(line, segments);
        self.scan(mac.tokens.clone());
    }
}

/// Every use of any of `forbidden` in the `.rs` files under `dir`, as `file:line: uses NAME`.
fn violations(dir: &str, forbidden: &[&str]) -> Vec<String> {
    let sources = files(&root().join(dir), &[".rs"]);
    assert!(
        !sources.is_empty(),
        "{dir} has no .rs files: tidy would check nothing"
    );
    let mut found = Vec::new();
    for path in sources {
        let names = Names::of(&fs::read_to_string(&path).unwrap());
        for name in forbidden {
            for line in names.lines_of(name) {
                found.push(format!("{}:{line}: uses `{name}`", relative(&path)));
            }
        }
    }
    found.sort();
    found
}

fn assert_none(rule: &str, found: Vec<String>) {
    assert!(found.is_empty(), "{rule}:\n  {}", found.join("\n  "));
}

// ---------------------------------------------------------------------------------------------
// (a) The manifests
// ---------------------------------------------------------------------------------------------

/// The names of a manifest's normal dependencies (`[dependencies]` and
/// `[target.'cfg(..)'.dependencies]`; not dev- or build-dependencies).
fn dependencies(manifest: &str) -> BTreeSet<String> {
    let mut names = BTreeSet::new();
    let mut inside = false;
    for line in manifest.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            inside = line == "[dependencies]"
                || (line.starts_with("[target.") && line.ends_with(".dependencies]"));
            continue;
        }
        if inside && !line.is_empty() && !line.starts_with('#') {
            let key = line.split(['=', '.']).next().unwrap().trim();
            names.insert(key.to_string());
        }
    }
    names
}

/// (a) What each layer may depend on (ARCHITECTURE.md, "Crates"). Adding a dependency is a
/// decision about the layer, so it is made here and in ARCHITECTURE.md, not in passing.
#[test]
fn manifests_list_only_allowed_dependencies() {
    let allowed: [(&str, &[&str]); 6] = [
        ("crates/pbf-sim", &["glam", "rayon", "serde", "thiserror"]),
        (
            "crates/pbf-gpu",
            &[
                "pbf-sim",
                "glam",
                "thiserror",
                "wgpu",
                "pollster",
                "bytemuck",
            ],
        ),
        (
            "crates/pbf-proto",
            &["pbf-sim", "glam", "serde", "serde_json", "thiserror"],
        ),
        (
            "crates/pbf-record",
            &[
                "pbf-sim",
                "glam",
                "rayon",
                "serde",
                "serde_json",
                "thiserror",
                "mcap",
            ],
        ),
        (
            "crates/pbf-surface",
            &[
                "pbf-sim",
                "glam",
                "rayon",
                "serde",
                "thiserror",
                "splashsurf_lib",
            ],
        ),
        (
            "crates/pbf-validate",
            &[
                "pbf-sim",
                "pbf-surface",
                "glam",
                "rayon",
                "serde",
                "thiserror",
            ],
        ),
    ];
    let crates: Vec<String> = fs::read_dir(root().join("crates"))
        .unwrap()
        .map(|e| format!("crates/{}", e.unwrap().file_name().to_string_lossy()))
        .collect();
    for krate in &crates {
        assert!(
            allowed.iter().any(|(name, _)| name == krate),
            "{krate} is a crate tidy knows nothing of: give it its allowed dependencies here \
             and in ARCHITECTURE.md"
        );
    }
    let mut found = Vec::new();
    for (krate, allowed) in allowed {
        let manifest = fs::read_to_string(root().join(krate).join("Cargo.toml")).unwrap();
        for name in dependencies(&manifest) {
            if !allowed.contains(&name.as_str()) {
                found.push(format!("{krate}/Cargo.toml: depends on `{name}`"));
            }
        }
    }
    assert_none(
        "a crate depends on what its layer may not (ARCHITECTURE.md, \"Crates\")",
        found,
    );
}

// ---------------------------------------------------------------------------------------------
// (b), (c) What the sources name
// ---------------------------------------------------------------------------------------------

/// What a crate that only computes may not name: files, sockets, processes, printing.
const COMPUTATION_ONLY: &[&str] = &[
    "std::fs",
    "std::net",
    "std::process",
    "println!",
    "eprintln!",
    "print!",
    "eprint!",
    "dbg!",
];

/// (b) The solver is pure computation.
#[test]
fn sim_is_pure_computation() {
    assert_none(
        "crates/pbf-sim must be pure computation: no files, sockets, processes or printing",
        violations("crates/pbf-sim/src", COMPUTATION_ONLY),
    );
}

/// (b) The GPU backend computes as the solver does: its only device is the GPU.
#[test]
fn gpu_backend_is_pure_computation() {
    assert_none(
        "crates/pbf-gpu must be computation only: no files, sockets, processes or printing",
        violations("crates/pbf-gpu/src", COMPUTATION_ONLY),
    );
}

/// (b) Wire formats do no I/O.
#[test]
fn proto_does_no_io() {
    assert_none(
        "crates/pbf-proto must do no I/O: encoding and decoding only",
        violations("crates/pbf-proto/src", &["std::fs", "std::net"]),
    );
}

/// (b) Surfaces and validations compute; the binary writes the files and prints.
#[test]
fn surface_and_validate_only_compute() {
    for dir in ["crates/pbf-surface/src", "crates/pbf-validate/src"] {
        assert_none(
            &format!(
                "{dir} must only compute (and encode into io::Write): no files, sockets or \
                 printing (src/cli writes and prints)"
            ),
            violations(dir, &["std::fs", "std::net", "println!", "eprintln!"]),
        );
    }
}

/// (c) Library errors are typed.
#[test]
fn anyhow_only_in_the_binary() {
    assert_none(
        "anyhow belongs to the binary (src/main.rs, src/cli): the server's errors are typed \
         (thiserror)",
        violations("src/server", &["anyhow"]),
    );
}

// ---------------------------------------------------------------------------------------------
// (d), (e) The files
// ---------------------------------------------------------------------------------------------

/// (d) Every file of the viewer is embedded: one missing from `pbf_server::web::ASSETS` would
/// work from a checkout (nothing serves web/ from disk) and 404 from a released binary, or the
/// reverse. Listed files must exist, or the build fails on `include_bytes!` already.
#[test]
fn every_viewer_file_is_embedded() {
    let web = root().join("web");
    let on_disk: Vec<String> = files(&web, &[""])
        .iter()
        .map(|p| {
            p.strip_prefix(&web)
                .unwrap()
                .to_string_lossy()
                .replace('\\', "/")
        })
        .collect();
    let mut embedded: Vec<String> = pbf_server::web::ASSETS
        .iter()
        .map(|a| a.path.to_string())
        .collect();
    embedded.sort();
    assert_eq!(
        on_disk, embedded,
        "web/ and pbf_server::web::ASSETS must list the same files"
    );
}

/// (e) A clone of the project is complete: no file cites notes that live beside it.
#[test]
fn no_file_points_outside_the_repository() {
    // Written in two parts so that this file does not match itself.
    let outside = ["../", "shared"].concat();
    let mut found = Vec::new();
    for path in files(
        &root(),
        &[
            ".rs",
            ".md",
            ".toml",
            ".mjs",
            ".js",
            ".py",
            ".sh",
            ".json",
            ".html",
            "Dockerfile",
        ],
    ) {
        let Ok(text) = fs::read_to_string(&path) else {
            continue;
        };
        for (n, line) in text.lines().enumerate() {
            if line.contains(&outside) {
                found.push(format!("{}:{}: {}", relative(&path), n + 1, line.trim()));
            }
        }
    }
    assert_none(
        "the project must stand alone: carry the fact and its source into the project's own \
         docs instead of pointing outside the repository",
        found,
    );
}

// ---------------------------------------------------------------------------------------------
// Self-checks
// ---------------------------------------------------------------------------------------------

#[test]
fn self_check_names_are_found_in_code_and_not_in_prose() {
    let source = r#"//! No tokio, no std::fs, no println! here: prose.
use tokio::sync::mpsc;
use std::{
    io,
    net::TcpStream,
};
fn f() {
    println!("x");
    let data = std::fs::read("p");
    let s = "std::fs::read and println!";
    assert!(std::process::id() > 0);
    let fsx = std::fsx;
}
#[tracing::instrument]
fn g() {}
use anyhow::Result as R;
"#;
    let names = Names::of(source);
    assert_eq!(names.lines_of("tokio"), vec![2]);
    assert_eq!(names.lines_of("std::net"), vec![5]);
    assert_eq!(names.lines_of("println!"), vec![8]);
    assert_eq!(names.lines_of("std::fs"), vec![9]);
    assert_eq!(names.lines_of("std::process"), vec![11]);
    assert_eq!(names.lines_of("tracing"), vec![14]);
    assert_eq!(names.lines_of("anyhow"), vec![16]);
    assert!(names.lines_of("std::fsx").len() == 1 && names.lines_of("eprintln!").is_empty());
}

#[test]
fn self_check_manifest_dependencies_are_read() {
    let manifest = r#"[package]
name = "x"
version.workspace = true

[dependencies]
# a comment
pbf-sim.workspace = true
glam = { version = "0.30" }

[target.'cfg(unix)'.dependencies]
libc = "0.2"

[dev-dependencies]
serde_json = "1"
"#;
    let names: Vec<String> = dependencies(manifest).into_iter().collect();
    assert_eq!(names, ["glam", "libc", "pbf-sim"]);
}
