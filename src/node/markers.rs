//! RViz/Foxglove output of `run`, made on the I/O thread from the ticks it
//! publishes: `/tf` (`gearbox_housing -> gearbox_carrier`) and the gear-set
//! `MarkerArray`, both at `markers.rate_hz` of simulation time (as an
//! rclcpp timer on the ROS clock with `use_sim_time`), so the physics
//! thread does no extra work. Switchable and retunable while running.

use crate::config::MarkerSettings;
use crate::ros::markers::MarkerBuilder;
use crate::ros::wire::{MarkerArray, TFMessage, TickMessages, TickParts, HOUSING_FRAME_ID};
use crate::schematic::{Geometry, GeometrySource, DEFAULT_EXAGGERATION};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

/// The settings as the parameter callbacks change them (lock-free: read per tick).
#[derive(Debug)]
pub struct LiveMarkerSettings {
    enabled: AtomicBool,
    rate_hz_bits: AtomicU64,
}

impl LiveMarkerSettings {
    pub fn new(s: &MarkerSettings) -> Arc<Self> {
        Arc::new(LiveMarkerSettings {
            enabled: AtomicBool::new(s.enabled),
            rate_hz_bits: AtomicU64::new(s.rate_hz.to_bits()),
        })
    }
    pub fn set_enabled(&self, on: bool) {
        self.enabled.store(on, Ordering::Relaxed);
    }
    pub fn set_rate_hz(&self, hz: f64) {
        self.rate_hz_bits.store(hz.to_bits(), Ordering::Relaxed);
    }
    pub fn enabled(&self) -> bool {
        self.enabled.load(Ordering::Relaxed)
    }
    pub fn rate_hz(&self) -> f64 {
        f64::from_bits(self.rate_hz_bits.load(Ordering::Relaxed))
    }
}

/// What to publish at one tick.
pub struct Due {
    pub tf: TFMessage,
    pub markers: Option<MarkerArray>,
    /// The stamp (ns of simulation time).
    pub t_ns: u64,
}

/// Paces and builds the `/tf` and marker messages.
pub struct SchematicTopics {
    settings: Arc<LiveMarkerSettings>,
    builder: MarkerBuilder,
    frame_id: String,
    tf: TFMessage,
    next_ns: i64,
    last_ns: i64,
}

impl SchematicTopics {
    /// For `model`'s gear set, in the telemetry frame `frame_id`.
    pub fn new(model: &crate::model::GearboxParams, frame_id: &str, settings: Arc<LiveMarkerSettings>) -> Self {
        let geometry = Geometry::from_params(model, GeometrySource::Running);
        SchematicTopics {
            settings,
            builder: MarkerBuilder::new(geometry, DEFAULT_EXAGGERATION, frame_id),
            frame_id: frame_id.to_string(),
            tf: TFMessage::default(),
            next_ns: i64::MIN,
            last_ns: i64::MIN,
        }
    }

    /// `msgs`: the tick just published. Returns what is due at it.
    pub fn tick(&mut self, msgs: &TickMessages) -> Option<Due> {
        let t = msgs.state.header.stamp.as_nanos();
        if t < self.last_ns {
            // A reset: time starts again, and so do the markers.
            self.next_ns = i64::MIN;
            self.builder.restart();
        }
        self.last_ns = t;
        if t < self.next_ns {
            return None;
        }
        let every = (1e9 / self.settings.rate_hz()).max(1.0) as i64;
        self.next_ns = t - t.rem_euclid(every) + every;
        let s = &msgs.state;
        self.tf
            .set_carrier(s.header.stamp, s.carrier_angle_rad, HOUSING_FRAME_ID, &self.frame_id);
        let markers = self.settings.enabled().then(|| {
            self.builder.update(&TickParts::all(msgs));
            self.builder.message()
        });
        Some(Due {
            tf: self.tf.clone(),
            markers,
            t_ns: t.max(0) as u64,
        })
    }
}
