//! gearbox-sim: a nonlinear lumped-parameter planetary gear model (Guo &
//! Parker, with tooth separation, back-side contact, tooth wedging, bearing
//! clearances, gravity and time-varying mesh stiffness), advanced tick by
//! tick for real-time use.
//!
//! Pipeline: [`config`] -> [`model`] -> [`integrate`] -> [`sim`] ->
//! [`telemetry::Sample`] -> sinks.

pub mod app;
pub mod cli;
pub mod columnar;
pub mod config;
pub mod export;
pub mod integrate;
pub mod model;
pub mod msgdef;
pub mod node;
pub mod record;
pub mod ros;
pub mod scenario;
pub mod schematic;
pub mod sensors;
pub mod sim;
pub mod sweep;
pub mod telemetry;
pub mod viz;
