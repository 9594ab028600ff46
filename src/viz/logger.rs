//! Telemetry to Rerun: [`TelemetryLogger`] turns the per-tick messages
//! (from a bag, or live from a [`Sample`]) into Rerun data.
//!
//! Data is buffered per entity and sent as columns (`send_columns`) every
//! `batch_rows` rows: row-by-row `log` calls cost far more per value, and
//! the replay must run well above real time.

mod sensors;
mod truth;

use super::paths::{self, CARRIER_MILLIREV, SIM_TIME};
use super::VizError;
pub use crate::ros::wire::TickParts;
use crate::ros::wire::{MeshStates, TickMessages, Vibration};
use crate::schematic::{self, DofIndex, Geometry, Schematic as Layout};
use crate::telemetry::Sample;
use rerun::{
    AnnotationContext, Arrows2D, LineStrips2D, Points2D, RecordingStream, Rgba32, Scalars, SeriesLines, StateChange,
    StateConfiguration, TextDocument, TextLog, TimeColumn, Transform3D,
};

pub use crate::schematic::STATE_NAMES;

const fn rgb([r, g, b]: [u8; 3]) -> Rgba32 {
    Rgba32::from_rgb(r, g, b)
}
/// Planet bearings: their outline and their load arrow.
const BEARING_COLOR: Rgba32 = rgb(schematic::BEARING_RGB);
const STATE_COLORS: [Rgba32; 4] = [
    rgb(schematic::STATE_RGB[0]),
    rgb(schematic::STATE_RGB[1]),
    rgb(schematic::STATE_RGB[2]),
    rgb(schematic::STATE_RGB[3]),
];

#[derive(Debug, Clone)]
pub struct LoggerOptions {
    /// Displacements are drawn this many times larger in the schematic.
    pub exaggeration: f64,
    /// Schematic frames at most this often (Hz of simulation time); 0 = every tick.
    pub schematic_rate_hz: f64,
    /// Rows buffered per entity before sending (lower for live viewing).
    pub batch_rows: usize,
    /// What the recording will hold, for the layout.
    pub layout: super::blueprint::LayoutHints,
}

impl Default for LoggerOptions {
    fn default() -> Self {
        LoggerOptions {
            exaggeration: schematic::DEFAULT_EXAGGERATION,
            schematic_rate_hz: 200.0,
            batch_rows: 4096,
            layout: Default::default(),
        }
    }
}

/// Scalar time series sharing one time index.
struct Group {
    times: Vec<i64>,
    revs: Vec<i64>,
    series: Vec<(String, Vec<f64>)>,
}

impl Group {
    fn new(paths: Vec<String>) -> Self {
        Group {
            times: vec![],
            revs: vec![],
            series: paths.into_iter().map(|p| (p, vec![])).collect(),
        }
    }
    fn push(&mut self, t_ns: i64, rev: i64, values: impl IntoIterator<Item = f64>) {
        self.times.push(t_ns);
        self.revs.push(rev);
        for ((_, v), x) in self.series.iter_mut().zip(values) {
            v.push(x);
        }
    }
    fn flush(&mut self, rec: &RecordingStream) -> Result<(), VizError> {
        if self.times.is_empty() {
            return Ok(());
        }
        let idx = time_columns(&mut self.times, &mut self.revs);
        for (path, v) in &mut self.series {
            // A series shorter than the index (arrays of another size) is skipped.
            if v.len() == idx.0.num_rows() {
                rec.send_columns(
                    path.as_str(),
                    [idx.0.clone(), idx.1.clone()],
                    Scalars::new(v.drain(..)).columns_of_unit_batches()?,
                )?;
            }
            v.clear();
        }
        Ok(())
    }
}

fn time_columns(times: &mut Vec<i64>, revs: &mut Vec<i64>) -> (TimeColumn, TimeColumn) {
    (
        TimeColumn::new_duration_nanos(SIM_TIME, times.drain(..)),
        TimeColumn::new_sequence(CARRIER_MILLIREV, revs.drain(..)),
    )
}

/// Time-varying schematic data, flattened per frame.
#[derive(Default)]
struct Schematic {
    times: Vec<i64>,
    revs: Vec<i64>,
    /// Per body (ring, sun, carrier, planets): translations (mm).
    translations: Vec<Vec<[f32; 3]>>,
    /// 4 per planet: sun drive, sun back, ring drive, ring back.
    arrow_origins: Vec<[f32; 2]>,
    arrow_vectors: Vec<[f32; 2]>,
    arrow_classes: Vec<u16>,
    /// 2 per planet: sun, ring pitch points.
    contact_points: Vec<[f32; 2]>,
    contact_classes: Vec<u16>,
    /// 1 per planet, in the planet's frame.
    bearing_vectors: Vec<Vec<[f32; 2]>>,
    gravity: Vec<[f32; 2]>,
}

/// State changes and events, sparse.
#[derive(Default)]
struct Sparse {
    times: Vec<i64>,
    revs: Vec<i64>,
    text: Vec<String>,
    level: Vec<&'static str>,
}

impl Sparse {
    fn push(&mut self, t: i64, rev: i64, text: String, level: &'static str) {
        self.times.push(t);
        self.revs.push(rev);
        self.text.push(text);
        self.level.push(level);
    }
}

/// Per mesh: last state and when the current wedging began.
#[derive(Clone, Copy, Default)]
struct MeshTrack {
    last: Option<u8>,
    wedged_since_ns: Option<i64>,
}

/// What was logged so far.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LoggedCounts {
    pub ticks: u64,
    pub schematic_frames: u64,
    pub wedging_onsets: u64,
    pub vibration_samples: u64,
    pub commands: u64,
    /// Accelerometer samples (each with every channel) and gaps in their
    /// sample index (dropped batches).
    pub accelerometer_samples: u64,
    pub accelerometer_gaps: u64,
    /// Carrier and sun pulses.
    pub tacho_pulses: u64,
    pub fault_messages: u64,
    pub tooth_contact_ticks: u64,
}

/// Logs telemetry into a [`RecordingStream`]; see the module docs.
pub struct TelemetryLogger {
    rec: RecordingStream,
    geo: Geometry,
    opts: LoggerOptions,
    planets: usize,
    tooth: Group,
    bearing: Group,
    mesh: Group,
    carrier: Group,
    vibration: Group,
    torque: Group,
    aero: Group,
    schematic: Schematic,
    /// The frame layout, shared with the ROS markers.
    layout: Layout,
    next_frame_ns: i64,
    states: Vec<Sparse>,
    events: Sparse,
    tracks: Vec<MeshTrack>,
    /// Coordinate indices in `GearboxState` (found by name once).
    dof_index: Option<DofIndex>,
    counts: LoggedCounts,
    live: Option<TickMessages>,
    sensors: sensors::SensorLog,
    truth: truth::TruthLog,
}

fn mesh_name(k: usize) -> String {
    let gear = if k.is_multiple_of(2) { "sun" } else { "ring" };
    format!("planet_{}.{gear}", k / 2 + 1)
}

impl TelemetryLogger {
    /// Logs the static parts (schematic outlines, legend, state colours,
    /// series names) for `planets` planets and sends the blueprint.
    pub fn new(rec: RecordingStream, geo: Geometry, planets: usize, opts: LoggerOptions) -> Result<Self, VizError> {
        let geo = geo.with_planets(planets);
        let mut paths_tooth = vec![];
        let mut paths_bearing = vec![];
        let mut paths_mesh = vec![];
        for j in 1..=planets {
            for gear in ["sun", "ring"] {
                paths_tooth.push(paths::tooth_force(j, gear, "drive"));
                paths_tooth.push(paths::tooth_force(j, gear, "back"));
            }
            for comp in ["radial", "tangential", "magnitude"] {
                paths_bearing.push(paths::planet_bearing(j, comp));
            }
        }
        paths_bearing.push(paths::CARRIER_RING_BEARING.into());
        paths_bearing.push(paths::SUN_RING_BEARING.into());
        for j in 1..=planets {
            paths_mesh.push(paths::load_sharing(j));
        }
        for j in 1..=planets {
            for gear in ["sun", "ring"] {
                paths_mesh.push(paths::radial_closure(j, gear));
            }
        }
        let me = TelemetryLogger {
            tooth: Group::new(paths_tooth),
            bearing: Group::new(paths_bearing),
            mesh: Group::new(paths_mesh),
            carrier: Group::new(vec![paths::CARRIER_ANGLE.into()]),
            vibration: Group::new(vec![paths::VIBRATION_X.into(), paths::VIBRATION_Y.into()]),
            torque: Group::new(vec![paths::CMD_TORQUE.into()]),
            aero: Group::new(vec![
                paths::CMD_AERO_FX.into(),
                paths::CMD_AERO_FY.into(),
                paths::CMD_AERO_TZ.into(),
            ]),
            schematic: Schematic {
                translations: vec![vec![]; planets + 3],
                bearing_vectors: vec![vec![]; planets],
                ..Default::default()
            },
            layout: Layout::new(geo.clone(), opts.exaggeration),
            next_frame_ns: i64::MIN,
            states: (0..2 * planets).map(|_| Sparse::default()).collect(),
            events: Sparse::default(),
            tracks: vec![MeshTrack::default(); 2 * planets],
            dof_index: None,
            counts: LoggedCounts::default(),
            live: None,
            sensors: Default::default(),
            truth: Default::default(),
            rec,
            geo,
            opts,
            planets,
        };
        me.log_static()?;
        super::blueprint::blueprint(planets, me.opts.exaggeration, me.opts.layout)
            .send(&me.rec, rerun::blueprint::BlueprintActivation::default())?;
        Ok(me)
    }

    pub fn planets(&self) -> usize {
        self.planets
    }
    pub fn counts(&self) -> &LoggedCounts {
        &self.counts
    }
    pub fn recording(&self) -> &RecordingStream {
        &self.rec
    }

    /// Force arrow scale: millimetres of arrow per newton (100 mm at the nominal mesh load).
    pub fn mm_per_newton(&self) -> f64 {
        100.0 / self.geo.nominal_mesh_load_n.max(1.0)
    }

    fn log_static(&self) -> Result<(), VizError> {
        let rec = &self.rec;
        let g = &self.geo;
        let mm = 1e3;
        rec.log_static(
            paths::SCHEMATIC,
            &AnnotationContext::new((0..4).map(|i| (i as u16, STATE_NAMES[i], STATE_COLORS[i]))),
        )?;
        let outline = |r_m: f64| LineStrips2D::new([circle(r_m * mm)]);
        let h = (1.25 * g.ring_pitch_radius_m * mm) as f32;
        rec.log_static(
            paths::FRAME,
            &LineStrips2D::new([vec![[-h, -h], [h, -h], [h, h], [-h, h], [-h, -h]]])
                .with_colors([Rgba32::from_unmultiplied_rgba(0, 0, 0, 0)]),
        )?;
        // No label on the ring: it would sit at the centre, on the sun's.
        rec.log_static(
            paths::RING,
            &outline(g.ring_pitch_radius_m)
                .with_colors([Rgba32::from_rgb(120, 120, 140)])
                .with_radii([2.0]),
        )?;
        rec.log_static(
            paths::SUN,
            &outline(g.sun_pitch_radius_m)
                .with_colors([Rgba32::from_rgb(220, 170, 40)])
                .with_radii([2.0])
                .with_labels(["sun"]),
        )?;
        // The carrier: arms from its centre to each planet pin.
        let arms: Vec<Vec<[f32; 2]>> = g
            .planet_angles_rad
            .iter()
            .map(|psi| {
                vec![
                    [0.0, 0.0],
                    [
                        (g.centre_distance_m * mm * psi.cos()) as f32,
                        (g.centre_distance_m * mm * psi.sin()) as f32,
                    ],
                ]
            })
            .collect();
        rec.log_static(
            paths::CARRIER,
            &LineStrips2D::new(arms)
                .with_colors([Rgba32::from_unmultiplied_rgba(200, 200, 200, 90)])
                .with_radii([6.0]),
        )?;
        for j in 1..=self.planets {
            rec.log_static(
                paths::planet(j),
                &outline(g.planet_pitch_radius_m)
                    .with_colors([planet_color(j)])
                    .with_radii([2.5])
                    .with_labels([format!("planet {j}")]),
            )?;
            rec.log_static(
                paths::planet_bearing_outline(j),
                &outline(0.3 * g.planet_pitch_radius_m)
                    .with_colors([BEARING_COLOR])
                    .with_radii([1.5]),
            )?;
            // The load arrow's style is static; its vector changes per frame.
            rec.log_static(
                paths::planet_bearing_load(j),
                &Arrows2D::update_fields().with_colors([BEARING_COLOR]).with_radii([2.0]),
            )?;
        }
        // Arrow labels are off: the state label sits once per mesh on its
        // contact point instead.
        rec.log_static(
            paths::MESH_FORCES,
            &Arrows2D::update_fields().with_show_labels(false).with_radii([1.5]),
        )?;
        rec.log_static(
            paths::GRAVITY,
            &Arrows2D::update_fields()
                .with_colors([Rgba32::from_rgb(235, 235, 235)])
                .with_labels(["gravity"])
                .with_radii([2.5]),
        )?;
        for k in 0..2 * self.planets {
            rec.log_static(
                paths::contact_state(k / 2 + 1, if k % 2 == 0 { "sun" } else { "ring" }),
                &StateConfiguration::new()
                    .with_values(STATE_NAMES)
                    .with_labels(STATE_NAMES)
                    .with_colors(STATE_COLORS),
            )?;
        }
        // Series names carry the units too: the legend is what a reader sees.
        let name = |p: &str| p.replace('/', " ");
        for group in [
            &self.tooth,
            &self.bearing,
            &self.mesh,
            &self.carrier,
            &self.vibration,
            &self.torque,
            &self.aero,
        ] {
            for (p, _) in &group.series {
                rec.log_static(
                    p.as_str(),
                    &SeriesLines::new().with_names([name(p)]).with_colors([series_color(p)]),
                )?;
            }
        }
        let source = match g.source {
            schematic::GeometrySource::Bag => "the bag's recorded configuration (gearbox_sim/config.json)",
            schematic::GeometrySource::Running => "the running configuration",
            schematic::GeometrySource::Default => "the embedded default configuration (the bag has none)",
        };
        let legend = format!(
            "# Schematic\n\nCarrier frame (rotates with the carrier), millimetres. Geometry from {source}.\n\n\
             - Ring, sun and planets: pitch circles at their positions, **displacements x{:.0}**. Each planet's colour is its colour in every plot.\n\
             - Purple circles: planet bearings; purple arrow: bearing load (radial, tangential) on the planet.\n\
             - Arrows at each mesh: drive and back tooth force on the planet, **{:.1} mm per kN** (100 mm = nominal mesh load {:.1} kN).\n\
             - Mesh colour = contact state: grey SEPARATED, green DRIVE, blue BACK, **red WEDGED**.\n\
             - White arrow at the centre: gravity direction (rotates in the carrier frame).\n             - Labels by each mesh: the tooth pairs in contact (`S3:P12` = sun tooth 3 with planet tooth 12, `R` ring; 0-based), from the tooth-contact ground truth.\n             - **Magenta**: a damaged tooth (crack, spall) on its pitch circle, placed to within a tooth pitch, and a mesh where it is in contact.\n\n\
             Timelines: `{SIM_TIME}` (message stamps), `{CARRIER_MILLIREV}` (1000 = one carrier revolution, {:.3} s).\n\
             Schematic frames at {}.\n",
            self.opts.exaggeration,
            self.mm_per_newton() * 1e3,
            g.nominal_mesh_load_n / 1e3,
            std::f64::consts::TAU / g.carrier_speed_rad_per_s,
            if self.opts.schematic_rate_hz > 0.0 { format!("{} Hz of simulation time", self.opts.schematic_rate_hz) } else { "every tick".into() },
        );
        rec.log_static(paths::LEGEND, &TextDocument::from_markdown(legend))?;
        self.truth_static()?;
        Ok(())
    }

    fn rev(&self, t_ns: i64) -> i64 {
        (self.geo.revolutions(t_ns as f64 * 1e-9) * 1000.0).round() as i64
    }

    /// Logs one live sample (the hook for `run --rerun`).
    pub fn log_sample(&mut self, s: &Sample) -> Result<(), VizError> {
        let mut m = self.live.take().unwrap_or_else(|| {
            let layout = crate::model::Layout::new(self.planets);
            TickMessages::new((0..layout.dim()).map(|i| layout.dof_name(i)).collect())
        });
        m.fill(s, crate::ros::wire::CARRIER_FRAME_ID);
        let r = self
            .log_tooth_contacts(&m.tooth_contacts)
            .and_then(|_| self.log_tick(TickParts::all(&m)));
        self.live = Some(m);
        r
    }

    /// Logs one tick's telemetry messages.
    pub fn log_tick(&mut self, p: TickParts<'_>) -> Result<(), VizError> {
        let Some(t) = p.stamp_ns() else { return Ok(()) };
        self.show_onsets_before(t + 1);
        let rev = self.rev(t);
        let n = self.planets;
        self.counts.ticks += 1;
        if let Some(m) = p.tooth_forces {
            let vals = (0..n).flat_map(|j| {
                [
                    m.sun_drive_force_n.get(j),
                    m.sun_back_force_n.get(j),
                    m.ring_drive_force_n.get(j),
                    m.ring_back_force_n.get(j),
                ]
            });
            self.tooth.push(t, rev, vals.map(|v| v.copied().unwrap_or(f64::NAN)));
        }
        if let Some(b) = p.bearing_loads {
            let vals = (0..n)
                .flat_map(|j| {
                    [
                        b.planet_radial_n.get(j),
                        b.planet_tangential_n.get(j),
                        b.planet_magnitude_n.get(j),
                    ]
                })
                .map(|v| v.copied().unwrap_or(f64::NAN));
            self.bearing
                .push(t, rev, vals.chain([b.carrier_ring_magnitude_n, b.sun_ring_magnitude_n]));
        }
        if let Some(m) = p.mesh_states {
            let ls = (0..n).map(|j| m.load_sharing.get(j).copied().unwrap_or(f64::NAN));
            let closure = (0..n)
                .flat_map(|j| [m.sun_radial_closure_m.get(j), m.ring_radial_closure_m.get(j)])
                .map(|v| v.map_or(f64::NAN, |x| x * 1e3));
            self.mesh.push(t, rev, ls.chain(closure));
            self.track_states(t, rev, m);
        }
        if let Some(s) = p.state {
            self.carrier
                .push(t, rev, [s.carrier_angle_rad.to_degrees().rem_euclid(360.0)]);
        }
        let every_ns = if self.opts.schematic_rate_hz > 0.0 {
            (1e9 / self.opts.schematic_rate_hz) as i64
        } else {
            0
        };
        if t >= self.next_frame_ns {
            self.schematic_frame(t, rev, &p);
            self.next_frame_ns = if every_ns > 0 {
                t - t.rem_euclid(every_ns) + every_ns
            } else {
                t + 1
            };
        }
        if self
            .tooth
            .times
            .len()
            .max(self.mesh.times.len())
            .max(self.bearing.times.len())
            >= self.opts.batch_rows
        {
            self.flush()?;
        }
        Ok(())
    }

    fn track_states(&mut self, t: i64, rev: i64, m: &MeshStates) {
        let n = self.planets;
        for k in 0..2 * n {
            let (j, ring) = (k / 2, k % 2 == 1);
            let Some(&s) = (if ring { m.ring_state.get(j) } else { m.sun_state.get(j) }) else {
                continue;
            };
            let tr = &mut self.tracks[k];
            if tr.last == Some(s) {
                continue;
            }
            tr.last = Some(s);
            let label = STATE_NAMES.get(s as usize).copied().unwrap_or("UNKNOWN");
            self.states[k].push(t, rev, label.to_string(), "");
            if s == MeshStates::WEDGED {
                tr.wedged_since_ns = Some(t);
                self.counts.wedging_onsets += 1;
                let closure = if ring {
                    m.ring_radial_closure_m.get(j)
                } else {
                    m.sun_radial_closure_m.get(j)
                }
                .copied()
                .unwrap_or(f64::NAN);
                let gap = if ring { m.ring_radial_gap_m } else { m.sun_radial_gap_m };
                self.events.push(
                    t,
                    rev,
                    format!(
                        "{}: wedging onset (radial closure {:.1} um, gap {:.1} um)",
                        mesh_name(k),
                        closure * 1e6,
                        gap * 1e6
                    ),
                    TextLogLevel::WARN,
                );
            } else if let Some(since) = tr.wedged_since_ns.take() {
                self.events.push(
                    t,
                    rev,
                    format!(
                        "{}: wedging end after {:.1} ms, now {label}",
                        mesh_name(k),
                        (t - since) as f64 * 1e-6
                    ),
                    TextLogLevel::INFO,
                );
            }
        }
    }

    fn schematic_frame(&mut self, t: i64, rev: i64, p: &TickParts<'_>) {
        let n = self.planets;
        let mm = 1e3;
        let s = &mut self.schematic;
        s.times.push(t);
        s.revs.push(rev);
        self.counts.schematic_frames += 1;
        if self.dof_index.as_ref().is_none_or(|d| d.planets.len() != n) {
            self.dof_index = Some(DofIndex::from_names(
                p.state.map(|s| s.names.as_slice()).unwrap_or(&[]),
                n,
            ));
        }
        let d = self.dof_index.as_ref().expect("set above");
        let scale = self.layout.geometry.metres_per_newton() * mm;
        let len = 0.5 * self.layout.geometry.sun_pitch_radius_m * mm;
        let f = self.layout.update(&p.frame_input(), d);
        let pt = |v: [f64; 2], k: f64| [(v[0] * k) as f32, (v[1] * k) as f32];
        for (k, v) in [f.ring_m, f.sun_m, f.carrier_m].into_iter().enumerate() {
            let [dx, dy] = pt(v, mm);
            s.translations[k].push([dx, dy, 0.0]);
        }
        for (j, pl) in f.planets.iter().enumerate() {
            let [cx, cy] = pt(pl.centre_m, mm);
            s.translations[3 + j].push([cx, cy, 0.0]);
            for a in &pl.arrows {
                s.arrow_origins.push(pt(a.origin_m, mm));
                s.arrow_vectors.push(pt(a.force_n, scale));
                s.arrow_classes.push(a.state.min(3) as u16);
            }
            s.contact_points.push(pt(pl.sun_contact_m, mm));
            s.contact_points.push(pt(pl.ring_contact_m, mm));
            s.contact_classes.push(pl.sun_state.min(3) as u16);
            s.contact_classes.push(pl.ring_state.min(3) as u16);
            // In the planet's own (translated, not rotated) frame.
            s.bearing_vectors[j].push(pt(pl.bearing_n, scale));
        }
        s.gravity.push(pt(f.gravity_dir, len));
        let contacts: Vec<[f32; 2]> = f
            .planets
            .iter()
            .flat_map(|pl| [pt(pl.sun_contact_m, mm), pt(pl.ring_contact_m, mm)])
            .collect();
        let centres: Vec<[f32; 2]> = f.planets.iter().map(|pl| pt(pl.centre_m, mm)).collect();
        let (sun, ring) = (pt(f.sun_m, mm), pt(f.ring_m, mm));
        self.truth_frame(t, &contacts, sun, ring, &centres);
    }

    /// Logs one vibration batch (samples at `header.stamp + i / sample_rate_hz`).
    pub fn log_vibration(&mut self, v: &Vibration) -> Result<(), VizError> {
        let t0 = v.header.stamp.as_nanos();
        let dt = if v.sample_rate_hz > 0.0 {
            1e9 / v.sample_rate_hz
        } else {
            0.0
        };
        for (i, (ax, ay)) in v.accel_x_m_per_s2.iter().zip(&v.accel_y_m_per_s2).enumerate() {
            let t = t0 + (i as f64 * dt).round() as i64;
            let rev = self.rev(t);
            self.vibration.push(t, rev, [*ax, *ay]);
            self.counts.vibration_samples += 1;
        }
        if self.vibration.times.len() >= 8 * self.opts.batch_rows {
            self.vibration.flush(&self.rec)?;
        }
        Ok(())
    }

    /// A carrier torque command (N m) received at `t_ns`.
    pub fn log_torque_command(&mut self, t_ns: i64, torque_n_m: f64) -> Result<(), VizError> {
        let rev = self.rev(t_ns);
        self.torque.push(t_ns, rev, [torque_n_m]);
        self.counts.commands += 1;
        Ok(())
    }

    /// An aerodynamic load command received at `t_ns`.
    pub fn log_aero_command(&mut self, t_ns: i64, w: &crate::ros::wire::Wrench) -> Result<(), VizError> {
        let rev = self.rev(t_ns);
        self.aero.push(t_ns, rev, [w.force.x, w.force.y, w.torque.z]);
        self.counts.commands += 1;
        Ok(())
    }

    /// Sends everything buffered.
    pub fn flush(&mut self) -> Result<(), VizError> {
        let rec = &self.rec;
        for g in [
            &mut self.tooth,
            &mut self.bearing,
            &mut self.mesh,
            &mut self.carrier,
            &mut self.vibration,
            &mut self.torque,
            &mut self.aero,
        ] {
            g.flush(rec)?;
        }
        for g in self.sensors.groups() {
            g.flush(rec)?;
        }
        let n = self.planets;
        let s = &mut self.schematic;
        let rows = s.times.len();
        let mut frame_cols = None;
        if rows > 0 {
            let idx = time_columns(&mut s.times, &mut s.revs);
            let cols = || [idx.0.clone(), idx.1.clone()];
            let bodies = [paths::RING.to_string(), paths::SUN.into(), paths::CARRIER.into()]
                .into_iter()
                .chain((1..=n).map(paths::planet));
            for (path, tr) in bodies.zip(&mut s.translations) {
                rec.send_columns(
                    path,
                    cols(),
                    Transform3D::update_fields()
                        .with_many_translation(tr.drain(..))
                        .columns_of_unit_batches()?,
                )?;
            }
            let arrows = Arrows2D::update_fields()
                .with_origins(s.arrow_origins.drain(..))
                .with_vectors(s.arrow_vectors.drain(..))
                .with_class_ids(s.arrow_classes.drain(..));
            rec.send_columns(
                paths::MESH_FORCES,
                cols(),
                arrows.columns(std::iter::repeat_n(4 * n, rows))?,
            )?;
            let pts = Points2D::update_fields()
                .with_positions(s.contact_points.drain(..))
                .with_class_ids(s.contact_classes.drain(..));
            rec.send_columns(
                paths::MESH_CONTACTS,
                cols(),
                pts.columns(std::iter::repeat_n(2 * n, rows))?,
            )?;
            for (j, b) in s.bearing_vectors.iter_mut().enumerate() {
                rec.send_columns(
                    paths::planet_bearing_load(j + 1),
                    cols(),
                    Arrows2D::update_fields()
                        .with_vectors(b.drain(..))
                        .columns_of_unit_batches()?,
                )?;
            }
            rec.send_columns(
                paths::GRAVITY,
                cols(),
                Arrows2D::update_fields()
                    .with_vectors(s.gravity.drain(..))
                    .columns_of_unit_batches()?,
            )?;
            frame_cols = Some([idx.0.clone(), idx.1.clone()]);
        }
        self.flush_truth(frame_cols.as_ref())?;
        let rec = &self.rec;
        for (k, st) in self.states.iter_mut().enumerate() {
            if st.times.is_empty() {
                continue;
            }
            let idx = time_columns(&mut st.times, &mut st.revs);
            st.level.clear();
            let path = paths::contact_state(k / 2 + 1, if k % 2 == 0 { "sun" } else { "ring" });
            rec.send_columns(
                path,
                [idx.0, idx.1],
                StateChange::update_fields()
                    .with_state(st.text.drain(..))
                    .columns_of_unit_batches()?,
            )?;
        }
        let e = &mut self.events;
        if !e.times.is_empty() {
            let idx = time_columns(&mut e.times, &mut e.revs);
            let log = TextLog::update_fields()
                .with_many_text(e.text.drain(..))
                .with_many_level(e.level.drain(..));
            rec.send_columns(paths::EVENTS, [idx.0, idx.1], log.columns_of_unit_batches()?)?;
        }
        Ok(())
    }

    /// Flushes and waits until the sink has everything.
    pub fn finish(mut self) -> Result<LoggedCounts, VizError> {
        self.flush()?;
        self.rec.flush_blocking()?;
        Ok(self.counts)
    }
}

use rerun::TextLogLevel;

/// Planet `j`'s colour (`schematic::planet_rgb`).
pub fn planet_color(j: usize) -> Rgba32 {
    rgb(schematic::planet_rgb(j))
}

/// `c` moved towards white (`f` > 0) or black (`f` < 0) by |f|.
fn shade(c: Rgba32, f: f32) -> Rgba32 {
    let [r, g, b, _] = c.to_array();
    let m = |v: u8| {
        if f >= 0.0 {
            v as f32 + (255.0 - v as f32) * f
        } else {
            v as f32 * (1.0 + f)
        }
    };
    Rgba32::from_rgb(m(r) as u8, m(g) as u8, m(b) as u8)
}

/// A series' colour from its entity path: the planet's colour, lighter for
/// the ring mesh, radial and y components, darker for back flanks and
/// tangential components; the shared bodies and commands get fixed colours.
fn series_color(path: &str) -> Rgba32 {
    let planet = path
        .split('/')
        .find_map(|part| part.strip_prefix("planet_"))
        .and_then(|j| j.parse::<usize>().ok());
    match planet {
        Some(j) => {
            let mut f = 0.0;
            if path.contains("/ring") {
                f += 0.45;
            }
            if path.contains("/back_") || path.contains("/tangential_") {
                f -= 0.45;
            }
            if path.contains("/radial_") {
                f += 0.45;
            }
            shade(planet_color(j), f)
        }
        None => match path {
            paths::CARRIER_RING_BEARING => Rgba32::from_rgb(200, 200, 200),
            paths::SUN_RING_BEARING => Rgba32::from_rgb(220, 170, 40),
            paths::VIBRATION_X | paths::CMD_AERO_FX => Rgba32::from_rgb(23, 190, 207),
            paths::TACHO_CARRIER_PULSE => Rgba32::from_rgb(200, 200, 200),
            paths::TACHO_SUN_PULSE => Rgba32::from_rgb(220, 170, 40),
            p if p.starts_with(paths::FAULTS_SEVERITY) => truth::FAULT_COLOR,
            paths::VIBRATION_Y | paths::CMD_AERO_FY => Rgba32::from_rgb(255, 187, 120),
            paths::CMD_AERO_TZ => Rgba32::from_rgb(227, 119, 194),
            _ => Rgba32::from_rgb(230, 230, 230),
        },
    }
}

fn circle(r: f64) -> Vec<[f32; 2]> {
    schematic::circle(r, 120).map(|[x, y]| [x as f32, y as f32]).collect()
}
