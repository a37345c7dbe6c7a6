//! The `formation` command-line tool's commands, as functions over readers and
//! writers so that tests drive them without a process.
//!
//! - `fix`: JSON Lines in, one response per line out; a bad line gets an
//!   `invalid_input` response and the next line is read.
//! - `trajectory`: one JSON request in, one JSON plan out.
//! - `plan`: the round-by-round simulation, as text or JSON Lines.
//! - `types`: every published topic's ROS type and its REP-2011 hash.

use crate::config::{ConfigError, PlanConfig};
use crate::fix::{
    solve, Angle, Bearing, FixError, FixOptions, FixRequest, FixStatus, Observation, Source,
    Transmitter,
};
use crate::plot::{ErrorPoint, PlotData, Track};
use crate::simulation::{FormationErrors, RoundReport, Simulation, SimulationError};
use crate::trajectory::{plan, TrajectoryRequest};
use crate::type_hash::{published_hashes, TypeHashError};
use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::{self, BufRead, Read, Write};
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
    /// A type could not be described or hashed.
    #[error(transparent)]
    TypeHash(#[from] TypeHashError),
    /// The picture could not be drawn or written.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
}

// ---------------------------------------------------------------- types

/// `formation types`: one line per published topic, `topic type hash`
/// (aligned), or with `json` one JSON object per topic (`topic`, `type`,
/// `hash`, `user_data`, `by`).
pub fn run_types(mut output: impl Write, json: bool) -> Result<(), CliError> {
    let rows = published_hashes()?;
    let topic_width = rows.iter().map(|(p, _)| p.topic.len()).max().unwrap_or(0);
    let type_width = rows
        .iter()
        .map(|(p, _)| p.type_name.len())
        .max()
        .unwrap_or(0);
    for (p, hash) in rows {
        if json {
            let line = json!({
                "topic": p.topic,
                "type": p.type_name,
                "hash": hash.to_string(),
                "user_data": hash.user_data(),
                "by": p.by,
            });
            writeln!(output, "{line}")?;
        } else {
            writeln!(
                output,
                "{:topic_width$}  {:type_width$}  {hash}",
                p.topic, p.type_name
            )?;
        }
    }
    output.flush()?;
    Ok(())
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
    /// 1-sigma bearing noise, rad; the solver's default (0.1 deg) when absent.
    #[serde(default)]
    sigma_rad: Option<f64>,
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

/// An angle's end: a known number, a label naming an unknown transmitter (the same
/// label in several angles is the same transmitter), or null (an unknown
/// transmitter of its own).
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum SourceJson {
    Known(u16),
    Label(String),
    Unnamed(()),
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
    let too_many = || format!("more than {} unknown transmitters in one request", u16::MAX);
    let observation = match (req.bearings, req.angles) {
        (Some(b), None) => {
            let mut next_label = 0u16;
            let mut bearings = Vec::with_capacity(b.len());
            for b in &b {
                let source = match b.id {
                    Some(id) => Source::Known(id),
                    None => {
                        let label = next_label;
                        next_label = next_label.checked_add(1).ok_or_else(too_many)?;
                        Source::Unknown(label)
                    }
                };
                bearings.push(Bearing {
                    source,
                    bearing_rad: b.rad,
                });
            }
            Observation::Bearings(bearings)
        }
        (None, Some(a)) => {
            let mut labels: BTreeMap<String, u16> = BTreeMap::new();
            let mut unnamed = 0usize;
            let mut source = |s: &SourceJson| -> Result<Source, String> {
                Ok(match s {
                    SourceJson::Known(id) => Source::Known(*id),
                    SourceJson::Label(l) => {
                        let next = u16::try_from(labels.len() + unnamed).map_err(|_| too_many())?;
                        Source::Unknown(*labels.entry(l.clone()).or_insert(next))
                    }
                    SourceJson::Unnamed(()) => {
                        let next = u16::try_from(labels.len() + unnamed).map_err(|_| too_many())?;
                        unnamed += 1;
                        Source::Unknown(next)
                    }
                })
            };
            let mut angles = Vec::with_capacity(a.len());
            for a in &a {
                angles.push(Angle {
                    a: source(&a.a)?,
                    b: source(&a.b)?,
                    angle_rad: a.rad,
                });
            }
            Observation::Angles(angles)
        }
        (Some(_), Some(_)) => return Err("give either \"bearings\" or \"angles\", not both".into()),
        (None, None) => return Err("missing \"bearings\" or \"angles\"".into()),
    };
    let mut options = FixOptions::default();
    if let Some(sigma) = req.sigma_rad {
        options.bearing_stddev_rad = sigma;
    }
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

/// The longest request `formation fix` (a line) or `formation trajectory`
/// (the whole input) reads: 16 MiB, far above any formation's request.
pub const MAX_REQUEST_BYTES: usize = 16 << 20;

/// Skips the rest of a line (through its newline) without keeping it.
fn skip_line(input: &mut impl BufRead) -> io::Result<()> {
    loop {
        let buf = input.fill_buf()?;
        if buf.is_empty() {
            return Ok(());
        }
        if let Some(i) = buf.iter().position(|&b| b == b'\n') {
            input.consume(i + 1);
            return Ok(());
        }
        let n = buf.len();
        input.consume(n);
    }
}

/// `formation fix`: one response line per request line; blank lines are skipped.
///
/// Each response is flushed as soon as it is written, so a client can send one
/// request and wait for its answer. A line that is not UTF-8, or longer than
/// [`MAX_REQUEST_BYTES`] (its rest is skipped, not kept), gets an
/// `invalid_input` response like any other malformed line.
pub fn run_fix(mut input: impl BufRead, mut output: impl Write) -> Result<usize, CliError> {
    let mut count = 0;
    let mut raw = Vec::new();
    loop {
        raw.clear();
        if (&mut input)
            .take(MAX_REQUEST_BYTES as u64 + 1)
            .read_until(b'\n', &mut raw)?
            == 0
        {
            break;
        }
        let ended = raw.last() == Some(&b'\n');
        let too_long = raw.len() - usize::from(ended) > MAX_REQUEST_BYTES;
        let response = match std::str::from_utf8(&raw) {
            _ if too_long => json!({
                "status": FixStatus::InvalidInput.as_str(),
                "error": format!("the line is longer than {MAX_REQUEST_BYTES} bytes"),
            }),
            Ok(line) if line.trim().is_empty() => continue,
            Ok(line) => fix_response(line),
            Err(e) => json!({
                "status": FixStatus::InvalidInput.as_str(),
                "error": format!("the line is not UTF-8: {e}"),
            }),
        };
        serde_json::to_writer(&mut output, &response).map_err(io::Error::other)?;
        output.write_all(b"\n")?;
        output.flush()?;
        count += 1;
        // Answered first: a line that never ends (`< /dev/zero`) is skipped
        // for as long as it lasts, but its client has its answer.
        if too_long && !ended {
            skip_line(&mut input)?;
        }
    }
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
pub fn run_trajectory(input: impl io::Read, mut output: impl Write) -> Result<(), CliError> {
    let mut bytes = Vec::new();
    input
        .take(MAX_REQUEST_BYTES as u64 + 1)
        .read_to_end(&mut bytes)?;
    if bytes.len() > MAX_REQUEST_BYTES {
        return Err(CliError::Input(format!(
            "the request is longer than {MAX_REQUEST_BYTES} bytes"
        )));
    }
    let text = String::from_utf8(bytes)
        .map_err(|e| CliError::Input(format!("the request is not UTF-8: {e}")))?;
    let req: TrajectoryJson =
        serde_json::from_str(&text).map_err(|e| CliError::Input(e.to_string()))?;
    let dim = req.waypoints.first().map_or(0, Vec::len);
    if !(2..=3).contains(&dim) {
        return Err(CliError::Input(format!(
            "waypoints have {dim} coordinates; formation trajectory plans in 2 or 3 dimensions"
        )));
    }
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
    /// `--drop`.
    pub drop_probability: Option<f64>,
    /// `--scheme`.
    pub scheme: Option<String>,
    /// `--formation`: `cumcm` (Table A1), `cone` (the CUMCM cone, 10 % deviations) or
    /// `random` (the Table A1 circle with Gaussian deviations, 5 m and 2 deg).
    pub formation: Option<String>,
    /// `--clusters`.
    pub clusters: Option<usize>,
}

/// The built-in formations `--formation` names.
pub const FORMATIONS: &[&str] = &["cumcm", "cone", "random"];

/// The node name `formation plan` reads its parameter file as: sections `/**`
/// and `/formation_plan` apply.
pub const PLAN_NODE_NAME: &str = "/formation_plan";

/// Reads the plan configuration (the built-in Table A1 without a file) and applies
/// the flags, validating them as the parameters they stand for.
pub fn plan_config(
    config_text: Option<(&str, &str)>,
    o: &PlanOverrides,
) -> Result<PlanConfig, CliError> {
    use crate::params::{read_params_yaml, ParamMap, ParamValue};
    if config_text.is_some() && o.formation.is_some() {
        return Err(CliError::Input(
            "give --config or --formation, not both".into(),
        ));
    }
    let (text, name) =
        config_text.unwrap_or((crate::config::TABLE_A1_YAML, "config/cumcm_table_a1.yaml"));
    let mut map = ParamMap::new();
    read_params_yaml(text, name, PLAN_NODE_NAME, &mut map).map_err(ConfigError::from)?;
    // A file of which no section applies (empty, or only other nodes'
    // sections) would fly the built-in defaults without a word.
    if config_text.is_some() && map.is_empty() {
        return Err(CliError::Input(format!(
            "{name}: no parameters apply to {PLAN_NODE_NAME} (`formation plan` reads the \
             sections `/**` and `{PLAN_NODE_NAME}`)"
        )));
    }
    let clear_initial =
        |map: &mut ParamMap| map.retain(|k, _| !k.starts_with("formation.initial_"));
    match o.formation.as_deref() {
        None | Some("cumcm") => {}
        Some("cone") => {
            clear_initial(&mut map);
            map.insert("formation.shape".into(), ParamValue::String("cone".into()));
            map.insert(
                "formation.initial_relative_deviation".into(),
                ParamValue::Double(0.1),
            );
        }
        Some("random") => {
            clear_initial(&mut map);
            map.insert(
                "formation.shape".into(),
                ParamValue::String("circle".into()),
            );
            map.insert(
                "formation.initial_radial_stddev_m".into(),
                ParamValue::Double(5.0),
            );
            map.insert(
                "formation.initial_angular_stddev_deg".into(),
                ParamValue::Double(2.0),
            );
        }
        Some(other) => {
            return Err(CliError::Input(format!(
                "--formation '{other}' is not one of {}",
                FORMATIONS.join(", ")
            )))
        }
    }
    let integer = |name: &str, v: u64| -> Result<ParamValue, CliError> {
        i64::try_from(v).map(ParamValue::Integer).map_err(|_| {
            CliError::Input(format!(
                "{name} = {v} is out of range: allowed [0, {}]",
                i64::MAX
            ))
        })
    };
    if let Some(r) = o.rounds {
        map.insert("simulation.rounds".into(), integer("--rounds", r as u64)?);
    }
    if let Some(n) = o.noise_deg {
        map.insert("simulation.bearing_noise_deg".into(), ParamValue::Double(n));
    }
    if let Some(seed) = o.seed {
        map.insert("simulation.seed".into(), integer("--seed", seed)?);
    }
    if let Some(p) = o.drop_probability {
        map.insert(
            "simulation.bearing_drop_probability".into(),
            ParamValue::Double(p),
        );
    }
    if let Some(s) = &o.scheme {
        map.insert("simulation.scheme".into(), ParamValue::String(s.clone()));
    }
    if let Some(c) = o.clusters {
        map.insert(
            "formation.clusters".into(),
            integer("--clusters", c as u64)?,
        );
    }
    Ok(PlanConfig::from_params(&map)?)
}

/// `formation plan`: runs the simulation and writes a line per round and a summary.
pub fn run_plan(config: PlanConfig, json_lines: bool, output: impl Write) -> Result<(), CliError> {
    run_plan_with(config, json_lines, &mut PlanExtras::default(), output).map(|_| ())
}

/// What `formation plan` and `formation demo` do beside their output.
#[derive(Default)]
pub struct PlanExtras<'a> {
    /// One progress line a round (or a seed) here: round, elapsed seconds, RMS and
    /// maximum error. `None`: quiet.
    pub progress: Option<&'a mut dyn Write>,
    /// Record the run for [`crate::plot`] (true positions of every UAV every round).
    pub record_plot: bool,
}

/// Writes progress lines with the time since it was made.
struct Progress<'a, 'b> {
    out: Option<&'a mut (dyn Write + 'b)>,
    started: std::time::Instant,
}

impl<'a, 'b> Progress<'a, 'b> {
    fn new(out: Option<&'a mut (dyn Write + 'b)>) -> Self {
        Self {
            out,
            started: std::time::Instant::now(),
        }
    }

    /// `round k/n  elapsed  rms  max`, prefixed by `what` when it is not empty.
    /// Best effort: a progress stream that fails (a closed stderr: `2>&1 >f |
    /// head -1`) is dropped, and the run and its output go on.
    fn line(&mut self, what: &str, k: usize, n: usize, e: &FormationErrors) {
        if self.try_line(what, k, n, e).is_err() {
            self.out = None;
        }
    }

    fn try_line(&mut self, what: &str, k: usize, n: usize, e: &FormationErrors) -> io::Result<()> {
        let Some(out) = self.out.as_mut() else {
            return Ok(());
        };
        let what = if what.is_empty() {
            String::new()
        } else {
            format!("{what} ")
        };
        writeln!(
            out,
            "{what}{k}/{n}  {:.2} s  rms {:.3e} m  max {:.3e} m",
            self.started.elapsed().as_secs_f64(),
            e.rms_position_error_m,
            e.max_position_error_m
        )?;
        out.flush()
    }
}

/// The picture's data of a simulation, before its first round.
fn plot_start(sim: &Simulation, title: String) -> PlotData {
    let mut tracks = Vec::with_capacity(sim.formation().uav_count());
    for (cluster, truth) in sim.formation().clusters.iter().zip(sim.true_positions_m()) {
        for (slot, p) in cluster.members().zip(truth) {
            tracks.push(Track {
                uav_id: slot.id,
                slot_m: [slot.position_m.x, slot.position_m.y],
                positions_m: vec![[p.x, p.y]],
            });
        }
    }
    let e = sim.errors();
    PlotData {
        title,
        tracks,
        transmitters: Vec::new(),
        errors: vec![ErrorPoint {
            rounds_flown: 0,
            rms_position_error_m: e.rms_position_error_m,
            max_position_error_m: e.max_position_error_m,
        }],
    }
}

/// Adds a round to the picture's data.
fn plot_round(data: &mut PlotData, sim: &Simulation, r: &RoundReport) {
    let positions = sim.true_positions_m().iter().flatten();
    for (track, p) in data.tracks.iter_mut().zip(positions) {
        track.positions_m.push([p.x, p.y]);
    }
    data.transmitters.push(r.transmitters.clone());
    data.errors.push(ErrorPoint {
        rounds_flown: r.round,
        rms_position_error_m: r.errors.rms_position_error_m,
        max_position_error_m: r.errors.max_position_error_m,
    });
}

/// [`run_plan`] with progress lines and, when asked, the picture's data.
pub fn run_plan_with(
    config: PlanConfig,
    json_lines: bool,
    extras: &mut PlanExtras<'_>,
    mut output: impl Write,
) -> Result<Option<PlotData>, CliError> {
    let mut sim = Simulation::new(config)?;
    let rounds = sim.config().simulation.rounds;
    let mut progress = Progress::new(extras.progress.as_deref_mut());
    let mut plot = extras.record_plot.then(|| {
        let s = &sim.config().simulation;
        plot_start(
            &sim,
            format!(
                "formation plan: {} UAVs, {} scheme, {rounds} rounds, bearing noise {} deg, seed {}",
                sim.formation().uav_count(),
                s.scheme,
                s.bearing_noise_deg,
                s.seed
            ),
        )
    });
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
    // Step by hand so that a closed output stops the run at once, and flush every
    // round so that a long run shows its progress.
    let initial = sim.errors();
    for _ in 0..rounds {
        let report = sim.step()?;
        write_round(&report, &mut output)?;
        output.flush()?;
        progress.line("round", report.round, rounds, &report.errors);
        if let Some(plot) = plot.as_mut() {
            plot_round(plot, &sim, &report);
        }
    }
    let summary = sim.summary(initial);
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
        if let Some(bound) = summary.estimate_rms_bound_m {
            writeln!(
                output,
                "estimate rms error {:.3e} m; Cramer-Rao bound of the schedule flown {:.3e} m; achieved / bound {:.3}",
                summary.estimate_rms_error_m,
                bound,
                summary.estimate_rms_error_m / bound
            )?;
        }
    }
    output.flush()?;
    Ok(plot)
}

/// `formation plan --compare`: the cooperative and the paper scheme on the same
/// inputs, round by round, side by side.
///
/// `progress` gets a line a round of each scheme.
pub fn run_compare(
    config: PlanConfig,
    json_lines: bool,
    progress: Option<&mut dyn Write>,
    mut output: impl Write,
) -> Result<(), CliError> {
    let mut progress = Progress::new(progress);
    let mut runs = Vec::new();
    for scheme in ["cooperative", "paper"] {
        let mut c = config.clone();
        c.simulation.scheme = scheme.into();
        let total = c.simulation.rounds;
        let mut sim = Simulation::new(c)?;
        let mut rounds = Vec::new();
        let summary = sim.run(|r| {
            rounds.push(r.errors);
            progress.line(&format!("{scheme} round"), r.round, total, &r.errors);
        })?;
        runs.push((scheme, rounds, summary));
    }
    let (cooperative, paper) = (&runs[0], &runs[1]);
    if json_lines {
        for (k, (a, b)) in cooperative.1.iter().zip(&paper.1).enumerate() {
            serde_json::to_writer(
                &mut output,
                &json!({"round": k + 1, "cooperative": a, "paper": b}),
            )
            .map_err(io::Error::other)?;
            writeln!(output)?;
        }
        serde_json::to_writer(
            &mut output,
            &json!({"summary": {"cooperative": cooperative.2, "paper": paper.2}}),
        )
        .map_err(io::Error::other)?;
        writeln!(output)?;
    } else {
        writeln!(
            output,
            "{:>5}  {:>12} {:>12} {:>12}  |  {:>12} {:>12} {:>12}",
            "round",
            "coop rms m",
            "coop max m",
            "coop ang deg",
            "paper rms m",
            "paper max m",
            "paper ang deg"
        )?;
        let i = cooperative.2.initial;
        writeln!(
            output,
            "{:>5}  {:>12.4e} {:>12.4e} {:>12.4e}  |  {:>12.4e} {:>12.4e} {:>12.4e}",
            0,
            i.rms_position_error_m,
            i.max_position_error_m,
            i.max_angular_error_deg,
            i.rms_position_error_m,
            i.max_position_error_m,
            i.max_angular_error_deg
        )?;
        for (k, (a, b)) in cooperative.1.iter().zip(&paper.1).enumerate() {
            writeln!(
                output,
                "{:>5}  {:>12.4e} {:>12.4e} {:>12.4e}  |  {:>12.4e} {:>12.4e} {:>12.4e}",
                k + 1,
                a.rms_position_error_m,
                a.max_position_error_m,
                a.max_angular_error_deg,
                b.rms_position_error_m,
                b.max_position_error_m,
                b.max_angular_error_deg
            )?;
        }
    }
    output.flush()?;
    Ok(())
}

/// What `formation plan --seeds N` found over its seeds.
#[derive(Debug, Clone, Serialize)]
pub struct SweepSummary {
    /// Seeds run.
    pub seeds: usize,
    /// Scheme.
    pub scheme: String,
    /// Median of the final formation RMS position error, metres.
    pub median_final_rms_m: f64,
    /// Largest final RMS position error, metres, and its seed.
    pub worst_final_rms_m: f64,
    /// The seed of the largest final RMS error.
    pub worst_rms_seed: u64,
    /// Largest final position error of any UAV in any run, metres.
    pub worst_final_max_m: f64,
    /// The seed of that largest position error.
    pub worst_max_seed: u64,
    /// Median of the estimate's Cramer-Rao bound (null without noise), metres.
    pub median_bound_m: Option<f64>,
    /// Median of achieved estimate RMS error over its bound (null without noise).
    pub median_efficiency_ratio: Option<f64>,
}

/// The most seeds `formation plan --seeds` runs: a whole simulation each,
/// so more would be days of work (and, past memory, an abort on the
/// summaries' allocation).
pub const MAX_SWEEP_SEEDS: usize = 100_000;

/// `formation plan --seeds N`: runs seeds `seed .. seed + N` and summarises them.
///
/// `progress` gets a line a seed (its final errors).
pub fn run_seeds(
    config: PlanConfig,
    count: usize,
    json_lines: bool,
    progress: Option<&mut dyn Write>,
    mut output: impl Write,
) -> Result<SweepSummary, CliError> {
    if !(1..=MAX_SWEEP_SEEDS).contains(&count) {
        return Err(CliError::Input(format!(
            "--seeds {count}: a sweep runs 1 to {MAX_SWEEP_SEEDS} seeds"
        )));
    }
    let first = config.simulation.seed;
    // Every seed reported must replay with `--seed` (at most i64::MAX, the
    // parameter's range); the sweep's last one included.
    let last = first.checked_add(count as u64 - 1);
    if last.is_none_or(|l| l > i64::MAX as u64) {
        return Err(CliError::Input(format!(
            "--seed {first} with --seeds {count}: the sweep's seeds run past {}, \
             beyond what --seed takes",
            i64::MAX
        )));
    }
    let mut progress = Progress::new(progress);
    let mut finals = Vec::with_capacity(count);
    for k in 0..count as u64 {
        let mut c = config.clone();
        c.simulation.seed = first.saturating_add(k);
        let mut sim = Simulation::new(c)?;
        let summary = sim.run(|_| {})?;
        progress.line(
            &format!("seed {}:", summary.seed),
            k as usize + 1,
            count,
            &summary.final_errors,
        );
        if json_lines {
            serde_json::to_writer(&mut output, &json!({"seed_summary": summary}))
                .map_err(io::Error::other)?;
            writeln!(output)?;
        }
        finals.push(summary);
    }
    let mut rms: Vec<f64> = finals
        .iter()
        .map(|s| s.final_errors.rms_position_error_m)
        .collect();
    let worst_rms = finals.iter().max_by(|a, b| {
        a.final_errors
            .rms_position_error_m
            .total_cmp(&b.final_errors.rms_position_error_m)
    });
    let worst_max = finals.iter().max_by(|a, b| {
        a.final_errors
            .max_position_error_m
            .total_cmp(&b.final_errors.max_position_error_m)
    });
    let mut bounds: Vec<f64> = finals
        .iter()
        .filter_map(|s| s.estimate_rms_bound_m)
        .collect();
    let mut ratios: Vec<f64> = finals
        .iter()
        .filter_map(|s| s.estimate_rms_bound_m.map(|b| s.estimate_rms_error_m / b))
        .collect();
    let sweep = SweepSummary {
        seeds: count,
        scheme: config.simulation.scheme.clone(),
        median_final_rms_m: median(&mut rms),
        worst_final_rms_m: worst_rms.map_or(f64::NAN, |s| s.final_errors.rms_position_error_m),
        worst_rms_seed: worst_rms.map_or(first, |s| s.seed),
        worst_final_max_m: worst_max.map_or(f64::NAN, |s| s.final_errors.max_position_error_m),
        worst_max_seed: worst_max.map_or(first, |s| s.seed),
        median_bound_m: (!bounds.is_empty()).then(|| median(&mut bounds)),
        median_efficiency_ratio: (!ratios.is_empty()).then(|| median(&mut ratios)),
    };
    if json_lines {
        serde_json::to_writer(&mut output, &json!({ "sweep": sweep })).map_err(io::Error::other)?;
        writeln!(output)?;
    } else {
        writeln!(
            output,
            "{} seeds from {first}, scheme {}, {} rounds: final rms median {:.4e} m, worst {:.4e} m (seed {}); worst single UAV {:.4e} m (seed {})",
            count,
            sweep.scheme,
            config.simulation.rounds,
            sweep.median_final_rms_m,
            sweep.worst_final_rms_m,
            sweep.worst_rms_seed,
            sweep.worst_final_max_m,
            sweep.worst_max_seed
        )?;
        if let (Some(b), Some(r)) = (sweep.median_bound_m, sweep.median_efficiency_ratio) {
            writeln!(
                output,
                "estimate: median Cramer-Rao bound of the schedule flown {b:.4e} m; median achieved / bound {r:.3}"
            )?;
        }
    }
    output.flush()?;
    Ok(sweep)
}

fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

// ---------------------------------------------------------------- demo

/// Options of `formation demo`.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Rounds each cluster flies at most (held rounds not counted); `None`:
    /// the configuration's `simulation.rounds`.
    pub rounds: Option<u32>,
    /// Seconds between rounds; `None`: the configuration's
    /// `round_period_s`, else [`DEMO_ROUND_PERIOD_S`].
    pub round_period_s: Option<f64>,
    /// Seconds each UAV takes to fly to its target; `None`: the
    /// configuration's `trajectory_duration_s`, else
    /// [`DEMO_TRAJECTORY_DURATION_S`].
    pub trajectory_duration_s: Option<f64>,
    /// Bearing noise, degrees; `None`: the configuration's
    /// `simulation.bearing_noise_deg`.
    pub noise_deg: Option<f64>,
    /// Seed; `None`: the configuration's `simulation.seed`.
    pub seed: Option<u64>,
    /// Converged when every UAV is this close to its slot, metres.
    pub tolerance_m: f64,
    /// No line a round (only the start and the summary).
    pub quiet: bool,
    /// Record the run for [`crate::plot`].
    pub record_plot: bool,
}

/// What `formation demo` ended with.
#[derive(Debug, Clone)]
pub struct DemoOutcome {
    /// Every UAV within the tolerance of its slot.
    pub converged: bool,
    /// The picture's data, when asked for: true positions and errors as the fake
    /// formation reported them at the start of each round.
    pub plot: Option<PlotData>,
}

/// The demo's round period where neither the flag nor the configuration
/// gives one, s: quicker than the nodes' 2 s default.
pub const DEMO_ROUND_PERIOD_S: f64 = 1.5;

/// The demo's flight time where neither the flag nor the configuration gives
/// one, s: below the round period (the nodes' 5 s default is above it).
pub const DEMO_TRAJECTORY_DURATION_S: f64 = 0.8;

impl Default for DemoOptions {
    fn default() -> Self {
        Self {
            rounds: None,
            round_period_s: None,
            trajectory_duration_s: None,
            noise_deg: None,
            seed: None,
            tolerance_m: 1e-6,
            quiet: false,
            record_plot: false,
        }
    }
}

/// `formation demo`: the whole system over real DDS on loopback, in this
/// process: the fake formation, the leader, and a follower and a trajectory node
/// per ring UAV, all on one DDS participant restricted to 127.0.0.1. Prints a
/// line per round (the progress: errors and elapsed time; none when quiet) and a
/// summary; returns whether the formation converged.
pub fn run_demo(
    config_text: Option<(&str, &str)>,
    o: &DemoOptions,
    mut output: impl Write,
) -> Result<DemoOutcome, CliError> {
    use crate::nodes::{fake_formation_node, follower_node, leader_node, trajectory_node};
    use crate::params::{read_params_yaml, ParamMap, ParamValue};
    use crate::ros::node::NodeSetup;
    use crate::ros_args::{parse_args, Discovery, DiscoveryRange};
    // A signal from here on stops the nodes and gives the summary (before,
    // during the setup of seconds, it killed the demo without one).
    crate::ros::node::catch_stop_signals();
    // Until the formation converges, a stop cut short by the shutdown
    // deadline exits 1, as a demo that did not converge does (and so after
    // the demo returns, until the process exits with its outcome).
    crate::ros::node::set_deadline_exit_status(1);
    if !(o.tolerance_m.is_finite() && o.tolerance_m >= 0.0) {
        return Err(CliError::Input(format!(
            "--tolerance-m {}: a finite distance of at least 0 m",
            o.tolerance_m
        )));
    }
    let (text, name) =
        config_text.unwrap_or((crate::config::TABLE_A1_YAML, "config/cumcm_table_a1.yaml"));
    // A flag given overrides the file; the file's value stands otherwise, and
    // the demo's own defaults where the file gives none.
    let mut flags: Vec<(&str, ParamValue)> = Vec::new();
    if let Some(seed) = o.seed {
        // A ROS 2 integer parameter is an i64: a larger seed is refused, as
        // `formation plan` refuses it, not clamped.
        let seed = i64::try_from(seed).map_err(|_| {
            CliError::Input(format!(
                "--seed {seed}: at most {} (a ROS 2 integer parameter)",
                i64::MAX
            ))
        })?;
        flags.push(("simulation.seed", ParamValue::Integer(seed)));
    }
    if let Some(noise_deg) = o.noise_deg {
        flags.push((
            "simulation.bearing_noise_deg",
            ParamValue::Double(noise_deg),
        ));
        flags.push(("bearing_noise_deg", ParamValue::Double(noise_deg)));
    }
    let mut defaults: Vec<(&str, ParamValue)> = Vec::new();
    for (name, flag, default) in [
        ("round_period_s", o.round_period_s, DEMO_ROUND_PERIOD_S),
        (
            "trajectory_duration_s",
            o.trajectory_duration_s,
            DEMO_TRAJECTORY_DURATION_S,
        ),
    ] {
        match flag {
            Some(v) => flags.push((name, ParamValue::Double(v))),
            None => defaults.push((name, ParamValue::Double(default))),
        }
    }
    // The file's sections for node `fqn` (`/**`, then its own), as a node
    // started with `--params-file` reads them, with the flags over them.
    let params_of = |fqn: &str| -> Result<ParamMap, CliError> {
        let mut m = ParamMap::new();
        read_params_yaml(text, name, fqn, &mut m).map_err(ConfigError::from)?;
        for (k, v) in &defaults {
            m.entry((*k).to_owned()).or_insert_with(|| v.clone());
        }
        for (k, v) in &flags {
            m.insert((*k).to_owned(), v.clone());
        }
        Ok(m)
    };
    let shared = params_of("/formation_demo")?;
    let config = PlanConfig::from_params(&shared)?;
    let formation = config.formation.build()?;
    // Validate every node's parameters before any node starts.
    let start = |e: crate::ros::node::StartError| CliError::Input(e.to_string());
    let (leader_params, _) =
        crate::nodes::leader_node::leader_from_params(&params_of("/leader_assignment_node")?)
            .map_err(start)?;
    // Each UAV's nodes as they will start, with their own sections; the
    // longest flight of them bounds a cluster's silence.
    let mut trajectory_duration_s: f64 = 0.0;
    for slot in formation.clusters.iter().flat_map(|c| c.ring.iter()) {
        if crate::ros::node::stop_requested() {
            break;
        }
        let ns = format!("/fy{:02}", slot.id);
        let with_id = |mut m: ParamMap| {
            m.insert("uav_id".into(), ParamValue::Integer(i64::from(slot.id)));
            m
        };
        let (follower, _, _) = crate::nodes::follower_node::follower_from_params(&with_id(
            params_of(&format!("{ns}/follower_node"))?,
        ))
        .map_err(start)?;
        trajectory_duration_s = trajectory_duration_s.max(follower.trajectory_duration_s);
        crate::nodes::trajectory_node::trajectory_from_params(&with_id(params_of(&format!(
            "{ns}/trajectory_node"
        ))?))
        .map_err(start)?;
    }
    let round_period_s = leader_params.round_period_s;
    // The simulated world's noise and seed, as its node reads them.
    let (world, _) =
        crate::nodes::fake_formation_node::fake_from_params(&params_of("/fake_formation_node")?)
            .map_err(start)?;
    let noise_deg = world.simulation.bearing_noise_deg;
    let seed = world.simulation.seed;
    let rounds_to_fly = match o.rounds {
        Some(r) => r,
        None => u32::try_from(config.simulation.rounds).map_err(|_| {
            CliError::Input(format!(
                "simulation.rounds {}: too many for the demo",
                config.simulation.rounds
            ))
        })?,
    };
    // A signal during the checks: stop before any node starts, with the
    // summary, well inside the shutdown deadline.
    if crate::ros::node::stop_requested() {
        writeln!(output, "interrupted: stopping before any node started")?;
        writeln!(output, "summary: no round was reported (interrupted)")?;
        output.flush()?;
        return Ok(DemoOutcome {
            converged: false,
            plot: None,
        });
    }
    // Self-contained: whatever the environment says, nothing leaves this machine.
    let discovery = Discovery {
        range: DiscoveryRange::Localhost,
        static_peers: Vec::new(),
        warnings: Vec::new(),
    };
    let domain_id = crate::ros_args::env_text("ROS_DOMAIN_ID")
        .and_then(|v| crate::ros_args::domain_id_from_env(v.as_deref()))
        .map_err(|e| CliError::Input(e.to_string()))?;
    // One DDS participant for every node of the demo, as nodes composed in one
    // ROS 2 process share one: RTPS allows at most 120 per domain and host.
    let (context, _) = crate::ros::dds::create_context(domain_id, &discovery)
        .map_err(|e| CliError::Input(e.to_string()))?;
    let setup = |node: &str,
                 namespace: &str,
                 extra: &[(&str, ParamValue)]|
     -> Result<NodeSetup, CliError> {
        let argv: Vec<String> = [
            "--ros-args",
            "-r",
            &format!("__ns:={namespace}"),
            "--disable-stdout-logs",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let mut args = parse_args(&argv, node).map_err(|e| CliError::Input(e.to_string()))?;
        let fqn = match namespace {
            "/" => format!("/{node}"),
            ns => format!("{ns}/{node}"),
        };
        let mut params = params_of(&fqn)?;
        for (k, v) in extra {
            params.insert((*k).to_owned(), v.clone());
        }
        args.params = params;
        Ok(NodeSetup {
            args,
            domain_id,
            discovery: discovery.clone(),
            security: crate::ros::security::SecurityPlan::Off,
            context: Some(context.clone()),
        })
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let outcome = runtime.block_on(async {
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        let stop = |rx: tokio::sync::watch::Receiver<bool>| async move {
            let mut rx = rx;
            let _ = rx.wait_for(|v| *v).await;
        };
        let (report_tx, mut report_rx) = tokio::sync::mpsc::unbounded_channel();
        let mut tasks = Vec::new();
        tasks.push(tokio::spawn(fake_formation_node::run_until(
            setup("fake_formation_node", "/", &[])?,
            stop(stop_rx.clone()),
            Some(report_tx),
        )));
        tasks.push(tokio::spawn(leader_node::run_until(
            setup("leader_assignment_node", "/", &[])?,
            stop(stop_rx.clone()),
        )));
        // Each cluster's followers pool a round once between them.
        let rounds = crate::cooperative::SharedRounds::default();
        // The trajectory nodes read each other's plans in-process.
        let plans = crate::nodes::intra::PlanBoard::new(
            formation
                .clusters
                .iter()
                .flat_map(|c| c.ring.iter().map(|s| s.id)),
        );
        for cluster in &formation.clusters {
            for slot in &cluster.ring {
                let ns = format!("/fy{:02}", slot.id);
                let id = ParamValue::Integer(slot.id as i64);
                // The UAV's target goes to its trajectory node in-process too.
                let (handing, taking) = crate::nodes::intra::target_link();
                tasks.push(tokio::spawn(follower_node::run_composed(
                    setup("follower_node", &ns, &[("uav_id", id.clone())])?,
                    stop(stop_rx.clone()),
                    Some(handing),
                    Some(rounds.clone()),
                )));
                tasks.push(tokio::spawn(trajectory_node::run_composed(
                    setup("trajectory_node", &ns, &[("uav_id", id)])?,
                    stop(stop_rx.clone()),
                    Some(taking),
                    Some(plans.clone()),
                )));
            }
        }
        writeln!(
            output,
            "demo: {} UAVs in {} cluster(s), {} nodes over DDS on 127.0.0.1 (domain {domain_id}), a round every {} s",
            formation.uav_count(),
            formation.clusters.len(),
            tasks.len(),
            round_period_s
        )?;
        let started = std::time::Instant::now();
        let mut converged = false;
        let mut last = None;
        let mut plot = o.record_plot.then(|| PlotData {
            title: format!(
                "formation demo over DDS: {} UAVs, bearing noise {} deg, seed {}",
                formation.uav_count(),
                noise_deg,
                seed
            ),
            tracks: formation
                .clusters
                .iter()
                .flat_map(|c| c.members())
                .map(|s| Track {
                    uav_id: s.id,
                    slot_m: [s.position_m.x, s.position_m.y],
                    positions_m: Vec::new(),
                })
                .collect(),
            ..PlotData::default()
        });
        // Between rounds, four periods and 5 s; before the first, the nodes'
        // start deadline too: every node's endpoints are created on the one
        // participant, and its discovery takes longer the more nodes there are
        // (about 12 s with 100 UAVs on this 2-core machine).
        let wait = std::time::Duration::from_secs_f64(round_period_s * 4.0 + 5.0);
        let first_wait = wait + crate::ros::node::start_timeout();
        let mut reported = false;
        // Rounds each cluster flew: a round held back while a cluster still
        // flies takes a round number but is no round of that cluster's.
        let mut flown: BTreeMap<u16, u32> =
            formation.clusters.iter().map(|c| (c.cluster_id, 0)).collect();
        // A cluster that goes silent while the others fly on (held at most
        // one flight) stops the run as the whole formation's silence does.
        let silent = wait + std::time::Duration::from_secs_f64(trajectory_duration_s);
        let mut last_heard = BTreeMap::new();
        // Ctrl-C or SIGTERM stops the nodes and still gives the summary (the
        // signal arms SHUTDOWN_GRACE for what follows).
        let interrupted = crate::ros::node::shutdown_signal();
        tokio::pin!(interrupted);
        let mut was_interrupted = false;
        loop {
            let next = tokio::select! {
                _ = &mut interrupted => {
                    writeln!(output, "interrupted: stopping the nodes")?;
                    was_interrupted = true;
                    break;
                }
                next = tokio::time::timeout(
                    if reported { wait } else { first_wait },
                    report_rx.recv(),
                ) => next,
            };
            let Ok(Some(r)) = next else {
                break;
            };
            let now = std::time::Instant::now();
            if !reported {
                last_heard = flown.keys().map(|&c| (c, now)).collect();
            }
            last_heard.insert(r.cluster_id, now);
            reported = true;
            let e = r.errors;
            let flown_before = flown.get(&r.cluster_id).copied().unwrap_or(0);
            if let Some(plot) = plot.as_mut() {
                demo_plot_round(plot, &r, flown_before);
            }
            let tx: Vec<String> = r.transmitters.iter().map(|id| format!("FY{id:02}")).collect();
            if !o.quiet {
            writeln!(
                output,
                "round {:>3}  transmitters {:<22}  before it: max radial {:.3e} m  max angular {:.3e} deg  rms {:.3e} m  max {:.3e} m  ({:.1} s)",
                r.round,
                tx.join(" "),
                e.max_radial_error_m,
                e.max_angular_error_deg,
                e.rms_position_error_m,
                e.max_position_error_m,
                started.elapsed().as_secs_f64()
            )?;
            output.flush()?;
            }
            last = Some(e);
            if e.max_position_error_m <= o.tolerance_m {
                converged = true;
                crate::ros::node::set_deadline_exit_status(0);
                break;
            }
            if let Some(n) = flown.get_mut(&r.cluster_id) {
                *n += 1;
            }
            // Each report is of the formation before a round: the one after
            // a cluster's `rounds` rounds is its rounds + 1st.
            if flown.values().all(|&n| n > rounds_to_fly) {
                break;
            }
            if let Some((c, _)) = last_heard.iter().find(|(_, &t)| now - t > silent) {
                writeln!(
                    output,
                    "cluster {c} flew no round for {:.1} s: stopping",
                    silent.as_secs_f64()
                )?;
                break;
            }
        }
        let _ = stop_tx.send(true);
        // The nodes stop together, within 10 s, or 2 s after a signal (inside
        // SHUTDOWN_GRACE, so that the summary is still given); one by one,
        // 5 s each, a stuck one held up the rest.
        let stop_within = std::time::Duration::from_secs(if was_interrupted { 2 } else { 10 });
        let stopping = futures::future::join_all(tasks);
        match tokio::time::timeout(stop_within, stopping).await {
            Ok(ended) => {
                for t in ended {
                    match t {
                        Ok(Ok(())) => {}
                        Ok(Err(e)) => writeln!(output, "a node failed: {e}")?,
                        Err(e) => writeln!(output, "a node panicked: {e}")?,
                    }
                }
            }
            Err(_) => writeln!(
                output,
                "some nodes did not stop within {} s",
                stop_within.as_secs()
            )?,
        }
        match last {
            Some(e) => writeln!(
                output,
                "summary: {} after {:.1} s; max position error {:.3e} m, rms {:.3e} m (tolerance {:.1e} m)",
                if converged { "converged" } else { "NOT converged" },
                started.elapsed().as_secs_f64(),
                e.max_position_error_m,
                e.rms_position_error_m,
                o.tolerance_m
            )?,
            None => writeln!(output, "summary: no round was reported (are the nodes talking?)")?,
        }
        output.flush()?;
        Ok::<DemoOutcome, CliError>(DemoOutcome { converged, plot })
    })?;
    Ok(outcome)
}

/// Adds a round the fake formation reported to the demo's picture: its errors
/// and positions are those before the round, after `rounds_flown` rounds of
/// its cluster (held round numbers are none).
fn demo_plot_round(
    plot: &mut PlotData,
    r: &crate::nodes::fake_formation_node::RoundErrors,
    rounds_flown: u32,
) {
    for track in &mut plot.tracks {
        if let Ok(i) = r
            .true_positions_m
            .binary_search_by_key(&track.uav_id, |(id, _)| *id)
        {
            track.positions_m.push(r.true_positions_m[i].1);
        }
    }
    plot.transmitters.push(r.transmitters.clone());
    plot.errors.push(ErrorPoint {
        rounds_flown: rounds_flown as usize,
        rms_position_error_m: r.errors.rms_position_error_m,
        max_position_error_m: r.errors.max_position_error_m,
    });
}
