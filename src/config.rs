//! Typed, defaulted and validated configuration, read from ROS 2 parameters.
//!
//! Every parameter has a name with its unit, a default and an allowed range;
//! a value out of range, of the wrong type, or a parameter this package does not
//! know is an error that names the parameter, the value and what is allowed,
//! reported before anything starts. This module turns parameters into plain
//! structs; it does not know what runs them.

use crate::geometry::{Cluster, Formation, GeometryError, Polar};
use crate::params::{read_params_yaml, ParamError, ParamMap, ParamValue};
use nalgebra::Vector2;
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use std::collections::BTreeSet;
use thiserror::Error;

/// The built-in data set: CUMCM 2022 B problem 1(3), paper Table A1.
pub const TABLE_A1_YAML: &str = include_str!("../config/cumcm_table_a1.yaml");

/// Errors of configuration; each names the parameter, the value and what is allowed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    /// A parameter file or override could not be read.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// A value outside its allowed range.
    #[error("parameter '{name}' = {value} is out of range: allowed {allowed}")]
    OutOfRange {
        /// Parameter name.
        name: String,
        /// The value given.
        value: String,
        /// The allowed range or set.
        allowed: String,
    },
    /// A value of the wrong type.
    #[error("parameter '{name}' = {value} has type {got}, expected {expected}")]
    WrongType {
        /// Parameter name.
        name: String,
        /// The value given.
        value: String,
        /// Its type.
        got: &'static str,
        /// The type wanted.
        expected: &'static str,
    },
    /// A parameter this package does not know (a typo would otherwise be ignored).
    #[error("unknown parameter '{name}' (known: {known})")]
    Unknown {
        /// Parameter name.
        name: String,
        /// The known names.
        known: String,
    },
    /// Parameters that are fine alone but not together.
    #[error("{0}")]
    Inconsistent(String),
    /// The formation the parameters describe cannot be built.
    #[error("formation: {0}")]
    Geometry(#[from] GeometryError),
}

/// Reads typed values out of a parameter map, remembering which names were used
/// so that the leftovers can be reported as unknown.
pub struct ParamReader<'a> {
    map: &'a ParamMap,
    used: BTreeSet<String>,
}

impl<'a> ParamReader<'a> {
    /// Starts reading `map`.
    pub fn new(map: &'a ParamMap) -> Self {
        Self {
            map,
            used: BTreeSet::new(),
        }
    }

    fn take(&mut self, name: &str) -> Option<&'a ParamValue> {
        self.used.insert(name.to_owned());
        self.map.get(name)
    }

    /// A double in `[min, max]` (integers are accepted and converted).
    pub fn double(
        &mut self,
        name: &str,
        default: f64,
        min: f64,
        max: f64,
    ) -> Result<f64, ConfigError> {
        let v = match self.take(name) {
            None => default,
            Some(ParamValue::Double(v)) => *v,
            Some(ParamValue::Integer(v)) => *v as f64,
            Some(other) => return Err(wrong_type(name, other, "double")),
        };
        if v.is_finite() && v >= min && v <= max {
            Ok(v)
        } else {
            Err(ConfigError::OutOfRange {
                name: name.to_owned(),
                value: format!("{v:?}"),
                allowed: format!("[{min}, {max}]"),
            })
        }
    }

    /// An integer in `[min, max]`.
    pub fn integer(
        &mut self,
        name: &str,
        default: i64,
        min: i64,
        max: i64,
    ) -> Result<i64, ConfigError> {
        let v = match self.take(name) {
            None => default,
            Some(ParamValue::Integer(v)) => *v,
            Some(other) => return Err(wrong_type(name, other, "integer")),
        };
        if v >= min && v <= max {
            Ok(v)
        } else {
            Err(ConfigError::OutOfRange {
                name: name.to_owned(),
                value: v.to_string(),
                allowed: format!("[{min}, {max}]"),
            })
        }
    }

    /// A boolean.
    pub fn boolean(&mut self, name: &str, default: bool) -> Result<bool, ConfigError> {
        match self.take(name) {
            None => Ok(default),
            Some(ParamValue::Bool(v)) => Ok(*v),
            Some(other) => Err(wrong_type(name, other, "bool")),
        }
    }

    /// The required `uav_id` parameter: the UAV a per-UAV node serves.
    pub fn uav_id(&mut self) -> Result<crate::UavId, ConfigError> {
        let max = crate::UavId::MAX as i64 - 1;
        let value = match self.take("uav_id") {
            None => "(not set)".to_owned(),
            Some(ParamValue::Integer(v)) => match crate::UavId::try_from(*v) {
                Ok(id) if i64::from(id) <= max => return Ok(id),
                _ => v.to_string(),
            },
            Some(other) => return Err(wrong_type("uav_id", other, "integer")),
        };
        Err(ConfigError::OutOfRange {
            name: "uav_id".into(),
            value,
            allowed: format!("[0, {max}]: the UAV this node serves must be given"),
        })
    }

    /// The optional `uav_ids` parameter of a container that composes several
    /// UAVs' nodes (`uav_nodes`): `None` when not given; else a non-empty list
    /// of distinct UAV numbers, each in the range `uav_id` allows.
    pub fn uav_ids(&mut self) -> Result<Option<Vec<crate::UavId>>, ConfigError> {
        const NAME: &str = "uav_ids";
        let max = crate::UavId::MAX as i64 - 1;
        let ids: &[i64] = match self.take(NAME) {
            None => return Ok(None),
            Some(ParamValue::IntegerArray(v)) => v,
            // `[]` reads as an empty double array (ROS 2 cannot type it either).
            Some(ParamValue::DoubleArray(v)) if v.is_empty() => &[],
            Some(other) => return Err(wrong_type(NAME, other, "integer[]")),
        };
        let out_of_range = |allowed: String| ConfigError::OutOfRange {
            name: NAME.into(),
            value: format!("{ids:?}"),
            allowed,
        };
        if ids.is_empty() {
            return Err(out_of_range(
                "a non-empty list: the UAVs whose nodes this process runs".into(),
            ));
        }
        let mut seen = BTreeSet::new();
        let mut out = Vec::with_capacity(ids.len());
        for &id in ids {
            if !(0..=max).contains(&id) {
                return Err(out_of_range(format!(
                    "UAV numbers in [0, {max}]; {id} is not"
                )));
            }
            if !seen.insert(id) {
                return Err(out_of_range(format!(
                    "distinct UAV numbers; {id} is listed twice"
                )));
            }
            out.push(id as crate::UavId);
        }
        Ok(Some(out))
    }

    /// A string from a fixed set of choices.
    pub fn choice(
        &mut self,
        name: &str,
        default: &str,
        choices: &[&str],
    ) -> Result<String, ConfigError> {
        let v = match self.take(name) {
            None => default.to_owned(),
            Some(ParamValue::String(v)) => v.clone(),
            Some(other) => return Err(wrong_type(name, other, "string")),
        };
        if choices.contains(&v.as_str()) {
            Ok(v)
        } else {
            Err(ConfigError::OutOfRange {
                name: name.to_owned(),
                value: format!("'{v}'"),
                allowed: format!("one of {}", choices.join(", ")),
            })
        }
    }

    /// Any string that `valid` accepts; `allowed` says what that is in the error.
    pub fn string(
        &mut self,
        name: &str,
        default: &str,
        valid: impl Fn(&str) -> bool,
        allowed: &str,
    ) -> Result<String, ConfigError> {
        let v = match self.take(name) {
            None => default.to_owned(),
            Some(ParamValue::String(v)) => v.clone(),
            Some(other) => return Err(wrong_type(name, other, "string")),
        };
        if valid(&v) {
            Ok(v)
        } else {
            Err(ConfigError::OutOfRange {
                name: name.to_owned(),
                value: format!("'{v}'"),
                allowed: allowed.to_owned(),
            })
        }
    }

    /// A double array whose every element is finite (integers accepted).
    pub fn double_array(&mut self, name: &str) -> Result<Vec<f64>, ConfigError> {
        let v = match self.take(name) {
            None => Vec::new(),
            Some(ParamValue::DoubleArray(v)) => v.clone(),
            Some(ParamValue::IntegerArray(v)) => v.iter().map(|&i| i as f64).collect(),
            Some(other) => return Err(wrong_type(name, other, "double[]")),
        };
        if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(ConfigError::OutOfRange {
                name: format!("{name}[{i}]"),
                value: format!("{x:?}"),
                allowed: "finite numbers".into(),
            });
        }
        Ok(v)
    }

    /// Errors on any parameter in the map that was never read.
    pub fn finish(self) -> Result<(), ConfigError> {
        self.finish_sharing(&[])
    }

    /// Errors on any parameter that was never read and that no other node of the
    /// package reads either (`shared` lists those names): a `/**` section in a
    /// parameter file feeds every node, so one node must not refuse another's
    /// parameters, but a typo is still caught.
    ///
    /// `use_sim_time` (which a launch file may give every node) must be a
    /// bool, and false: these nodes stamp, schedule and time out by the
    /// system clock and do not read `/clock`, so simulated time would leave
    /// their stamps and arrivals in another time base without a word.
    pub fn finish_sharing(mut self, shared: &[&str]) -> Result<(), ConfigError> {
        if self.boolean("use_sim_time", false)? {
            return Err(ConfigError::OutOfRange {
                name: "use_sim_time".into(),
                value: "true".into(),
                allowed: "false: these nodes run on the system clock and do not read /clock".into(),
            });
        }
        if let Some(name) = self
            .map
            .keys()
            .find(|k| !self.used.contains(*k) && !shared.contains(&k.as_str()))
        {
            return Err(ConfigError::Unknown {
                name: name.clone(),
                known: self.used.iter().cloned().collect::<Vec<_>>().join(", "),
            });
        }
        Ok(())
    }
}

fn wrong_type(name: &str, v: &ParamValue, expected: &'static str) -> ConfigError {
    ConfigError::WrongType {
        name: name.to_owned(),
        value: v.to_string(),
        got: v.type_name(),
        expected,
    }
}

/// The shape of every cluster of the formation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapeKind {
    /// Centre plus a ring on a circle.
    Circle,
    /// The CUMCM 15-UAV cone.
    Cone,
}

/// Where the UAVs start.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialPositions {
    /// Every UAV at its slot.
    AtSlots,
    /// Polar positions about the cluster centre, one per UAV of a cluster in id
    /// order (the same for every cluster).
    Explicit {
        /// Radii, metres.
        rho_m: Vec<f64>,
        /// Polar angles, degrees.
        theta_deg: Vec<f64>,
    },
    /// Every non-anchor UAV displaced from its slot by exactly this fraction of
    /// its slot's distance from the centre, in a seeded random direction.
    Relative {
        /// The fraction (0.1 for the "10 % deviations" of the cone exercise).
        fraction: f64,
    },
    /// Gaussian deviations from the slots (anchors stay at their slots).
    Random {
        /// Radial standard deviation, metres.
        radial_stddev_m: f64,
        /// Angular standard deviation, degrees.
        angular_stddev_deg: f64,
    },
}

/// The formation to fly and where it starts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FormationConfig {
    /// Shape of each cluster.
    pub shape: ShapeKind,
    /// Number of clusters.
    pub clusters: usize,
    /// Ring UAVs per circle cluster.
    pub ring_size: usize,
    /// Circle radius, metres.
    pub radius_m: f64,
    /// Cone neighbour spacing, metres.
    pub spacing_m: f64,
    /// Initial positions.
    pub initial: InitialPositions,
}

/// Leader-assignment parameters (model section 5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AssignmentConfig {
    /// `K`: at most this many ring UAVs transmit per round.
    pub max_ring_transmitters: usize,
    /// Receivers whose `eps` exceeds this listen to three ring transmitters, others two.
    pub strong_deviation_threshold: f64,
}

/// Monte Carlo endpoint-target parameters (model section 7).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TargetConfig {
    /// Distance correction coefficient `k1`.
    pub k1: f64,
    /// Angle correction coefficient `k2`.
    pub k2: f64,
    /// Probability with which the constraints must hold.
    pub constraint_probability: f64,
    /// Number of Monte Carlo samples.
    pub samples: usize,
}

/// Parameters of the pooled estimator (the `cooperative` scheme).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EstimatorParams {
    /// 1-sigma of each UAV's initial position about its slot, metres.
    pub initial_stddev_m: f64,
    /// Rounds solved exactly; older ones are folded into the prior.
    pub window_rounds: usize,
    /// A round whose bearings leave the window's RMS residual above this many
    /// bearing sigmas is refused and the estimator starts afresh; one that
    /// raises the window's weighted cost by more than its square (at least
    /// 4) per degree of freedom is left out, and a second in a row starts
    /// afresh.
    pub max_residual_sigmas: f64,
}

impl EstimatorParams {
    /// The estimator's configuration, bearings weighted by `bearing_stddev_rad`.
    pub fn estimator_config(&self, bearing_stddev_rad: f64) -> crate::cooperative::EstimatorConfig {
        crate::cooperative::EstimatorConfig {
            initial_stddev_m: self.initial_stddev_m,
            bearing_stddev_rad,
            window_rounds: self.window_rounds,
            max_residual_sigmas: self.max_residual_sigmas,
            ..crate::cooperative::EstimatorConfig::default()
        }
    }
}

/// The offline simulation that `formation plan` runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulationConfig {
    /// Rounds to run.
    pub rounds: usize,
    /// Bearing noise, 1-sigma, degrees.
    pub bearing_noise_deg: f64,
    /// Seed of every random draw.
    pub seed: u64,
    /// Scheme name.
    pub scheme: String,
    /// Probability that a receiver's bearings of a round are lost (lossy link):
    /// nobody hears them, and that receiver does not move that round.
    pub bearing_drop_probability: f64,
}

/// Everything `formation plan` needs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanConfig {
    /// The formation.
    pub formation: FormationConfig,
    /// Leader assignment.
    pub assignment: AssignmentConfig,
    /// Endpoint targets.
    pub target: TargetConfig,
    /// The pooled estimator.
    pub estimator: EstimatorParams,
    /// The simulation.
    pub simulation: SimulationConfig,
}

/// Every parameter name a node of this package reads, so that one node accepts
/// (and ignores) another's parameters from a shared `/**` section.
pub const PACKAGE_PARAMETERS: &[&str] = &[
    "formation.shape",
    "formation.clusters",
    "formation.ring_size",
    "formation.radius_m",
    "formation.spacing_m",
    "formation.initial_rho_m",
    "formation.initial_theta_deg",
    "formation.initial_radial_stddev_m",
    "formation.initial_angular_stddev_deg",
    "formation.initial_relative_deviation",
    "assignment.max_ring_transmitters",
    "assignment.strong_deviation_threshold",
    "target.k1",
    "target.k2",
    "target.constraint_probability",
    "target.samples",
    "estimator.initial_stddev_m",
    "estimator.window_rounds",
    "estimator.max_residual_sigmas",
    "simulation.rounds",
    "simulation.bearing_noise_deg",
    "simulation.seed",
    "simulation.scheme",
    "simulation.bearing_drop_probability",
    "uav_id",
    "setpoint_rate_hz",
    "frame_id",
    "round_period_s",
    "cluster_stagger_fraction",
    "trajectory_duration_s",
    "pooled",
    "pool_timeout_s",
    "max_answer_delay_s",
    "bearing_noise_deg",
    "seed",
    "use_sim_time",
    "world.origin_m",
    "world.yaw_deg",
    "world.velocity_mps",
    "world.epoch_s",
    "limits.max_speed_mps",
    "limits.max_acceleration_mps2",
    "limits.policy",
    "limits.max_stretch",
    "safety.min_separation_m",
    "safety.policy",
    "safety.brake_time_s",
    "viz.enabled",
    "viz.ellipse_k_sigma",
    "viz.ellipse_points",
    "px4.enabled",
    "px4.namespace",
    "pose_setpoint.enabled",
];

/// The schemes `formation plan` can run: `cooperative` (pooled estimation with
/// uncertainty-driven rounds, the default) and `paper` (the paper run faithfully).
pub const SCHEMES: &[&str] = &["cooperative", "paper"];

/// Listen-set searches the exact assignments of a round (every cluster's)
/// may take at most, as bounded by [`assignment_searches`]: about 0.4 s of one core on the
/// benchmark machine (a ring of 100 with K = 3, 1.6e7, took 34 ms). The
/// leader solves a round between two of its messages, so a larger program
/// would hold the node (and `formation plan`) for minutes a round.
pub const MAX_ASSIGNMENT_SEARCHES: f64 = 2e8;

/// The exact search's worst case for a ring of `ring_uavs` with at most `k`
/// ring transmitters: every transmitter set of `k` (C(n, k)) times a listen
/// set searched for each receiver (n). Round 1, when every deviation factor
/// is alike, comes near it.
pub fn assignment_searches(ring_uavs: usize, k: usize) -> f64 {
    let k = k.min(ring_uavs);
    let sets = (0..k).fold(1.0, |c, i| c * (ring_uavs - i) as f64 / (i + 1) as f64);
    sets * ring_uavs as f64
}

/// Refuses an assignment program no round can solve (too few transmitters
/// for a strongly deviated receiver) or that would take too long to solve
/// exactly: the leader solves every cluster's in turn in a round, so the
/// clusters' searches together are held to [`MAX_ASSIGNMENT_SEARCHES`].
fn check_assignment_is_solvable(
    a: &AssignmentConfig,
    ring_uavs: usize,
    clusters: usize,
) -> Result<(), ConfigError> {
    let k = a.max_ring_transmitters;
    if k < 3 && a.strong_deviation_threshold < 1.0 {
        // Deviation factors are at most 1: with a threshold of 1 no receiver
        // is strongly deviated. Below it, round 1 already has such receivers
        // (every factor is 1 before any fix), and every round would fail.
        return Err(ConfigError::Inconsistent(format!(
            "assignment.max_ring_transmitters = {k} cannot serve a strongly deviated receiver, \
             which listens to 3 ring transmitters (deviation factor above \
             assignment.strong_deviation_threshold = {}; in round 1 every receiver is): give at \
             least 3, or a threshold of 1",
            a.strong_deviation_threshold
        )));
    }
    let searches = assignment_searches(ring_uavs, k) * clusters as f64;
    if searches > MAX_ASSIGNMENT_SEARCHES {
        return Err(ConfigError::Inconsistent(format!(
            "{clusters} cluster(s), each a ring of {ring_uavs} with \
             assignment.max_ring_transmitters = {k}: the exact assignments may search \
             {clusters} x C({ring_uavs}, {k}) x {ring_uavs} = {searches:.2e} listen sets a round, \
             more than {MAX_ASSIGNMENT_SEARCHES:e} (about 0.4 s of one core): lower \
             formation.ring_size, formation.clusters or assignment.max_ring_transmitters"
        )));
    }
    Ok(())
}

impl PlanConfig {
    /// Reads and validates a plan configuration from parameters; unknown names are errors.
    pub fn from_params(map: &ParamMap) -> Result<Self, ConfigError> {
        let mut r = ParamReader::new(map);
        let shape = match r
            .choice("formation.shape", "circle", &["circle", "cone"])?
            .as_str()
        {
            "cone" => ShapeKind::Cone,
            _ => ShapeKind::Circle,
        };
        let clusters = r.integer("formation.clusters", 1, 1, 4096)? as usize;
        let ring_size = r.integer("formation.ring_size", 9, 3, 1000)? as usize;
        let radius_m = r.double("formation.radius_m", 100.0, 1e-3, 1e6)?;
        let spacing_m = r.double("formation.spacing_m", 50.0, 1e-3, 1e6)?;
        let rho_m = r.double_array("formation.initial_rho_m")?;
        // Where no UAV can be, and where the deviation factors' statistics
        // overflow (about 1e154 m): they came out NaN, read as a perfect
        // formation.
        if let Some((i, rho)) = rho_m
            .iter()
            .enumerate()
            .find(|(_, rho)| rho.abs() > crate::cooperative::MAX_POSITION_M)
        {
            return Err(ConfigError::OutOfRange {
                name: format!("formation.initial_rho_m[{i}]"),
                value: rho.to_string(),
                allowed: format!(
                    "within {:e} m of the centre (cooperative::MAX_POSITION_M)",
                    crate::cooperative::MAX_POSITION_M
                ),
            });
        }
        let theta_deg = r.double_array("formation.initial_theta_deg")?;
        let radial_stddev_m = r.double("formation.initial_radial_stddev_m", 0.0, 0.0, 1e4)?;
        let angular_stddev_deg =
            r.double("formation.initial_angular_stddev_deg", 0.0, 0.0, 90.0)?;
        let fraction = r.double("formation.initial_relative_deviation", 0.0, 0.0, 0.5)?;
        let kinds = [
            !rho_m.is_empty() || !theta_deg.is_empty(),
            radial_stddev_m > 0.0 || angular_stddev_deg > 0.0,
            fraction > 0.0,
        ];
        if kinds.iter().filter(|&&k| k).count() > 1 {
            return Err(ConfigError::Inconsistent(
                "give one of formation.initial_rho_m/initial_theta_deg, the random deviations \
                 (initial_radial_stddev_m, initial_angular_stddev_deg) or initial_relative_deviation"
                    .into(),
            ));
        }
        let initial = if kinds[0] {
            InitialPositions::Explicit { rho_m, theta_deg }
        } else if kinds[2] {
            InitialPositions::Relative { fraction }
        } else if kinds[1] {
            InitialPositions::Random {
                radial_stddev_m,
                angular_stddev_deg,
            }
        } else {
            InitialPositions::AtSlots
        };
        let formation = FormationConfig {
            shape,
            clusters,
            ring_size,
            radius_m,
            spacing_m,
            initial,
        };
        let max_ring_transmitters =
            r.integer("assignment.max_ring_transmitters", 3, 2, 64)? as usize;
        let strong_deviation_threshold =
            r.double("assignment.strong_deviation_threshold", 0.5, 0.0, 1.0)?;
        let assignment = AssignmentConfig {
            max_ring_transmitters,
            strong_deviation_threshold,
        };
        let target = TargetConfig {
            k1: r.double("target.k1", 0.5, 0.0, 1.0)?,
            k2: r.double("target.k2", 1.0, 0.0, 1.0)?,
            constraint_probability: r.double("target.constraint_probability", 0.9, 0.0, 1.0)?,
            samples: r.integer(
                "target.samples",
                1000,
                1,
                crate::monte_carlo::MAX_SAMPLES as i64,
            )? as usize,
        };
        // 0 turns the consistency check off; otherwise at least 1 sigma.
        let max_residual_sigmas = r.double(
            "estimator.max_residual_sigmas",
            crate::cooperative::DEFAULT_MAX_RESIDUAL_SIGMAS,
            0.0,
            1e6,
        )?;
        if max_residual_sigmas > 0.0 && max_residual_sigmas < 1.0 {
            return Err(ConfigError::OutOfRange {
                name: "estimator.max_residual_sigmas".into(),
                value: max_residual_sigmas.to_string(),
                allowed: "0 (off) or 1..1e6".into(),
            });
        }
        let estimator = EstimatorParams {
            initial_stddev_m: r.double("estimator.initial_stddev_m", 10.0, 1e-3, 1e4)?,
            window_rounds: r.integer("estimator.window_rounds", 64, 1, 100_000)? as usize,
            max_residual_sigmas: if max_residual_sigmas == 0.0 {
                f64::INFINITY
            } else {
                max_residual_sigmas
            },
        };
        let simulation = SimulationConfig {
            rounds: r.integer("simulation.rounds", 10, 0, 1_000_000)? as usize,
            bearing_noise_deg: r.double("simulation.bearing_noise_deg", 0.0, 0.0, 10.0)?,
            seed: r.integer("simulation.seed", 0, 0, i64::MAX)? as u64,
            scheme: r.choice("simulation.scheme", "cooperative", SCHEMES)?,
            bearing_drop_probability: r.double(
                "simulation.bearing_drop_probability",
                0.0,
                0.0,
                0.9,
            )?,
        };
        // Node parameters (uav_id, rates, ...) may share the file: they are known.
        r.finish_sharing(PACKAGE_PARAMETERS)?;
        let ring_uavs = match formation.shape {
            ShapeKind::Circle => formation.ring_size,
            ShapeKind::Cone => 14,
        };
        if assignment.max_ring_transmitters > ring_uavs {
            return Err(ConfigError::OutOfRange {
                name: "assignment.max_ring_transmitters".into(),
                value: assignment.max_ring_transmitters.to_string(),
                allowed: format!("[2, {ring_uavs}]: no more transmitters than ring UAVs"),
            });
        }
        check_assignment_is_solvable(&assignment, ring_uavs, formation.clusters)?;
        let config = Self {
            formation,
            assignment,
            target,
            estimator,
            simulation,
        };
        config.formation.build()?;
        Ok(config)
    }

    /// Reads a plan configuration from a ROS 2 parameter YAML text (the section for
    /// node `/formation_plan`, or any wildcard that matches it).
    pub fn from_yaml(text: &str, source_name: &str) -> Result<Self, ConfigError> {
        let mut map = ParamMap::new();
        read_params_yaml(text, source_name, "/formation_plan", &mut map)?;
        Self::from_params(&map)
    }

    /// The built-in CUMCM 1(3) configuration (Table A1).
    pub fn table_a1() -> Result<Self, ConfigError> {
        Self::from_yaml(TABLE_A1_YAML, "config/cumcm_table_a1.yaml")
    }
}

impl FormationConfig {
    /// Builds the formation's slots.
    pub fn build(&self) -> Result<Formation, ConfigError> {
        let formation = match self.shape {
            ShapeKind::Circle => Formation::circles(self.clusters, self.ring_size, self.radius_m)?,
            ShapeKind::Cone => Formation::cones(self.clusters, self.spacing_m)?,
        };
        if let InitialPositions::Explicit { rho_m, theta_deg } = &self.initial {
            let per = formation.clusters.first().map_or(0, |c| c.ring.len() + 1);
            for (name, len) in [
                ("formation.initial_rho_m", rho_m.len()),
                ("formation.initial_theta_deg", theta_deg.len()),
            ] {
                if len != per {
                    return Err(ConfigError::OutOfRange {
                        name: name.into(),
                        value: format!("{len} values"),
                        allowed: format!(
                            "exactly {per} values, one per UAV of a cluster in id order"
                        ),
                    });
                }
            }
        }
        Ok(formation)
    }

    /// The initial true positions of every cluster's members (centre first, then
    /// ring order), formation frame. `seed` drives the random deviations.
    pub fn initial_positions(
        &self,
        formation: &Formation,
        seed: u64,
    ) -> Result<Vec<Vec<Vector2<f64>>>, ConfigError> {
        let mut rng = ChaCha12Rng::seed_from_u64(seed);
        formation
            .clusters
            .iter()
            .map(|cluster| self.cluster_initial(cluster, &mut rng))
            .collect()
    }

    fn cluster_initial(
        &self,
        cluster: &Cluster,
        rng: &mut ChaCha12Rng,
    ) -> Result<Vec<Vector2<f64>>, ConfigError> {
        let members: Vec<_> = cluster.members().copied().collect();
        match &self.initial {
            InitialPositions::AtSlots => Ok(members.iter().map(|s| s.position_m).collect()),
            InitialPositions::Explicit { rho_m, theta_deg } => {
                // Given in id order; members are centre first then ring order.
                let first_id = members.iter().map(|s| s.id).min().unwrap_or(0);
                members
                    .iter()
                    .map(|s| {
                        let k = (s.id - first_id) as usize;
                        if !cluster.is_anchor(s.id) && rho_m[k] <= 0.0 {
                            return Err(ConfigError::OutOfRange {
                                name: format!("formation.initial_rho_m[{k}]"),
                                value: format!("{}", rho_m[k]),
                                allowed: "> 0 for a ring UAV (0 is the centre's place)".into(),
                            });
                        }
                        let p = Polar::from_deg(rho_m[k], theta_deg[k]).to_cartesian();
                        if cluster.is_anchor(s.id) && (p - s.position_m).norm() > 1e-6 {
                            return Err(ConfigError::OutOfRange {
                                name: format!("formation.initial_rho_m/initial_theta_deg[{k}]"),
                                value: format!("({}, {})", rho_m[k], theta_deg[k]),
                                allowed: format!(
                                    "the slot of anchor FY{:02} ({:.6}, {:.6}): anchors are at their slots by definition",
                                    s.id,
                                    s.polar().rho_m,
                                    s.polar().theta_deg()
                                ),
                            });
                        }
                        Ok(if cluster.is_anchor(s.id) { s.position_m } else { p })
                    })
                    .collect()
            }
            InitialPositions::Relative { fraction } => Ok(members
                .iter()
                .map(|s| {
                    let direction = rand::Rng::random_range(rng, 0.0..2.0 * std::f64::consts::PI);
                    if cluster.is_anchor(s.id) {
                        s.position_m
                    } else {
                        let d = fraction * s.position_m.norm();
                        s.position_m + Vector2::new(d * direction.cos(), d * direction.sin())
                    }
                })
                .collect()),
            InitialPositions::Random {
                radial_stddev_m,
                angular_stddev_deg,
            } => {
                let radial = Normal::new(0.0, *radial_stddev_m)
                    .map_err(|e| ConfigError::Inconsistent(format!("radial deviation: {e}")))?;
                let angular = Normal::new(0.0, *angular_stddev_deg)
                    .map_err(|e| ConfigError::Inconsistent(format!("angular deviation: {e}")))?;
                Ok(members
                    .iter()
                    .map(|s| {
                        let dr = radial.sample(rng);
                        let dt = angular.sample(rng);
                        if cluster.is_anchor(s.id) {
                            s.position_m
                        } else {
                            let p = s.polar();
                            Polar {
                                rho_m: (p.rho_m + dr).max(0.05 * p.rho_m),
                                theta_rad: p.theta_rad + dt.to_radians(),
                            }
                            .to_cartesian()
                        }
                    })
                    .collect())
            }
        }
    }
}
