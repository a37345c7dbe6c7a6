//! Behavioural tests of the minimum-jerk trajectory planner.
//!
//! Everything the planner claims is verified here independently of its
//! internals: polynomials are re-evaluated from the published coefficients by
//! explicit power sums (not Horner), jerk integrals by exact polynomial
//! integration (not Gauss–Legendre), and optimality by perturbation.
//!
//! Relative errors are stated against the SCALE of the quantity in the
//! instance: for derivative order r (0 position, 1 velocity, 2 acceleration,
//! 3 jerk, 4 snap) the scale is the largest absolute value of that derivative
//! over all axes at five points of every segment (τ = 0, h/4, h/2, 3h/4, h,
//! so both sides of every waypoint), a proxy for its sup norm. An error e in
//! derivative r is reported as e / scale_r.

use formation_keeping::trajectory::*;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::{ChaCha12Rng, ChaCha8Rng};

const TOL: f64 = 1e-9;

// ---------------------------------------------------------------- helpers

/// Coefficient of τⁿ from a highest-power-first array.
fn coef(c: &[f64; 6], n: usize) -> f64 {
    c[5 - n]
}

/// r-th derivative of the quintic at local time τ, by explicit power sum.
fn deriv(c: &[f64; 6], tau: f64, order: usize) -> f64 {
    (order..=5)
        .map(|n| {
            let falling: f64 = ((n - order + 1)..=n).map(|m| m as f64).product();
            falling * coef(c, n) * tau.powi((n - order) as i32)
        })
        .sum()
}

/// Ascending-power polynomial helpers for exact integration.
fn ascending(c: &[f64; 6]) -> Vec<f64> {
    (0..6).map(|n| coef(c, n)).collect()
}

fn poly_deriv(p: &[f64]) -> Vec<f64> {
    p.iter()
        .enumerate()
        .skip(1)
        .map(|(n, &c)| c * n as f64)
        .collect()
}

fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, &x) in a.iter().enumerate() {
        for (j, &y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

fn poly_add(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len().max(b.len())];
    for (i, &x) in a.iter().enumerate() {
        out[i] += x;
    }
    for (i, &y) in b.iter().enumerate() {
        out[i] += y;
    }
    out
}

/// ∫₀ʰ p(τ) dτ exactly (monomial by monomial).
fn integrate(p: &[f64], h: f64) -> f64 {
    p.iter()
        .enumerate()
        .map(|(n, &c)| c * h.powi(n as i32 + 1) / (n as f64 + 1.0))
        .sum()
}

/// ∫₀ʰ f'''(τ) g'''(τ) dτ exactly for ascending polynomials f, g.
fn jerk_inner(f: &[f64], g: &[f64], h: f64) -> f64 {
    let f3 = poly_deriv(&poly_deriv(&poly_deriv(f)));
    let g3 = poly_deriv(&poly_deriv(&poly_deriv(g)));
    integrate(&poly_mul(&f3, &g3), h)
}

/// Exact jerk integral of a piecewise polynomial (per segment, per axis).
fn exact_jerk_integral(pieces: &[Vec<Vec<f64>>], durations: &[f64]) -> f64 {
    pieces
        .iter()
        .zip(durations)
        .map(|(axes, &h)| axes.iter().map(|p| jerk_inner(p, p, h)).sum::<f64>())
        .sum()
}

fn pieces_of(traj: &Trajectory) -> (Vec<Vec<Vec<f64>>>, Vec<f64>) {
    let pieces = traj
        .segments()
        .iter()
        .map(|s| s.coefficients.iter().map(ascending).collect())
        .collect();
    let durations = traj.segments().iter().map(|s| s.t1_s - s.t0_s).collect();
    (pieces, durations)
}

/// Quintic Hermite (ascending) on [0, h] with given end data (test's own copy).
fn hermite(p0: f64, v0: f64, a0: f64, p1: f64, v1: f64, a1: f64, h: f64) -> Vec<f64> {
    let c3 = (20.0 * (p1 - p0) - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h * h)
        / (2.0 * h.powi(3));
    let c4 = (30.0 * (p0 - p1) + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h * h)
        / (2.0 * h.powi(4));
    let c5 = (12.0 * (p1 - p0) - 6.0 * (v1 + v0) * h - (a0 - a1) * h * h) / (2.0 * h.powi(5));
    vec![p0, v0, a0 / 2.0, c3, c4, c5]
}

fn eval_ascending(p: &[f64], tau: f64, order: usize) -> f64 {
    let mut q = p.to_vec();
    for _ in 0..order {
        q = poly_deriv(&q);
    }
    q.iter()
        .enumerate()
        .map(|(n, &c)| c * tau.powi(n as i32))
        .sum()
}

fn random_request<R: Rng>(
    rng: &mut R,
    dimension: usize,
    segments: usize,
    min_duration: f64,
    max_duration: f64,
) -> TrajectoryRequest {
    let mut t = rng.random_range(-50.0..50.0);
    let mut times_s = vec![t];
    for _ in 0..segments {
        t += rng.random_range(min_duration..max_duration);
        times_s.push(t);
    }
    let waypoints_m = (0..=segments)
        .map(|_| {
            (0..dimension)
                .map(|_| rng.random_range(-100.0..100.0))
                .collect()
        })
        .collect();
    let mut velocity = || -> Vec<f64> {
        (0..dimension)
            .map(|_| rng.random_range(-5.0..5.0))
            .collect()
    };
    let start_velocity_mps = velocity();
    let end_velocity_mps = velocity();
    TrajectoryRequest {
        times_s,
        waypoints_m,
        start_velocity_mps,
        end_velocity_mps,
    }
}

/// Seeded random instances: 2-D and 3-D, 1..=50 segments, durations 0.2..5 s.
fn random_instances(seed: u64, count: usize) -> Vec<TrajectoryRequest> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let dimension = rng.random_range(2..=3);
            let segments = rng.random_range(1..=50);
            random_request(&mut rng, dimension, segments, 0.2, 5.0)
        })
        .collect()
}

/// Harsher family: durations log-uniform over 10 ms .. 10 s (ratios up to
/// 1000 between neighbours), 1..=50 segments, 2-D and 3-D.
fn wide_duration_instances(seed: u64, count: usize) -> Vec<TrajectoryRequest> {
    let mut rng = ChaCha12Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let dimension = rng.random_range(2..=3);
            let segments = rng.random_range(1..=50);
            let mut req = random_request(&mut rng, dimension, segments, 0.2, 5.0);
            let mut t = req.times_s[0];
            for k in 1..req.times_s.len() {
                t += 10f64.powf(rng.random_range(-2.0..1.0));
                req.times_s[k] = t;
            }
            req
        })
        .collect()
}

/// Scale of derivative `order`: max |x^(order)| over all axes at τ = 0, h/4,
/// h/2, 3h/4 and h of every segment (see the module header).
fn derivative_scale(traj: &Trajectory, order: usize) -> f64 {
    let mut scale: f64 = 0.0;
    for s in traj.segments() {
        let h = s.t1_s - s.t0_s;
        for c in &s.coefficients {
            for tau in [0.0, 0.25 * h, 0.5 * h, 0.75 * h, h] {
                scale = scale.max(deriv(c, tau, order).abs());
            }
        }
    }
    scale.max(f64::MIN_POSITIVE)
}

/// Worst boundary errors (relative): positions at every waypoint from both
/// sides, start/end velocity, start/end acceleration.
fn boundary_errors(req: &TrajectoryRequest, traj: &Trajectory) -> [f64; 3] {
    let p_scale = derivative_scale(traj, 0);
    let v_scale = derivative_scale(traj, 1);
    let a_scale = derivative_scale(traj, 2);
    let segs = traj.segments();
    let mut pos: f64 = 0.0;
    for (k, s) in segs.iter().enumerate() {
        let h = s.t1_s - s.t0_s;
        for (axis, c) in s.coefficients.iter().enumerate() {
            pos = pos.max((deriv(c, 0.0, 0) - req.waypoints_m[k][axis]).abs());
            pos = pos.max((deriv(c, h, 0) - req.waypoints_m[k + 1][axis]).abs());
        }
    }
    let first = &segs[0];
    let last = &segs[segs.len() - 1];
    let h_last = last.t1_s - last.t0_s;
    let mut vel: f64 = 0.0;
    let mut acc: f64 = 0.0;
    for axis in 0..traj.dimension() {
        vel = vel
            .max((deriv(&first.coefficients[axis], 0.0, 1) - req.start_velocity_mps[axis]).abs());
        vel = vel
            .max((deriv(&last.coefficients[axis], h_last, 1) - req.end_velocity_mps[axis]).abs());
        acc = acc.max(deriv(&first.coefficients[axis], 0.0, 2).abs());
        acc = acc.max(deriv(&last.coefficients[axis], h_last, 2).abs());
    }
    [pos / p_scale, vel / v_scale, acc / a_scale]
}

/// Worst relative jump of derivatives 1..=4 at interior waypoints.
fn continuity_errors(traj: &Trajectory) -> [f64; 4] {
    let mut worst = [0.0f64; 4];
    let segs = traj.segments();
    for order in 1..=4 {
        let scale = derivative_scale(traj, order);
        for pair in segs.windows(2) {
            let h = pair[0].t1_s - pair[0].t0_s;
            for axis in 0..traj.dimension() {
                let left = deriv(&pair[0].coefficients[axis], h, order);
                let right = deriv(&pair[1].coefficients[axis], 0.0, order);
                worst[order - 1] = worst[order - 1].max((left - right).abs() / scale);
            }
        }
    }
    worst
}

fn max3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0].max(b[0]), a[1].max(b[1]), a[2].max(b[2])]
}

fn max4(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0].max(b[0]),
        a[1].max(b[1]),
        a[2].max(b[2]),
        a[3].max(b[3]),
    ]
}

fn valid_request() -> TrajectoryRequest {
    TrajectoryRequest {
        times_s: vec![0.0, 1.0, 2.5],
        waypoints_m: vec![vec![0.0, 0.0], vec![1.0, 2.0], vec![3.0, 1.0]],
        start_velocity_mps: vec![0.0, 0.0],
        end_velocity_mps: vec![0.0, 0.0],
    }
}

// ---------------------------------------------- boundary conditions, continuity

#[test]
fn passes_through_every_waypoint_and_meets_boundary_velocity_and_zero_acceleration() {
    let mut worst = [0.0; 3];
    for req in random_instances(1, 300) {
        let traj = plan(&req).expect("valid request plans");
        assert_eq!(traj.segment_count(), req.times_s.len() - 1);
        assert_eq!(traj.dimension(), req.waypoints_m[0].len());
        worst = max3(worst, boundary_errors(&req, &traj));
    }
    println!(
        "worst relative boundary errors (random, 1..50 segments): position {:.3e}, velocity {:.3e}, acceleration {:.3e}",
        worst[0], worst[1], worst[2]
    );
    assert!(worst.iter().all(|&e| e <= TOL), "{worst:?}");
}

#[test]
fn velocity_acceleration_jerk_and_snap_are_continuous_at_interior_waypoints() {
    let mut worst = [0.0; 4];
    for req in random_instances(2, 300) {
        let traj = plan(&req).expect("valid request plans");
        worst = max4(worst, continuity_errors(&traj));
    }
    println!(
        "worst relative continuity errors (random, 1..50 segments): velocity {:.3e}, acceleration {:.3e}, jerk {:.3e}, snap {:.3e}",
        worst[0], worst[1], worst[2], worst[3]
    );
    assert!(worst.iter().all(|&e| e <= TOL), "{worst:?}");
}

/// With neighbouring durations up to 1000x apart, positions, velocities,
/// accelerations and their continuity keep the 1e-9 bound. Jerk and snap on a
/// 10 ms segment are, in any (p, v, a) Hermite representation in f64, the
/// residue of terms ~|v|/h³ and ~|v|/h⁴ that cancel by up to 1e8 (measured
/// on the worst knot of seed 20: terms ~4e3 summing to ~1.6e-5), so their
/// floor is ε·1e8 ≈ 1e-8 of the global scale: the bounds there are 1e-8 for
/// jerk and 1e-6 for snap, and the measured values are printed.
#[test]
fn boundary_and_continuity_hold_with_durations_spanning_three_decades() {
    let mut boundary = [0.0; 3];
    let mut continuity = [0.0; 4];
    for req in wide_duration_instances(20, 300) {
        let traj = plan(&req).expect("valid request plans");
        boundary = max3(boundary, boundary_errors(&req, &traj));
        continuity = max4(continuity, continuity_errors(&traj));
    }
    println!(
        "durations 10 ms..10 s: worst relative boundary pos/vel/acc {:.3e} {:.3e} {:.3e}; continuity vel/acc/jerk/snap {:.3e} {:.3e} {:.3e} {:.3e}",
        boundary[0], boundary[1], boundary[2], continuity[0], continuity[1], continuity[2], continuity[3]
    );
    assert!(boundary.iter().all(|&e| e <= TOL), "{boundary:?}");
    assert!(
        continuity[0] <= TOL && continuity[1] <= TOL,
        "{continuity:?}"
    );
    assert!(
        continuity[2] <= 1e-8 && continuity[3] <= 1e-6,
        "{continuity:?}"
    );
}

#[test]
fn jerk_and_snap_really_jump_for_a_non_optimal_c2_spline() {
    // Guards the continuity test itself: the checker must see the jumps of a
    // C² Hermite spline whose interior (v, a) are not the optimum.
    let req = random_instances(3, 1).remove(0);
    let traj = plan(&req).unwrap();
    if traj.segment_count() < 2 {
        return;
    }
    let (mut pieces, durations) = pieces_of(&traj);
    // Perturb the velocity at waypoint 1, axis 0.
    let bump_end = hermite(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, durations[0]);
    let bump_start = hermite(0.0, 1.0, 0.0, 0.0, 0.0, 0.0, durations[1]);
    pieces[0][0] = poly_add(&pieces[0][0], &bump_end);
    pieces[1][0] = poly_add(&pieces[1][0], &bump_start);
    let snap_left = eval_ascending(&pieces[0][0], durations[0], 4);
    let snap_right = eval_ascending(&pieces[1][0], 0.0, 4);
    let scale = derivative_scale(&traj, 4);
    assert!((snap_left - snap_right).abs() / scale > 1e-3);
}

// ---------------------------------------------------------------- arrival

#[test]
fn arrives_exactly_at_the_predefined_time() {
    for req in random_instances(4, 100) {
        let traj = plan(&req).unwrap();
        let t_end = *req.times_s.last().unwrap();
        assert_eq!(traj.arrival_time_s().to_bits(), t_end.to_bits());
        assert_eq!(traj.start_time_s().to_bits(), req.times_s[0].to_bits());
        assert_eq!(
            traj.segments().last().unwrap().t1_s.to_bits(),
            t_end.to_bits()
        );
        let s = traj.state_at(t_end);
        assert_eq!(s.t_s, t_end);
        assert_eq!(&s.position_m, req.waypoints_m.last().unwrap());
        assert_eq!(s.velocity_mps, req.end_velocity_mps);
        assert!(s.acceleration_mps2.iter().all(|&a| a == 0.0));
        // Just before the arrival, the polynomial is already there.
        let before = traj.state_at(t_end - 1e-9);
        for (x, w) in before
            .position_m
            .iter()
            .zip(req.waypoints_m.last().unwrap())
        {
            assert!((x - w).abs() < 1e-6);
        }
    }
}

#[test]
fn states_are_clamped_outside_the_planned_interval() {
    let req = valid_request();
    let traj = plan(&req).unwrap();
    let before = traj.state_at(-10.0);
    assert_eq!(before, traj.state_at(0.0));
    assert_eq!(before.t_s, 0.0);
    assert_eq!(before.position_m, req.waypoints_m[0]);
    assert_eq!(before.velocity_mps, req.start_velocity_mps);
    let after = traj.state_at(1e9);
    let at_end = traj.state_at(2.5);
    // Holding after the arrival: the end state with no jerk; at the arrival
    // itself the jerk is the plan's as it ends.
    assert_eq!(
        after,
        formation_keeping::trajectory::State {
            jerk_mps3: vec![0.0; 2],
            ..at_end.clone()
        }
    );
    assert!(at_end.jerk_mps3.iter().any(|j| j.abs() > 1.0), "{at_end:?}");
    assert_eq!(after.position_m, req.waypoints_m[2]);
    assert_eq!(traj.state_at(f64::NAN), traj.state_at(0.0));
    assert_eq!(traj.state_at(f64::INFINITY), after);
    assert_eq!(traj.state_at(f64::NEG_INFINITY), before);
}

#[test]
fn state_at_interior_waypoint_times_is_the_waypoint_and_matches_coefficients() {
    for req in random_instances(5, 50) {
        let traj = plan(&req).unwrap();
        for (k, (&t, w)) in req.times_s.iter().zip(&req.waypoints_m).enumerate() {
            let s = traj.state_at(t);
            for (x, y) in s.position_m.iter().zip(w) {
                assert!((x - y).abs() <= 1e-12 * 100.0, "waypoint {k}");
            }
        }
        // Mid-segment: state_at agrees with the published coefficients.
        for seg in traj.segments() {
            let tm = 0.5 * (seg.t0_s + seg.t1_s);
            let s = traj.state_at(tm);
            let tau = tm - seg.t0_s;
            for (axis, c) in seg.coefficients.iter().enumerate() {
                let expect = [
                    deriv(c, tau, 0),
                    deriv(c, tau, 1),
                    deriv(c, tau, 2),
                    deriv(c, tau, 3),
                ];
                let got = [
                    s.position_m[axis],
                    s.velocity_mps[axis],
                    s.acceleration_mps2[axis],
                    s.jerk_mps3[axis],
                ];
                for (e, g) in expect.iter().zip(got) {
                    assert!((e - g).abs() <= 1e-9 * (1.0 + e.abs()));
                }
            }
        }
    }
}

#[test]
fn segment_lookup_finds_the_right_segment_for_clustered_and_uneven_knots() {
    // A long segment, then 200 tiny ones, then medium ones: uniform time
    // buckets hold very different numbers of segments.
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut durations = vec![1000.0];
    durations.extend((0..200).map(|_| rng.random_range(1e-3..2e-3)));
    durations.extend((0..50).map(|_| rng.random_range(1.0..20.0)));
    durations.push(3000.0);
    let mut times_s = vec![-5.0];
    for d in &durations {
        times_s.push(times_s.last().unwrap() + d);
    }
    let n = times_s.len();
    let req = TrajectoryRequest {
        times_s: times_s.clone(),
        waypoints_m: (0..n)
            .map(|k| vec![(k as f64 * 0.7).sin(), k as f64 * 0.01])
            .collect(),
        start_velocity_mps: vec![0.0, 0.0],
        end_velocity_mps: vec![0.0, 0.0],
    };
    let traj = plan(&req).unwrap();
    for (k, seg) in traj.segments().iter().enumerate() {
        for frac in [0.0, 0.1, 0.5, 0.9] {
            let t = seg.t0_s + frac * (seg.t1_s - seg.t0_s);
            // Linear scan: the last segment starting at or before t.
            let expected = traj.segments().iter().rposition(|s| s.t0_s <= t).unwrap();
            assert_eq!(expected, k);
            let st = traj.state_at(t);
            let tau = t - seg.t0_s;
            for (axis, c) in seg.coefficients.iter().enumerate() {
                let p = deriv(c, tau, 0);
                assert!(
                    (st.position_m[axis] - p).abs() <= 1e-9 * (1.0 + p.abs()),
                    "segment {k}"
                );
            }
        }
        // Interior knots belong to the segment they start.
        let st = traj.state_at(seg.t0_s);
        assert_eq!(st.t_s, seg.t0_s);
        for (axis, w) in req.waypoints_m[k].iter().enumerate() {
            assert!((st.position_m[axis] - w).abs() <= 1e-12);
        }
    }
}

#[test]
fn evaluate_into_matches_state_at_and_reuses_the_buffer() {
    let req = random_instances(6, 1).remove(0);
    let traj = plan(&req).unwrap();
    let mut out = State::zeros(traj.dimension());
    let ptr = out.position_m.as_ptr();
    let (t0, t1) = (traj.start_time_s(), traj.arrival_time_s());
    for i in 0..=1000 {
        let t = t0 - 1.0 + (t1 - t0 + 2.0) * i as f64 / 1000.0;
        traj.evaluate_into(t, &mut out);
        assert_eq!(out, traj.state_at(t));
    }
    assert_eq!(ptr, out.position_m.as_ptr(), "no reallocation");
    // A wrongly sized buffer is fixed, not a panic.
    let mut wrong = State::zeros(7);
    traj.evaluate_into(t0, &mut wrong);
    assert_eq!(wrong, traj.state_at(t0));
}

#[test]
fn coefficients_are_highest_power_first_in_local_time() {
    let req = valid_request();
    let traj = plan(&req).unwrap();
    for (k, seg) in traj.segments().iter().enumerate() {
        assert_eq!(seg.t0_s, req.times_s[k]);
        assert_eq!(seg.t1_s, req.times_s[k + 1]);
        for (axis, c) in seg.coefficients.iter().enumerate() {
            // Constant term (last) is the waypoint at local time 0.
            assert_eq!(c[5], req.waypoints_m[k][axis]);
        }
    }
    let first = &traj.segments()[0];
    assert_eq!(first.coefficients[0][4], req.start_velocity_mps[0]);
    assert_eq!(first.coefficients[0][3], 0.0); // a0 / 2
}

// ---------------------------------------------------------------- optimality

#[test]
fn jerk_integral_equals_exact_polynomial_integration() {
    for req in random_instances(7, 100) {
        let traj = plan(&req).unwrap();
        let (pieces, durations) = pieces_of(&traj);
        let exact = exact_jerk_integral(&pieces, &durations);
        let got = traj.jerk_integral();
        assert!((got - exact).abs() <= 1e-10 * exact, "{got} vs {exact}");
    }
}

#[test]
fn no_admissible_bump_lowers_the_jerk_integral() {
    // δ(τ) = c·τ³(h−τ)³ keeps position, velocity and acceleration at both
    // ends of its segment, so the perturbed trajectory is still admissible.
    let mut rng = ChaCha12Rng::seed_from_u64(8);
    let mut trials = 0;
    for req in random_instances(9, 60) {
        let traj = plan(&req).unwrap();
        let optimum = traj.jerk_integral();
        let (pieces, durations) = pieces_of(&traj);
        for _ in 0..20 {
            let k = rng.random_range(0..durations.len());
            let h = durations[k];
            let mut perturbed = pieces.clone();
            for axis_poly in perturbed[k].iter_mut() {
                // Amplitudes over many decades relative to the jerk scale.
                let c = rng.random_range(-1.0..1.0) * 10f64.powf(rng.random_range(-6.0..1.0))
                    / h.powi(6)
                    * 100.0;
                let bump = vec![
                    0.0,
                    0.0,
                    0.0,
                    c * h.powi(3),
                    -3.0 * c * h * h,
                    3.0 * c * h,
                    -c,
                ];
                // Position, velocity and acceleration of δ vanish at both ends.
                for order in 0..=2 {
                    let size = c.abs() * h.powi(6 - order as i32);
                    assert!(eval_ascending(&bump, 0.0, order).abs() <= 1e-9 * size);
                    assert!(eval_ascending(&bump, h, order).abs() <= 1e-9 * size);
                }
                *axis_poly = poly_add(axis_poly, &bump);
            }
            let value = exact_jerk_integral(&perturbed, &durations);
            assert!(value >= optimum * (1.0 - 1e-12), "{value} < {optimum}");
            trials += 1;
        }
    }
    assert!(trials >= 1000);
}

#[test]
fn no_perturbation_of_interior_hermite_data_lowers_the_jerk_integral() {
    // Changing (v_k, a_k) at interior waypoints and re-interpolating the two
    // adjacent segments gives another admissible C² trajectory through the
    // waypoints. Also checks first-order optimality: the directional
    // derivative 2∫x*'''δ''' vanishes relative to sqrt(J*·J(δ)).
    let mut rng = ChaCha12Rng::seed_from_u64(10);
    let mut worst_directional: f64 = 0.0;
    let mut trials = 0;
    for req in random_instances(11, 80) {
        let traj = plan(&req).unwrap();
        let n = traj.segment_count();
        if n < 2 {
            continue;
        }
        let optimum = traj.jerk_integral();
        let (pieces, durations) = pieces_of(&traj);
        let v_scale = derivative_scale(&traj, 1);
        let a_scale = derivative_scale(&traj, 2);
        for _ in 0..20 {
            let mut delta: Vec<Vec<Vec<f64>>> = vec![vec![vec![0.0; 6]; traj.dimension()]; n];
            let all_knots = rng.random_bool(0.5);
            let single = rng.random_range(1..n);
            let magnitude = 10f64.powf(rng.random_range(-6.0..0.0));
            for knot in 1..n {
                if !all_knots && knot != single {
                    continue;
                }
                let (before, after) = delta.split_at_mut(knot);
                let axes = before[knot - 1].iter_mut().zip(after[0].iter_mut());
                for (left_poly, right_poly) in axes {
                    let dv = rng.random_range(-1.0..1.0) * magnitude * v_scale;
                    let da = rng.random_range(-1.0..1.0) * magnitude * a_scale;
                    let left = hermite(0.0, 0.0, 0.0, 0.0, dv, da, durations[knot - 1]);
                    let right = hermite(0.0, dv, da, 0.0, 0.0, 0.0, durations[knot]);
                    *left_poly = poly_add(left_poly, &left);
                    *right_poly = poly_add(right_poly, &right);
                }
            }
            let perturbed: Vec<Vec<Vec<f64>>> = pieces
                .iter()
                .zip(&delta)
                .map(|(p, d)| p.iter().zip(d).map(|(a, b)| poly_add(a, b)).collect())
                .collect();
            // Still passes through the waypoints with the boundary data.
            for (k, seg) in perturbed.iter().enumerate() {
                for (axis, p) in seg.iter().enumerate() {
                    let w0 = req.waypoints_m[k][axis];
                    let w1 = req.waypoints_m[k + 1][axis];
                    assert!((eval_ascending(p, 0.0, 0) - w0).abs() < 1e-9 * 100.0);
                    assert!((eval_ascending(p, durations[k], 0) - w1).abs() < 1e-9 * 100.0);
                }
            }
            let value = exact_jerk_integral(&perturbed, &durations);
            assert!(value >= optimum * (1.0 - 1e-12), "{value} < {optimum}");

            let delta_energy = exact_jerk_integral(&delta, &durations);
            let directional: f64 = pieces
                .iter()
                .zip(&delta)
                .zip(&durations)
                .map(|((p, d), &h)| {
                    p.iter()
                        .zip(d)
                        .map(|(a, b)| 2.0 * jerk_inner(a, b, h))
                        .sum::<f64>()
                })
                .sum();
            let relative = directional.abs() / (optimum * delta_energy).sqrt();
            worst_directional = worst_directional.max(relative);
            trials += 1;
        }
    }
    println!("worst relative directional derivative of the jerk integral: {worst_directional:.3e}");
    assert!(trials >= 1000);
    assert!(worst_directional <= 1e-8, "{worst_directional}");
}

// ---------------------------------------------------------------- closed forms

#[test]
fn single_rest_to_rest_segment_is_the_classic_minimum_jerk_profile() {
    let (t0, duration, distance) = (2.0, 3.7, 5.0);
    let req = TrajectoryRequest {
        times_s: vec![t0, t0 + duration],
        waypoints_m: vec![vec![1.0, -2.0], vec![1.0 + distance, -2.0 - 2.0 * distance]],
        start_velocity_mps: vec![0.0, 0.0],
        end_velocity_mps: vec![0.0, 0.0],
    };
    let traj = plan(&req).unwrap();
    let c = &traj.segments()[0].coefficients[0];
    let expect = [
        6.0 * distance / duration.powi(5),
        -15.0 * distance / duration.powi(4),
        10.0 * distance / duration.powi(3),
        0.0,
        0.0,
        1.0,
    ];
    for (g, e) in c.iter().zip(expect) {
        assert!((g - e).abs() <= 1e-12 * (1.0 + e.abs()), "{c:?}");
    }
    for i in 0..=100 {
        let s = i as f64 / 100.0;
        let st = traj.state_at(t0 + s * duration);
        let x = 1.0 + distance * (10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5));
        let v = distance / duration * (30.0 * s * s - 60.0 * s.powi(3) + 30.0 * s.powi(4));
        assert!((st.position_m[0] - x).abs() <= 1e-12 * distance);
        assert!((st.velocity_mps[0] - v).abs() <= 1e-12 * distance);
    }
    // Classic jerk integral: 720 L² / T⁵ per axis.
    let expected_j = 720.0 * (distance * distance + 4.0 * distance * distance) / duration.powi(5);
    assert!((traj.jerk_integral() - expected_j).abs() <= 1e-12 * expected_j);
}

#[test]
fn max_speed_and_acceleration_of_rest_to_rest_segment_match_closed_forms() {
    let (duration, distance) = (4.0, 10.0);
    let req = TrajectoryRequest {
        times_s: vec![0.0, duration],
        waypoints_m: vec![vec![0.0], vec![distance]],
        start_velocity_mps: vec![0.0],
        end_velocity_mps: vec![0.0],
    };
    let traj = plan(&req).unwrap();
    let speed = traj.max_speed();
    assert!((speed.value - 1.875 * distance / duration).abs() <= 1e-12 * distance);
    assert!((speed.t_s - duration / 2.0).abs() <= 1e-9);
    let acc = traj.max_acceleration();
    let expected = 10.0 / 3f64.sqrt() * distance / (duration * duration);
    assert!((acc.value - expected).abs() <= 1e-12 * expected);
    // Two equal peaks at s = 1/2 ∓ √3/6: the earliest is reported.
    let s_peak = 0.5 - 3f64.sqrt() / 6.0;
    assert!((acc.t_s - s_peak * duration).abs() <= 1e-7, "{}", acc.t_s);
}

/// 10,000 segments with jittered uneven durations (ratio up to 3 between
/// neighbours), as times in `[0, total]`.
fn jittered_times(rng: &mut ChaCha8Rng, segments: usize, total: f64) -> Vec<f64> {
    let raw: Vec<f64> = (0..segments).map(|_| rng.random_range(0.5..1.5)).collect();
    let sum: f64 = raw.iter().sum();
    let mut times = vec![0.0];
    let mut t = 0.0;
    for d in &raw[..segments - 1] {
        t += d / sum * total;
        times.push(t);
    }
    times.push(total);
    times
}

#[test]
fn ten_thousand_segments_plan_with_tight_boundary_and_continuity_errors() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for dimension in [2, 3] {
        let req = random_request(&mut rng, dimension, 10_000, 0.2, 5.0);
        let start = std::time::Instant::now();
        let traj = plan(&req).unwrap();
        let elapsed = start.elapsed();
        assert_eq!(traj.segment_count(), 10_000);
        let b = boundary_errors(&req, &traj);
        let c = continuity_errors(&traj);
        println!(
            "10,000 segments {dimension}-D planned in {elapsed:?}; boundary pos/vel/acc {:.3e} {:.3e} {:.3e}; continuity vel/acc/jerk/snap {:.3e} {:.3e} {:.3e} {:.3e}",
            b[0], b[1], b[2], c[0], c[1], c[2], c[3]
        );
        assert!(b.iter().chain(c.iter()).all(|&e| e <= TOL), "{b:?} {c:?}");
    }
}

/// Plans through `segments` waypoints of the classic profile and returns the
/// worst relative errors of position, velocity, acceleration and jerk against
/// the closed form, and the planned and closed-form jerk integrals.
fn classic_profile_errors(segments: usize, seed: u64) -> ([f64; 4], f64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (total, lengths) = (600.0, [40.0, -25.0, 7.0]);
    let times = jittered_times(&mut rng, segments, total);
    let profile = |t: f64, order: usize| -> f64 {
        let s = t / total;
        match order {
            0 => 10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5),
            1 => (30.0 * s * s - 60.0 * s.powi(3) + 30.0 * s.powi(4)) / total,
            2 => (60.0 * s - 180.0 * s * s + 120.0 * s.powi(3)) / total.powi(2),
            _ => (60.0 - 360.0 * s + 360.0 * s * s) / total.powi(3),
        }
    };
    let req = TrajectoryRequest {
        waypoints_m: times
            .iter()
            .map(|&t| lengths.iter().map(|l| l * profile(t, 0)).collect())
            .collect(),
        times_s: times,
        start_velocity_mps: vec![0.0; 3],
        end_velocity_mps: vec![0.0; 3],
    };
    let traj = plan(&req).unwrap();
    // Sup norms of the closed-form derivatives for the largest axis.
    let scales = [
        40.0,
        1.875 * 40.0 / total,
        10.0 / 3f64.sqrt() * 40.0 / total.powi(2),
        60.0 * 40.0 / total.powi(3),
    ];
    let mut worst = [0.0f64; 4];
    for i in 0..=20_000 {
        let t = total * i as f64 / 20_000.0;
        let s = traj.state_at(t);
        for (axis, l) in lengths.iter().enumerate() {
            let got = [
                s.position_m[axis],
                s.velocity_mps[axis],
                s.acceleration_mps2[axis],
                s.jerk_mps3[axis],
            ];
            for order in 0..4 {
                let err = (got[order] - l * profile(t, order)).abs() / scales[order];
                worst[order] = worst[order].max(err);
            }
        }
    }
    let expected_j: f64 = lengths.iter().map(|l| 720.0 * l * l / total.powi(5)).sum();
    (worst, traj.jerk_integral(), expected_j)
}

#[test]
fn waypoints_on_the_classic_profile_reproduce_it_up_to_data_precision() {
    // A single quintic x(t) = L(10s³ − 15s⁴ + 6s⁵), s = t/T, has zero velocity
    // and acceleration at both ends, passes through its own samples and is C∞:
    // it is THE minimiser, so a many-segment plan must reproduce it.
    //
    // Limit of any method: waypoints are rounded to ε·|x| (ε = 2.2e-16), and
    // the exact minimiser for the rounded data wiggles through that noise at
    // spacing T/λ, so derivative r can only match to ~ε·λʳ relative. The
    // tolerance is therefore max(1e-9, 100·ε·λʳ): 1e-9 for everything at
    // λ = 30, and for position and velocity at λ = 10,000.
    for segments in [30, 10_000] {
        let (worst, planned_j, expected_j) = classic_profile_errors(segments, 13);
        println!(
            "classic profile over {segments} segments, worst relative error pos/vel/acc/jerk: {:?}",
            worst.map(|e| format!("{e:.3e}"))
        );
        let lambda = segments as f64;
        for (order, &err) in worst.iter().enumerate() {
            let tol = TOL.max(100.0 * f64::EPSILON * lambda.powi(order as i32));
            assert!(
                err <= tol,
                "{segments} segments, order {order}: {err} > {tol}"
            );
        }
        let tol_j = 3.0 * TOL.max(100.0 * f64::EPSILON * lambda.powi(3));
        assert!((planned_j - expected_j).abs() <= tol_j * expected_j);
        // The closed form is admissible, so the plan can never beat it by
        // more than the data rounding allows.
        assert!(planned_j <= expected_j * (1.0 + tol_j));
    }
}

#[test]
fn collinear_constant_speed_waypoints_give_the_constant_velocity_line() {
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let times = jittered_times(&mut rng, 10_000, 2_000.0);
    let (origin, velocity) = ([3.0, -1.0, 10.0], [1.5, -0.5, 0.25]);
    let req = TrajectoryRequest {
        waypoints_m: times
            .iter()
            .map(|&t| (0..3).map(|i| origin[i] + velocity[i] * t).collect())
            .collect(),
        times_s: times.clone(),
        start_velocity_mps: velocity.to_vec(),
        end_velocity_mps: velocity.to_vec(),
    };
    let traj = plan(&req).unwrap();
    let mut worst_pos: f64 = 0.0;
    let mut worst_vel: f64 = 0.0;
    let mut worst_acc: f64 = 0.0;
    for i in 0..=50_000 {
        let t = 2_000.0 * i as f64 / 50_000.0;
        let s = traj.state_at(t);
        for axis in 0..3 {
            worst_pos =
                worst_pos.max((s.position_m[axis] - origin[axis] - velocity[axis] * t).abs());
            worst_vel = worst_vel.max((s.velocity_mps[axis] - velocity[axis]).abs());
            worst_acc = worst_acc.max(s.acceleration_mps2[axis].abs());
        }
    }
    println!("constant-velocity line, 10,000 segments: worst |Δp| {worst_pos:.3e} m, |Δv| {worst_vel:.3e} m/s, |a| {worst_acc:.3e} m/s²");
    let (pos_scale, vel_scale) = (3010.0, 1.5);
    assert!(worst_pos <= TOL * pos_scale);
    assert!(worst_vel <= TOL * vel_scale);
    assert!(worst_acc <= TOL * vel_scale);
    assert!(traj.jerk_integral() <= 1e-12);
}

// ---------------------------------------------------------------- sampling

#[test]
fn sampling_on_grid_includes_both_ends_without_duplicates() {
    let req = valid_request(); // 0 .. 2.5 s
    let traj = plan(&req).unwrap();
    let samples = traj.sample(2.0).unwrap();
    let times: Vec<f64> = samples.iter().map(|s| s.t_s).collect();
    assert_eq!(times, vec![0.0, 0.5, 1.0, 1.5, 2.0, 2.5]);
    assert_eq!(samples.last().unwrap().position_m, req.waypoints_m[2]);
    assert_eq!(samples[0].position_m, req.waypoints_m[0]);
}

#[test]
fn sampling_appends_an_off_grid_arrival_as_the_last_sample() {
    let req = valid_request();
    let traj = plan(&req).unwrap();
    let samples = traj.sample(0.8).unwrap(); // grid 0, 1.25, 2.5 — on grid
    assert_eq!(samples.len(), 3);
    let samples = traj.sample(1.0).unwrap(); // grid 0, 1, 2; then 2.5 appended
    let times: Vec<f64> = samples.iter().map(|s| s.t_s).collect();
    assert_eq!(times, vec![0.0, 1.0, 2.0, 2.5]);
    let samples = traj.sample(0.1).unwrap(); // only T0, then arrival
    let times: Vec<f64> = samples.iter().map(|s| s.t_s).collect();
    assert_eq!(times, vec![0.0, 2.5]);
}

#[test]
fn sample_times_are_computed_from_the_index_not_accumulated() {
    let mut req = valid_request();
    req.times_s = vec![100.0, 101.0, 103.7];
    let traj = plan(&req).unwrap();
    let rate = 50.0;
    let samples = traj.sample(rate).unwrap();
    // 3.7 s at 50 Hz: indices 0..=185 on the grid (185/50 = 3.7).
    let on_grid = (0..)
        .take_while(|&i| 100.0 + (i as f64) / rate <= 103.7)
        .count();
    let expected_len = on_grid + usize::from(100.0 + ((on_grid - 1) as f64) / rate < 103.7);
    assert_eq!(samples.len(), expected_len);
    for (i, s) in samples.iter().enumerate().take(on_grid) {
        assert_eq!(s.t_s.to_bits(), (100.0 + (i as f64) / rate).to_bits());
    }
    assert_eq!(samples.last().unwrap().t_s, 103.7);
    assert!(samples.windows(2).all(|w| w[0].t_s < w[1].t_s));
}

#[test]
fn sampling_rejects_zero_negative_and_non_finite_rates() {
    let traj = plan(&valid_request()).unwrap();
    for rate in [0.0, -1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        match traj.sample(rate) {
            Err(TrajectoryError::InvalidSampleRate { rate_hz }) => {
                assert!(rate_hz.to_bits() == rate.to_bits())
            }
            other => panic!("rate {rate}: {other:?}"),
        }
    }
    let message = traj.sample(0.0).unwrap_err().to_string();
    assert!(
        message.contains("0 Hz") && message.contains("greater than 0"),
        "{message}"
    );
}

#[test]
fn sampling_refuses_more_than_the_maximum_number_of_samples() {
    let traj = plan(&valid_request()).unwrap(); // 2.5 s
    let rate = (MAX_SAMPLES as f64) / 2.5 * 1.5;
    match traj.sample(rate) {
        Err(TrajectoryError::TooManySamples { max, needed, .. }) => {
            assert_eq!(max, MAX_SAMPLES);
            assert!(needed > MAX_SAMPLES as f64);
        }
        other => panic!("{other:?}"),
    }
    assert!(traj.sample(f64::MAX).is_err());
    // Just under the cap still works.
    let ok = traj.sample(1000.0).unwrap();
    assert_eq!(ok.len(), 2501);
}

// ---------------------------------------------------------------- limits

/// Dense brute-force maximum of speed or acceleration norm.
fn brute_force_max(traj: &Trajectory, per_segment: usize, acceleration: bool) -> Extremum {
    let mut best = Extremum {
        value: -1.0,
        t_s: 0.0,
    };
    for seg in traj.segments() {
        for i in 0..=per_segment {
            let t = seg.t0_s + (seg.t1_s - seg.t0_s) * i as f64 / per_segment as f64;
            let s = traj.state_at(t);
            let v = if acceleration {
                s.acceleration_norm_mps2()
            } else {
                s.speed_mps()
            };
            if v > best.value {
                best = Extremum { value: v, t_s: t };
            }
        }
    }
    best
}

#[test]
fn limit_check_reports_the_worst_violation_and_its_time_like_dense_sampling() {
    for (n, req) in random_instances(15, 40).into_iter().enumerate() {
        let traj = plan(&req).unwrap();
        for acceleration in [false, true] {
            let found = if acceleration {
                traj.max_acceleration()
            } else {
                traj.max_speed()
            };
            let brute = brute_force_max(&traj, 2000, acceleration);
            // Sampling can only underestimate the true maximum.
            assert!(
                found.value >= brute.value * (1.0 - 1e-12),
                "instance {n}: {found:?} < {brute:?}"
            );
            assert!(
                found.value <= brute.value * (1.0 + 1e-5),
                "instance {n}: {found:?} >> {brute:?}"
            );
            // The reported time really attains the value.
            let at = traj.state_at(found.t_s);
            let v = if acceleration {
                at.acceleration_norm_mps2()
            } else {
                at.speed_mps()
            };
            assert!((v - found.value).abs() <= 1e-12 * found.value);
            // Same place as the brute-force peak, unless two peaks nearly tie.
            let brute_at_found_time_close = (found.t_s - brute.t_s).abs() <= 1e-2;
            let near_tie = {
                let b = traj.state_at(brute.t_s);
                let bv = if acceleration {
                    b.acceleration_norm_mps2()
                } else {
                    b.speed_mps()
                };
                bv >= found.value * (1.0 - 1e-5)
            };
            assert!(
                brute_at_found_time_close || near_tie,
                "{found:?} vs {brute:?}"
            );
        }
        let speed = traj.max_speed().value;
        let acc = traj.max_acceleration().value;
        let limits = Limits {
            max_speed_mps: 0.8 * speed,
            max_acceleration_mps2: 0.5 * acc,
        };
        let report = traj.check_limits(&limits);
        assert!(!report.is_within());
        assert!(!report.speed.is_within() && !report.acceleration.is_within());
        let brute_speed = brute_force_max(&traj, 2000, false);
        let excess = report.speed.excess.unwrap();
        assert!((excess - (brute_speed.value - limits.max_speed_mps)).abs() <= 1e-5 * speed);
        assert_eq!(report.speed.worst, traj.max_speed());
        assert_eq!(report.speed.limit, limits.max_speed_mps);
        let excess = report.acceleration.excess.unwrap();
        assert!((excess - 0.5 * acc).abs() <= 1e-12 * acc);
        assert_eq!(report.acceleration.worst, traj.max_acceleration());
    }
}

#[test]
fn limit_check_within_limits_reports_no_excess() {
    let traj = plan(&random_instances(16, 1).remove(0)).unwrap();
    let limits = Limits {
        max_speed_mps: traj.max_speed().value * 1.01,
        max_acceleration_mps2: traj.max_acceleration().value * 1.01,
    };
    let report = traj.check_limits(&limits);
    assert!(report.is_within());
    assert_eq!(report.speed.excess, None);
    assert_eq!(report.acceleration.excess, None);
    // A NaN limit can never be met (fail closed).
    let report = traj.check_limits(&Limits {
        max_speed_mps: f64::NAN,
        ..limits
    });
    assert!(!report.is_within());
    assert_eq!(report.speed.excess, Some(f64::INFINITY));
}

// ---------------------------------------------------------------- validation

#[test]
fn rejects_fewer_than_two_waypoints() {
    let mut req = valid_request();
    req.times_s.truncate(1);
    req.waypoints_m.truncate(1);
    let err = plan(&req).unwrap_err();
    assert_eq!(err, TrajectoryError::TooFewWaypoints { count: 1, min: 2 });
    assert!(err.to_string().contains("1 waypoints") && err.to_string().contains("at least 2"));
    req.times_s.clear();
    req.waypoints_m.clear();
    assert_eq!(
        plan(&req).unwrap_err(),
        TrajectoryError::TooFewWaypoints { count: 0, min: 2 }
    );
}

#[test]
fn rejects_times_and_waypoints_of_different_lengths() {
    let mut req = valid_request();
    req.times_s.push(4.0);
    let err = plan(&req).unwrap_err();
    assert_eq!(
        err,
        TrajectoryError::LengthMismatch {
            times: 4,
            waypoints: 3
        }
    );
    assert!(err.to_string().contains('4') && err.to_string().contains('3'));
}

#[test]
fn rejects_zero_dimensions() {
    let req = TrajectoryRequest {
        times_s: vec![0.0, 1.0],
        waypoints_m: vec![vec![], vec![]],
        start_velocity_mps: vec![],
        end_velocity_mps: vec![],
    };
    assert_eq!(plan(&req).unwrap_err(), TrajectoryError::ZeroDimension);
}

#[test]
fn rejects_inconsistent_waypoint_dimensions() {
    let mut req = valid_request();
    req.waypoints_m[2] = vec![1.0, 2.0, 3.0];
    let err = plan(&req).unwrap_err();
    assert_eq!(
        err,
        TrajectoryError::InconsistentDimension {
            index: 2,
            expected: 2,
            got: 3
        }
    );
    assert!(
        err.to_string()
            .contains("waypoints_m[2] has 3 axes, expected 2"),
        "{err}"
    );
}

#[test]
fn rejects_boundary_velocities_of_the_wrong_dimension() {
    let mut req = valid_request();
    req.start_velocity_mps = vec![0.0];
    assert_eq!(
        plan(&req).unwrap_err(),
        TrajectoryError::VelocityDimensionMismatch {
            which: BoundaryVelocity::Start,
            expected: 2,
            got: 1
        }
    );
    let mut req = valid_request();
    req.end_velocity_mps = vec![0.0; 3];
    let err = plan(&req).unwrap_err();
    assert_eq!(
        err,
        TrajectoryError::VelocityDimensionMismatch {
            which: BoundaryVelocity::End,
            expected: 2,
            got: 3
        }
    );
    assert!(
        err.to_string()
            .contains("end_velocity_mps has 3 axes, expected 2"),
        "{err}"
    );
}

#[test]
fn rejects_non_finite_values_naming_index_axis_and_value() {
    let mut req = valid_request();
    req.times_s[1] = f64::NAN;
    assert!(matches!(
        plan(&req).unwrap_err(),
        TrajectoryError::NonFiniteTime { index: 1, value } if value.is_nan()
    ));
    let mut req = valid_request();
    req.waypoints_m[2][1] = f64::INFINITY;
    let err = plan(&req).unwrap_err();
    assert_eq!(
        err,
        TrajectoryError::NonFiniteWaypoint {
            index: 2,
            axis: 1,
            value: f64::INFINITY
        }
    );
    assert!(err.to_string().contains("waypoints_m[2][1] = inf"), "{err}");
    let mut req = valid_request();
    req.start_velocity_mps[1] = f64::NEG_INFINITY;
    assert_eq!(
        plan(&req).unwrap_err(),
        TrajectoryError::NonFiniteVelocity {
            which: BoundaryVelocity::Start,
            axis: 1,
            value: f64::NEG_INFINITY
        }
    );
    let mut req = valid_request();
    req.end_velocity_mps[0] = f64::NAN;
    assert!(matches!(
        plan(&req).unwrap_err(),
        TrajectoryError::NonFiniteVelocity {
            which: BoundaryVelocity::End,
            axis: 0,
            ..
        }
    ));
}

#[test]
fn rejects_times_that_do_not_strictly_increase() {
    for bad in [1.0, 0.5] {
        let mut req = valid_request();
        req.times_s = vec![0.0, 1.0, bad];
        let err = plan(&req).unwrap_err();
        assert_eq!(
            err,
            TrajectoryError::TimesNotIncreasing {
                index: 2,
                previous_index: 1,
                previous: 1.0,
                value: bad
            }
        );
        assert!(
            err.to_string().contains(&format!("times_s[2] = {bad} s")),
            "{err}"
        );
    }
}

#[test]
fn rejects_durations_that_overflow_or_are_absurdly_uneven() {
    let mut req = valid_request();
    req.times_s = vec![-1e308, 0.0, 1e308];
    assert!(matches!(
        plan(&req).unwrap_err(),
        TrajectoryError::DurationOverflow { .. }
    ));
    let mut req = valid_request();
    req.times_s = vec![0.0, 1e-300, 1.0];
    assert!(matches!(
        plan(&req).unwrap_err(),
        TrajectoryError::DurationRatioOutOfRange { segment: 0, .. }
    ));
    let mut req = valid_request();
    req.waypoints_m[1] = vec![1e200, 0.0];
    assert!(matches!(
        plan(&req).unwrap_err(),
        TrajectoryError::MagnitudeOutOfRange { .. }
    ));
}

// ---------------------------------------------------------------- robustness

fn all_finite(s: &State) -> bool {
    s.t_s.is_finite()
        && s.position_m
            .iter()
            .chain(&s.velocity_mps)
            .chain(&s.acceleration_mps2)
            .chain(&s.jerk_mps3)
            .all(|x| x.is_finite())
}

fn check_no_nan(traj: &Trajectory) {
    let (t0, t1) = (traj.start_time_s(), traj.arrival_time_s());
    for i in 0..=64 {
        let t = t0 + (t1 - t0) * i as f64 / 64.0;
        let s = traj.state_at(t);
        assert!(!s
            .position_m
            .iter()
            .chain(&s.velocity_mps)
            .chain(&s.acceleration_mps2)
            .chain(&s.jerk_mps3)
            .any(|x| x.is_nan()));
    }
    assert!(!traj.jerk_integral().is_nan());
    let report = traj.check_limits(&Limits {
        max_speed_mps: 1.0,
        max_acceleration_mps2: 1.0,
    });
    assert!(!report.speed.worst.value.is_nan() && !report.speed.worst.t_s.is_nan());
    assert!(!report.acceleration.worst.value.is_nan() && !report.acceleration.worst.t_s.is_nan());
}

fn physical_request() -> impl Strategy<Value = TrajectoryRequest> {
    (1usize..=4, 2usize..=8).prop_flat_map(|(dim, n)| {
        (
            -1e4..1e4f64,
            prop::collection::vec(-3.0..3.0f64, n - 1),
            prop::collection::vec(prop::collection::vec(-1e4..1e4f64, dim), n),
            prop::collection::vec(-1e3..1e3f64, dim),
            prop::collection::vec(-1e3..1e3f64, dim),
        )
            .prop_map(|(t0, log_durations, waypoints_m, start, end)| {
                let mut times_s = vec![t0];
                for l in log_durations {
                    let last = *times_s.last().unwrap();
                    times_s.push(last + 10f64.powf(l));
                }
                TrajectoryRequest {
                    times_s,
                    waypoints_m,
                    start_velocity_mps: start,
                    end_velocity_mps: end,
                }
            })
    })
}

fn wild_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL | prop::num::f64::ZERO,
        -10.0..10.0f64,
    ]
}

fn wild_request() -> impl Strategy<Value = TrajectoryRequest> {
    (1usize..=3, 2usize..=6).prop_flat_map(|(dim, n)| {
        (
            prop::collection::vec(wild_f64(), n),
            prop::collection::vec(prop::collection::vec(wild_f64(), dim), n),
            prop::collection::vec(wild_f64(), dim),
            prop::collection::vec(wild_f64(), dim),
            any::<bool>(),
        )
            .prop_map(|(mut times_s, waypoints_m, start, end, sort)| {
                if sort {
                    times_s.sort_by(f64::total_cmp);
                }
                TrajectoryRequest {
                    times_s,
                    waypoints_m,
                    start_velocity_mps: start,
                    end_velocity_mps: end,
                }
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 500,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn physical_random_inputs_always_plan_and_never_produce_nan(req in physical_request()) {
        let traj = plan(&req).expect("physical inputs plan");
        check_no_nan(&traj);
        let s = traj.state_at(traj.arrival_time_s());
        prop_assert!(all_finite(&s));
        prop_assert_eq!(&s.position_m, req.waypoints_m.last().unwrap());
        let b = boundary_errors(&req, &traj);
        prop_assert!(b.iter().all(|&e| e <= 1e-9), "{:?}", b);
        // Durations here span six decades independently of the distances
        // (km in a millisecond), far outside physical plans; continuity at such
        // ratios is limited by rounding (see the three-decade test) and only
        // required to be finite here.
        let c = continuity_errors(&traj);
        prop_assert!(c.iter().all(|e| e.is_finite()), "{:?}", c);
    }

    #[test]
    fn arbitrary_finite_inputs_never_panic_nor_produce_nan(req in wild_request()) {
        if let Ok(traj) = plan(&req) {
            check_no_nan(&traj);
            if let Ok(samples) = traj.sample(1.0) {
                prop_assert!(samples.iter().all(|s| !s.t_s.is_nan()));
            }
        }
    }
}

// ---------------------------------------------------------------- performance

#[test]
fn a_plan_taken_over_mid_flight_keeps_position_velocity_and_acceleration() {
    let first = plan(&TrajectoryRequest {
        times_s: vec![0.0, 3.0, 6.0],
        waypoints_m: vec![vec![0.0, 0.0], vec![10.0, 4.0], vec![20.0, 0.0]],
        start_velocity_mps: vec![0.0, 0.0],
        end_velocity_mps: vec![0.0, 0.0],
    })
    .unwrap();
    let now = first.state_at(2.2);
    for segments in [1usize, 3] {
        let mut times = vec![now.t_s];
        let mut waypoints = vec![now.position_m.clone()];
        for k in 1..=segments {
            times.push(now.t_s + 4.0 * k as f64 / segments as f64);
            waypoints.push(vec![25.0 + k as f64, -3.0 * k as f64]);
        }
        let request = TrajectoryRequest {
            times_s: times,
            waypoints_m: waypoints.clone(),
            start_velocity_mps: now.velocity_mps.clone(),
            end_velocity_mps: vec![0.0, 0.0],
        };
        let second = plan_from_state(&request, &now.acceleration_mps2).unwrap();
        let start = second.state_at(now.t_s);
        for axis in 0..2 {
            assert!((start.position_m[axis] - now.position_m[axis]).abs() < 1e-9);
            assert!((start.velocity_mps[axis] - now.velocity_mps[axis]).abs() < 1e-9);
            assert!(
                (start.acceleration_mps2[axis] - now.acceleration_mps2[axis]).abs() < 1e-9,
                "{segments} segments: acceleration {} vs {}",
                start.acceleration_mps2[axis],
                now.acceleration_mps2[axis]
            );
        }
        let end = second.state_at(second.arrival_time_s());
        assert_eq!(end.position_m, *waypoints.last().unwrap());
        // Interior waypoints are still passed through with continuous derivatives.
        for (k, waypoint) in waypoints.iter().enumerate().take(segments).skip(1) {
            let t = second.segments()[k].t0_s;
            let before = second.state_at(t - 1e-9);
            let after = second.state_at(t);
            for (axis, &w) in waypoint.iter().enumerate() {
                assert!((after.position_m[axis] - w).abs() < 1e-9);
                assert!(
                    (before.acceleration_mps2[axis] - after.acceleration_mps2[axis]).abs() < 1e-6
                );
            }
        }
    }
    // The default entry point is the same with zero start acceleration.
    let request = TrajectoryRequest {
        times_s: vec![0.0, 2.0],
        waypoints_m: vec![vec![0.0, 0.0], vec![1.0, 1.0]],
        start_velocity_mps: vec![0.0, 0.0],
        end_velocity_mps: vec![0.0, 0.0],
    };
    assert_eq!(
        plan(&request).unwrap().segments(),
        plan_from_state(&request, &[0.0, 0.0]).unwrap().segments()
    );
    // A bad start acceleration is named as such (it read as the velocity,
    // which was valid, in m/s).
    let e = plan_from_state(&request, &[f64::NAN, 0.0]).unwrap_err();
    assert!(matches!(
        e,
        TrajectoryError::NonFiniteVelocity {
            which: BoundaryVelocity::StartAcceleration,
            axis: 0,
            ..
        }
    ));
    assert!(
        e.to_string()
            .contains("start_acceleration_mps2[0] = NaN m/s^2"),
        "{e}"
    );
    let e = plan_from_state(&request, &[0.0]).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("start_acceleration_mps2 has 1 axes"),
        "{e}"
    );
}
