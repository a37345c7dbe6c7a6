//! Leader assignment behaviour.
//!
//! Test idea: the solver decouples receivers for a fixed transmitter set and
//! prunes with bounds; the reference here does neither. It enumerates every
//! role vector (each ring UAV transmits or not) and, for each, every joint
//! combination of listen sets for all receivers, checks the constraints with
//! its own geometry (mirror images by reflecting angles, not by modular
//! arithmetic) and takes the minimum under the documented tie rules. The
//! solver must return exactly the same schedule, bit for bit.

use formation_keeping::assignment::*;
use formation_keeping::UavId;
use proptest::prelude::*;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::cmp::Ordering;
use std::f64::consts::TAU;

// ---------------------------------------------------------------------------
// Independent reference
// ---------------------------------------------------------------------------

/// Steps between ring positions the shorter way round, by walking.
fn steps_between(i: usize, j: usize, n: usize) -> usize {
    let mut clockwise = 0;
    let mut k = i;
    while k != j {
        k = (k + 1) % n;
        clockwise += 1;
    }
    clockwise.min(n - clockwise)
}

/// Whether b is where a lands when reflected about the line from the centre
/// through receiver j, with the UAVs at their slots.
fn mirrored_by_geometry(a: usize, b: usize, j: usize, n: usize) -> bool {
    if a == b {
        return false;
    }
    let angle = |k: usize| TAU * k as f64 / n as f64;
    let reflected = 2.0 * angle(j) - angle(a);
    let d = (reflected - angle(b)).rem_euclid(TAU);
    d < 1e-9 || TAU - d < 1e-9
}

/// Whether ring UAV a stands diametrically opposite receiver j, so that the centre
/// and a lie on one ray from j.
fn opposite_by_geometry(a: usize, j: usize, n: usize) -> bool {
    let angle = |k: usize| TAU * k as f64 / n as f64;
    let d = (angle(a) - angle(j) - TAU / 2.0).rem_euclid(TAU);
    d < 1e-9 || TAU - d < 1e-9
}

fn needs(p: &AssignmentProblem, j: usize) -> usize {
    if p.ring[j].deviation > p.strong_deviation_threshold {
        3
    } else {
        2
    }
}

/// A listen set's cost: terms added in ascending order (the documented
/// canonical order).
fn ascending_sum(mut terms: Vec<f64>) -> f64 {
    terms.sort_by(f64::total_cmp);
    terms.iter().fold(0.0, |s, &x| s + x)
}

#[derive(Clone, Debug)]
struct ListenOption {
    /// Ring indices in ring order.
    ring: Vec<usize>,
    /// Ids ascending (the tie-break key).
    sorted_ids: Vec<UavId>,
    cost: f64,
}

/// Every admissible listen set of receiver j within transmitter mask `t`.
fn listen_options(p: &AssignmentProblem, t: u64, j: usize) -> Vec<ListenOption> {
    let n = p.ring.len();
    let k = needs(p, j);
    let mut out = Vec::new();
    let mut sub = t;
    loop {
        if sub.count_ones() as usize == k {
            let ring: Vec<usize> = (0..n).filter(|&a| sub >> a & 1 == 1).collect();
            let listens_to_itself = ring.contains(&j);
            let hides_behind_centre = ring.iter().any(|&a| opposite_by_geometry(a, j, n));
            let has_mirror = p.exclude_mirror_pairs
                && ring.iter().any(|&a| {
                    ring.iter()
                        .any(|&b| a < b && mirrored_by_geometry(a, b, j, n))
                });
            if !listens_to_itself && !has_mirror && !hides_behind_centre {
                let mut sorted_ids: Vec<UavId> = ring.iter().map(|&a| p.ring[a].id).collect();
                sorted_ids.sort_unstable();
                let cost = ascending_sum(
                    ring.iter()
                        .map(|&a| p.ring[a].deviation * steps_between(a, j, n) as f64)
                        .collect(),
                );
                out.push(ListenOption {
                    ring,
                    sorted_ids,
                    cost,
                });
            }
        }
        if sub == 0 {
            break;
        }
        sub = (sub - 1) & t;
    }
    out
}

/// One joint schedule as the reference sees it.
struct Joint<'a> {
    transmitters: &'a [usize],
    sorted_ids: &'a [UavId],
    receivers: &'a [usize],
    /// Per receiver: index into its options, or None when unserved.
    picks: &'a [Option<usize>],
    options: &'a [Vec<ListenOption>],
    unserved: usize,
    cost: f64,
}

/// Calls `f` for every admissible joint schedule; returns how many.
fn for_each_joint(p: &AssignmentProblem, allow_unserved: bool, f: &mut dyn FnMut(&Joint)) -> u64 {
    let n = p.ring.len();
    let mut count = 0;
    for mask in 0u64..(1 << n) {
        let transmitters: Vec<usize> = (0..n).filter(|&a| mask >> a & 1 == 1).collect();
        if transmitters.len() > p.max_ring_transmitters
            || transmitters.iter().any(|&a| !p.ring[a].can_transmit)
        {
            continue;
        }
        let mut sorted_ids: Vec<UavId> = transmitters.iter().map(|&a| p.ring[a].id).collect();
        sorted_ids.sort_unstable();
        let receivers: Vec<usize> = (0..n)
            .filter(|&j| p.ring[j].needs_fix && mask >> j & 1 == 0)
            .collect();
        let options: Vec<Vec<ListenOption>> = receivers
            .iter()
            .map(|&j| listen_options(p, mask, j))
            .collect();
        let mut picks = vec![None; receivers.len()];
        count += product(
            0,
            0,
            0.0,
            allow_unserved,
            &mut picks,
            &options,
            &mut |picks, unserved, cost| {
                f(&Joint {
                    transmitters: &transmitters,
                    sorted_ids: &sorted_ids,
                    receivers: &receivers,
                    picks,
                    options: &options,
                    unserved,
                    cost,
                })
            },
        );
    }
    count
}

/// Called per joint schedule with the picks, unserved count and cost.
type Leaf<'a> = dyn FnMut(&[Option<usize>], usize, f64) + 'a;

/// Cartesian product of the receivers' choices; the cost is summed in ring
/// order of receivers as it goes.
fn product(
    r: usize,
    unserved: usize,
    cost: f64,
    allow_unserved: bool,
    picks: &mut Vec<Option<usize>>,
    options: &[Vec<ListenOption>],
    leaf: &mut Leaf,
) -> u64 {
    if r == options.len() {
        leaf(picks, unserved, cost);
        return 1;
    }
    let mut count = 0;
    for (i, o) in options[r].iter().enumerate() {
        picks[r] = Some(i);
        count += product(
            r + 1,
            unserved,
            cost + o.cost,
            allow_unserved,
            picks,
            options,
            leaf,
        );
    }
    if allow_unserved {
        picks[r] = None;
        count += product(
            r + 1,
            unserved + 1,
            cost,
            allow_unserved,
            picks,
            options,
            leaf,
        );
    }
    count
}

/// The reference's choice, in the solver's output form.
struct Reference {
    best: Option<Assignment>,
    /// Exact minimum of the objective (before tolerance ties).
    optimum: Option<f64>,
    combinations: u64,
}

fn plan_key(j: &Joint) -> Vec<Option<(f64, Vec<UavId>)>> {
    j.picks
        .iter()
        .enumerate()
        .map(|(r, pick)| pick.map(|i| (j.options[r][i].cost, j.options[r][i].sorted_ids.clone())))
        .collect()
}

fn compare_plan_keys(a: &[Option<(f64, Vec<UavId>)>], b: &[Option<(f64, Vec<UavId>)>]) -> Ordering {
    for (x, y) in a.iter().zip(b) {
        let o = match (x, y) {
            (None, None) => Ordering::Equal,
            (None, Some(_)) => Ordering::Less,
            (Some(_), None) => Ordering::Greater,
            (Some((cx, ix)), Some((cy, iy))) => cx.total_cmp(cy).then(ix.cmp(iy)),
        };
        if o != Ordering::Equal {
            return o;
        }
    }
    Ordering::Equal
}

fn brute_force(p: &AssignmentProblem, allow_unserved: bool) -> Reference {
    // Pass 1: the exact optimum (fewest unserved, then cost).
    let mut optimum: Option<(usize, f64)> = None;
    let combinations = for_each_joint(p, allow_unserved, &mut |j| {
        let better = match optimum {
            None => true,
            Some((u, c)) => (j.unserved, j.cost) < (u, c),
        };
        if better {
            optimum = Some((j.unserved, j.cost));
        }
    });
    let Some((u_star, c_star)) = optimum else {
        return Reference {
            best: None,
            optimum: None,
            combinations,
        };
    };
    let limit = c_star + 1e-12 * (1.0 + c_star);
    // Pass 2: among ties, fewest transmitters, smallest sorted ids, then the
    // receivers' (cost, sorted ids) in ring order.
    type Chosen = (
        usize,
        Vec<UavId>,
        Vec<Option<(f64, Vec<UavId>)>>,
        Assignment,
    );
    let mut chosen: Option<Chosen> = None;
    for_each_joint(p, allow_unserved, &mut |j| {
        if j.unserved != u_star || j.cost > limit {
            return;
        }
        let key = plan_key(j);
        let better = match &chosen {
            None => true,
            Some((size, ids, plans, _)) => j
                .transmitters
                .len()
                .cmp(size)
                .then(j.sorted_ids.cmp(ids))
                .then(compare_plan_keys(&key, plans))
                .is_lt(),
        };
        if better {
            let mut transmitter_ids = vec![p.centre_id];
            transmitter_ids.extend(j.transmitters.iter().map(|&a| p.ring[a].id));
            let mut plans = Vec::new();
            let mut unserved_ids = Vec::new();
            for (r, &recv) in j.receivers.iter().enumerate() {
                match j.picks[r] {
                    Some(i) => {
                        let o = &j.options[r][i];
                        let mut ids = vec![p.centre_id];
                        ids.extend(o.ring.iter().map(|&a| p.ring[a].id));
                        plans.push(ListenPlan {
                            receiver_id: p.ring[recv].id,
                            transmitter_ids: ids,
                            cost: o.cost,
                        });
                    }
                    None => unserved_ids.push(p.ring[recv].id),
                }
            }
            let assignment = Assignment {
                cluster_id: p.cluster_id,
                transmitter_ids,
                plans,
                unserved_ids,
                objective: j.cost,
            };
            chosen = Some((j.transmitters.len(), j.sorted_ids.to_vec(), key, assignment));
        }
    });
    Reference {
        best: chosen.map(|c| c.3),
        optimum: Some(c_star),
        combinations,
    }
}

/// Second reference for rings too large for the joint product: every
/// transmitter set of size <= K, each receiver's best option on its own (the
/// decoupling the solver relies on, without its bounds or pruning).
fn exhaustive_decoupled(p: &AssignmentProblem) -> Option<Assignment> {
    let n = p.ring.len();
    let capable: Vec<usize> = (0..n).filter(|&a| p.ring[a].can_transmit).collect();
    let allow_unserved = p.coverage == Coverage::ServeMost;
    // (unserved, cost, |T|, sorted ids, assignment) per feasible set.
    let mut all = Vec::new();
    let mut stack: Vec<usize> = Vec::new();
    fn subsets(
        from: usize,
        k: usize,
        capable: &[usize],
        stack: &mut Vec<usize>,
        f: &mut dyn FnMut(&[usize]),
    ) {
        f(stack);
        if stack.len() == k {
            return;
        }
        for i in from..capable.len() {
            stack.push(capable[i]);
            subsets(i + 1, k, capable, stack, f);
            stack.pop();
        }
    }
    subsets(0, p.max_ring_transmitters, &capable, &mut stack, &mut |t| {
        let mask = t.iter().fold(0u64, |m, &a| m | 1 << a);
        let mut transmitters = t.to_vec();
        transmitters.sort_unstable();
        let mut transmitter_ids = vec![p.centre_id];
        transmitter_ids.extend(transmitters.iter().map(|&a| p.ring[a].id));
        let mut sorted_ids: Vec<UavId> = transmitter_ids[1..].to_vec();
        sorted_ids.sort_unstable();
        let mut plans = Vec::new();
        let mut unserved_ids = Vec::new();
        let mut cost = 0.0;
        for j in (0..n).filter(|&j| p.ring[j].needs_fix && mask >> j & 1 == 0) {
            let best = listen_options(p, mask, j).into_iter().min_by(|x, y| {
                x.cost
                    .total_cmp(&y.cost)
                    .then(x.sorted_ids.cmp(&y.sorted_ids))
            });
            match best {
                Some(o) => {
                    let mut ids = vec![p.centre_id];
                    ids.extend(o.ring.iter().map(|&a| p.ring[a].id));
                    cost += o.cost;
                    plans.push(ListenPlan {
                        receiver_id: p.ring[j].id,
                        transmitter_ids: ids,
                        cost: o.cost,
                    });
                }
                None if allow_unserved => unserved_ids.push(p.ring[j].id),
                None => return,
            }
        }
        let a = Assignment {
            cluster_id: p.cluster_id,
            transmitter_ids,
            plans,
            unserved_ids,
            objective: cost,
        };
        all.push((a.unserved_ids.len(), cost, t.len(), sorted_ids, a));
    });
    let (u_star, c_star) = all
        .iter()
        .map(|e| (e.0, e.1))
        .min_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)))?;
    let limit = c_star + 1e-12 * (1.0 + c_star);
    all.into_iter()
        .filter(|e| e.0 == u_star && e.1 <= limit)
        .min_by(|x, y| x.2.cmp(&y.2).then(x.3.cmp(&y.3)))
        .map(|e| e.4)
}

// ---------------------------------------------------------------------------
// Constraint checker (also independent of the solver)
// ---------------------------------------------------------------------------

fn check_constraints(p: &AssignmentProblem, a: &Assignment) {
    let n = p.ring.len();
    let index_of = |id: UavId| p.ring.iter().position(|u| u.id == id);
    assert_eq!(a.cluster_id, p.cluster_id);
    assert_eq!(
        a.transmitter_ids.first(),
        Some(&p.centre_id),
        "centre first"
    );
    let t: Vec<usize> = a.transmitter_ids[1..]
        .iter()
        .map(|&id| index_of(id).expect("transmitter is a ring UAV"))
        .collect();
    assert!(t.len() <= p.max_ring_transmitters, "|T| <= K: {a:?}");
    assert!(t.windows(2).all(|w| w[0] < w[1]), "ring order, no repeats");
    assert!(t.iter().all(|&i| p.ring[i].can_transmit));
    assert_eq!(a.ring_transmitter_count(), t.len());

    let mut listed = Vec::new();
    let mut objective = 0.0;
    for plan in &a.plans {
        let j = index_of(plan.receiver_id).expect("receiver is a ring UAV");
        listed.push(j);
        assert!(p.ring[j].needs_fix);
        assert!(!t.contains(&j), "a transmitter does not receive");
        assert_eq!(
            plan.transmitter_ids.first(),
            Some(&p.centre_id),
            "centre first"
        );
        let l: Vec<usize> = plan.transmitter_ids[1..]
            .iter()
            .map(|&id| index_of(id).expect("listens to a ring UAV"))
            .collect();
        assert!(l.windows(2).all(|w| w[0] < w[1]), "ring order, no repeats");
        assert!(
            l.iter().all(|i| t.contains(i)),
            "listens to transmitters only"
        );
        assert!(!l.contains(&j), "no self listening");
        assert_eq!(
            l.len(),
            needs(p, j),
            "n_j ring transmitters for {}",
            plan.receiver_id
        );
        for &x in &l {
            assert!(!opposite_by_geometry(x, j, n), "no UAV behind the centre");
            for &y in &l {
                assert!(
                    !p.exclude_mirror_pairs || !mirrored_by_geometry(x, y, j, n),
                    "mirror pair {x},{y} for receiver {j} in {a:?}"
                );
            }
        }
        let cost = ascending_sum(
            l.iter()
                .map(|&x| p.ring[x].deviation * steps_between(x, j, n) as f64)
                .collect(),
        );
        assert_eq!(plan.cost, cost);
        objective += plan.cost;
    }
    for &id in &a.unserved_ids {
        listed.push(index_of(id).expect("unserved is a ring UAV"));
    }
    listed.sort_unstable();
    let expected: Vec<usize> = (0..n)
        .filter(|&j| p.ring[j].needs_fix && !t.contains(&j))
        .collect();
    assert_eq!(
        listed, expected,
        "every receiver planned or listed unserved once"
    );
    if p.coverage == Coverage::ServeAll {
        assert!(a.unserved_ids.is_empty());
    }
    assert_eq!(
        a.objective, objective,
        "objective is the plans' sum in ring order"
    );
}

// ---------------------------------------------------------------------------
// Instances
// ---------------------------------------------------------------------------

fn random_problem(
    rng: &mut ChaCha8Rng,
    n: usize,
    k: usize,
    coverage: Coverage,
) -> AssignmentProblem {
    let mut ids: Vec<UavId> = if rng.random_bool(0.5) {
        (1..=n as UavId).collect()
    } else {
        let mut pool: Vec<UavId> = (1..=200).collect();
        pool.shuffle(rng);
        pool.truncate(n);
        pool
    };
    if rng.random_bool(0.3) {
        ids.shuffle(rng);
    }
    let palette = [0.0, 0.0, 0.25, 0.5, 0.5, 1.0, 0.1, 0.2, 0.3];
    // Decimals whose sums round differently in different orders
    // (0.1 + 0.2 != 0.3): exercises the objective tie tolerance.
    let decimals = [0.1, 0.2, 0.3, 0.6, 0.7];
    let mode = rng.random_range(0..4);
    let ring = ids
        .iter()
        .map(|&id| {
            let deviation = match mode {
                0 => palette[rng.random_range(0..palette.len())],
                1 => rng.random::<f64>(),
                2 => decimals[rng.random_range(0..decimals.len())],
                _ => {
                    if rng.random_bool(0.5) {
                        palette[rng.random_range(0..palette.len())]
                    } else {
                        rng.random::<f64>()
                    }
                }
            };
            RingUav {
                id,
                deviation,
                can_transmit: rng.random_bool(0.85),
                needs_fix: rng.random_bool(0.85),
            }
        })
        .collect();
    let threshold = match rng.random_range(0..4) {
        0 => DEFAULT_STRONG_DEVIATION_THRESHOLD,
        1 => rng.random::<f64>(),
        2 => -0.1, // everyone strongly deviated
        _ => 2.0,  // nobody
    };
    AssignmentProblem {
        cluster_id: rng.random_range(0..10),
        centre_id: 0,
        ring,
        max_ring_transmitters: k,
        strong_deviation_threshold: threshold,
        coverage,
        // Mostly the paper's rule; sometimes the signed-bearing variant without it.
        exclude_mirror_pairs: rng.random_range(0..4) != 0,
        behind_centre: None,
        mirror_pairs: None,
    }
}

fn table_a1() -> AssignmentProblem {
    let eps = [
        0.0, 0.1669, 0.9997, 0.4173, 0.1671, 0.9988, 0.4164, 0.1673, 1.0000,
    ];
    let ring = eps
        .iter()
        .enumerate()
        .map(|(i, &e)| {
            let id = i as UavId + 1;
            if id == 1 {
                RingUav::anchor(id, e)
            } else {
                RingUav::new(id, e)
            }
        })
        .collect();
    AssignmentProblem::new(1, 0, ring)
}

fn uniform_ring(deviations: &[f64]) -> Vec<RingUav> {
    deviations
        .iter()
        .enumerate()
        .map(|(i, &e)| RingUav::new(i as UavId + 1, e))
        .collect()
}

/// What one comparison with the reference saw.
struct Checked {
    /// Joint combinations the reference enumerated.
    combinations: u64,
    feasible: bool,
    /// The chosen objective is above the exact minimum but within the tie
    /// tolerance (a rounding tie decided by the later rules).
    rounding_tie: bool,
}

/// Checks `assign` against the reference on one instance.
fn check_against_reference(p: &AssignmentProblem) -> Checked {
    let allow_unserved = p.coverage == Coverage::ServeMost;
    let reference = brute_force(p, allow_unserved);
    let got = assign(p);
    let mut rounding_tie = false;
    match (&reference.best, &got) {
        (Some(expected), Ok(actual)) => {
            assert_eq!(actual, expected, "problem {p:?}");
            check_constraints(p, actual);
            rounding_tie = Some(actual.objective) != reference.optimum;
        }
        (None, Err(AssignmentError::Unservable { receiver_ids, .. })) => {
            let most = brute_force(
                &AssignmentProblem {
                    coverage: Coverage::ServeMost,
                    ..p.clone()
                },
                true,
            );
            let most = most.best.expect("serve-most always has a schedule");
            assert_eq!(receiver_ids, &most.unserved_ids, "problem {p:?}");
            assert!(!receiver_ids.is_empty());
        }
        _ => panic!("reference {:?} but solver {got:?} on {p:?}", reference.best),
    }
    Checked {
        combinations: reference.combinations,
        feasible: got.is_ok(),
        rounding_tie,
    }
}

// ---------------------------------------------------------------------------
// Exactness
// ---------------------------------------------------------------------------

#[test]
fn exact_solution_matches_joint_brute_force_on_random_instances() {
    let mut rng = ChaCha8Rng::seed_from_u64(20220917);
    let mut largest = (0, 0, 0u64);
    let mut instances = 0;
    let mut infeasible = 0;
    let mut rounding_ties = 0;
    // (n, largest K, instances per K): small rings many times, the largest a
    // few (the joint product grows like C(n, K) * C(K, 2)^(n - K)).
    let plan: &[(usize, usize, usize)] = &[
        (3, 3, 30),
        (4, 4, 30),
        (5, 4, 30),
        (6, 4, 25),
        (7, 4, 20),
        (8, 4, 20),
        (9, 4, 12),
        (10, 4, 8),
        (11, 4, 5),
        (12, 4, 3),
        (13, 3, 3),
        (14, 3, 2),
    ];
    for &(n, max_k, count) in plan {
        for k in 1..=max_k {
            for _ in 0..count {
                let p = random_problem(&mut rng, n, k, Coverage::ServeAll);
                let checked = check_against_reference(&p);
                instances += 1;
                infeasible += usize::from(!checked.feasible);
                rounding_ties += usize::from(checked.rounding_tie);
                if checked.combinations > largest.2 {
                    largest = (n, k, checked.combinations);
                }
            }
        }
    }
    println!(
        "serve-all: {instances} instances ({infeasible} infeasible, {rounding_ties} decided by \
         a rounding tie); largest: n = {}, K = {}, {} joint combinations enumerated",
        largest.0, largest.1, largest.2
    );
    assert!(
        infeasible > 0 && infeasible < instances,
        "both kinds exercised"
    );
}

#[test]
fn serve_most_matches_joint_brute_force_on_random_instances() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut largest = (0, 0, 0u64);
    let mut with_unserved = 0;
    let plan: &[(usize, usize, usize)] = &[
        (3, 3, 20),
        (4, 4, 20),
        (5, 4, 20),
        (6, 4, 15),
        (7, 4, 10),
        (8, 4, 10),
        (9, 4, 6),
        (10, 4, 3),
        (11, 3, 2),
    ];
    for &(n, max_k, count) in plan {
        for k in 1..=max_k {
            for _ in 0..count {
                let p = random_problem(&mut rng, n, k, Coverage::ServeMost);
                let checked = check_against_reference(&p);
                if assign(&p).is_ok_and(|a| !a.unserved_ids.is_empty()) {
                    with_unserved += 1;
                }
                if checked.combinations > largest.2 {
                    largest = (n, k, checked.combinations);
                }
            }
        }
    }
    println!(
        "serve-most: largest: n = {}, K = {}, {} joint combinations enumerated",
        largest.0, largest.1, largest.2
    );
    assert!(with_unserved > 0);
}

#[test]
fn pruned_search_matches_exhaustive_enumeration_on_larger_rings() {
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let mut instances = 0;
    for (n, max_k, count) in [(13, 5, 3), (17, 4, 3), (24, 4, 2), (32, 3, 2), (40, 3, 1)] {
        for k in 1..=max_k {
            for coverage in [Coverage::ServeAll, Coverage::ServeMost] {
                for _ in 0..count {
                    let p = random_problem(&mut rng, n, k, coverage);
                    let expected = exhaustive_decoupled(&p);
                    match (expected, assign(&p)) {
                        (Some(e), Ok(a)) => {
                            assert_eq!(a, e, "problem {p:?}");
                            check_constraints(&p, &a);
                        }
                        (None, Err(AssignmentError::Unservable { .. })) => {}
                        (e, a) => panic!("reference {e:?} but solver {a:?} on {p:?}"),
                    }
                    instances += 1;
                }
            }
        }
    }
    println!("pruned search equals exhaustive enumeration on {instances} rings of 13-40 UAVs");
}

#[test]
fn table_a1_schedule_is_admissible_and_optimal() {
    let p = table_a1();
    let a = assign(&p).expect("Table A1 is feasible with K = 3");
    check_constraints(&p, &a);
    assert!(a.ring_transmitter_count() <= 3);
    for plan in &a.plans {
        let strong = matches!(plan.receiver_id, 3 | 6 | 9);
        let ring_transmitters = plan.transmitter_ids.len() - 1;
        assert_eq!(ring_transmitters, if strong { 3 } else { 2 }, "{plan:?}");
    }
    assert!(
        a.plans.iter().all(|pl| pl.receiver_id != 1),
        "the anchor never receives"
    );
    let reference = brute_force(&p, false).best.expect("feasible");
    assert_eq!(a, reference);
    println!("Table A1 schedule: {a:?}");
}

// ---------------------------------------------------------------------------
// Constraints and helpers
// ---------------------------------------------------------------------------

#[test]
fn every_schedule_satisfies_the_constraints() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut checked = 0;
    for n in [3, 5, 8, 11, 16, 23, 31] {
        for k in 1..=n.min(if n > 16 { 3 } else { 4 }) {
            for coverage in [Coverage::ServeAll, Coverage::ServeMost] {
                for _ in 0..3 {
                    let p = random_problem(&mut rng, n, k, coverage);
                    match assign(&p) {
                        Ok(a) => {
                            check_constraints(&p, &a);
                            checked += 1;
                        }
                        Err(AssignmentError::Unservable { receiver_ids, .. }) => {
                            assert_eq!(coverage, Coverage::ServeAll);
                            let most = assign(&AssignmentProblem {
                                coverage: Coverage::ServeMost,
                                ..p.clone()
                            })
                            .expect("serve-most has a schedule");
                            assert_eq!(receiver_ids, most.unserved_ids);
                        }
                        Err(e) => panic!("unexpected {e} on {p:?}"),
                    }
                }
            }
        }
    }
    assert!(checked > 50);
}

#[test]
fn strongly_deviated_receivers_get_three_ring_transmitters() {
    let p = AssignmentProblem {
        strong_deviation_threshold: 0.5,
        ..AssignmentProblem::new(0, 0, uniform_ring(&[0.1, 0.2, 0.9, 0.1, 0.6, 0.1, 0.3]))
    };
    let a = assign(&p).expect("feasible");
    check_constraints(&p, &a);
    for plan in &a.plans {
        let strong = matches!(plan.receiver_id, 3 | 5);
        assert_eq!(
            plan.transmitter_ids.len(),
            if strong { 4 } else { 3 },
            "{plan:?}"
        );
    }
}

#[test]
fn mirror_pair_rule_matches_reflection_geometry() {
    for n in 3..=16 {
        for j in 0..n {
            for a in 0..n {
                for b in 0..n {
                    assert_eq!(
                        is_mirror_pair(a, b, j, n),
                        mirrored_by_geometry(a, b, j, n),
                        "a={a} b={b} j={j} n={n}"
                    );
                }
            }
        }
    }
    assert!(
        is_mirror_pair(0, 4, 2, 9),
        "FY01 and FY05 mirror about FY03"
    );
    assert!(!is_mirror_pair(3, 3, 3, 9), "one UAV is no pair");
    assert!(!is_mirror_pair(1, 2, 0, 0), "empty ring");
    assert!(
        is_mirror_pair(usize::MAX - 1, 1, 0, usize::MAX),
        "no overflow on huge indices"
    );
}

#[test]
fn ring_distance_is_the_shorter_way_round() {
    for n in 1..=12 {
        for i in 0..n {
            for j in 0..n {
                assert_eq!(ring_distance(i, j, n), steps_between(i, j, n));
            }
        }
    }
    assert_eq!(ring_distance(0, 8, 9), 1);
    assert_eq!(ring_distance(3, 3, 0), 0);
}

#[test]
fn required_transmitters_follow_the_threshold() {
    assert_eq!(
        required_ring_transmitters(0.5, 0.5),
        2,
        "at the threshold: 2"
    );
    assert_eq!(required_ring_transmitters(0.5000001, 0.5), 3);
    assert_eq!(required_ring_transmitters(0.0, -1.0), 3);
}

// ---------------------------------------------------------------------------
// Deterministic ties
// ---------------------------------------------------------------------------

#[test]
fn all_zero_deviations_pick_the_three_smallest_ids() {
    // Nine receivers on an odd ring: every pair is a mirror pair about its
    // midpoint UAV, so two transmitters never suffice; every triple does.
    let p = AssignmentProblem::new(0, 0, uniform_ring(&[0.0; 9]));
    let a = assign(&p).expect("feasible");
    assert_eq!(a.transmitter_ids, vec![0, 1, 2, 3]);
    assert_eq!(a.objective, 0.0);
    for plan in &a.plans {
        // FY01+FY02 mirror about FY06 (0 + 1 ≡ 2·5 mod 9): it takes the next
        // smallest pair.
        let expected = if plan.receiver_id == 6 {
            vec![0, 1, 3]
        } else {
            vec![0, 1, 2]
        };
        assert_eq!(plan.transmitter_ids, expected, "{plan:?}");
    }
}

#[test]
fn ties_prefer_fewer_transmitters() {
    // With the anchor FY01 not receiving, FY02+FY09 (mirror only about FY01)
    // serve everyone at zero cost: two transmitters beat any three.
    let mut ring = uniform_ring(&[0.0; 9]);
    ring[0].needs_fix = false;
    let p = AssignmentProblem::new(0, 0, ring);
    let a = assign(&p).expect("feasible");
    assert_eq!(a.transmitter_ids, vec![0, 2, 9]);
    assert_eq!(a.ring_transmitter_count(), 2);
    assert!(a.plans.iter().all(|pl| pl.transmitter_ids == vec![0, 2, 9]));
}

#[test]
fn ties_compare_ids_not_ring_positions() {
    // Ids descending along the ring: the smallest ids sit at the end.
    let ring: Vec<RingUav> = (0..9).map(|i| RingUav::new(9 - i as UavId, 0.0)).collect();
    let p = AssignmentProblem::new(0, 0, ring);
    let a = assign(&p).expect("feasible");
    assert_eq!(
        a.transmitter_ids,
        vec![0, 3, 2, 1],
        "ids 1,2,3, listed in ring order"
    );
}

#[test]
fn rounding_ties_are_broken_by_the_tie_rules_not_the_last_bit() {
    // {FY01, FY02, FY03} and {FY01, FY03, FY07} both cost 0.9 in exact
    // arithmetic; in floating point the first sums to 0.9000000000000001 and
    // the second to 0.8999999999999999. The tolerance makes them tie, and the
    // lexicographically smaller id list wins.
    let p = AssignmentProblem {
        max_ring_transmitters: 3,
        strong_deviation_threshold: 2.0,
        ..AssignmentProblem::new(0, 0, uniform_ring(&[0.0, 0.2, 0.1, 0.8, 0.5, 0.8, 0.2]))
    };
    let a = assign(&p).expect("feasible");
    assert_eq!(a.transmitter_ids, vec![0, 1, 2, 3]);
    assert_eq!(a.objective, 0.9000000000000001);
    let mut only_1_3_7 = p.clone();
    for (i, u) in only_1_3_7.ring.iter_mut().enumerate() {
        u.can_transmit = [0, 2, 6].contains(&i);
    }
    let b = assign(&only_1_3_7).expect("feasible");
    assert_eq!(b.transmitter_ids, vec![0, 1, 3, 7]);
    assert_eq!(
        b.objective, 0.8999999999999999,
        "the exact minimum is the other set"
    );
}

#[test]
fn repeated_calls_give_identical_results() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..20 {
        let n = rng.random_range(3..14);
        let k = rng.random_range(1..=n.min(3));
        let p = random_problem(&mut rng, n, k, Coverage::ServeMost);
        let first = assign(&p);
        for _ in 0..3 {
            assert_eq!(assign(&p), first);
        }
    }
}

// ---------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------

#[test]
fn infeasible_instance_names_the_unserved_receivers() {
    // Only FY01 and FY02 may transmit; FY04 is strongly deviated and needs
    // three ring transmitters, and FY05 stands behind the centre from FY02
    // (diametrically opposite on this even ring). The others take FY01+FY02
    // (no mirror pair on an even ring, since 0 + 1 is odd).
    let mut ring = uniform_ring(&[0.1, 0.1, 0.1, 0.9, 0.1, 0.1]);
    for u in &mut ring[2..] {
        u.can_transmit = false;
    }
    let p = AssignmentProblem::new(4, 0, ring);
    assert_eq!(
        assign(&p),
        Err(AssignmentError::Unservable {
            cluster_id: 4,
            max_ring_transmitters: 3,
            receiver_ids: vec![4, 5],
        })
    );
    let serve_most = AssignmentProblem {
        coverage: Coverage::ServeMost,
        ..p.clone()
    };
    let most = assign(&serve_most).expect("serve-most always answers");
    assert_eq!(most.unserved_ids, vec![4, 5]);
    assert_eq!(most.transmitter_ids, vec![0, 1, 2]);
    check_constraints(&serve_most, &most);
    // The message names the receiver too.
    let message = assign(&p).unwrap_err().to_string();
    assert!(message.contains("[4, 5]"), "{message}");
}

#[test]
fn two_transmitters_cannot_serve_an_odd_ring() {
    // Every pair is a mirror pair about its midpoint receiver.
    let p = AssignmentProblem {
        max_ring_transmitters: 2,
        ..AssignmentProblem::new(0, 0, uniform_ring(&[0.2; 9]))
    };
    match assign(&p) {
        Err(AssignmentError::Unservable { receiver_ids, .. }) => {
            assert_eq!(receiver_ids.len(), 1, "{receiver_ids:?}");
        }
        other => panic!("expected Unservable, got {other:?}"),
    }
}

#[test]
fn invalid_inputs_are_rejected_with_the_offending_values() {
    let good = AssignmentProblem::new(2, 0, uniform_ring(&[0.1; 5]));
    assert!(assign(&good).is_ok());
    let with = |f: &dyn Fn(&mut AssignmentProblem)| {
        let mut p = good.clone();
        f(&mut p);
        assign(&p)
    };
    assert!(matches!(
        with(&|p| p.ring[2].deviation = f64::NAN),
        Err(AssignmentError::InvalidDeviation { cluster_id: 2, id: 3, value }) if value.is_nan()
    ));
    assert_eq!(
        with(&|p| p.ring[4].deviation = f64::INFINITY),
        Err(AssignmentError::InvalidDeviation {
            cluster_id: 2,
            id: 5,
            value: f64::INFINITY
        })
    );
    assert_eq!(
        with(&|p| p.ring[0].deviation = -0.25),
        Err(AssignmentError::InvalidDeviation {
            cluster_id: 2,
            id: 1,
            value: -0.25
        })
    );
    assert_eq!(
        with(&|p| p.ring[3].id = 2),
        Err(AssignmentError::DuplicateId {
            cluster_id: 2,
            id: 2
        })
    );
    assert_eq!(
        with(&|p| p.centre_id = 4),
        Err(AssignmentError::DuplicateId {
            cluster_id: 2,
            id: 4
        }),
        "the centre is no ring UAV"
    );
    assert_eq!(
        with(&|p| p.ring.truncate(2)),
        Err(AssignmentError::RingTooSmall {
            cluster_id: 2,
            ring_size: 2
        })
    );
    assert_eq!(
        with(&|p| p.max_ring_transmitters = 0),
        Err(AssignmentError::InvalidMaxTransmitters {
            cluster_id: 2,
            max_ring_transmitters: 0,
            ring_size: 5
        })
    );
    assert_eq!(
        with(&|p| p.max_ring_transmitters = 6),
        Err(AssignmentError::InvalidMaxTransmitters {
            cluster_id: 2,
            max_ring_transmitters: 6,
            ring_size: 5
        })
    );
    assert!(matches!(
        with(&|p| p.strong_deviation_threshold = f64::NAN),
        Err(AssignmentError::InvalidThreshold { cluster_id: 2, value }) if value.is_nan()
    ));
    assert_eq!(
        with(&|p| p.strong_deviation_threshold = f64::NEG_INFINITY),
        Err(AssignmentError::InvalidThreshold {
            cluster_id: 2,
            value: f64::NEG_INFINITY
        })
    );
    assert_eq!(
        with(&|p| p.ring[1].deviation = 1e307),
        Err(AssignmentError::ObjectiveOverflow {
            cluster_id: 2,
            max_deviation: 1e307,
            ring_size: 5
        })
    );
    // K = n is allowed: everyone transmits, nobody needs a fix.
    let all = with(&|p| p.max_ring_transmitters = 5).expect("K = n is valid");
    assert_eq!(all.objective, 0.0);
}

// ---------------------------------------------------------------------------
// Many clusters
// ---------------------------------------------------------------------------

#[test]
fn assign_many_equals_assign_per_cluster() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut problems: Vec<AssignmentProblem> = (0..12)
        .map(|c| {
            let n = rng.random_range(3..12);
            let k = rng.random_range(1..=n.min(3));
            let coverage = if c % 2 == 0 {
                Coverage::ServeAll
            } else {
                Coverage::ServeMost
            };
            let mut p = random_problem(&mut rng, n, k, coverage);
            p.cluster_id = c;
            p
        })
        .collect();
    problems.push(table_a1());
    let mut broken = table_a1();
    broken.ring[3].deviation = f64::NEG_INFINITY;
    problems.push(broken);
    let many = assign_many(&problems);
    assert_eq!(many.len(), problems.len());
    for (p, r) in problems.iter().zip(&many) {
        assert_eq!(r, &assign(p));
    }
    assert!(many.iter().any(|r| r.is_ok()) && many.iter().any(|r| r.is_err()));
}

// ---------------------------------------------------------------------------
// Robustness
// ---------------------------------------------------------------------------

fn deviation_strategy() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(0.0),
        0.0..1.0f64,
        any::<f64>(),
        prop::sample::select(vec![0.5, 1e-300, 1e300, f64::MAX, -0.0, f64::MIN_POSITIVE]),
    ]
}

proptest! {
    // No regression files: this crate writes nothing outside target/.
    #![proptest_config(ProptestConfig {
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_inputs_never_panic(
        ring in prop::collection::vec(
            (0u16..14, deviation_strategy(), any::<bool>(), any::<bool>()),
            0..11,
        ),
        centre in 0u16..14,
        k in 0usize..12,
        threshold in prop_oneof![0.0..1.0f64, any::<f64>()],
        serve_most in any::<bool>(),
    ) {
        let p = AssignmentProblem {
            cluster_id: 0,
            centre_id: centre,
            ring: ring
                .iter()
                .map(|&(id, deviation, can_transmit, needs_fix)| RingUav {
                    id,
                    deviation,
                    can_transmit,
                    needs_fix,
                })
                .collect(),
            max_ring_transmitters: k,
            strong_deviation_threshold: threshold,
            coverage: if serve_most { Coverage::ServeMost } else { Coverage::ServeAll },
            exclude_mirror_pairs: !serve_most || centre % 2 == 0,
            behind_centre: None,
            mirror_pairs: None,
        };
        if let Ok(a) = assign(&p) {
            check_constraints(&p, &a);
            prop_assert!(a.objective.is_finite());
        }
    }
}

#[test]
fn a_receiver_never_listens_to_the_uav_behind_the_centre() {
    // On an even ring the UAV diametrically opposite a receiver is on the same ray
    // as the centre: its bearing equals the centre's and adds no information.
    for n in [4usize, 6, 8, 10] {
        let ring: Vec<RingUav> = (0..n).map(|i| RingUav::new(i as UavId + 1, 0.0)).collect();
        let p = AssignmentProblem {
            max_ring_transmitters: 3.min(n - 1),
            ..AssignmentProblem::new(0, 0, ring)
        };
        let Ok(a) = assign(&p) else { continue };
        for plan in &a.plans {
            let j = (plan.receiver_id - 1) as usize;
            for &t in &plan.transmitter_ids[1..] {
                let i = (t - 1) as usize;
                assert!(
                    !opposite_by_geometry(i, j, n),
                    "n = {n}: FY{:02} hears FY{t:02}",
                    plan.receiver_id
                );
            }
        }
    }
    assert!(is_behind_centre(3, 0, 6) && !is_behind_centre(2, 0, 6) && !is_behind_centre(4, 0, 9));
}

#[test]
fn explicit_behind_centre_pairs_replace_the_even_ring_rule() {
    // On an odd ring nothing is behind the centre by the index rule; an explicit
    // pair (from the caller's geometry) is honoured instead.
    let ring: Vec<RingUav> = (0..7).map(|i| RingUav::new(i as UavId + 1, 0.0)).collect();
    let base = AssignmentProblem {
        exclude_mirror_pairs: false,
        ..AssignmentProblem::new(0, 0, ring)
    };
    let free = assign(&base).unwrap();
    let plan = free.plans.iter().find(|p| p.receiver_id == 5).unwrap();
    let used = plan.transmitter_ids[1];
    let restricted = AssignmentProblem {
        behind_centre: Some(vec![(5, used)]),
        ..base.clone()
    };
    let a = assign(&restricted).unwrap();
    for p in &a.plans {
        if p.receiver_id == 5 {
            assert!(!p.transmitter_ids.contains(&used), "{p:?}");
        }
    }
}

/// The ring rule's mirror pairs of `p` as explicit `(receiver, a, b)` triples.
fn ring_rule_triples(p: &AssignmentProblem) -> Vec<(UavId, UavId, UavId)> {
    let n = p.ring.len();
    let mut triples = Vec::new();
    for j in 0..n {
        for a in 0..n {
            for b in a + 1..n {
                if a != j && b != j && is_mirror_pair(a, b, j, n) {
                    let (x, y) = (
                        p.ring[a].id.min(p.ring[b].id),
                        p.ring[a].id.max(p.ring[b].id),
                    );
                    triples.push((p.ring[j].id, x, y));
                }
            }
        }
    }
    triples.sort_unstable();
    triples
}

/// Test idea: the mirror rule was ring-index arithmetic, true only of evenly
/// spaced rings; the cone (CUMCM problem 2) admitted true mirror images and
/// refused pairs that are none. The pairs now come from the slots. On a
/// circle the geometric pairs are the ring rule's, and a solver given them
/// explicitly returns what the ring rule gives, bit for bit.
#[test]
fn explicit_mirror_pairs_are_the_ring_rule_on_a_circle_and_solve_the_same() {
    use formation_keeping::geometry::{mirror_pairs, Cluster};
    for n in 3..=16 {
        let cluster = Cluster::circle(0, 0, n, 100.0).unwrap();
        let p = AssignmentProblem::new(
            0,
            0,
            cluster
                .ring
                .iter()
                .map(|s| RingUav::new(s.id, 0.0))
                .collect(),
        );
        assert_eq!(mirror_pairs(&cluster), ring_rule_triples(&p), "ring of {n}");
    }
    let mut rng = ChaCha8Rng::seed_from_u64(29);
    for case in 0..400 {
        let n = rng.random_range(3..=12);
        let k = rng.random_range(1..=n.min(4));
        let coverage = if rng.random_bool(0.5) {
            Coverage::ServeAll
        } else {
            Coverage::ServeMost
        };
        let p = random_problem(&mut rng, n, k, coverage);
        let explicit = AssignmentProblem {
            mirror_pairs: Some(ring_rule_triples(&p)),
            ..p.clone()
        };
        assert_eq!(assign(&p), assign(&explicit), "case {case}: {p:?}");
    }
}

#[test]
fn the_cone_refuses_its_true_mirror_pairs_not_ring_index_ones() {
    use formation_keeping::geometry::{behind_centre_pairs, mirror_pairs, Cluster};
    let cone = Cluster::cone(0, 1, 50.0).unwrap();
    let triples = mirror_pairs(&cone);
    let base = AssignmentProblem::new(
        0,
        cone.centre.id,
        cone.ring.iter().map(|s| RingUav::new(s.id, 0.0)).collect(),
    );
    let by_index = ring_rule_triples(&base);
    // The cone is symmetric about its axis: true mirror images exist, and
    // the ring rule misses some of them and flags some that are none.
    let missed: Vec<_> = triples.iter().filter(|t| !by_index.contains(t)).collect();
    assert!(!missed.is_empty(), "{triples:?}");
    assert!(
        by_index.iter().any(|t| !triples.contains(t)),
        "{by_index:?}"
    );
    // A receiver that can hear only a true mirror pair (and the centre) is
    // not served by it; with the ring rule it was.
    let only =
        |receiver: UavId, a: UavId, b: UavId, mirrors: Option<Vec<(UavId, UavId, UavId)>>| {
            AssignmentProblem {
                ring: base
                    .ring
                    .iter()
                    .map(|u| RingUav {
                        can_transmit: u.id == a || u.id == b,
                        needs_fix: u.id == receiver,
                        ..u.clone()
                    })
                    .collect(),
                behind_centre: Some(behind_centre_pairs(&cone)),
                mirror_pairs: mirrors,
                ..base.clone()
            }
        };
    let mut checked = 0;
    for &&(receiver, a, b) in &missed {
        let Ok(served) = assign(&only(receiver, a, b, None)) else {
            continue; // one of them is behind the centre for this receiver
        };
        assert!(served.plans.iter().any(|pl| pl.receiver_id == receiver));
        let geometric = assign(&only(receiver, a, b, Some(triples.clone())));
        assert!(
            matches!(geometric, Err(AssignmentError::Unservable { .. })),
            "FY{receiver:02} from FY{a:02} and FY{b:02}, mirror images: {geometric:?}"
        );
        checked += 1;
    }
    assert!(
        checked > 0,
        "no missed pair the ring rule served: {missed:?}"
    );
}
