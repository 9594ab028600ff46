//! Sensors, shared by `run` and `simulate`: housing accelerometers with
//! planet-pass transmission paths (`accelerometer`, `window`), their signal
//! chains (`conditioning`: noise, saturation, sensitivity, ADC), a
//! tachometer (`tacho`), and the step handler that samples them at exact
//! times into batches (`sampler`, `batch`), optionally through an
//! anti-alias filter (`antialias`), or records what they read to be
//! replayed on another thread (`feed`). Settings: `settings`, built by
//! `crate::config` from the `sensors:` section. Model: docs/MODEL.md, Sensors.

pub mod accelerometer;
pub mod antialias;
pub mod batch;
pub mod conditioning;
pub mod feed;
pub mod sampler;
pub mod settings;
pub mod tacho;
pub mod window;

pub use batch::SensorBatch;
pub use feed::SensorFeed;
pub use sampler::Sensors;
pub use settings::{AccelerometerSettings, AdcSettings, Direction, SensorSettings, TachoSettings, WindowShape};
