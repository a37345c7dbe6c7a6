//! The nodes' logic, apart from DDS: each node's executable takes messages, calls
//! into these, and publishes what they return.

pub mod counts;
pub mod echo;
pub mod fake;
pub mod fake_formation_node;
pub mod follower;
pub mod follower_node;
pub mod intra;
pub mod leader;
pub mod leader_node;
pub mod px4;
pub mod setpoint_clock;
pub mod tracker;
pub mod trajectory_node;
pub mod viz;
