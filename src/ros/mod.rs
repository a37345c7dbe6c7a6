//! What every node of the package shares: command-line and environment handling,
//! the DDS context, QoS and topic names. The nodes' own logic lives in
//! `crate::nodes`; the maths in the pure library modules.

pub mod aligned;
pub mod dds;
pub mod dds_log;
pub mod log_file;
pub mod node;
pub mod qos;
pub mod security;
