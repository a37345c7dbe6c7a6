//! # formation_keeping
//!
//! Onboard formation keeping for UAV clusters with passive (bearing-only)
//! positioning, after "Predefined Location Formation: Keeping Control for UAV
//! Clusters Based on Monte Carlo Strategy" (the 2022 CUMCM Problem B setting),
//! with the paper's misprints fixed as `docs/model.md` states.
//!
//! The library is pure maths first, glue last:
//!
//! - [`geometry`]: clusters, slots, the formation frame, angle arithmetic;
//! - [`weights`]: the standard-deviation weights and deviation factors;
//! - [`assignment`]: the exact leader assignment (who transmits, who listens);
//! - [`fix`]: the passive position fix, its covariance and the Cramér-Rao bound;
//! - [`monte_carlo`]: endpoint targets by Monte Carlo;
//! - [`cooperative`]: pooled estimation of a cluster over rounds;
//! - [`trajectory`]: minimum-jerk piecewise quintic trajectories;
//! - [`simulation`]: the round-by-round simulation behind `formation plan`;
//! - [`params`], [`config`]: ROS 2 parameters and the typed configuration;
//! - [`wire`]: serde mirrors of `msg/` (checked against the `.msg` files);
//! - [`type_hash`]: REP-2011 (RIHS01) hashes of the types we publish;
//! - [`ros`], [`ros_args`], [`nodes`]: what the ROS 2 nodes share, and their logic;
//! - [`cli`]: the `formation` tool's commands;
//! - [`plot`]: the SVG picture of a run (`--svg`).
//!
//! None of the maths modules imports the middleware, tokio or a clock:
//! randomness and time are arguments.

pub mod assignment;
pub mod cli;
pub mod config;
pub mod cooperative;
pub mod fix;
pub mod frames;
pub mod geometry;
pub mod monte_carlo;
pub mod nodes;
pub mod params;
pub mod plot;
pub mod rcl_yaml;
pub mod ros;
pub mod ros_args;
mod sample_stream;
pub mod separation;
pub mod simulation;
pub mod trajectory;
pub mod type_hash;
pub mod weights;
pub mod wire;

pub use geometry::UavId;
