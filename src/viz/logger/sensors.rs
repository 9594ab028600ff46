//! The CM sensors in Rerun: every accelerometer channel as a time series at
//! its sample times, the tachometer's pulses as markers and its true
//! carrier angle. Columnar like the rest: 51.2 kHz channels are pushed
//! per sample into plain vectors and sent every `8 batch_rows` samples.

use super::{paths, series_color, Group, TelemetryLogger};
use crate::ros::wire::{Accelerometers, Tacho};
use crate::viz::VizError;
use rerun::{Rgba32, SeriesLines, SeriesPoints};

/// Sensor state of a [`TelemetryLogger`].
#[derive(Default)]
pub(super) struct SensorLog {
    /// One series per channel, created at the first batch (channel names
    /// come with every batch; a change of names starts a new group).
    accel: Option<(Vec<String>, Group)>,
    /// The next sample index expected: a gap is a dropped batch.
    next_sample: Option<u64>,
    tacho: Option<Group>,
    carrier_pulses: Option<Group>,
    sun_pulses: Option<Group>,
    sun_count: u64,
}

impl SensorLog {
    pub(super) fn groups(&mut self) -> impl Iterator<Item = &mut Group> {
        self.accel
            .as_mut()
            .map(|(_, g)| g)
            .into_iter()
            .chain(self.tacho.as_mut())
            .chain(self.carrier_pulses.as_mut())
            .chain(self.sun_pulses.as_mut())
    }
}

impl TelemetryLogger {
    /// Logs one accelerometer batch: sample `first_sample_index + k` at
    /// `(first_sample_index + k) / sample_rate_hz`.
    pub fn log_accelerometers(&mut self, a: &Accelerometers) -> Result<(), VizError> {
        let channels = a.channel_names.len();
        if channels == 0 || a.sample_rate_hz <= 0.0 {
            return Ok(());
        }
        if self
            .sensors
            .accel
            .as_ref()
            .is_none_or(|(names, _)| names != &a.channel_names)
        {
            if let Some((_, mut g)) = self.sensors.accel.take() {
                g.flush(&self.rec)?;
            }
            let paths: Vec<String> = a.channel_names.iter().map(|c| paths::accelerometer(c)).collect();
            for (k, p) in paths.iter().enumerate() {
                let name = format!(
                    "{} ({} at {:.0} deg)",
                    a.channel_names[k],
                    a.channel_directions.get(k).map_or("?", |d| d.as_str()),
                    a.channel_angles_rad.get(k).map_or(f64::NAN, |r| r.to_degrees())
                );
                self.rec.log_static(
                    p.as_str(),
                    &SeriesLines::new().with_names([name]).with_colors([channel_color(k)]),
                )?;
            }
            self.sensors.accel = Some((a.channel_names.clone(), Group::new(paths)));
        }
        if let Some(next) = self.sensors.next_sample {
            if a.first_sample_index > next {
                self.counts.accelerometer_gaps += 1;
            }
        }
        let rows = a.data.len() / channels;
        self.sensors.next_sample = Some(a.first_sample_index + rows as u64);
        let dt_ns = 1e9 / a.sample_rate_hz;
        let (speed, carrier) = (self.geo.carrier_speed_rad_per_s, &mut self.sensors.accel);
        let g = &mut carrier.as_mut().expect("set above").1;
        for (k, row) in a.data.chunks_exact(channels).enumerate() {
            let t = ((a.first_sample_index + k as u64) as f64 * dt_ns).round() as i64;
            g.push(t, millirev(speed, t), row.iter().copied());
        }
        self.counts.accelerometer_samples += rows as u64;
        if g.times.len() >= 8 * self.opts.batch_rows {
            g.flush(&self.rec)?;
        }
        Ok(())
    }

    /// Logs one tacho message: the true carrier angle at its stamp and each
    /// pulse at its time (value: the pulse's revolution number).
    pub fn log_tacho(&mut self, m: &Tacho) -> Result<(), VizError> {
        let t = m.header.stamp.as_nanos();
        let speed = self.geo.carrier_speed_rad_per_s;
        if self.sensors.tacho.is_none() {
            self.series_static(paths::TACHO_ANGLE, "tacho: true carrier angle (deg)", false)?;
            self.series_static(paths::TACHO_CARRIER_PULSE, "tacho: carrier pulse (revolution n)", true)?;
            self.series_static(paths::TACHO_SUN_PULSE, "tacho: sun pulse (revolution n)", true)?;
            self.sensors.tacho = Some(Group::new(vec![paths::TACHO_ANGLE.into()]));
            self.sensors.carrier_pulses = Some(Group::new(vec![paths::TACHO_CARRIER_PULSE.into()]));
            self.sensors.sun_pulses = Some(Group::new(vec![paths::TACHO_SUN_PULSE.into()]));
        }
        let s = &mut self.sensors;
        s.tacho
            .as_mut()
            .expect("set above")
            .push(t, millirev(speed, t), [m.carrier_angle_rad.to_degrees()]);
        // `carrier_revolutions` counts the pulses up to the stamp, these included.
        let first = m
            .carrier_revolutions
            .saturating_sub(m.carrier_pulse_times_s.len() as u64);
        let cp = s.carrier_pulses.as_mut().expect("set above");
        for (i, &ts) in m.carrier_pulse_times_s.iter().enumerate() {
            let tp = (ts * 1e9).round() as i64;
            cp.push(tp, millirev(speed, tp), [(first + i as u64 + 1) as f64]);
        }
        let sp = s.sun_pulses.as_mut().expect("set above");
        for &ts in &m.sun_pulse_times_s {
            let tp = (ts * 1e9).round() as i64;
            s.sun_count += 1;
            sp.push(tp, millirev(speed, tp), [s.sun_count as f64]);
        }
        self.counts.tacho_pulses += (m.carrier_pulse_times_s.len() + m.sun_pulse_times_s.len()) as u64;
        Ok(())
    }

    /// Names a scalar series; `points`: markers only (events), no line.
    pub(super) fn series_static(&self, path: &str, name: &str, points: bool) -> Result<(), VizError> {
        let color = series_color(path);
        if points {
            self.rec.log_static(
                path,
                &SeriesPoints::new()
                    .with_names([name])
                    .with_colors([color])
                    .with_marker_sizes([4.0]),
            )?;
        } else {
            self.rec
                .log_static(path, &SeriesLines::new().with_names([name]).with_colors([color]))?;
        }
        Ok(())
    }
}

fn millirev(speed_rad_per_s: f64, t_ns: i64) -> i64 {
    (speed_rad_per_s * t_ns as f64 * 1e-9 / std::f64::consts::TAU * 1000.0).round() as i64
}

/// Channel colours, distinct from the planets' and the contact states'.
fn channel_color(k: usize) -> Rgba32 {
    const C: [[u8; 3]; 4] = [[23, 190, 207], [255, 187, 120], [188, 189, 34], [247, 182, 210]];
    let [r, g, b] = C[k % C.len()];
    Rgba32::from_rgb(r, g, b)
}
