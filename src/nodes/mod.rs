//! The nodes' logic, apart from DDS: each node's executable takes messages, calls
//! into these, and publishes what they return.

pub mod fake;
pub mod follower;
pub mod follower_node;
pub mod leader;
pub mod tracker;
pub mod trajectory_node;
