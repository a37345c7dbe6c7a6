//! The `formation` command-line tool's commands, as functions over readers and
//! writers so that tests drive them without a process.
//!
//! - `fix`: JSON Lines in, one response per line out; a bad line gets an
//!   `invalid_input` response and the next line is read.
//! - `trajectory`: one JSON request in, one JSON plan out.
//! - `plan`: the round-by-round simulation, as text or JSON Lines.

use crate::config::{ConfigError, PlanConfig};
use crate::fix::{
    solve, Angle, Bearing, FixError, FixOptions, FixRequest, FixStatus, Observation, Source,
    Transmitter,
};
use crate::simulation::{RoundReport, Simulation, SimulationError};
use crate::trajectory::{plan, TrajectoryRequest};
use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::{self, BufRead, Write};
use thiserror::Error;

/// Errors that end a command (per-line problems of `fix` do not).
#[derive(Debug, Error)]
pub enum CliError {
    /// Reading input or writing output failed.
    #[error("i/o: {0}")]
    Io(#[from] io::Error),
    /// The input could not be used.
    #[error("invalid input: {0}")]
    Input(String),
    /// The configuration could not be used.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The simulation stopped.
    #[error(transparent)]
    Simulation(#[from] SimulationError),
}

// ---------------------------------------------------------------- fix

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FixRequestJson {
    transmitters: Vec<TransmitterJson>,
    #[serde(default)]
    bearings: Option<Vec<BearingJson>>,
    #[serde(default)]
    angles: Option<Vec<AngleJson>>,
    #[serde(default)]
    sigma_rad: f64,
    prior: PointJson,
    #[serde(default)]
    receiver_id: Option<u16>,
    #[serde(default)]
    max_iterations: Option<usize>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TransmitterJson {
    id: u16,
    x: f64,
    y: f64,
    /// Isotropic 1-sigma position uncertainty, metres.
    #[serde(default)]
    sigma_m: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct BearingJson {
    id: Option<u16>,
    rad: f64,
}

/// An angle's end: a known number, or a label naming an unknown transmitter.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum SourceJson {
    Known(u16),
    Label(String),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AngleJson {
    a: SourceJson,
    b: SourceJson,
    rad: f64,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct PointJson {
    x: f64,
    y: f64,
}

/// Turns one JSON request into a solver request.
fn fix_request(text: &str) -> Result<FixRequest, String> {
    let req: FixRequestJson = serde_json::from_str(text).map_err(|e| e.to_string())?;
    let transmitters = req
        .transmitters
        .iter()
        .map(|t| {
            if !(t.sigma_m.is_finite() && t.sigma_m >= 0.0) {
                return Err(format!(
                    "transmitter {} has sigma_m = {}; it must be finite and >= 0",
                    t.id, t.sigma_m
                ));
            }
            Ok(Transmitter {
                id: t.id,
                position_m: Vector2::new(t.x, t.y),
                covariance_m2: Matrix2::identity() * (t.sigma_m * t.sigma_m),
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let observation = match (req.bearings, req.angles) {
        (Some(b), None) => {
            let mut next_label = 0u16;
            Observation::Bearings(
                b.iter()
                    .map(|b| Bearing {
                        source: match b.id {
                            Some(id) => Source::Known(id),
                            None => {
                                next_label += 1;
                                Source::Unknown(next_label - 1)
                            }
                        },
                        bearing_rad: b.rad,
                    })
                    .collect(),
            )
        }
        (None, Some(a)) => {
            let mut labels: BTreeMap<String, u16> = BTreeMap::new();
            let mut source = |s: &SourceJson| match s {
                SourceJson::Known(id) => Source::Known(*id),
                SourceJson::Label(l) => {
                    let next = labels.len() as u16;
                    Source::Unknown(*labels.entry(l.clone()).or_insert(next))
                }
            };
            Observation::Angles(
                a.iter()
                    .map(|a| Angle {
                        a: source(&a.a),
                        b: source(&a.b),
                        angle_rad: a.rad,
                    })
                    .collect(),
            )
        }
        (Some(_), Some(_)) => return Err("give either \"bearings\" or \"angles\", not both".into()),
        (None, None) => return Err("missing \"bearings\" or \"angles\"".into()),
    };
    let mut options = FixOptions {
        bearing_stddev_rad: req.sigma_rad,
        ..FixOptions::default()
    };
    if let Some(n) = req.max_iterations {
        options.max_iterations = n;
    }
    Ok(FixRequest {
        transmitters,
        observation,
        prior_m: Vector2::new(req.prior.x, req.prior.y),
        receiver_id: req.receiver_id,
        options,
    })
}

/// Answers one `fix` request line with one JSON response object.
pub fn fix_response(line: &str) -> Value {
    let request = match fix_request(line) {
        Ok(r) => r,
        Err(error) => return json!({"status": FixStatus::InvalidInput.as_str(), "error": error}),
    };
    match solve(&request) {
        Ok(fix) => json!({
            "status": "ok",
            "x": fix.position_m.x,
            "y": fix.position_m.y,
            "heading": fix.heading_rad,
            "covariance": [fix.covariance_m2[(0, 0)], fix.covariance_m2[(0, 1)], fix.covariance_m2[(1, 0)], fix.covariance_m2[(1, 1)]],
            "rms_residual": fix.rms_residual_rad,
            "gdop": fix.gdop,
            "iterations": fix.iterations,
            "ids": fix.transmitter_ids,
        }),
        Err(e) => fix_error_json(&e),
    }
}

fn fix_error_json(e: &FixError) -> Value {
    let mut v = json!({"status": e.status().as_str(), "error": e.to_string()});
    if let FixError::Ambiguous { assignments, .. } = e {
        v["assignments"] = json!(assignments);
    }
    v
}

/// `formation fix`: one response line per request line; blank lines are skipped.
pub fn run_fix(input: impl BufRead, mut output: impl Write) -> Result<usize, CliError> {
    let mut count = 0;
    for line in input.lines() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let response = fix_response(&line);
        serde_json::to_writer(&mut output, &response).map_err(io::Error::other)?;
        output.write_all(b"\n")?;
        count += 1;
    }
    output.flush()?;
    Ok(count)
}

// ---------------------------------------------------------------- trajectory

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrajectoryJson {
    times: Vec<f64>,
    waypoints: Vec<Vec<f64>>,
    #[serde(default)]
    start_velocity: Option<Vec<f64>>,
    #[serde(default)]
    end_velocity: Option<Vec<f64>>,
    #[serde(default = "default_rate_hz")]
    rate_hz: f64,
}

fn default_rate_hz() -> f64 {
    50.0
}

/// `formation trajectory`: plans the minimum-jerk quintic of one JSON request.
pub fn run_trajectory(mut input: impl io::Read, mut output: impl Write) -> Result<(), CliError> {
    let mut text = String::new();
    input.read_to_string(&mut text)?;
    let req: TrajectoryJson =
        serde_json::from_str(&text).map_err(|e| CliError::Input(e.to_string()))?;
    let dim = req.waypoints.first().map_or(0, Vec::len);
    let request = TrajectoryRequest {
        times_s: req.times,
        waypoints_m: req.waypoints,
        start_velocity_mps: req.start_velocity.unwrap_or_else(|| vec![0.0; dim]),
        end_velocity_mps: req.end_velocity.unwrap_or_else(|| vec![0.0; dim]),
    };
    let trajectory = plan(&request).map_err(|e| CliError::Input(e.to_string()))?;
    let samples = trajectory
        .sample(req.rate_hz)
        .map_err(|e| CliError::Input(e.to_string()))?;
    let segments: Vec<Value> = trajectory
        .segments()
        .iter()
        .map(|s| json!({"t0": s.t0_s, "t1": s.t1_s, "coefficients": s.coefficients}))
        .collect();
    let samples: Vec<Value> = samples
        .iter()
        .map(|s| json!({"t": s.t_s, "p": s.position_m, "v": s.velocity_mps, "a": s.acceleration_mps2, "j": s.jerk_mps3}))
        .collect();
    let out = json!({
        "segments": segments,
        "samples": samples,
        "max_speed": trajectory.max_speed().value,
        "max_accel": trajectory.max_acceleration().value,
    });
    serde_json::to_writer(&mut output, &out).map_err(io::Error::other)?;
    output.write_all(b"\n")?;
    output.flush()?;
    Ok(())
}

// ---------------------------------------------------------------- plan

/// Overrides of the configuration that `formation plan` takes as flags.
#[derive(Debug, Clone, Default)]
pub struct PlanOverrides {
    /// `--rounds`.
    pub rounds: Option<usize>,
    /// `--noise-deg`.
    pub noise_deg: Option<f64>,
    /// `--seed`.
    pub seed: Option<u64>,
    /// `--scheme`.
    pub scheme: Option<String>,
}

/// Reads the plan configuration (the built-in Table A1 without a file) and applies
/// the flags, validating them as the parameters they stand for.
pub fn plan_config(
    config_text: Option<(&str, &str)>,
    o: &PlanOverrides,
) -> Result<PlanConfig, CliError> {
    use crate::params::{read_params_yaml, ParamMap, ParamValue};
    let (text, name) =
        config_text.unwrap_or((crate::config::TABLE_A1_YAML, "config/cumcm_table_a1.yaml"));
    let mut map = ParamMap::new();
    read_params_yaml(text, name, "/formation_plan", &mut map).map_err(ConfigError::from)?;
    if let Some(r) = o.rounds {
        map.insert(
            "simulation.rounds".into(),
            ParamValue::Integer(r.min(i64::MAX as usize) as i64),
        );
    }
    if let Some(n) = o.noise_deg {
        map.insert("simulation.bearing_noise_deg".into(), ParamValue::Double(n));
    }
    if let Some(s) = o.seed {
        map.insert(
            "simulation.seed".into(),
            ParamValue::Integer(s.min(i64::MAX as u64) as i64),
        );
    }
    if let Some(s) = &o.scheme {
        map.insert("simulation.scheme".into(), ParamValue::String(s.clone()));
    }
    Ok(PlanConfig::from_params(&map)?)
}

/// `formation plan`: runs the simulation and writes a line per round and a summary.
pub fn run_plan(
    config: PlanConfig,
    json_lines: bool,
    mut output: impl Write,
) -> Result<(), CliError> {
    let mut sim = Simulation::new(config)?;
    let mut write_error: Option<io::Error> = None;
    let write_round = |r: &RoundReport, out: &mut dyn Write| -> io::Result<()> {
        if json_lines {
            serde_json::to_writer(&mut *out, r).map_err(io::Error::other)?;
            writeln!(out)
        } else {
            let tx: Vec<String> = r
                .transmitters
                .iter()
                .map(|id| format!("FY{id:02}"))
                .collect();
            writeln!(
                out,
                "round {:>3}  transmitters {:<24}  max radial {:>10.3e} m  max angular {:>10.3e} deg  rms {:>10.3e} m  max {:>10.3e} m{}",
                r.round,
                tx.join(" "),
                r.errors.max_radial_error_m,
                r.errors.max_angular_error_deg,
                r.errors.rms_position_error_m,
                r.errors.max_position_error_m,
                if r.failed_receivers > 0 { format!("  ({} receivers failed)", r.failed_receivers) } else { String::new() }
            )
        }
    };
    if !json_lines {
        let e = sim.errors();
        writeln!(
            output,
            "initial  {} UAVs  max radial {:.3e} m  max angular {:.3e} deg  rms {:.3e} m  max {:.3e} m",
            sim.formation().uav_count(),
            e.max_radial_error_m,
            e.max_angular_error_deg,
            e.rms_position_error_m,
            e.max_position_error_m
        )?;
    }
    let summary = sim.run(|r| {
        if write_error.is_none() {
            if let Err(e) = write_round(r, &mut output) {
                write_error = Some(e);
            }
        }
    })?;
    if let Some(e) = write_error {
        return Err(e.into());
    }
    if json_lines {
        serde_json::to_writer(&mut output, &json!({ "summary": summary }))
            .map_err(io::Error::other)?;
        writeln!(output)?;
    } else {
        let f = summary.final_errors;
        writeln!(
            output,
            "final    scheme {}  rounds {}  max radial {:.3e} m  max angular {:.3e} deg  rms {:.3e} m  max {:.3e} m",
            summary.scheme, summary.rounds, f.max_radial_error_m, f.max_angular_error_deg, f.rms_position_error_m, f.max_position_error_m
        )?;
    }
    output.flush()?;
    Ok(())
}
