//! Passive fix (`fix::solve`): issue 5 wants <= 1 us median with 3-4
//! transmitters. Table A1 geometry: FY00 at the origin, FY01 at (100, 0), ring
//! slots every 40 degrees on the 100 m circle; the receiver FY02 really stands
//! at polar (98 m, 40.10 deg) and starts from its slot.
//!
//! Before timing, the inputs and our solutions are written to
//! `$CARGO_TARGET_DIR/fix_inputs.json` (default `target/`), so that
//! `benches/scipy_fix.py` solves exactly the same problems and checks it finds
//! the same answers.

use criterion::{criterion_group, Criterion};
use formation_keeping::fix::{
    solve, Angle, Bearing, FixOptions, FixRequest, Observation, Source, Transmitter,
};
use formation_keeping::geometry::{wrap_angle_rad, Polar};
use formation_keeping::UavId;
use nalgebra::Vector2;
use std::hint::black_box;

/// The receiver's unknown heading, radians.
const HEADING_RAD: f64 = 0.4;
/// Fixed "noise" on the bearings, degrees (a few tenths of the 0.1 deg sensor
/// sigma), so the least-squares problem has a residual and is not trivially
/// exact. Hard-coded rather than random: SciPy gets the very same numbers.
const NOISE_DEG: [f64; 4] = [0.03, -0.05, 0.04, -0.02];

fn slot(id: UavId) -> Vector2<f64> {
    if id == 0 {
        Vector2::zeros()
    } else {
        Polar::from_deg(100.0, 40.0 * f64::from(id - 1)).to_cartesian()
    }
}

fn receiver_truth() -> Vector2<f64> {
    Polar::from_deg(98.0, 40.10).to_cartesian()
}

/// Signed bearings from FY02 (truth) to `ids` at their slots, with the fixed noise.
fn bearings(ids: &[UavId]) -> Vec<Bearing> {
    let p = receiver_truth();
    ids.iter()
        .zip(NOISE_DEG)
        .map(|(&id, noise_deg)| {
            let d = slot(id) - p;
            Bearing {
                source: Source::Known(id),
                bearing_rad: wrap_angle_rad(d.y.atan2(d.x) - HEADING_RAD + noise_deg.to_radians()),
            }
        })
        .collect()
}

/// The contest's form: unsigned angles between every pair of bearings.
fn all_pair_angles(b: &[Bearing]) -> Vec<Angle> {
    let mut out = Vec::new();
    for (i, x) in b.iter().enumerate() {
        for y in &b[i + 1..] {
            out.push(Angle {
                a: x.source,
                b: y.source,
                angle_rad: wrap_angle_rad(x.bearing_rad - y.bearing_rad).abs(),
            });
        }
    }
    out
}

fn request(ids: &[UavId], angles: bool) -> FixRequest {
    let b = bearings(ids);
    FixRequest {
        transmitters: ids
            .iter()
            .map(|&id| Transmitter::exact(id, slot(id)))
            .collect(),
        observation: if angles {
            Observation::Angles(all_pair_angles(&b))
        } else {
            Observation::Bearings(b)
        },
        prior_m: slot(2),
        receiver_id: Some(2),
        options: FixOptions::default(),
    }
}

const THREE: [UavId; 3] = [0, 1, 5];
const FOUR: [UavId; 4] = [0, 1, 5, 7];

/// Writes the signed-bearing cases and our answers for `benches/scipy_fix.py`.
fn write_inputs() {
    let cases: Vec<serde_json::Value> = [("bearings_3tx", &THREE[..]), ("bearings_4tx", &FOUR[..])]
        .iter()
        .map(|&(name, ids)| {
            let req = request(ids, false);
            let fix = solve(&req).expect("the Table A1 fix is well posed");
            let Observation::Bearings(b) = &req.observation else {
                unreachable!("built as bearings")
            };
            serde_json::json!({
                "name": name,
                "transmitters_m": req.transmitters.iter()
                    .map(|t| [t.position_m.x, t.position_m.y]).collect::<Vec<_>>(),
                "bearings_rad": b.iter().map(|b| b.bearing_rad).collect::<Vec<_>>(),
                "prior_m": [req.prior_m.x, req.prior_m.y],
                "rust_solution": {
                    "x_m": fix.position_m.x,
                    "y_m": fix.position_m.y,
                    "heading_rad": fix.heading_rad,
                    "iterations": fix.iterations,
                },
            })
        })
        .collect();
    let dir = std::env::var("CARGO_TARGET_DIR").unwrap_or_else(|_| "target".into());
    std::fs::create_dir_all(&dir).expect("the target directory can be created");
    let path = std::path::Path::new(&dir).join("fix_inputs.json");
    let text = serde_json::to_string_pretty(&serde_json::json!({ "cases": cases }))
        .expect("plain numbers serialise");
    std::fs::write(&path, text).expect("fix_inputs.json can be written");
}

fn bench_fix(c: &mut Criterion) {
    let mut group = c.benchmark_group("fix");
    for (name, ids, angles) in [
        ("bearings_3tx", &THREE[..], false),
        ("bearings_4tx", &FOUR[..], false),
        ("angles_3tx", &THREE[..], true),
        ("angles_4tx", &FOUR[..], true),
    ] {
        let req = request(ids, angles);
        solve(&req).expect("the Table A1 fix is well posed");
        group.bench_function(name, |b| b.iter(|| solve(black_box(&req))));
    }
    group.finish();
}

criterion_group!(benches, bench_fix);

fn main() {
    write_inputs();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
