//! The ground truth in Rerun: the faults (`gearbox_msgs/FaultState`, the
//! latched faults topic) as a document of the faults in force, an event per
//! change and a severity series per fault; the tooth contacts
//! (`gearbox_msgs/ToothContacts`) as tooth-index series per mesh, a
//! "faulted tooth in contact" series, and labels and markers on the
//! schematic.
//!
//! A fault message lists pending faults too (onset after its stamp); each
//! onset is shown at its own time, without waiting for another message.

use super::{paths, Group, Sparse, TelemetryLogger};
use crate::ros::faults::{FaultMsg, FaultState, MeshTeethMsg, ToothContactsMsg};
use crate::schematic::teeth::{tooth_angle_rad, NewestPair, ToothGear};
use crate::viz::VizError;
use rerun::{Rgba32, TextLogLevel};

/// Faulted teeth and contacts with them: magenta, a colour nothing else uses.
pub(super) const FAULT_COLOR: Rgba32 = Rgba32::from_rgb(255, 0, 255);

/// Ground-truth state of a [`TelemetryLogger`].
#[derive(Default)]
pub(super) struct TruthLog {
    /// The faults of the last message, and its stamp (ns).
    faults: Vec<FaultMsg>,
    stamp_ns: i64,
    /// Onsets (ns) of its pending faults not shown yet, ascending.
    onsets: Vec<i64>,
    /// Fault names with a severity series so far, in first-seen order, and
    /// those whose series is not named yet (name, kind).
    named: Vec<String>,
    new_series: Vec<(String, String)>,
    docs: Sparse,
    events: Sparse,
    severity_times: Vec<i64>,
    severity_revs: Vec<i64>,
    /// Per fault in `named`: (time index, value).
    severity: Vec<Vec<(usize, f64)>>,
    /// Per mesh: the pairs in contact at the last message.
    contacts: Vec<MeshTeethMsg>,
    contact_series: Option<Group>,
    /// Schematic points, per frame: tooth labels at every mesh, and the faulted teeth.
    pub(super) label_counts: Vec<usize>,
    pub(super) label_points: Vec<[f32; 2]>,
    pub(super) label_text: Vec<String>,
    pub(super) label_colors: Vec<Rgba32>,
    pub(super) label_radii: Vec<f32>,
    pub(super) faulted_counts: Vec<usize>,
    pub(super) faulted_points: Vec<[f32; 2]>,
    pub(super) faulted_text: Vec<String>,
}

fn is_tooth_fault(f: &FaultMsg) -> bool {
    f.kind == "crack" || f.kind == "spall"
}

fn ns(secs: f64) -> i64 {
    (secs * 1e9).round() as i64
}

/// Where the fault is, in words (0-based indices as in the message; the
/// views name planets 1-based, `planet_1` for planet 0).
fn location(f: &FaultMsg) -> String {
    let planet = |j: u32| format!("planet {j} (planet_{})", j + 1);
    match f.kind.as_str() {
        "crack" | "spall" if f.gear == "planet" => format!("{} tooth {}", planet(f.planet), f.tooth),
        "crack" | "spall" => format!("{} tooth {}", f.gear, f.tooth),
        "planet_bearing_wear" | "pin_error" => format!("{} bearing/pin", planet(f.planet)),
        "radial_gap" => format!("{} mesh of {}", f.mesh, planet(f.planet)),
        "carrier_ring_clearance" => "carrier-ring bearing".into(),
        _ => String::new(),
    }
}

/// The size fields the kind uses, with units.
fn size(f: &FaultMsg) -> String {
    match f.kind.as_str() {
        "spall" => format!(
            "depth {:.1} um, length {:.0}% of contact",
            f.depth_m * 1e6,
            f.length_fraction * 100.0
        ),
        "planet_bearing_wear" | "carrier_ring_clearance" => format!("clearance {:.3} mm", f.clearance_m * 1e3),
        "pin_error" => format!(
            "tangential {:.1} um, radial {:.1} um",
            f.tangential_m * 1e6,
            f.radial_m * 1e6
        ),
        "radial_gap" => format!("gap {:.1} um", f.gap_m * 1e6),
        _ => String::new(),
    }
}

fn describe(f: &FaultMsg) -> String {
    let extra = size(f);
    format!(
        "{}: {} at {}, severity {:.3}, onset {:.3} s{}{}",
        f.name,
        f.kind,
        location(f),
        f.severity,
        f.onset_s,
        if extra.is_empty() { "" } else { ", " },
        extra
    )
}

/// The document of the faults as of `t_ns`: those in force, then those pending.
fn document(faults: &[FaultMsg], t_ns: i64, stamp_ns: i64) -> String {
    let mut s = format!(
        "# Faults (ground truth) at {:.3} s\n\nFrom the faults topic (`gearbox_msgs/FaultState`) of {:.3} s. \
         Severity: fraction of mesh stiffness lost while the tooth is in contact (crack, spall), \
         else the label a detector is scored against. On the schematic, magenta marks the damaged \
         tooth and a mesh where it is in contact.\n\n",
        t_ns as f64 * 1e-9,
        stamp_ns as f64 * 1e-9
    );
    if faults.is_empty() {
        s.push_str("**No faults**: a healthy gearbox.\n");
        return s;
    }
    s.push_str("| status | name | kind | location | severity | onset (s) | size |\n|---|---|---|---|---|---|---|\n");
    let mut rows: Vec<&FaultMsg> = faults.iter().collect();
    rows.sort_by_key(|f| ns(f.onset_s) > t_ns);
    for f in rows {
        let active = ns(f.onset_s) <= t_ns;
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.3} | {:.3} | {} |\n",
            if active { "**ACTIVE**" } else { "pending" },
            f.name,
            f.kind,
            location(f),
            f.severity,
            f.onset_s,
            size(f)
        ));
    }
    s
}

impl TelemetryLogger {
    /// Logs a faults message: what changed, as events, and the faults in
    /// force from its stamp on.
    pub fn log_faults(&mut self, m: &FaultState) -> Result<(), VizError> {
        let t = m.header.stamp.as_nanos();
        // Onsets announced by the previous message that came before this one.
        self.show_onsets_before(t);
        let rev = self.rev(t);
        let old = std::mem::take(&mut self.truth.faults);
        for f in &m.faults {
            match old.iter().find(|o| o.name == f.name) {
                None => self
                    .truth
                    .events
                    .push(t, rev, format!("fault added: {}", describe(f)), TextLogLevel::WARN),
                Some(o) if o != f => {
                    let what = if o.kind == f.kind && o.severity != f.severity {
                        format!("severity {:.3} -> {:.3}", o.severity, f.severity)
                    } else {
                        "changed".to_string()
                    };
                    self.truth.events.push(
                        t,
                        rev,
                        format!("fault {} {what}: {}", f.name, describe(f)),
                        TextLogLevel::INFO,
                    )
                }
                _ => {}
            }
        }
        for o in old.iter().filter(|o| !m.faults.iter().any(|f| f.name == o.name)) {
            self.truth
                .events
                .push(t, rev, format!("fault cleared: {}", o.name), TextLogLevel::INFO);
        }
        self.truth.faults = m.faults.clone();
        self.truth.stamp_ns = t;
        self.truth.onsets = m.faults.iter().map(|f| ns(f.onset_s)).filter(|&o| o > t).collect();
        self.truth.onsets.sort_unstable();
        self.truth.onsets.dedup();
        self.counts.fault_messages += 1;
        self.fault_snapshot(t, t);
        Ok(())
    }

    /// Shows the onsets due before `t_ns` (from the last faults message).
    pub(super) fn show_onsets_before(&mut self, t_ns: i64) {
        while let Some(&o) = self.truth.onsets.first() {
            if o >= t_ns {
                break;
            }
            self.truth.onsets.remove(0);
            let rev = self.rev(o);
            let started: Vec<String> = self
                .truth
                .faults
                .iter()
                .filter(|f| ns(f.onset_s) == o)
                .map(describe)
                .collect();
            for d in started {
                self.truth
                    .events
                    .push(o, rev, format!("fault onset: {d}"), TextLogLevel::WARN);
            }
            let stamp = self.truth.stamp_ns;
            self.fault_snapshot(o, stamp);
        }
    }

    /// The document and severities as of `t_ns`.
    fn fault_snapshot(&mut self, t_ns: i64, stamp_ns: i64) {
        let rev = self.rev(t_ns);
        let doc = document(&self.truth.faults, t_ns, stamp_ns);
        self.truth.docs.push(t_ns, rev, doc, "");
        for f in self.truth.faults.clone() {
            if !self.truth.named.contains(&f.name) {
                self.truth.new_series.push((f.name.clone(), f.kind.clone()));
                self.truth.named.push(f.name.clone());
                self.truth.severity.push(vec![]);
            }
        }
        let row = self.truth.severity_times.len();
        self.truth.severity_times.push(t_ns);
        self.truth.severity_revs.push(rev);
        for (k, name) in self.truth.named.iter().enumerate() {
            // 0 before its onset and once cleared: no fault.
            let v = self
                .truth
                .faults
                .iter()
                .find(|f| &f.name == name && ns(f.onset_s) <= t_ns)
                .map_or(0.0, |f| f.severity);
            self.truth.severity[k].push((row, v));
        }
    }

    /// Logs a tooth-contacts message (one tick's contacts at every mesh).
    pub fn log_tooth_contacts(&mut self, m: &ToothContactsMsg) -> Result<(), VizError> {
        let t = m.header.stamp.as_nanos();
        self.show_onsets_before(t + 1);
        let n = self.planets;
        if self.truth.contact_series.is_none() {
            let mut ps = vec![];
            for j in 1..=n {
                for gear in ["sun", "ring"] {
                    for (leaf, what) in [
                        (format!("{gear}_tooth"), format!("{gear} tooth")),
                        ("planet_tooth".to_string(), "planet tooth".to_string()),
                        ("faulted".to_string(), "faulted tooth in contact (severity)".to_string()),
                    ] {
                        let p = paths::tooth_contact(j, gear, &leaf);
                        self.series_static(&p, &format!("planet_{j} {gear} mesh: {what}"), false)?;
                        ps.push(p);
                    }
                }
            }
            self.truth.contact_series = Some(Group::new(ps));
        }
        self.truth.contacts.clone_from(&m.meshes);
        let rev = self.rev(t);
        let mut vals = Vec::with_capacity(6 * n);
        for k in 0..2 * n {
            let Some(c) = self.truth.contacts.get(k) else {
                vals.extend([f64::NAN; 3]);
                continue;
            };
            // The newest pair: a staircase, one step per mesh cycle.
            let last = |v: &[u32]| v.last().map_or(f64::NAN, |&x| x as f64);
            vals.extend([
                last(&c.gear_tooth),
                last(&c.planet_tooth),
                self.faulted_contact(k, c, t).unwrap_or(0.0),
            ]);
        }
        self.truth
            .contact_series
            .as_mut()
            .expect("set above")
            .push(t, rev, vals);
        self.counts.tooth_contact_ticks += 1;
        Ok(())
    }

    /// The largest severity of the tooth faults in force at `t_ns` whose
    /// tooth is in contact at mesh `k` (`None`: none).
    fn faulted_contact(&self, k: usize, c: &MeshTeethMsg, t_ns: i64) -> Option<f64> {
        let (j, ring) = ((k / 2) as u32, k % 2 == 1);
        self.truth
            .faults
            .iter()
            .filter(|f| is_tooth_fault(f) && ns(f.onset_s) <= t_ns)
            .filter(|f| match f.gear.as_str() {
                "sun" => !ring && c.gear_tooth.contains(&f.tooth),
                "ring" => ring && c.gear_tooth.contains(&f.tooth),
                "planet" => f.planet == j && c.planet_tooth.contains(&f.tooth),
                _ => false,
            })
            .map(|f| f.severity)
            .reduce(f64::max)
    }

    /// Adds the tooth labels and faulted-tooth markers of the schematic frame
    /// at `t_ns`; `sun`, `ring`, `centres`: the frame's gear centres (mm).
    pub(super) fn truth_frame(
        &mut self,
        t_ns: i64,
        contact_mm: &[[f32; 2]],
        sun: [f32; 2],
        ring: [f32; 2],
        centres: &[[f32; 2]],
    ) {
        let n = self.planets;
        let mut labels = 0;
        for k in 0..2 * n {
            let (Some(c), Some(&p), Some(&o)) = (self.truth.contacts.get(k), contact_mm.get(k), centres.get(k / 2))
            else {
                continue;
            };
            // Just off the pitch point, away from the planet centre: the
            // contact-state label sits on the point itself.
            let p = [p[0] + 0.25 * (p[0] - o[0]), p[1] + 0.25 * (p[1] - o[1])];
            let gear = if k % 2 == 0 { "S" } else { "R" };
            let pairs: Vec<String> = c
                .gear_tooth
                .iter()
                .zip(&c.planet_tooth)
                .map(|(g, q)| format!("{gear}{g}:P{q}"))
                .collect();
            let faulted = self.faulted_contact(k, c, t_ns).is_some();
            let tr = &mut self.truth;
            tr.label_points.push(p);
            tr.label_text.push(pairs.join(" "));
            tr.label_colors.push(if faulted {
                FAULT_COLOR
            } else {
                Rgba32::from_rgb(200, 200, 200)
            });
            tr.label_radii.push(if faulted { 9.0 } else { 1.0 });
            labels += 1;
        }
        self.truth.label_counts.push(labels);
        // The damaged teeth, on their pitch circles.
        let newest: Vec<Option<NewestPair>> = (0..2 * n)
            .map(|k| {
                self.truth.contacts.get(k).and_then(|c| {
                    Some(NewestPair {
                        gear_tooth: *c.gear_tooth.last()?,
                        planet_tooth: *c.planet_tooth.last()?,
                    })
                })
            })
            .collect();
        let g = &self.layout.geometry;
        let tr = &mut self.truth;
        let mut count = 0;
        for f in tr.faults.iter().filter(|f| is_tooth_fault(f)) {
            let (gear, centre, r_m) = match f.gear.as_str() {
                "sun" => (ToothGear::Sun, sun, g.sun_pitch_radius_m),
                "ring" => (ToothGear::Ring, ring, g.ring_pitch_radius_m),
                "planet" if (f.planet as usize) < n => (
                    ToothGear::Planet(f.planet as usize),
                    centres[f.planet as usize],
                    g.planet_pitch_radius_m,
                ),
                _ => continue,
            };
            let Some(a) = tooth_angle_rad(g, gear, f.tooth, &newest) else {
                continue;
            };
            let r = (r_m * 1e3) as f32;
            let (sa, ca) = (a as f32).sin_cos();
            tr.faulted_points.push([centre[0] + r * ca, centre[1] + r * sa]);
            let pending = ns(f.onset_s) > t_ns;
            tr.faulted_text.push(format!(
                "{} {} tooth {}{}",
                f.kind,
                if f.gear == "planet" {
                    format!("planet_{}", f.planet + 1)
                } else {
                    f.gear.clone()
                },
                f.tooth,
                if pending { " (pending)" } else { "" }
            ));
            count += 1;
        }
        tr.faulted_counts.push(count);
    }

    /// Sends the buffered ground truth; `frame_cols`: the schematic frames'
    /// time columns, when there are frames.
    pub(super) fn flush_truth(&mut self, frame_cols: Option<&[rerun::TimeColumn; 2]>) -> Result<(), VizError> {
        use rerun::{Points2D, TextDocument, TextLog};
        for (name, kind) in std::mem::take(&mut self.truth.new_series) {
            self.series_static(
                &paths::fault_severity(&name),
                &format!("{name} severity ({kind})"),
                false,
            )?;
        }
        let rec = &self.rec;
        if let Some(g) = self.truth.contact_series.as_mut() {
            g.flush(rec)?;
        }
        let tr = &mut self.truth;
        if !tr.docs.times.is_empty() {
            let docs = tr.docs.times.len();
            let idx = super::time_columns(&mut tr.docs.times, &mut tr.docs.revs);
            tr.docs.level.clear();
            rec.send_columns(
                paths::FAULTS_ACTIVE,
                [idx.0, idx.1],
                TextDocument::update_fields()
                    .with_many_text(tr.docs.text.drain(..))
                    .with_many_media_type(std::iter::repeat_n(rerun::MediaType::markdown(), docs))
                    .columns_of_unit_batches()?,
            )?;
        }
        if !tr.events.times.is_empty() {
            let idx = super::time_columns(&mut tr.events.times, &mut tr.events.revs);
            rec.send_columns(
                paths::FAULTS_EVENTS,
                [idx.0, idx.1],
                TextLog::update_fields()
                    .with_many_text(tr.events.text.drain(..))
                    .with_many_level(tr.events.level.drain(..))
                    .columns_of_unit_batches()?,
            )?;
        }
        if !tr.severity_times.is_empty() {
            let times = std::mem::take(&mut tr.severity_times);
            let revs = std::mem::take(&mut tr.severity_revs);
            for (name, vals) in tr.named.iter().zip(&mut tr.severity) {
                // Faults first seen later have no value for the earlier rows.
                let (mut t, mut r): (Vec<i64>, Vec<i64>) = vals.iter().map(|&(i, _)| (times[i], revs[i])).unzip();
                let idx = super::time_columns(&mut t, &mut r);
                rec.send_columns(
                    paths::fault_severity(name).as_str(),
                    [idx.0, idx.1],
                    rerun::Scalars::new(vals.drain(..).map(|(_, v)| v)).columns_of_unit_batches()?,
                )?;
            }
        }
        if let Some(cols) = frame_cols {
            let rows = tr.label_counts.len();
            if rows > 0 {
                rec.send_columns(
                    paths::TOOTH_LABELS,
                    cols.clone(),
                    Points2D::update_fields()
                        .with_positions(tr.label_points.drain(..))
                        .with_labels(tr.label_text.drain(..))
                        .with_colors(tr.label_colors.drain(..))
                        .with_radii(tr.label_radii.drain(..))
                        .columns(std::mem::take(&mut tr.label_counts))?,
                )?;
                rec.send_columns(
                    paths::FAULTED_TEETH,
                    cols.clone(),
                    Points2D::update_fields()
                        .with_positions(tr.faulted_points.drain(..))
                        .with_labels(tr.faulted_text.drain(..))
                        .columns(std::mem::take(&mut tr.faulted_counts))?,
                )?;
            }
        }
        Ok(())
    }

    /// The static style of the faulted-teeth markers.
    pub(super) fn truth_static(&self) -> Result<(), VizError> {
        self.rec.log_static(
            paths::FAULTED_TEETH,
            &rerun::Points2D::update_fields()
                .with_colors([FAULT_COLOR])
                .with_radii([12.0])
                .with_show_labels(true),
        )?;
        Ok(())
    }
}
