//! Tidy: the architecture's invariants, checked by reading the sources under `src/` as text.
//!
//! - (a) `src/sim` is pure computation: no async runtime, HTTP, recording format, files,
//!   sockets, logging or printing, and no `use` of `serde_json`.
//! - (b) `src/proto` (once it exists) does no I/O: no `std::fs`, `std::net`, `tokio`.
//! - (c) `src/record` does not reach into the server: no `crate::server`, no `tokio`, `axum`
//!   or `hyper` (it is std threads and files).
//! - (d) only `src/server` and `src/main.rs` mention `axum` or `tokio`.
//! - (e) `anyhow` appears only in `src/main.rs`: library errors are typed.
//! - (f) every `pub` fn, struct, enum, const, trait, mod and field has a `///` doc comment.
//!
//! A module is the file `src/<name>.rs` and everything under `src/<name>/`, whichever exists.
//! Comments are removed and string and char literals blanked before matching, so prose that
//! names a crate is not a violation; line numbers are kept. The `self_check_*` tests run the
//! matchers on in-memory sources holding violations, so a matcher that stops matching fails.

use std::fs;
use std::path::{Path, PathBuf};

// ---------------------------------------------------------------------------------------------
// Source files
// ---------------------------------------------------------------------------------------------

/// One `.rs` file under `src/`.
struct Source {
    /// Path from the package root with `/` separators: `src/sim/world.rs`.
    rel: String,
    /// The file as written.
    raw: String,
    /// The file with comments removed and literal contents blanked ([`code_view`]).
    code: String,
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every `.rs` file under `src/`, sorted by path.
fn sources() -> Vec<Source> {
    let mut paths = Vec::new();
    collect_rs(&root().join("src"), &mut paths);
    paths.sort();
    assert!(!paths.is_empty(), "tidy found no .rs files under src/");
    paths
        .into_iter()
        .map(|path| {
            let raw = fs::read_to_string(&path)
                .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
            let rel = path
                .strip_prefix(root())
                .expect("under the package root")
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect::<Vec<_>>()
                .join("/");
            let code = code_view(&raw);
            Source { rel, raw, code }
        })
        .collect()
}

fn collect_rs(dir: &Path, out: &mut Vec<PathBuf>) {
    let entries =
        fs::read_dir(dir).unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()));
    for entry in entries {
        let path = entry.expect("directory entry").path();
        if path.is_dir() {
            collect_rs(&path, out);
        } else if path.extension().is_some_and(|ext| ext == "rs") {
            out.push(path);
        }
    }
}

/// Whether `rel` belongs to the top-level module `name` (`src/name.rs` or under `src/name/`).
fn in_module(rel: &str, name: &str) -> bool {
    rel == format!("src/{name}.rs") || rel.starts_with(&format!("src/{name}/"))
}

/// The files of the top-level module `name`; empty when it does not exist yet.
fn module<'a>(all: &'a [Source], name: &str) -> Vec<&'a Source> {
    all.iter().filter(|s| in_module(&s.rel, name)).collect()
}

/// How many `super::` lead from this file's module to the crate root: 0 for `src/lib.rs`,
/// 1 for `src/record.rs` and `src/record/mod.rs`, 2 for `src/record/writer.rs`.
fn module_depth(rel: &str) -> usize {
    let parts: Vec<&str> = rel.trim_start_matches("src/").split('/').collect();
    match parts.last() {
        Some(&"lib.rs") | Some(&"main.rs") if parts.len() == 1 => 0,
        Some(&"mod.rs") => parts.len() - 1,
        _ => parts.len(),
    }
}

// ---------------------------------------------------------------------------------------------
// Lexing: comments out, literal contents blanked, line structure kept
// ---------------------------------------------------------------------------------------------

fn is_ident_char(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// `raw` with every comment (`//…`, nested `/* … */`, doc comments included) replaced by
/// spaces and the contents of string, raw string, byte string and char literals replaced by
/// spaces (the quotes stay). Newlines are kept, so line `n` of the result is line `n` of `raw`.
fn code_view(raw: &str) -> String {
    let src: Vec<char> = raw.chars().collect();
    let mut out = src.clone();
    let n = src.len();
    let at = |i: usize| src.get(i).copied().unwrap_or('\0');
    let blank = |out: &mut Vec<char>, from: usize, to: usize| {
        for c in out.iter_mut().take(to.min(n)).skip(from) {
            if *c != '\n' {
                *c = ' ';
            }
        }
    };
    let mut i = 0;
    while i < n {
        let c = src[i];
        if c == '/' && at(i + 1) == '/' {
            let end = (i..n).find(|&k| src[k] == '\n').unwrap_or(n);
            blank(&mut out, i, end);
            i = end;
        } else if c == '/' && at(i + 1) == '*' {
            let start = i;
            let mut depth = 1;
            i += 2;
            while i < n && depth > 0 {
                if src[i] == '/' && at(i + 1) == '*' {
                    depth += 1;
                    i += 2;
                } else if src[i] == '*' && at(i + 1) == '/' {
                    depth -= 1;
                    i += 2;
                } else {
                    i += 1;
                }
            }
            blank(&mut out, start, i);
        } else if c == '"' {
            let start = i + 1;
            i += 1;
            while i < n && src[i] != '"' {
                i += if src[i] == '\\' { 2 } else { 1 };
            }
            blank(&mut out, start, i);
            i += 1;
        } else if c == 'r' && raw_string_prefix(&src, i) {
            let mut j = i + 1;
            while at(j) == '#' {
                j += 1;
            }
            if at(j) == '"' {
                let hashes = j - i - 1;
                let start = j + 1;
                let mut k = start;
                let end = loop {
                    if k >= n {
                        break n;
                    }
                    if src[k] == '"' && (1..=hashes).all(|h| at(k + h) == '#') {
                        break k;
                    }
                    k += 1;
                };
                blank(&mut out, start, end);
                i = end + 1 + hashes;
            } else {
                i += 1;
            }
        } else if c == '\'' {
            if at(i + 1) == '\\' {
                // An escaped char literal: '\n', '\'', '\u{1F600}'.
                let mut k = i + 3;
                while k < n && src[k] != '\'' {
                    k += 1;
                }
                blank(&mut out, i + 1, k);
                i = k + 1;
            } else if at(i + 2) == '\'' && at(i + 1) != '\n' {
                blank(&mut out, i + 1, i + 2);
                i += 3;
            } else {
                // A lifetime or a label.
                i += 1;
            }
        } else if is_ident_char(c) {
            // A whole identifier or number, so an `r` inside a word is not a raw string.
            let start = i;
            while i < n && is_ident_char(src[i]) {
                i += 1;
            }
            // `br"…"`, `cr#"…"#`: back to the `r`, which starts a raw string next round.
            if i - start == 2 && matches!(src[start], 'b' | 'c') && raw_string_prefix(&src, i - 1) {
                i -= 1;
            }
        } else {
            i += 1;
        }
    }
    out.into_iter().collect()
}

/// Whether the `r` at `i` starts a raw string literal (`r"`, `r#"`, `br"`, `cr#"`), not a raw
/// identifier (`r#type`) or the end of a word.
fn raw_string_prefix(src: &[char], i: usize) -> bool {
    let before_ok = match i.checked_sub(1).map(|p| src[p]) {
        None => true,
        Some('b') | Some('c') => i < 2 || !is_ident_char(src[i - 2]),
        Some(p) => !is_ident_char(p),
    };
    if !before_ok {
        return false;
    }
    let mut j = i + 1;
    while j < src.len() && src[j] == '#' {
        j += 1;
    }
    j < src.len() && src[j] == '"'
}

/// A token of the code view: an identifier (or number), `::`, or one punctuation character.
#[derive(Debug)]
struct Token<'a> {
    text: &'a str,
    /// 1-based line.
    line: usize,
}

impl Token<'_> {
    fn is_ident(&self) -> bool {
        self.text
            .chars()
            .next()
            .is_some_and(|c| c.is_alphabetic() || c == '_')
    }
}

fn tokens(code: &str) -> Vec<Token<'_>> {
    let mut out = Vec::new();
    let mut line = 1;
    let mut chars = code.char_indices().peekable();
    while let Some((start, c)) = chars.next() {
        if c.is_whitespace() {
            line += usize::from(c == '\n');
        } else if is_ident_char(c) {
            let mut end = start + c.len_utf8();
            while let Some(&(k, d)) = chars.peek() {
                if !is_ident_char(d) {
                    break;
                }
                end = k + d.len_utf8();
                chars.next();
            }
            out.push(Token {
                text: &code[start..end],
                line,
            });
        } else if c == ':' && chars.peek().is_some_and(|&(_, d)| d == ':') {
            chars.next();
            out.push(Token {
                text: &code[start..start + 2],
                line,
            });
        } else {
            out.push(Token {
                text: &code[start..start + c.len_utf8()],
                line,
            });
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Patterns
// ---------------------------------------------------------------------------------------------

/// Something a module must not use.
#[derive(Clone, Copy, Debug)]
enum Pattern {
    /// A crate named by any identifier: `tokio`, `tokio::spawn`, `#[tokio::main]`, and its
    /// companion crates (`tokio_util`).
    Crate(&'static str),
    /// A macro call: `println!`.
    Macro(&'static str),
    /// A path starting at `root`: `log::info!`.
    PathRoot(&'static str),
    /// `root::item`, also inside a `use` group: `std::fs`, `use std::{io, fs::File}`.
    Path(&'static str, &'static str),
    /// `crate::item`, or `super::…::item` climbing to the crate root, also in `use` groups.
    CrateItem(&'static str),
    /// A `use` declaration (or `extern crate`) naming the crate: `use serde_json::Value`.
    Use(&'static str),
}

impl std::fmt::Display for Pattern {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Pattern::Crate(name) => write!(f, "`{name}`"),
            Pattern::Macro(name) => write!(f, "`{name}!`"),
            Pattern::PathRoot(root) => write!(f, "`{root}::`"),
            Pattern::Path(root, item) => write!(f, "`{root}::{item}`"),
            Pattern::CrateItem(item) => write!(f, "`crate::{item}`"),
            Pattern::Use(name) => write!(f, "`use {name}`"),
        }
    }
}

/// Whether the token at `i` starts a path (`std` in `std::fs`, `::std::fs`, `use std::fs`) and
/// is not a later segment (`fs` in `std::fs`).
fn is_path_start(toks: &[Token], i: usize) -> bool {
    if i == 0 || toks[i - 1].text != "::" {
        return true;
    }
    // `::name`: a leading `::` (after `use`, `(`, `<`, …) is a path from the extern prelude.
    i < 2 || !toks[i - 2].is_ident() || toks[i - 2].text == "use"
}

/// After a path's first segments, ending before index `j`: if `toks[j..]` is `:: item` or
/// `:: { …, item…, … }`, the line of that `item`.
fn path_continues_with(toks: &[Token], j: usize, item: &str) -> Option<usize> {
    if toks.get(j)?.text != "::" {
        return None;
    }
    let next = toks.get(j + 1)?;
    if next.text == item {
        return Some(next.line);
    }
    if next.text != "{" {
        return None;
    }
    let mut depth = 1;
    let mut at_item_start = true;
    for tok in &toks[j + 2..] {
        match tok.text {
            "{" => depth += 1,
            "}" => {
                depth -= 1;
                if depth == 0 {
                    return None;
                }
            }
            "," if depth == 1 => {
                at_item_start = true;
                continue;
            }
            text if depth == 1 && at_item_start && text == item => return Some(tok.line),
            _ => {}
        }
        at_item_start = false;
    }
    None
}

/// The lines of `code` (a [`code_view`]) where `pattern` occurs; `depth` is the file's
/// [`module_depth`], for `super::` paths.
fn find(pattern: Pattern, code: &str, depth: usize) -> Vec<usize> {
    let toks = tokens(code);
    let mut lines = Vec::new();
    for (i, tok) in toks.iter().enumerate() {
        let next = toks.get(i + 1).map(|t| t.text);
        let hit = match pattern {
            Pattern::Crate(name) => {
                (tok.text == name || tok.text.starts_with(&format!("{name}_"))).then_some(tok.line)
            }
            Pattern::Macro(name) => (tok.text == name && next == Some("!")).then_some(tok.line),
            Pattern::PathRoot(root) => {
                (tok.text == root && next == Some("::") && is_path_start(&toks, i))
                    .then_some(tok.line)
            }
            Pattern::Path(root, item) => {
                if tok.text == root && is_path_start(&toks, i) {
                    path_continues_with(&toks, i + 1, item)
                } else {
                    None
                }
            }
            Pattern::CrateItem(item) => {
                if tok.text == "crate" && is_path_start(&toks, i) {
                    path_continues_with(&toks, i + 1, item)
                } else if tok.text == "super" && is_path_start(&toks, i) {
                    // Count the chain `super::super::…`.
                    let mut ups = 1;
                    let mut j = i + 1;
                    while toks.get(j).map(|t| t.text) == Some("::")
                        && toks.get(j + 1).map(|t| t.text) == Some("super")
                    {
                        ups += 1;
                        j += 2;
                    }
                    if ups >= depth.max(1) {
                        path_continues_with(&toks, j, item)
                    } else {
                        None
                    }
                } else {
                    None
                }
            }
            Pattern::Use(name) => {
                let starts_use =
                    tok.text == "use" || (tok.text == "extern" && next == Some("crate"));
                if starts_use {
                    toks[i + 1..]
                        .iter()
                        .take_while(|t| t.text != ";")
                        .find(|t| t.text == name)
                        .map(|t| t.line)
                } else {
                    None
                }
            }
        };
        if let Some(line) = hit {
            if lines.last() != Some(&line) {
                lines.push(line);
            }
        }
    }
    lines
}

/// Every occurrence of any of `patterns` in `files`, as `file:line: uses PATTERN: line text`.
fn violations<'a>(
    files: impl IntoIterator<Item = &'a Source>,
    patterns: &[Pattern],
) -> Vec<String> {
    let mut out = Vec::new();
    for file in files {
        let raw_lines: Vec<&str> = file.raw.lines().collect();
        for &pattern in patterns {
            for line in find(pattern, &file.code, module_depth(&file.rel)) {
                let text = raw_lines.get(line - 1).map_or("", |l| l.trim());
                out.push(format!("{}:{line}: uses {pattern}: {text}", file.rel));
            }
        }
    }
    out.sort();
    out
}

fn assert_none(rule: &str, found: Vec<String>) {
    assert!(
        found.is_empty(),
        "{rule}\n{} violation(s):\n  {}",
        found.len(),
        found.join("\n  ")
    );
}

// ---------------------------------------------------------------------------------------------
// Doc comments
// ---------------------------------------------------------------------------------------------

/// The kind and name of a public item declared by a line of code (comments removed, trimmed):
/// `pub fn`, `pub struct`, `pub enum`, `pub const`, `pub trait`, `pub mod` or a `pub` field.
/// `pub(crate)`, `pub(super)` and `pub(in …)` are not public; `pub use` is a re-export.
fn public_item(code: &str) -> Option<(&'static str, String)> {
    let rest = code.strip_prefix("pub")?;
    if !rest.starts_with(char::is_whitespace) {
        return None;
    }
    let rest = rest.trim_start();
    // A field: `pub name: Type`.
    let field = rest.strip_prefix("r#").unwrap_or(rest);
    let name_len = field
        .find(|c: char| !is_ident_char(c))
        .unwrap_or(field.len());
    let after = field[name_len..].trim_start();
    if name_len > 0 && after.starts_with(':') && !after.starts_with("::") {
        return Some(("field", field[..name_len].to_string()));
    }
    let words: Vec<&str> = rest
        .split(|c: char| !is_ident_char(c))
        .filter(|w| !w.is_empty())
        .collect();
    let mut k = 0;
    while let Some(&word) = words.get(k) {
        let qualifier = match word {
            "unsafe" | "async" | "extern" | "default" | "safe" => true,
            "const" => matches!(
                words.get(k + 1),
                Some(&"fn") | Some(&"unsafe") | Some(&"async") | Some(&"extern")
            ),
            _ => false,
        };
        if !qualifier {
            break;
        }
        k += 1;
    }
    let kind = match *words.get(k)? {
        "fn" => "fn",
        "struct" => "struct",
        "enum" => "enum",
        "const" => "const",
        "trait" => "trait",
        "mod" => "mod",
        _ => return None,
    };
    Some((kind, words.get(k + 1).unwrap_or(&"?").to_string()))
}

/// Consumes an attribute's brackets from `code`, `depth` being the brackets open before it;
/// returns what follows the attribute on this line (empty while it stays open).
fn close_attribute<'a>(code: &'a str, depth: &mut i32) -> &'a str {
    for (i, c) in code.char_indices() {
        match c {
            '[' => *depth += 1,
            ']' => {
                *depth -= 1;
                if *depth == 0 {
                    return &code[i + 1..];
                }
            }
            _ => {}
        }
    }
    ""
}

/// Whether a comment line is an outer doc comment: `/// …` or `/** …`, not `////` or `/***`.
fn is_outer_doc(raw: &str) -> bool {
    (raw.starts_with("///") && !raw.starts_with("////"))
        || (raw.starts_with("/**") && !raw.starts_with("/***") && !raw.starts_with("/**/"))
}

/// Whether a file starts with inner docs (`//!`, `/*!`, `#![doc = …]`), after blank lines and
/// other inner attributes.
fn has_inner_docs(raw: &str) -> bool {
    raw.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .find(|l| l.starts_with("#![doc") || !l.starts_with("#!["))
        .is_some_and(|l| l.starts_with("//!") || l.starts_with("/*!") || l.starts_with("#![doc"))
}

/// The undocumented public items of one file, as `(line, "pub KIND NAME")`. An item is
/// documented when a `///` comment (or `#[doc = …]`) comes before it, with attributes, blank
/// lines and plain comments allowed between. `pub mod name;` is also documented when the
/// module's own file starts with `//!` docs: `mod_docs(name)` says whether it does.
fn undocumented(raw: &str, code: &str, mod_docs: impl Fn(&str) -> bool) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut documented = false;
    let mut attr_depth = 0;
    for (index, (raw_line, code_line)) in raw.lines().zip(code.lines()).enumerate() {
        let mut rest = code_line.trim();
        let mut had_attribute = attr_depth > 0;
        loop {
            if attr_depth > 0 {
                rest = close_attribute(rest, &mut attr_depth).trim_start();
                if attr_depth > 0 {
                    break;
                }
            }
            let Some(attr) = rest.strip_prefix("#!").or_else(|| rest.strip_prefix('#')) else {
                break;
            };
            let attr = attr.trim_start();
            if !attr.starts_with('[') {
                break;
            }
            had_attribute = true;
            let inner = attr[1..].trim_start();
            if !rest.starts_with("#!")
                && inner.starts_with("doc")
                && inner[3..].trim_start().starts_with('=')
            {
                documented = true;
            }
            rest = close_attribute(attr, &mut attr_depth).trim_start();
        }
        if rest.is_empty() {
            if !had_attribute && is_outer_doc(raw_line.trim()) {
                documented = true;
            }
            continue;
        }
        if let Some((kind, name)) = public_item(rest) {
            let declared_elsewhere = kind == "mod" && rest.ends_with(';') && mod_docs(&name);
            if !documented && !declared_elsewhere {
                out.push((index + 1, format!("pub {kind} {name}")));
            }
        }
        documented = false;
    }
    out
}

/// The file that `pub mod name;` in `rel` loads: `dir/name.rs` or `dir/name/mod.rs`.
fn declared_module_file(rel: &str, name: &str) -> Option<PathBuf> {
    let path = root().join(rel);
    let file_name = path.file_name()?.to_str()?;
    let dir = if matches!(file_name, "mod.rs" | "lib.rs" | "main.rs") {
        path.parent()?.to_path_buf()
    } else {
        path.with_extension("")
    };
    [
        dir.join(format!("{name}.rs")),
        dir.join(name).join("mod.rs"),
    ]
    .into_iter()
    .find(|p| p.is_file())
}

// ---------------------------------------------------------------------------------------------
// The rules
// ---------------------------------------------------------------------------------------------

/// (a) The solver is pure computation.
#[test]
fn sim_is_pure_computation() {
    let all = sources();
    let sim = module(&all, "sim");
    assert!(
        !sim.is_empty(),
        "src/sim has no .rs files: tidy would check nothing"
    );
    let forbidden = [
        Pattern::Crate("tokio"),
        Pattern::Crate("axum"),
        Pattern::Crate("mcap"),
        Pattern::Path("std", "fs"),
        Pattern::Path("std", "net"),
        Pattern::Crate("tracing"),
        Pattern::PathRoot("log"),
        Pattern::Macro("println"),
        Pattern::Macro("eprintln"),
        Pattern::Use("serde_json"),
    ];
    assert_none(
        "src/sim must be pure computation: no async, HTTP, recording, files, sockets, logging, \
         printing or serde_json (see src/sim/mod.rs)",
        violations(sim, &forbidden),
    );
}

/// (b) Wire formats do no I/O.
#[test]
fn proto_does_no_io() {
    let all = sources();
    let forbidden = [
        Pattern::Path("std", "fs"),
        Pattern::Path("std", "net"),
        Pattern::Crate("tokio"),
    ];
    assert_none(
        "src/proto must do no I/O: encoding and decoding only",
        violations(module(&all, "proto"), &forbidden),
    );
}

/// (b2) Surfaces are computation and encoding: files are `export`'s, HTTP the server's.
#[test]
fn surface_does_no_io_and_knows_no_server() {
    let all = sources();
    let surface = module(&all, "surface");
    assert!(
        !surface.is_empty(),
        "src/surface has no .rs files: tidy would check nothing"
    );
    let forbidden = [
        Pattern::Path("std", "fs"),
        Pattern::Path("std", "net"),
        Pattern::Crate("tokio"),
        Pattern::Crate("mcap"),
        Pattern::CrateItem("server"),
        Pattern::CrateItem("record"),
        Pattern::Macro("println"),
        Pattern::Macro("eprintln"),
    ];
    assert_none(
        "src/surface must only compute and encode into io::Write: no files, sockets, async, \
         recordings, server or printing (src/export.rs writes the files)",
        violations(surface, &forbidden),
    );
}

/// (c) Recording does not depend on the server.
#[test]
fn record_does_not_reach_into_server() {
    let all = sources();
    let record = module(&all, "record");
    assert!(
        !record.is_empty(),
        "src/record has no .rs files: tidy would check nothing"
    );
    let forbidden = [
        Pattern::CrateItem("server"),
        Pattern::Crate("tokio"),
        Pattern::Crate("axum"),
        Pattern::Crate("hyper"),
    ];
    assert_none(
        "src/record must not use the server, the async runtime or HTTP",
        violations(record, &forbidden),
    );
}

/// (d) The async runtime and the HTTP framework stay in the server and the binary.
#[test]
fn only_server_and_main_use_async_and_http() {
    let all = sources();
    let others = all
        .iter()
        .filter(|s| s.rel != "src/main.rs" && !in_module(&s.rel, "server"));
    assert_none(
        "only src/server and src/main.rs may mention axum or tokio",
        violations(others, &[Pattern::Crate("axum"), Pattern::Crate("tokio")]),
    );
}

/// (e) Library errors are typed; `anyhow` is for the binary.
#[test]
fn anyhow_only_in_main() {
    let all = sources();
    let others = all.iter().filter(|s| s.rel != "src/main.rs");
    assert_none(
        "anyhow belongs to src/main.rs only: library errors are typed (thiserror)",
        violations(others, &[Pattern::Crate("anyhow")]),
    );
}

/// (f) Every public item is documented.
#[test]
fn public_items_are_documented() {
    let mut found = Vec::new();
    for file in sources() {
        let mod_docs = |name: &str| {
            declared_module_file(&file.rel, name)
                .and_then(|p| fs::read_to_string(p).ok())
                .is_some_and(|text| has_inner_docs(&text))
        };
        for (line, item) in undocumented(&file.raw, &file.code, mod_docs) {
            found.push(format!("{}:{line}: undocumented {item}", file.rel));
        }
    }
    // A real assertion, never skipped: undocumented items in src/ fail this test.
    assert_none(
        "every pub fn, struct, enum, const, trait, mod and field in src/ needs a /// doc \
         comment (pub(crate) items are exempt)",
        found,
    );
}

// ---------------------------------------------------------------------------------------------
// Self-checks: the matchers catch violations and ignore comments and literals
// ---------------------------------------------------------------------------------------------

fn lines_of(pattern: Pattern, source: &str) -> Vec<usize> {
    find(pattern, &code_view(source), 1)
}

#[test]
fn self_check_code_view_removes_comments_and_literals() {
    let source = "let a = 1; // tokio\n\
                  /* axum /* nested */ still comment */ let b = 2;\n\
                  /// println!(\"doc\")\n\
                  let s = \"tokio // not a comment\"; let c = 3;\n\
                  let q = '\"'; let t = tokio::spawn(f);\n\
                  let r = r#\"a \" // tokio\"#; let u = 'x'; fn f<'a>(x: &'a str) {}\n\
                  let e = '\\''; let z = b\"tokio\";";
    let code = code_view(source);
    assert_eq!(code.lines().count(), source.lines().count());
    assert!(
        !code.contains("axum") && !code.contains("println"),
        "{code}"
    );
    assert!(
        code.contains("let b = 2;") && code.contains("let c = 3;"),
        "{code}"
    );
    assert!(code.contains("fn f<'a>(x: &'a str)"), "{code}");
    // Only the real call on line 5 remains.
    assert_eq!(lines_of(Pattern::Crate("tokio"), source), vec![5]);
}

#[test]
fn self_check_patterns_catch_violations() {
    // Line numbers below are those of this text, starting at 1 on `use tokio::…`.
    let source = r#"use tokio::sync::mpsc;
fn f() { println!("x"); eprintln!("y"); }
let data = std::fs::read(p);
use std::{
    io,
    net::TcpStream,
};
use serde_json::Value;
log::info!("z"); let l = x.log(2.0); let c = catalog::x;
#[tracing::instrument] fn g() {}
use crate::{sim, server::Session};
use super::server;
let v = serde_json::to_string(&x);
use tokio_util::codec;
let fsx = std::fsx; let i = std::io::stdin();"#;
    assert_eq!(lines_of(Pattern::Crate("tokio"), source), vec![1, 14]);
    assert_eq!(lines_of(Pattern::Macro("println"), source), vec![2]);
    assert_eq!(lines_of(Pattern::Macro("eprintln"), source), vec![2]);
    assert_eq!(lines_of(Pattern::Path("std", "fs"), source), vec![3]);
    assert_eq!(lines_of(Pattern::Path("std", "net"), source), vec![6]);
    assert_eq!(lines_of(Pattern::Use("serde_json"), source), vec![8]);
    assert_eq!(lines_of(Pattern::PathRoot("log"), source), vec![9]);
    assert_eq!(lines_of(Pattern::Crate("tracing"), source), vec![10]);
    assert_eq!(lines_of(Pattern::CrateItem("server"), source), vec![11, 12]);
    // `super::server` two modules down is not the crate's server.
    assert!(find(Pattern::CrateItem("server"), "use super::server;", 2).is_empty());
    assert_eq!(
        find(Pattern::CrateItem("server"), "use super::super::server;", 2),
        vec![1]
    );
    // Prose and strings naming the crates are fine.
    let clean = "//! No tokio, no std::fs, no println!.\n\
                 /// Unlike axum.\n\
                 let s = \"use tokio; std::fs::read\";\n\
                 fn stdout() {}";
    for pattern in [
        Pattern::Crate("tokio"),
        Pattern::Crate("axum"),
        Pattern::Path("std", "fs"),
        Pattern::Macro("println"),
    ] {
        assert!(lines_of(pattern, clean).is_empty(), "{pattern} in {clean}");
    }
}

#[test]
fn self_check_violations_name_file_and_line() {
    let raw = "fn ok() {}\nfn bad() { println!(\"hi\"); }\n";
    let file = Source {
        rel: "src/sim/demo.rs".into(),
        raw: raw.into(),
        code: code_view(raw),
    };
    assert_eq!(
        violations([&file], &[Pattern::Macro("println")]),
        vec!["src/sim/demo.rs:2: uses `println!`: fn bad() { println!(\"hi\"); }".to_string()]
    );
    assert!(in_module("src/sim/demo.rs", "sim") && in_module("src/sim.rs", "sim"));
    assert!(!in_module("src/simulator.rs", "sim"));
    assert_eq!(module_depth("src/lib.rs"), 0);
    assert_eq!(module_depth("src/record/mod.rs"), 1);
    assert_eq!(module_depth("src/record.rs"), 1);
    assert_eq!(module_depth("src/record/writer.rs"), 2);
}

#[test]
fn self_check_undocumented_items_are_found() {
    // Line numbers below are those of this text, starting at 1 on `/// Documented.`.
    let source = r#"/// Documented.
pub fn documented() {}
pub fn bare() {}
/// Documented, attributes between.
#[derive(
    Debug,
    Clone,
)]
#[serde(default)]
pub struct Params {
    /// Documented field.
    #[serde(rename = "x")]
    pub x: f32,
    pub y: f32,
    pub(crate) z: f32,
}
// A plain comment is not documentation.
pub enum Kind { A }
pub(crate) fn internal() {}
pub use other::Thing;
pub const fn make() -> u32 { 1 }
pub const LIMIT: u32 = 3;
#[doc = "Documented by attribute."]
pub trait Shape {}
pub mod documented_inside;
pub mod bare_module;
#[derive(Debug)] pub struct OneLine;
let s = "
pub fn in_a_string() {}";
pub unsafe trait Raw {}"#;
    let found = undocumented(source, &code_view(source), |name| {
        name == "documented_inside"
    });
    let expected = [
        (3, "pub fn bare"),
        (14, "pub field y"),
        (18, "pub enum Kind"),
        (21, "pub fn make"),
        (22, "pub const LIMIT"),
        (26, "pub mod bare_module"),
        (27, "pub struct OneLine"),
        (30, "pub trait Raw"),
    ];
    let found: Vec<(usize, &str)> = found.iter().map(|(l, s)| (*l, s.as_str())).collect();
    assert_eq!(found, expected);
    assert!(has_inner_docs("\n#![allow(dead_code)]\n//! Docs.\n"));
    assert!(!has_inner_docs("use x;\n//! Late.\n"));
}

/// (g) Every file of the viewer is embedded: one missing from `server::web::ASSETS` would work
/// from a checkout (nothing serves web/ from disk) and 404 from a released binary, or the
/// reverse. Listed files must exist, or the build fails on `include_bytes!` already.
#[test]
fn every_viewer_file_is_embedded() {
    fn collect(dir: &Path, out: &mut Vec<String>, web: &Path) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                collect(&path, out, web);
            } else {
                let rel = path.strip_prefix(web).unwrap();
                out.push(rel.to_string_lossy().replace('\\', "/"));
            }
        }
    }
    let web = root().join("web");
    let mut on_disk = Vec::new();
    collect(&web, &mut on_disk, &web);
    on_disk.sort();
    let mut embedded: Vec<String> = pbf_server::web::ASSETS
        .iter()
        .map(|a| a.path.to_string())
        .collect();
    embedded.sort();
    assert_eq!(
        on_disk, embedded,
        "web/ and server::web::ASSETS must list the same files"
    );
}
