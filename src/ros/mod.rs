//! ROS 2 side: wire types for `msg/` and the standard messages, the check
//! that they match the definitions field for field, and the gear-set
//! markers for RViz/Foxglove.

pub mod faults;
pub mod markers;
pub mod names;
pub mod schema_check;
pub mod type_description;
pub mod wire;
