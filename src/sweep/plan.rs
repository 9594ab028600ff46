//! The sweep file (docs/DATASETS.md) and the cases it expands to: a grid
//! (cartesian product, first parameter slowest) or a seeded random sample.
//! Each case is a list of `-p`-style overrides on the base configuration.

use super::SweepError;
use crate::columnar::{Cell, Kind};
use rand::{Rng, SeedableRng};
use serde::Deserialize;
use serde_yaml_ng::{Mapping, Value};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The sweep file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    /// ROS 2 params file, relative to the sweep file; default the embedded example.
    base_config: Option<PathBuf>,
    /// Scenario file of every case, relative to the sweep file.
    scenario: Option<PathBuf>,
    /// Default: the scenario's `duration_s`.
    duration_s: Option<f64>,
    /// Carrier revolutions added to `duration_s`, at each case's own speed.
    duration_carrier_cycles: Option<f64>,
    #[serde(default)]
    seed: u64,
    record_rate_hz: Option<f64>,
    /// Chunk compression of the bags: zstd (default), lz4 or none.
    #[serde(default)]
    compression: crate::cli::CompressionArg,
    /// Overrides of every case.
    #[serde(default)]
    set: Mapping,
    grid: Option<Mapping>,
    random: Option<RandomFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RandomFile {
    cases: usize,
    parameters: Mapping,
}

/// How a random sweep draws one parameter.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum Draw {
    /// Uniform in `[lo, hi]`.
    Uniform([f64; 2]),
    /// `exp` of a uniform in `[ln lo, ln hi]` (stiffnesses, clearances).
    LogUniform([f64; 2]),
    /// One of these values, equally likely.
    Choice(Vec<Value>),
}

/// A swept parameter: dotted name (with its unit, as in the params file)
/// and the type of its manifest column.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    pub name: String,
    pub kind: Kind,
}

/// One case: its index, values (one per [`Plan::parameters`]) and seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    pub index: usize,
    pub values: Vec<Value>,
    /// Recorded in the bag; derived from the sweep seed and the index.
    pub seed: u64,
}

/// A loaded sweep: what to run and how to name it.
#[derive(Debug, Clone)]
pub struct Plan {
    pub file: PathBuf,
    /// SHA-256 of the sweep file and of the base config file: shards of
    /// one sweep agree on it, `sweep-merge` checks it.
    pub sha256: String,
    pub base_config: Option<PathBuf>,
    /// The scenario of every case (resolved against the sweep file's
    /// directory); each case plays it with its own seed.
    pub scenario: Option<PathBuf>,
    /// The scenario as the sweep file names it (the manifest's `scenario`).
    pub scenario_name: Option<String>,
    /// Simulated time of every case; with `duration_carrier_cycles`, the
    /// settling time before those cycles.
    pub duration_secs: f64,
    /// Carrier revolutions after `duration_secs`, at each case's own
    /// carrier speed (a sweep over speed then sees whole cycles).
    pub duration_carrier_cycles: Option<f64>,
    pub seed: u64,
    pub record_rate_hz: Option<f64>,
    pub compression: crate::cli::CompressionArg,
    /// `set:` overrides, applied before the case's own.
    pub fixed: Vec<(String, Value)>,
    pub parameters: Vec<Parameter>,
    pub cases: Vec<Case>,
}

impl Case {
    /// `case_00042`: bag directory and row file name.
    pub fn id(&self) -> String {
        case_id(self.index)
    }
}

pub fn case_id(index: usize) -> String {
    format!("case_{index:05}")
}

impl Plan {
    /// Reads and expands `path`.
    pub fn load(path: &Path) -> Result<Plan, SweepError> {
        let text = std::fs::read(path).map_err(|source| SweepError::Read {
            path: path.into(),
            source,
        })?;
        let file: SweepFile = serde_yaml_ng::from_slice(&text).map_err(|e| SweepError::Parse {
            path: path.into(),
            message: e.to_string(),
        })?;
        let bad = |field: &str, message: String| SweepError::Field {
            path: path.into(),
            field: field.into(),
            message,
        };
        let mut hash = Sha256::new();
        hash.update(&text);
        let relative = |b: PathBuf| match path.parent() {
            Some(dir) if b.is_relative() => dir.join(b),
            _ => b,
        };
        let base_config = file.base_config.map(relative);
        if let Some(b) = &base_config {
            // Named as the scenario is: the sweep file's field, then the file it names.
            let base = std::fs::read(b).map_err(|e| bad("base_config", format!("cannot read {}: {e}", b.display())))?;
            hash.update(&base);
        }
        let scenario_name = file.scenario.as_ref().map(|p| p.display().to_string());
        let scenario = file.scenario.map(relative);
        let mut scenario_duration = None;
        if let Some(s) = &scenario {
            let bytes = std::fs::read(s).map_err(|e| bad("scenario", format!("cannot read {}: {e}", s.display())))?;
            // The whole scenario is validated per case, against that case's model.
            scenario_duration = serde_yaml_ng::from_slice::<Value>(&bytes)
                .ok()
                .and_then(|v| v.get("duration_s").and_then(Value::as_f64));
            hash.update(&bytes);
        }
        let duration_s = file.duration_s.or(scenario_duration).ok_or_else(|| {
            bad(
                "duration_s",
                if scenario.is_some() {
                    "is missing, and the scenario gives none".into()
                } else {
                    "is missing".into()
                },
            )
        })?;
        if let Some(n) = file.duration_carrier_cycles {
            if !(n.is_finite() && n > 0.0) {
                return Err(bad(
                    "duration_carrier_cycles",
                    format!("{n} must be a positive number of carrier revolutions"),
                ));
            }
            if !(duration_s.is_finite() && duration_s >= 0.0) {
                return Err(bad(
                    "duration_s",
                    format!(
                        "{duration_s} must be a number of seconds >= 0 (the settling time before the carrier cycles)"
                    ),
                ));
            }
        } else if !(duration_s.is_finite() && duration_s > 0.0) {
            return Err(bad(
                "duration_s",
                format!("{duration_s} must be a positive number of seconds"),
            ));
        }
        let fixed = names_of(&file.set, "set", path)?;
        let (parameters, cases) = match (file.grid, file.random) {
            (Some(grid), None) => grid_cases(&grid, file.seed, path)?,
            (None, Some(random)) => random_cases(&random, file.seed, path)?,
            _ => return Err(bad("grid", "give exactly one of `grid` and `random`".into())),
        };
        if cases.is_empty() {
            return Err(bad(
                if parameters.is_empty() { "grid" } else { "random.cases" },
                "the sweep has no cases".into(),
            ));
        }
        Ok(Plan {
            file: path.into(),
            sha256: format!("{:x}", hash.finalize()),
            base_config,
            scenario,
            scenario_name,
            duration_secs: duration_s,
            duration_carrier_cycles: file.duration_carrier_cycles,
            seed: file.seed,
            record_rate_hz: file.record_rate_hz,
            compression: file.compression,
            fixed,
            parameters,
            cases,
        })
    }

    /// Simulated time of a case whose configuration is `cfg`.
    pub fn case_duration_secs(&self, cfg: &crate::config::Config) -> f64 {
        let cycles = self.duration_carrier_cycles.unwrap_or(0.0);
        self.duration_secs + cycles * std::f64::consts::TAU / cfg.model.carrier_speed_rad_per_s()
    }

    /// The `name:=value` overrides of `case`: `set:` first, then its own.
    pub fn overrides(&self, case: &Case) -> Vec<String> {
        let fixed = self.fixed.iter().map(|(n, v)| (n, v));
        let own = self.parameters.iter().map(|p| &p.name).zip(&case.values);
        fixed
            .chain(own)
            .map(|(n, v)| format!("{n}:={}", yaml_text(v)))
            .collect()
    }
}

/// A YAML value as the text of a `-p name:=value` (reads back as the same value).
pub fn yaml_text(v: &Value) -> String {
    match v {
        Value::Number(n) if n.is_f64() => Cell::F64(n.as_f64().unwrap_or(f64::NAN)).to_string(),
        _ => serde_yaml_ng::to_string(v)
            .map(|s| s.trim_end().to_string())
            .unwrap_or_default(),
    }
}

/// A value as a manifest cell.
pub fn cell(v: &Value) -> Option<Cell> {
    match v {
        Value::Null => None,
        Value::Bool(b) => Some(Cell::Bool(*b)),
        Value::Number(n) => Some(match n.as_i64() {
            Some(i) if !n.is_f64() => Cell::I64(i),
            _ => Cell::F64(n.as_f64().unwrap_or(f64::NAN)),
        }),
        Value::String(s) => Some(Cell::Str(s.clone())),
        other => Some(Cell::Str(yaml_text(other))),
    }
}

/// The column type that holds every one of `values`.
fn kind_of<'a>(values: impl Iterator<Item = &'a Value>) -> Kind {
    let mut kind = None;
    for v in values {
        let k = match cell(v) {
            None => continue,
            Some(Cell::F64(_)) => Kind::F64,
            Some(Cell::I64(_) | Cell::U64(_)) => Kind::I64,
            Some(Cell::Bool(_)) => Kind::Bool,
            Some(Cell::Str(_)) => Kind::Str,
        };
        kind = Some(match (kind, k) {
            (None, k) => k,
            (Some(a), b) if a == b => a,
            (Some(Kind::I64 | Kind::F64), Kind::I64 | Kind::F64) => Kind::F64,
            _ => Kind::Str,
        });
    }
    kind.unwrap_or(Kind::Str)
}

/// Dotted names of a mapping, checked against the parameter table
/// (`faults.*` is checked when each case's configuration is validated).
fn names_of(map: &Mapping, section: &str, path: &Path) -> Result<Vec<(String, Value)>, SweepError> {
    let mut out = Vec::new();
    for (k, v) in map {
        let name = k.as_str().ok_or_else(|| SweepError::Field {
            path: path.into(),
            field: section.into(),
            message: format!("parameter name {k:?} is not a string"),
        })?;
        if crate::config::spec::spec(name).is_none() && !name.starts_with("faults.") {
            return Err(SweepError::Field {
                path: path.into(),
                field: format!("{section}.{name}"),
                message: "no such parameter (`gearbox-sim config` lists them)".into(),
            });
        }
        out.push((name.to_string(), v.clone()));
    }
    Ok(out)
}

/// splitmix64: decorrelates consecutive seeds.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of case `index`: independent of how many cases there are.
pub fn case_seed(sweep_seed: u64, index: usize) -> u64 {
    mix(sweep_seed ^ mix(index as u64))
}

/// One axis of a grid: a parameter and its values, or a linked axis
/// (several parameters that move together, one point per entry).
struct Axis {
    names: Vec<String>,
    /// Per point, one value per name.
    points: Vec<Vec<Value>>,
}

fn grid_axis(key: &Value, v: &Value, path: &Path) -> Result<Axis, SweepError> {
    let label = key.as_str().unwrap_or_default().to_string();
    let bad = |field: String, message: String| SweepError::Field {
        path: path.into(),
        field,
        message,
    };
    let Value::Sequence(values) = v else {
        return Err(bad(format!("grid.{label}"), "must be a list of values".into()));
    };
    if values.is_empty() {
        return Err(bad(format!("grid.{label}"), "is an empty list".into()));
    }
    if !values.iter().any(|v| matches!(v, Value::Mapping(_))) {
        let mut one = Mapping::new();
        one.insert(key.clone(), v.clone());
        let (name, _) = names_of(&one, "grid", path)?.remove(0);
        return Ok(Axis {
            names: vec![name],
            points: values.iter().map(|v| vec![v.clone()]).collect(),
        });
    }
    // A linked axis: `label: [{a: 1, b: 2}, {a: 3, b: 4}]`; every entry
    // names the same parameters.
    let mut names: Vec<String> = Vec::new();
    let mut points = Vec::new();
    for (i, entry) in values.iter().enumerate() {
        let field = format!("grid.{label}[{i}]");
        let Value::Mapping(m) = entry else {
            return Err(bad(
                field,
                "must be a mapping of parameters like the other entries of this linked axis".into(),
            ));
        };
        let pairs = names_of(m, &field, path)?;
        let these: Vec<&str> = pairs.iter().map(|(n, _)| n.as_str()).collect();
        fn sorted(mut v: Vec<&str>) -> Vec<&str> {
            v.sort_unstable();
            v
        }
        if i == 0 {
            names = these.iter().map(|n| n.to_string()).collect();
        } else if sorted(these.clone()) != sorted(names.iter().map(String::as_str).collect()) {
            return Err(bad(
                field,
                format!(
                    "names {these:?}; every entry of a linked axis names the same parameters as the first, {names:?}"
                ),
            ));
        }
        points.push(
            names
                .iter()
                .map(|n| {
                    pairs
                        .iter()
                        .find(|(p, _)| p == n)
                        .map(|(_, v)| v.clone())
                        .unwrap_or(Value::Null)
                })
                .collect(),
        );
    }
    Ok(Axis { names, points })
}

/// The most cases one sweep file may make: each is a run with its own
/// folder, and the plan holds them all (issue 31: a case count taken from
/// the file sized an allocation before anything bounded it).
const MAX_CASES: usize = 1_000_000;

fn grid_cases(grid: &Mapping, seed: u64, path: &Path) -> Result<(Vec<Parameter>, Vec<Case>), SweepError> {
    let mut axes: Vec<Axis> = Vec::new();
    for (k, v) in grid {
        let axis = grid_axis(k, v, path)?;
        if let Some(dup) = axis.names.iter().find(|n| axes.iter().any(|a| a.names.contains(n))) {
            return Err(SweepError::Field {
                path: path.into(),
                field: format!("grid.{}", k.as_str().unwrap_or_default()),
                message: format!("sweeps `{dup}`, which another axis of the grid sweeps already"),
            });
        }
        axes.push(axis);
    }
    let parameters = axes
        .iter()
        .flat_map(|a| {
            a.names.iter().enumerate().map(|(i, name)| Parameter {
                name: name.clone(),
                kind: kind_of(a.points.iter().map(|p| &p[i])),
            })
        })
        .collect();
    let total = axes
        .iter()
        .try_fold(1usize, |n, a| n.checked_mul(a.points.len()))
        .filter(|&n| n <= MAX_CASES)
        .ok_or_else(|| SweepError::Field {
            path: path.into(),
            field: "grid".into(),
            message: format!("makes more than {MAX_CASES} cases"),
        })?;
    let cases = (0..total)
        .map(|index| {
            // Mixed radix, the last axis fastest.
            let mut rest = index;
            let mut picked = vec![0; axes.len()];
            for (slot, a) in picked.iter_mut().zip(&axes).rev() {
                *slot = rest % a.points.len();
                rest /= a.points.len();
            }
            let values = axes
                .iter()
                .zip(&picked)
                .flat_map(|(a, &k)| a.points[k].iter().cloned())
                .collect();
            Case {
                index,
                values,
                seed: case_seed(seed, index),
            }
        })
        .collect();
    Ok((parameters, cases))
}

fn random_cases(r: &RandomFile, seed: u64, path: &Path) -> Result<(Vec<Parameter>, Vec<Case>), SweepError> {
    if r.cases > MAX_CASES {
        return Err(SweepError::Field {
            path: path.into(),
            field: "random.cases".into(),
            message: format!("is {}, more than the {MAX_CASES} cases a sweep may make", r.cases),
        });
    }
    let mut draws = Vec::new();
    for (name, v) in names_of(&r.parameters, "random.parameters", path)? {
        let field = format!("random.parameters.{name}");
        // `{uniform: [lo, hi]}`: a one-key map, not a YAML tag.
        let draw: Draw = serde_yaml_ng::with::singleton_map::deserialize(v).map_err(|e| SweepError::Field {
            path: path.into(),
            field: field.clone(),
            message: format!("{e} (expected {{uniform: [lo, hi]}}, {{log_uniform: [lo, hi]}} or {{choice: [...]}})"),
        })?;
        let bad = |message: &str| SweepError::Field {
            path: path.into(),
            field: field.clone(),
            message: message.into(),
        };
        match &draw {
            Draw::Uniform([lo, hi]) if !(lo.is_finite() && hi.is_finite() && lo <= hi) => {
                return Err(bad("needs finite lo <= hi"))
            }
            Draw::LogUniform([lo, hi]) if !(lo.is_finite() && hi.is_finite() && *lo > 0.0 && lo <= hi) => {
                return Err(bad("needs finite 0 < lo <= hi"))
            }
            Draw::Choice(c) if c.is_empty() => return Err(bad("has no choices")),
            _ => {}
        }
        draws.push((name, draw));
    }
    let cases: Vec<Case> = (0..r.cases)
        .map(|index| {
            let case = case_seed(seed, index);
            // ChaCha8's stream is fixed by its definition: the same values everywhere.
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(case);
            let values = draws
                .iter()
                .map(|(_, d)| match d {
                    Draw::Uniform([lo, hi]) => Value::from(lo + (hi - lo) * rng.random::<f64>()),
                    Draw::LogUniform([lo, hi]) => Value::from(
                        (lo.ln() + (hi.ln() - lo.ln()) * rng.random::<f64>())
                            .exp()
                            .clamp(*lo, *hi),
                    ),
                    Draw::Choice(c) => c[rng.random_range(0..c.len())].clone(),
                })
                .collect();
            Case {
                index,
                values,
                seed: case,
            }
        })
        .collect();
    let parameters = draws
        .iter()
        .enumerate()
        .map(|(i, (name, _))| Parameter {
            name: name.clone(),
            kind: kind_of(cases.iter().map(|c| &c.values[i])),
        })
        .collect();
    Ok((parameters, cases))
}

/// Which cases one process runs: case k belongs to shard `k mod count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    pub fn owns(&self, case: usize) -> bool {
        case % self.count == self.index
    }

    /// `i/n`, 0 <= i < n.
    pub fn parse(s: &str) -> Result<Shard, SweepError> {
        let bad = || SweepError::Shard(format!("--shard {s}: expected i/n with 0 <= i < n, or `auto`"));
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        Shard::new(index, count).ok_or_else(bad)
    }

    pub fn new(index: usize, count: usize) -> Option<Shard> {
        (count > 0 && index < count).then_some(Shard { index, count })
    }

    /// The shard of this array task: Slurm (`SLURM_ARRAY_TASK_ID` minus
    /// `SLURM_ARRAY_TASK_MIN`, of `SLURM_ARRAY_TASK_COUNT` or `shards`) or
    /// a Kubernetes Indexed Job (`JOB_COMPLETION_INDEX` of `shards`).
    pub fn auto(env: impl Fn(&str) -> Option<String>, shards: Option<usize>) -> Result<Shard, SweepError> {
        let num = |name: &str| -> Result<Option<usize>, SweepError> {
            env(name)
                .map(|v| {
                    v.trim()
                        .parse()
                        .map_err(|_| SweepError::Shard(format!("--shard auto: {name}={v} is not a number")))
                })
                .transpose()
        };
        let (index, count, source) = if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let index = id.checked_sub(min).ok_or_else(|| {
                SweepError::Shard(format!(
                    "--shard auto: SLURM_ARRAY_TASK_ID={id} is below SLURM_ARRAY_TASK_MIN={min}"
                ))
            })?;
            (index, shards.or(num("SLURM_ARRAY_TASK_COUNT")?), "SLURM_ARRAY_TASK_ID")
        } else if let Some(i) = num("JOB_COMPLETION_INDEX")? {
            (i, shards, "JOB_COMPLETION_INDEX")
        } else {
            return Err(SweepError::Shard(
                "--shard auto: neither SLURM_ARRAY_TASK_ID (Slurm job array) nor JOB_COMPLETION_INDEX (Kubernetes Indexed Job) is set".into(),
            ));
        };
        let count = count.ok_or_else(|| {
            SweepError::Shard(format!(
                "--shard auto: {source} is set but the shard count is not: give --shards N"
            ))
        })?;
        Shard::new(index, count).ok_or_else(|| {
            SweepError::Shard(format!(
                "--shard auto: {source} gives shard {index}, but there are only {count} shards"
            ))
        })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}
