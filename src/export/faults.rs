//! The fault ground truth of the recorded `faults` topic: the `faults`
//! table (one row per fault per message, so a scenario's onsets and growth
//! show as they were applied) and the per-tick label columns of `ticks`.

use super::{f, DecodeFailed, ExportError, Sink, Table};
use crate::columnar::{Cell, Kind};
use crate::record::decode_cdr;
use crate::ros::faults::{FaultMsg, FaultState};
use crate::ros::wire::Message;

/// A fault counts as started when its onset is this close to the tick (s):
/// stamps are rounded to the ns.
const ONSET_EPS_SECS: f64 = 1e-9;

/// Columns of `faults.parquet`, in order.
const COLUMNS: [(&str, Kind); 16] = [
    ("time_s", Kind::F64),
    ("name", Kind::Str),
    ("kind", Kind::Str),
    ("gear", Kind::Str),
    ("mesh", Kind::Str),
    ("planet", Kind::I64),
    ("tooth", Kind::I64),
    ("severity", Kind::F64),
    ("onset_s", Kind::F64),
    ("active", Kind::Bool),
    ("depth_m", Kind::F64),
    ("length_fraction", Kind::F64),
    ("clearance_m", Kind::F64),
    ("tangential_m", Kind::F64),
    ("radial_m", Kind::F64),
    ("gap_m", Kind::F64),
];

/// `gearbox_msgs/FaultState`, every message: the fault set from its time on.
#[derive(Default)]
pub(super) struct FaultsTable {
    seen: bool,
}

impl Table for FaultsTable {
    fn name(&self) -> &'static str {
        "faults"
    }

    fn takes(&self, _topic: &str, ty: &str) -> bool {
        ty == FaultState::TYPE_NAME
    }

    fn message(&mut self, out: &mut Sink, _ty: &str, _time_ns: u64, data: &[u8]) -> Result<(), DecodeFailed> {
        let m: FaultState = decode_cdr(data)?;
        self.seen = true;
        let t = m.header.stamp.as_nanos() as f64 * 1e-9;
        for x in &m.faults {
            let s = |v: &str| Some(Cell::Str(v.into()));
            let cells = [
                Some(Cell::F64(t)),
                s(&x.name),
                s(&x.kind),
                s(&x.gear),
                s(&x.mesh),
                Some(Cell::I64(x.planet as i64)),
                Some(Cell::I64(x.tooth as i64)),
                Some(Cell::F64(x.severity)),
                Some(Cell::F64(x.onset_s)),
                Some(Cell::Bool(x.onset_s <= t + ONSET_EPS_SECS)),
                Some(Cell::F64(x.depth_m)),
                Some(Cell::F64(x.length_fraction)),
                Some(Cell::F64(x.clearance_m)),
                Some(Cell::F64(x.tangential_m)),
                Some(Cell::F64(x.radial_m)),
                Some(Cell::F64(x.gap_m)),
            ];
            let row: Vec<_> = COLUMNS
                .iter()
                .zip(cells)
                .map(|((n, k), c)| (n.to_string(), *k, c))
                .collect();
            out.row(&row);
        }
        Ok(())
    }

    fn end(&mut self, out: &mut Sink) -> Result<(), ExportError> {
        // A healthy run (no faults) still gets its (empty) table.
        if self.seen {
            out.ensure(&COLUMNS);
        }
        Ok(())
    }
}

/// The fault set in force over time, from every `faults` message of the
/// bag (read before the tables, so the labels do not depend on where in
/// the files the messages are).
#[derive(Debug, Default, Clone)]
pub struct FaultTimeline {
    /// (stamp in ns, faults), in stamp order; equal stamps in recording order.
    states: Vec<(u64, Vec<FaultMsg>)>,
    /// Every fault name, in order of first appearance: one label column each.
    names: Vec<String>,
    cursor: usize,
}

impl FaultTimeline {
    /// Adds one `faults` message (a CDR payload).
    pub(super) fn push(&mut self, data: &[u8]) -> Result<(), cdr_encoding::Error> {
        let m: FaultState = decode_cdr(data)?;
        for x in &m.faults {
            if !self.names.contains(&x.name) {
                self.names.push(x.name.clone());
            }
        }
        let ns = m.header.stamp.as_nanos().max(0) as u64;
        let at = self.states.partition_point(|(t, _)| *t <= ns);
        self.states.insert(at, (ns, m.faults));
        Ok(())
    }

    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The label columns of the tick at `stamp_ns` (call in stamp order):
    /// `faults.active_n` (faults past their onset), `faults.max_severity`
    /// and `fault.<name>.severity` (0 before its onset or when absent).
    /// The tick at `t` ends the interval `(t - tick, t]`: a change stamped
    /// `t` (taking effect from `t` on) labels the ticks after it.
    pub(super) fn labels(&mut self, stamp_ns: u64, row: &mut Vec<(String, Kind, Option<Cell>)>) {
        if self.states.is_empty() {
            return;
        }
        while self.cursor + 1 < self.states.len() && self.states[self.cursor + 1].0 < stamp_ns {
            self.cursor += 1;
        }
        if self.states[self.cursor].0 >= stamp_ns && stamp_ns > 0 {
            // Before the first faults message: not known (null), not healthy.
            row.push(("faults.active_n".into(), Kind::I64, None));
            row.push(("faults.max_severity".into(), Kind::F64, None));
            for n in &self.names {
                row.push((format!("fault.{n}.severity"), Kind::F64, None));
            }
            return;
        }
        let t = stamp_ns as f64 * 1e-9;
        let faults = &self.states[self.cursor].1;
        let severity = |x: &FaultMsg| (x.onset_s <= t + ONSET_EPS_SECS).then_some(x.severity);
        let active: Vec<f64> = faults.iter().filter_map(severity).collect();
        row.push((
            "faults.active_n".into(),
            Kind::I64,
            Some(Cell::I64(active.len() as i64)),
        ));
        row.push(f(
            "faults.max_severity".into(),
            active.iter().fold(0.0f64, |m, s| m.max(*s)),
        ));
        for n in &self.names {
            let s = faults.iter().find(|x| &x.name == n).and_then(severity);
            row.push(f(format!("fault.{n}.severity"), s.unwrap_or(0.0)));
        }
    }
}
