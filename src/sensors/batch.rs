//! Plain data that crosses threads: the sensor samples and tacho pulses
//! gathered between two published (or recorded) ticks, in preallocated
//! buffers refilled in place.

/// One batch of every sensor.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SensorBatch {
    pub sample_rate_hz: f64,
    /// Global index of the first sample: sample `k` is due at `k / sample_rate_hz`.
    pub first_sample_index: u64,
    /// Simulation time at which the first sample was taken (s): its due
    /// time with the exact stepper; the first step end at or past it with
    /// the generic ones.
    pub start_secs: f64,
    /// Accelerometer channels per sample.
    pub channels: usize,
    /// Accelerometer outputs, samples x channels, row-major: channel `c` of
    /// sample `k` is `data[k * channels + c]`.
    pub data: Vec<f64>,
    /// The ring's fixed-frame acceleration (the `vibration` topic), one per sample.
    pub ring_x_m_per_s2: Vec<f64>,
    pub ring_y_m_per_s2: Vec<f64>,
    /// Tacho pulse times (simulation time, s).
    pub carrier_pulse_times_secs: Vec<f64>,
    pub sun_pulse_times_secs: Vec<f64>,
    /// Carrier pulses since the start, up to the end of this batch.
    pub carrier_revolutions: u64,
}

impl SensorBatch {
    /// Buffers for `samples` samples of `channels` channels and `pulses` pulses per kind.
    pub fn with_capacity(sample_rate_hz: f64, channels: usize, samples: usize, pulses: usize) -> Self {
        SensorBatch {
            sample_rate_hz,
            channels,
            data: Vec::with_capacity(samples * channels),
            ring_x_m_per_s2: Vec::with_capacity(samples),
            ring_y_m_per_s2: Vec::with_capacity(samples),
            carrier_pulse_times_secs: Vec::with_capacity(pulses),
            sun_pulse_times_secs: Vec::with_capacity(pulses),
            ..Default::default()
        }
    }

    /// Samples in the batch.
    pub fn samples(&self) -> usize {
        self.ring_x_m_per_s2.len()
    }

    /// Empties the batch, keeping the capacity.
    pub fn clear(&mut self) {
        self.data.clear();
        self.ring_x_m_per_s2.clear();
        self.ring_y_m_per_s2.clear();
        self.carrier_pulse_times_secs.clear();
        self.sun_pulse_times_secs.clear();
    }

    /// Copies `other` into `self` (no allocation when `self` has the capacity).
    pub fn copy_from(&mut self, other: &SensorBatch) {
        self.sample_rate_hz = other.sample_rate_hz;
        self.first_sample_index = other.first_sample_index;
        self.start_secs = other.start_secs;
        self.channels = other.channels;
        self.carrier_revolutions = other.carrier_revolutions;
        self.clear();
        self.data.extend_from_slice(&other.data);
        self.ring_x_m_per_s2.extend_from_slice(&other.ring_x_m_per_s2);
        self.ring_y_m_per_s2.extend_from_slice(&other.ring_y_m_per_s2);
        self.carrier_pulse_times_secs
            .extend_from_slice(&other.carrier_pulse_times_secs);
        self.sun_pulse_times_secs.extend_from_slice(&other.sun_pulse_times_secs);
    }

    /// Channel `c` of every sample.
    pub fn channel(&self, c: usize) -> impl Iterator<Item = f64> + '_ {
        self.data.iter().skip(c).step_by(self.channels.max(1)).copied()
    }
}
