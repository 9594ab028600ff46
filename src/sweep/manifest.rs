//! The sweep manifest: one row per case (parameters, seed, bag, status,
//! error, wall time), as CSV and as Parquet, and the merge of shard
//! manifests. While a sweep runs, each finished case is one row file
//! (`rows/case_NNNNN.json`, written whole then renamed), so a killed sweep
//! keeps every finished row; the manifests are assembled from them.

use super::plan::{case_id, Parameter, Plan};
use super::SweepError;
use crate::columnar::{write_table, Cell, Column, Kind};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// How a case ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Ok,
    Failed,
}

impl Status {
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Failed => "failed",
        }
    }
}

/// One case of the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub case: usize,
    /// The swept values as written in `-p name:=value` (one per parameter).
    pub values: Vec<String>,
    pub seed: u64,
    /// The bag directory, relative to the manifest's directory (empty if the case failed).
    pub bag: String,
    pub status: Status,
    /// Why the case failed (empty if ok).
    pub error: String,
    pub wall_time_s: f64,
    /// Transitions into tooth wedging over all meshes (ok cases).
    pub wedging_events: Option<u64>,
    /// The case's faults (the labels): JSON of the validated `faults:`
    /// section, `[]` for none (ok cases).
    #[serde(default)]
    pub faults: String,
    /// The scenario file every case plays, as the sweep file names it (empty: none).
    #[serde(default)]
    pub scenario: String,
    pub sweep_sha256: String,
    /// Cases in the whole sweep (all shards).
    pub sweep_cases: usize,
}

/// The columns before and after the parameters.
const LEAD: &str = "case";
const TAIL: [&str; 10] = [
    "seed",
    "bag",
    "status",
    "error",
    "wall_time_s",
    "wedging_events",
    "faults",
    "scenario",
    "sweep_sha256",
    "sweep_cases",
];

/// Row file of `case` under the sweep directory.
pub fn row_path(dir: &Path, case: usize) -> PathBuf {
    dir.join("rows").join(format!("{}.json", case_id(case)))
}

/// Writes `row` whole and renames it into place (fsynced): a reader sees
/// the old row, the new one, or none, never a part.
pub fn write_row(dir: &Path, row: &Row) -> Result<(), SweepError> {
    let path = row_path(dir, row.case);
    let text = serde_json::to_vec_pretty(row).expect("a row serialises");
    write_atomically(&path, &text)
}

pub fn read_row(dir: &Path, case: usize) -> Option<Row> {
    let text = std::fs::read(row_path(dir, case)).ok()?;
    serde_json::from_slice(&text).ok()
}

pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), SweepError> {
    use std::io::Write;
    let err = |source| SweepError::Write {
        path: path.into(),
        source,
    };
    let tmp = PathBuf::from(format!("{}.partial", path.display()));
    let mut f = std::fs::File::create(&tmp).map_err(err)?;
    f.write_all(bytes).map_err(err)?;
    f.sync_all().map_err(err)?;
    std::fs::rename(&tmp, path).map_err(err)
}

/// `manifest` (every case) or `manifest.shard-<i>-of-<n>`.
pub fn manifest_stem(shard: super::plan::Shard) -> String {
    if shard.count == 1 {
        "manifest".into()
    } else {
        format!("manifest.shard-{}-of-{}", shard.index, shard.count)
    }
}

/// Writes `<dir>/<stem>.csv` and `<dir>/<stem>.parquet`; `parameters`
/// name the value columns. Returns the two paths.
pub fn write_manifest(
    dir: &Path,
    stem: &str,
    parameters: &[Parameter],
    rows: &[Row],
) -> Result<(PathBuf, PathBuf), SweepError> {
    let csv_path = dir.join(format!("{stem}.csv"));
    let mut w = csv::Writer::from_writer(vec![]);
    let header: Vec<&str> = std::iter::once(LEAD)
        .chain(parameters.iter().map(|p| p.name.as_str()))
        .chain(TAIL)
        .collect();
    let csv_err = |e: csv::Error| SweepError::Csv {
        path: csv_path.clone(),
        message: e.to_string(),
    };
    w.write_record(&header).map_err(csv_err)?;
    for r in rows {
        let mut rec = vec![r.case.to_string()];
        rec.extend(r.values.iter().cloned());
        rec.extend([
            r.seed.to_string(),
            r.bag.clone(),
            r.status.as_str().to_string(),
            r.error.clone(),
            format!("{:.3}", r.wall_time_s),
            r.wedging_events.map(|e| e.to_string()).unwrap_or_default(),
            r.faults.clone(),
            r.scenario.clone(),
            r.sweep_sha256.clone(),
            r.sweep_cases.to_string(),
        ]);
        w.write_record(&rec).map_err(csv_err)?;
    }
    let bytes = w.into_inner().map_err(|e| SweepError::Csv {
        path: csv_path.clone(),
        message: e.to_string(),
    })?;
    write_atomically(&csv_path, &bytes)?;

    let mut columns = vec![Column::new(LEAD, Kind::I64)];
    columns.extend(parameters.iter().map(|p| Column::new(&p.name, p.kind)));
    columns.extend([
        Column::new("seed", Kind::U64),
        Column::new("bag", Kind::Str),
        Column::new("status", Kind::Str),
        Column::new("error", Kind::Str),
        Column::new("wall_time_s", Kind::F64),
        Column::new("wedging_events", Kind::I64),
        Column::new("faults", Kind::Str),
        Column::new("scenario", Kind::Str),
        Column::new("sweep_sha256", Kind::Str),
        Column::new("sweep_cases", Kind::I64),
    ]);
    let p = parameters.len();
    for r in rows {
        columns[0].push(Some(Cell::I64(r.case as i64)));
        for (c, v) in columns[1..=p].iter_mut().zip(&r.values) {
            let kind = c.kind;
            c.push(parse_cell(v, kind));
        }
        let tail = &mut columns[p + 1..];
        tail[0].push(Some(Cell::U64(r.seed)));
        tail[1].push((!r.bag.is_empty()).then(|| Cell::Str(r.bag.clone())));
        tail[2].push(Some(Cell::Str(r.status.as_str().into())));
        tail[3].push(Some(Cell::Str(r.error.clone())));
        tail[4].push(Some(Cell::F64(r.wall_time_s)));
        tail[5].push(r.wedging_events.map(|e| Cell::I64(e as i64)));
        tail[6].push((!r.faults.is_empty()).then(|| Cell::Str(r.faults.clone())));
        tail[7].push((!r.scenario.is_empty()).then(|| Cell::Str(r.scenario.clone())));
        tail[8].push(Some(Cell::Str(r.sweep_sha256.clone())));
        tail[9].push(Some(Cell::I64(r.sweep_cases as i64)));
    }
    let pq_path = dir.join(format!("{stem}.parquet"));
    let meta = vec![(
        "gearbox_sim.sweep_sha256".to_string(),
        rows.first().map(|r| r.sweep_sha256.clone()).unwrap_or_default(),
    )];
    write_table(&pq_path, columns, meta)?;
    Ok((csv_path, pq_path))
}

/// A value as written back into its column type (`None`: empty or not of that type).
fn parse_cell(text: &str, kind: Kind) -> Option<Cell> {
    if text.is_empty() {
        return None;
    }
    match kind {
        Kind::F64 => text.parse().ok().map(Cell::F64),
        Kind::I64 => text.parse().ok().map(Cell::I64),
        Kind::U64 => text.parse().ok().map(Cell::U64),
        Kind::Bool => text.parse().ok().map(Cell::Bool),
        Kind::Str => Some(Cell::Str(text.into())),
    }
}

/// The narrowest column type that holds every one of `texts`.
fn infer_kind<'a>(texts: impl Iterator<Item = &'a str> + Clone) -> Kind {
    let all = |f: fn(&str) -> bool| texts.clone().filter(|t| !t.is_empty()).all(f);
    if all(|t| t.parse::<i64>().is_ok()) {
        Kind::I64
    } else if all(|t| t.parse::<f64>().is_ok()) {
        Kind::F64
    } else if all(|t| t.parse::<bool>().is_ok()) {
        Kind::Bool
    } else {
        Kind::Str
    }
}

/// A manifest read back: its parameter names and rows.
pub struct Manifest {
    pub path: PathBuf,
    pub parameters: Vec<String>,
    pub rows: Vec<Row>,
}

/// Reads a manifest CSV written by [`write_manifest`].
pub fn read_manifest(path: &Path) -> Result<Manifest, SweepError> {
    let bad = |message: String| SweepError::Csv {
        path: path.into(),
        message,
    };
    let mut r = csv::Reader::from_path(path).map_err(|e| match e.into_kind() {
        csv::ErrorKind::Io(source) => SweepError::Read {
            path: path.into(),
            source,
        },
        other => bad(format!("{other:?}")),
    })?;
    let header: Vec<String> = r
        .headers()
        .map_err(|e| bad(e.to_string()))?
        .iter()
        .map(String::from)
        .collect();
    let p = header
        .len()
        .checked_sub(1 + TAIL.len())
        .filter(|_| header.first().map(String::as_str) == Some(LEAD));
    let Some(p) = p.filter(|&p| header[1 + p..] == TAIL) else {
        return Err(bad(format!(
            "not a sweep manifest: columns must be `{LEAD}`, the parameters, then {}",
            TAIL.join(", ")
        )));
    };
    let mut rows = Vec::new();
    for (line, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| bad(e.to_string()))?;
        let field = |i: usize| rec.get(i).unwrap_or_default();
        let num = |i: usize| -> Result<u64, SweepError> {
            field(i).parse().map_err(|_| {
                bad(format!(
                    "row {}: {} = `{}` is not a number",
                    line + 1,
                    header[i],
                    field(i)
                ))
            })
        };
        let t = 1 + p;
        rows.push(Row {
            case: num(0)? as usize,
            values: (1..=p).map(|i| field(i).to_string()).collect(),
            seed: num(t)?,
            bag: field(t + 1).into(),
            status: match field(t + 2) {
                "ok" => Status::Ok,
                "failed" => Status::Failed,
                s => return Err(bad(format!("row {}: status `{s}` is neither ok nor failed", line + 1))),
            },
            error: field(t + 3).into(),
            wall_time_s: field(t + 4).parse().unwrap_or(f64::NAN),
            wedging_events: field(t + 5).parse().ok(),
            faults: field(t + 6).into(),
            scenario: field(t + 7).into(),
            sweep_sha256: field(t + 8).into(),
            sweep_cases: num(t + 9)? as usize,
        });
    }
    Ok(Manifest {
        path: path.into(),
        parameters: header[1..=p].to_vec(),
        rows,
    })
}

/// What [`merge`] wrote.
#[derive(Debug)]
pub struct MergeReport {
    pub csv: PathBuf,
    pub parquet: PathBuf,
    pub cases: usize,
    pub failed: usize,
    pub inputs: usize,
}

/// The manifests to merge: CSV files as given, and from each directory its
/// shard manifests (`manifest.shard-*-of-*.csv`).
pub fn merge_inputs(args: &[PathBuf]) -> Result<Vec<PathBuf>, SweepError> {
    let mut out = Vec::new();
    for a in args {
        if !a.is_dir() {
            out.push(a.clone());
            continue;
        }
        let rd = std::fs::read_dir(a).map_err(|source| SweepError::Read {
            path: a.clone(),
            source,
        })?;
        let mut found: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                let name = p.file_name().unwrap_or_default().to_string_lossy();
                name.starts_with("manifest.shard-") && name.ends_with(".csv")
            })
            .collect();
        if found.is_empty() {
            return Err(SweepError::Merge(format!(
                "{}: no shard manifests (manifest.shard-*-of-*.csv)",
                a.display()
            )));
        }
        found.sort();
        out.extend(found);
    }
    Ok(out)
}

/// Merges shard manifests into `<out>/manifest.csv` and `.parquet`. They
/// must come from the same sweep (file hash and case count) and together
/// hold every case exactly once. Bag paths are rewritten relative to `out`
/// (absolute where a bag is not under it).
pub fn merge(inputs: &[PathBuf], out: &Path) -> Result<MergeReport, SweepError> {
    if inputs.is_empty() {
        return Err(SweepError::Merge("no manifests to merge".into()));
    }
    std::fs::create_dir_all(out).map_err(|source| SweepError::Write {
        path: out.into(),
        source,
    })?;
    let canon = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let out_abs = canon(out);
    let manifests = inputs.iter().map(|p| read_manifest(p)).collect::<Result<Vec<_>, _>>()?;
    let first = &manifests[0];
    let (sha, total) = match first.rows.first() {
        Some(r) => (r.sweep_sha256.clone(), r.sweep_cases),
        None => (String::new(), 0),
    };
    let mut by_case: BTreeMap<usize, (Row, &Path)> = BTreeMap::new();
    for m in &manifests {
        if m.parameters != first.parameters {
            return Err(SweepError::Merge(format!(
                "{} sweeps {:?}, {} sweeps {:?}: not the same sweep",
                first.path.display(),
                first.parameters,
                m.path.display(),
                m.parameters
            )));
        }
        let dir = canon(m.path.parent().unwrap_or(Path::new(".")));
        for r in &m.rows {
            if r.sweep_sha256 != sha || r.sweep_cases != total {
                return Err(SweepError::Merge(format!(
                    "{} case {} is from another sweep (sha256 {}, {} cases) than {} (sha256 {sha}, {total} cases)",
                    m.path.display(),
                    r.case,
                    r.sweep_sha256,
                    r.sweep_cases,
                    first.path.display()
                )));
            }
            if let Some((_, other)) = by_case.get(&r.case) {
                return Err(SweepError::Merge(format!(
                    "case {} is in both {} and {}",
                    r.case,
                    other.display(),
                    m.path.display()
                )));
            }
            let mut row = r.clone();
            if !row.bag.is_empty() {
                let abs = dir.join(&row.bag);
                row.bag = abs
                    .strip_prefix(&out_abs)
                    .map(Path::to_path_buf)
                    .unwrap_or(abs)
                    .display()
                    .to_string();
            }
            by_case.insert(r.case, (row, m.path.as_path()));
        }
    }
    let missing: Vec<usize> = (0..total).filter(|c| !by_case.contains_key(c)).collect();
    if !missing.is_empty() || by_case.keys().any(|&c| c >= total) {
        let shown: Vec<String> = missing.iter().take(10).map(|c| c.to_string()).collect();
        return Err(SweepError::Merge(format!(
            "{} of {total} cases missing (cases {}{}); rerun their shard (it resumes), then merge again",
            missing.len(),
            shown.join(", "),
            if missing.len() > 10 { ", ..." } else { "" }
        )));
    }
    let rows: Vec<Row> = by_case.into_values().map(|(r, _)| r).collect();
    let parameters: Vec<Parameter> = first
        .parameters
        .iter()
        .enumerate()
        .map(|(i, name)| Parameter {
            name: name.clone(),
            kind: infer_kind(rows.iter().map(|r| r.values[i].as_str())),
        })
        .collect();
    let (csv, parquet) = write_manifest(out, "manifest", &parameters, &rows)?;
    Ok(MergeReport {
        csv,
        parquet,
        cases: rows.len(),
        failed: rows.iter().filter(|r| r.status == Status::Failed).count(),
        inputs: manifests.len(),
    })
}

/// The row of a case that did not run to the end.
pub fn failed_row(plan: &Plan, case: usize, error: String, wall_time_s: f64) -> Row {
    let c = &plan.cases[case];
    Row {
        case,
        values: c.values.iter().map(super::plan::yaml_text).collect(),
        seed: c.seed,
        bag: String::new(),
        status: Status::Failed,
        error,
        wall_time_s,
        wedging_events: None,
        faults: String::new(),
        scenario: plan.scenario_name.clone().unwrap_or_default(),
        sweep_sha256: plan.sha256.clone(),
        sweep_cases: plan.cases.len(),
    }
}
