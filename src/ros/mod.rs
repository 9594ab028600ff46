//! ROS 2 side: wire types for `msg/` and the standard messages, and the
//! check that they match the definitions field for field.

pub mod markers;
pub mod schema_check;
pub mod wire;
