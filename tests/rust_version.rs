//! Issue 10: the stated minimum Rust version is true. `rust-version` in
//! Cargo.toml is at least every dependency's own `rust-version` (from
//! `cargo metadata`, the locked graph for this host), and the README's
//! toolchain line names the same version.

use serde_json::Value;
use std::process::Command;

/// `"1.85"` or `"1.85.0"` as `(1, 85, 0)`.
fn parse(v: &str) -> (u64, u64, u64) {
    let mut it = v
        .split('.')
        .map(|p| p.parse::<u64>().unwrap_or_else(|_| panic!("bad version {v:?}")));
    let major = it.next().unwrap();
    (major, it.next().unwrap_or(0), it.next().unwrap_or(0))
}

fn metadata() -> Value {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let host = String::from_utf8(Command::new("rustc").arg("-vV").output().expect("rustc -vV").stdout).unwrap();
    let host = host
        .lines()
        .find_map(|l| l.strip_prefix("host: "))
        .expect("host in rustc -vV")
        .to_string();
    let out = Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--locked",
            "--filter-platform",
            &host,
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run cargo metadata");
    assert!(
        out.status.success(),
        "cargo metadata failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("cargo metadata JSON")
}

fn own_rust_version(meta: &Value) -> String {
    let root = meta["resolve"]["root"].as_str().expect("resolve.root");
    let pkg = meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["id"] == root)
        .expect("root package");
    pkg["rust_version"]
        .as_str()
        .expect("Cargo.toml states rust-version")
        .to_string()
}

#[test]
fn rust_version_covers_every_dependency() {
    let meta = metadata();
    let ours = own_rust_version(&meta);
    let root = meta["resolve"]["root"].as_str().unwrap();
    // Every package in the resolved graph: normal, build and dev dependencies.
    let in_graph: Vec<&str> = meta["resolve"]["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|n| n["id"].as_str())
        .filter(|id| *id != root)
        .collect();
    assert!(
        in_graph.len() > 100,
        "suspiciously few dependencies: {}",
        in_graph.len()
    );
    let mut newer: Vec<String> = meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| in_graph.contains(&p["id"].as_str().unwrap_or_default()))
        .filter_map(|p| {
            let rv = p["rust_version"].as_str()?;
            (parse(rv) > parse(&ours)).then(|| {
                format!(
                    "{} {} needs Rust {rv}",
                    p["name"].as_str().unwrap_or("?"),
                    p["version"].as_str().unwrap_or("?")
                )
            })
        })
        .collect();
    newer.sort();
    assert!(
        newer.is_empty(),
        "Cargo.toml says rust-version = {ours:?}, but:\n  {}",
        newer.join("\n  ")
    );
}

#[test]
fn readme_states_the_rust_version() {
    let ours = own_rust_version(&metadata());
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let line = format!("Rust toolchain ({ours} or newer)");
    assert!(
        readme.contains(&line),
        "README.md should say \"{line}\", as Cargo.toml's rust-version does"
    );
}
