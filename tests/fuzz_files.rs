//! Mutated configuration, scenario and sweep files never crash their
//! loaders (issue 31): seeded mutations of the files in launch_configs/
//! (numbers set to extremes, duplicated keys, broken indentation, bytes that
//! are not UTF-8, deleted or swapped lines, truncation, bit flips), each
//! loaded by the function the commands call. An error must name the file.
//!
//! `GEARBOX_FUZZ_CASES` (default 200) sets the cases per kind;
//! `GEARBOX_FUZZ_SEED` the first seed (case i uses seed + i);
//! `GEARBOX_FUZZ_KEEP=DIR` writes each case there before loading it.

use gearbox_sim::config::ConfigSource;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// A copy of launch_configs/ (the files refer to their neighbours).
fn tree(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gearbox-fuzz-files-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    copy(&Path::new(env!("CARGO_MANIFEST_DIR")).join("launch_configs"), &d);
    d
}

fn copy(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let t = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy(&p, &t);
        } else {
            std::fs::copy(&p, &t).unwrap();
        }
    }
}

fn yaml_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
        .collect();
    v.sort();
    v
}

const WILD: &[&str] = &[
    "1e308",
    "-1e308",
    ".nan",
    ".inf",
    "-.inf",
    "0",
    "-0",
    "1e-320",
    "-1",
    "99999999999999999999",
    "4294967296",
    "1e9",
    "-2147483649",
    "0x7fffffff",
    "\"\"",
    "[]",
    "{}",
    "~",
    "true",
];

/// One mutation of `text`, and what was done.
fn mutate(text: &[u8], rng: &mut ChaCha8Rng) -> (Vec<u8>, String) {
    let s = String::from_utf8_lossy(text).into_owned();
    let mut lines: Vec<String> = s.lines().map(str::to_string).collect();
    if lines.is_empty() {
        lines.push(String::new());
    }
    let n = lines.len();
    let what;
    match rng.random_range(0..9) {
        0 | 1 => {
            // A number (or a scalar after `: `) set to an extreme.
            let i = rng.random_range(0..n);
            let w = WILD[rng.random_range(0..WILD.len())];
            let line = &lines[i];
            let new = match line.find(": ") {
                Some(k) => format!("{}: {w}", &line[..k]),
                None => match line.find(|c: char| c.is_ascii_digit()) {
                    Some(k) => {
                        let end = line[k..]
                            .find(|c: char| !(c.is_ascii_digit() || ".eE-+".contains(c)))
                            .map_or(line.len(), |e| k + e);
                        format!("{}{w}{}", &line[..k], &line[end..])
                    }
                    None => format!("{line} {w}"),
                },
            };
            what = format!("line {i} set to {new:?}");
            lines[i] = new;
        }
        2 => {
            let i = rng.random_range(0..n);
            what = format!("line {i} duplicated");
            let l = lines[i].clone();
            lines.insert(i, l);
        }
        3 => {
            let i = rng.random_range(0..n);
            let l = &lines[i];
            let new = match rng.random_range(0..3) {
                0 => format!("  {l}"),
                1 => format!("\t{l}"),
                _ => l.trim_start().to_string(),
            };
            what = format!("line {i} re-indented");
            lines[i] = new;
        }
        4 => {
            let i = rng.random_range(0..n);
            what = format!("line {i} deleted");
            lines.remove(i);
        }
        5 => {
            let (i, j) = (rng.random_range(0..n), rng.random_range(0..n));
            what = format!("lines {i} and {j} swapped");
            lines.swap(i, j);
        }
        6 => {
            let mut b = text.to_vec();
            let at = rng.random_range(0..=b.len());
            b.splice(at..at, [0xff, 0xfe, 0xc3]);
            return (b, format!("bytes that are not UTF-8 at {at}"));
        }
        7 => {
            let mut b = text.to_vec();
            let at = rng.random_range(0..=b.len());
            b.truncate(at);
            return (b, format!("truncated at {at}"));
        }
        _ => {
            let mut b = text.to_vec();
            for _ in 0..rng.random_range(1..=4) {
                let i = rng.random_range(0..b.len().max(1));
                if let Some(x) = b.get_mut(i) {
                    *x ^= 1 << rng.random_range(0..8);
                }
            }
            return (b, "bits flipped".into());
        }
    }
    let mut out = lines.join("\n");
    out.push('\n');
    (out.into_bytes(), what)
}

/// Mutates every file of `dir` in turn, `cases` times in all, loading each
/// mutation with `load`: no panic, and an `Err` names the file unless
/// `unnamed_ok` says this error is known not to.
fn fuzz(kind: &str, dir: &Path, load: &dyn Fn(&Path) -> Result<(), String>, unnamed_ok: fn(&str) -> bool) {
    let cases = env_u64("GEARBOX_FUZZ_CASES", 200);
    let seed = env_u64("GEARBOX_FUZZ_SEED", 31);
    let files = yaml_files(dir);
    assert!(!files.is_empty(), "{kind}: no files in {}", dir.display());
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut crashes = Vec::new();
    let mut unnamed = Vec::new();
    let (mut ok, mut refused) = (0u64, 0u64);
    for i in 0..cases {
        let base = &files[i as usize % files.len()];
        let mut rng = ChaCha8Rng::seed_from_u64(seed + i);
        let (bytes, what) = mutate(&std::fs::read(base).unwrap(), &mut rng);
        let path = base.with_file_name(format!("fuzz_{}", base.file_name().unwrap().to_string_lossy()));
        std::fs::write(&path, &bytes).unwrap();
        // To look at a case that aborts (no unwinding to catch): keep it first.
        if let Some(keep) = std::env::var_os("GEARBOX_FUZZ_KEEP") {
            std::fs::write(Path::new(&keep).join(format!("{kind}-seed-{}.yaml", seed + i)), &bytes).unwrap();
        }
        match catch_unwind(AssertUnwindSafe(|| load(&path))) {
            Ok(Ok(())) => ok += 1,
            Ok(Err(msg)) => {
                refused += 1;
                if !msg.contains(&*path.file_name().unwrap().to_string_lossy()) && !unnamed_ok(&msg) {
                    unnamed.push(format!("{kind} seed {} ({} {what}): {msg}", seed + i, base.display()));
                }
            }
            Err(p) => crashes.push(format!(
                "{kind} seed {} ({}: {what}): {}",
                seed + i,
                base.display(),
                p.downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default()
            )),
        }
        let _ = std::fs::remove_file(&path);
    }
    std::panic::set_hook(hook);
    eprintln!(
        "{cases} mutated {kind} files (seeds {seed}..{}): {} crashes, {ok} loaded, {refused} refused",
        seed + cases,
        crashes.len()
    );
    assert!(crashes.is_empty(), "{} crashes:\n{}", crashes.len(), crashes.join("\n"));
    assert!(
        unnamed.is_empty(),
        "{} errors do not name the file:\n{}",
        unnamed.len(),
        unnamed.join("\n")
    );
}

fn chain(e: &dyn std::error::Error) -> String {
    gearbox_sim::record::error_chain(e)
}

#[test]
fn mutated_configs_do_not_crash_the_loader() {
    let d = tree("config");
    fuzz(
        "config",
        &d,
        &|p| {
            ConfigSource {
                file: Some(p.into()),
                ..Default::default()
            }
            .load()
            .map(drop)
            .map_err(|e| chain(&e))
        },
        // Known gap (src/config, reported on issue 31): the semantic check
        // names the key and its value, not the file.
        |m| m.starts_with("invalid configuration ("),
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn mutated_scenarios_do_not_crash_the_loader() {
    let d = tree("scenario");
    let cfg = ConfigSource::default().load().unwrap();
    fuzz(
        "scenario",
        &d.join("scenarios"),
        &|p| {
            gearbox_sim::scenario::Scenario::load(p, &cfg)
                .map(drop)
                .map_err(|e| chain(&e))
        },
        |_| false,
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn mutated_sweep_files_do_not_crash_the_loader() {
    let d = tree("sweep");
    fuzz(
        "sweep",
        &d.join("sweeps"),
        &|p| gearbox_sim::sweep::plan::Plan::load(p).map(drop).map_err(|e| chain(&e)),
        |_| false,
    );
    let _ = std::fs::remove_dir_all(&d);
}
