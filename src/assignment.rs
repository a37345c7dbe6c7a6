//! Leader assignment: which ring UAVs transmit this round and who listens to
//! whom, solved exactly.
//!
//! This module knows nothing about positions, bearings, time or the
//! middleware. It takes one deviation factor per ring UAV (model.md section
//! 3) and returns a schedule; the fix itself lives elsewhere.
//!
//! # The program (model.md section 5, paper eqs. 3, 4 and 18)
//!
//! A cluster has a centre UAV (FY00) and `n >= 3` ring UAVs with ring indices
//! `0..n` in ring order. The centre always transmits, costs nothing and is not
//! part of the decision. Per ring UAV `i` the input is its deviation factor
//! `eps_i >= 0` (finite), whether it may transmit ([`RingUav::can_transmit`])
//! and whether it needs a fix this round ([`RingUav::needs_fix`]; the anchor
//! FY01 may transmit but never needs one).
//!
//! - **Decision.** A ring transmitter set `T` of transmit-capable UAVs with
//!   `|T| <= K` ([`AssignmentProblem::max_ring_transmitters`]; CUMCM: 3), and
//!   for every *receiver* `j` (a UAV that needs a fix and is not in `T`) a
//!   listen set `L_j ⊆ T` with `|L_j| = n_j`, where `n_j = 3` if
//!   `eps_j > strong_deviation_threshold` and `n_j = 2` otherwise
//!   ([`required_ring_transmitters`]). A ring UAV that neither transmits nor
//!   needs a fix is silent.
//! - **Ring distance.** `xi_aj = min(|a - j|, n - |a - j|)` on ring indices
//!   ([`ring_distance`]).
//! - **Objective.** Minimise `sum_j sum_{a in L_j} eps_a * xi_aj`, the paper's
//!   `eps * xi` cost with the deviation of the *transmitter* (paper eq. 18):
//!   listening to a badly placed or distant transmitter is expensive.
//! - **Constraints.** No receiver listens to itself (it is not in `T`), and no
//!   `L_j` contains a *mirror pair*: two transmitters `a != b` that are mirror
//!   images about the line through FY00 and receiver `j`, i.e.
//!   `(a - j) ≡ -(b - j) (mod n)` on an evenly spaced ring ([`is_mirror_pair`];
//!   other slots, the cone's, give theirs in
//!   [`AssignmentProblem::mirror_pairs`]). With unsigned angles,
//!   or transmitters whose numbers the receiver does not know, such a pair
//!   leaves the fix ambiguous: the position reflected about that line explains
//!   the measured angles with the two transmitters swapped. Nor does it contain
//!   the UAV diametrically opposite `j` on an even ring ([`is_behind_centre`]):
//!   that UAV and the centre are on one ray from `j`, so their bearings coincide.
//! - **Coverage.** With [`Coverage::ServeAll`] every receiver must be served;
//!   if no `T` with `|T| <= K` does that, [`assign`] returns
//!   [`AssignmentError::Unservable`]. With [`Coverage::ServeMost`] the number
//!   of unserved receivers is minimised first and the objective counts served
//!   receivers only.
//!
//! # Exact solution
//!
//! For a fixed `T` the receivers decouple: each takes its cheapest admissible
//! listen set. The solver enumerates transmitter sets in tie-break order (by
//! size, then ascending id list) with a branch and bound. Adding a
//! transmitter never hurts (a receiver gains options, a new transmitter needs
//! no fix), even in floating point, so the optimum value is attained with
//! `min(K, number of capable UAVs)` transmitters. A node's bound relaxes the
//! mirror rule: every receiver outside the reachable sets pays at least its
//! cheapest members of the fixed part plus its cheapest members of the
//! remaining pool; all sums are taken in the same order as the objective, so
//! the bound is a true lower bound bit for bit. One pass over the full-size
//! sets (seeded by a greedy schedule) finds the exact optimum value and keeps
//! every set that ties with the best seen so far; smaller sets are then tried
//! for a tie, and else the first kept set that ties with the optimum wins.
//! With at most three transmitters a receiver's listen set is picked from the
//! one or three candidate subsets written out. The worst case is still the
//! number of subsets of size `<= K`; in practice (release build, random
//! deviations) a ring of 100 with `K = 3` takes tens of milliseconds.
//!
//! # Deterministic tie-breaking
//!
//! Costs are floating-point numbers computed in a fixed order, so the answer
//! is a function of the input alone, never of the enumeration order:
//!
//! - a listen set costs its terms `eps_a * xi_aj` added in ascending order;
//!   the objective adds the receivers' costs in ring order;
//! 1. fewest unserved receivers ([`Coverage::ServeMost`] only);
//! 2. objective: every schedule whose objective is within
//!    `OBJECTIVE_TIE_RELATIVE_TOLERANCE * (1 + c*)` of the exact optimum `c*`
//!    counts as optimal (mathematically equal sums may differ by rounding);
//! 3. among those, fewer ring transmitters (electromagnetic silence);
//! 4. then the lexicographically smallest ascending list of ring transmitter
//!    ids;
//! 5. within a receiver, the exactly cheapest listen set, then the
//!    lexicographically smallest ascending list of its ring ids.
//!
//! Id lists in the output are in ring order (centre first), which is not
//! necessarily ascending id order.

use crate::UavId;
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::ops::ControlFlow;
use thiserror::Error;

/// Receivers whose deviation factor exceeds this listen to three ring
/// transmitters instead of two (paper: strongly deviated UAVs need more).
pub const DEFAULT_STRONG_DEVIATION_THRESHOLD: f64 = 0.5;

/// At most this many ring UAVs transmit per round in CUMCM problem 1(3).
pub const CUMCM_MAX_RING_TRANSMITTERS: usize = 3;

/// Relative tolerance under which two objectives count as equal, see the
/// module documentation. Far above the rounding of a few hundred
/// non-negative terms (about 1e-14 relative), far below any difference a
/// deviation factor normalised to `[0, 1]` can make.
pub const OBJECTIVE_TIE_RELATIVE_TOLERANCE: f64 = 1e-12;

/// Largest precomputed table: the cost matrix (8 MiB at this size) and the
/// branch-and-bound table of three cheapest transmitters per (receiver,
/// suffix) (24 MiB). Beyond it (rings of over a thousand UAVs) costs are
/// computed on the fly and the search runs without pruning: the same answer,
/// only slower.
const TABLE_MAX_ENTRIES: usize = 1 << 20;

/// One ring UAV as the assignment sees it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RingUav {
    /// UAV number (FY03 is 3).
    pub id: UavId,
    /// Deviation tendency factor `eps >= 0` (model.md section 3), or any
    /// other non-negative measure of how little this UAV is to be trusted.
    pub deviation: f64,
    /// Whether it may transmit this round.
    #[serde(default = "default_true")]
    pub can_transmit: bool,
    /// Whether it needs a position fix this round (false for the anchor FY01).
    #[serde(default = "default_true")]
    pub needs_fix: bool,
}

fn default_true() -> bool {
    true
}

impl RingUav {
    /// A UAV that may transmit and needs a fix.
    pub fn new(id: UavId, deviation: f64) -> Self {
        Self {
            id,
            deviation,
            can_transmit: true,
            needs_fix: true,
        }
    }

    /// An anchor (FY01): may transmit, never needs a fix.
    pub fn anchor(id: UavId, deviation: f64) -> Self {
        Self {
            needs_fix: false,
            ..Self::new(id, deviation)
        }
    }
}

/// What to do when no admissible schedule serves every receiver.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Coverage {
    /// Every receiver must be served, otherwise [`AssignmentError::Unservable`].
    #[default]
    ServeAll,
    /// Serve as many receivers as possible; the rest are listed in
    /// [`Assignment::unserved_ids`].
    ServeMost,
}

/// One cluster's assignment problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AssignmentProblem {
    /// Cluster number, echoed in the output and in errors.
    pub cluster_id: u16,
    /// The centre UAV (FY00): always transmits, never decided on.
    pub centre_id: UavId,
    /// Ring UAVs in ring order (ring index = position in this vector).
    pub ring: Vec<RingUav>,
    /// `K`: at most this many ring UAVs transmit, `1 <= K <= ring.len()`.
    #[serde(default = "default_max_ring_transmitters")]
    pub max_ring_transmitters: usize,
    /// Receivers with `deviation >` this need three ring transmitters.
    #[serde(default = "default_threshold")]
    pub strong_deviation_threshold: f64,
    /// Whether every receiver must be served.
    #[serde(default)]
    pub coverage: Coverage,
    /// Whether listen sets may not contain mirror pairs (see the module
    /// documentation). The mirror ambiguity exists for unsigned angles and for
    /// transmitters whose numbers are not told; a scheme that uses signed
    /// bearings from numbered transmitters may turn the rule off.
    #[serde(default = "default_true")]
    pub exclude_mirror_pairs: bool,
    /// `(receiver, transmitter)` pairs in which the transmitter stands behind the
    /// centre as the receiver sees it (the two bearings coincide), so the
    /// receiver may not use it. `None` takes the evenly spaced ring's rule,
    /// [`is_behind_centre`]; a caller with other geometry (the cone) passes the
    /// pairs its slots give.
    #[serde(default)]
    pub behind_centre: Option<Vec<(UavId, UavId)>>,
    /// `(receiver, a, b)` triples, `a < b`: the mirror pairs of each receiver
    /// (see [`Self::exclude_mirror_pairs`]). `None` takes the evenly spaced
    /// ring's rule, [`is_mirror_pair`]; a caller with other geometry (the
    /// cone) passes the triples its slots give
    /// ([`crate::geometry::mirror_pairs`]).
    #[serde(default)]
    pub mirror_pairs: Option<Vec<(UavId, UavId, UavId)>>,
}

fn default_max_ring_transmitters() -> usize {
    CUMCM_MAX_RING_TRANSMITTERS
}

fn default_threshold() -> f64 {
    DEFAULT_STRONG_DEVIATION_THRESHOLD
}

impl AssignmentProblem {
    /// A problem with the CUMCM defaults: `K = 3`, threshold 0.5, every
    /// receiver served.
    pub fn new(cluster_id: u16, centre_id: UavId, ring: Vec<RingUav>) -> Self {
        Self {
            cluster_id,
            centre_id,
            ring,
            max_ring_transmitters: CUMCM_MAX_RING_TRANSMITTERS,
            strong_deviation_threshold: DEFAULT_STRONG_DEVIATION_THRESHOLD,
            coverage: Coverage::ServeAll,
            exclude_mirror_pairs: true,
            behind_centre: None,
            mirror_pairs: None,
        }
    }

    /// Checks the input. Errors come in this order: ring size, `K`,
    /// threshold, duplicate ids (the centre counts), deviations in ring
    /// order, overflow of the objective.
    pub fn validate(&self) -> Result<(), AssignmentError> {
        let cluster_id = self.cluster_id;
        let n = self.ring.len();
        if n < 3 {
            return Err(AssignmentError::RingTooSmall {
                cluster_id,
                ring_size: n,
            });
        }
        if self.max_ring_transmitters == 0 || self.max_ring_transmitters > n {
            return Err(AssignmentError::InvalidMaxTransmitters {
                cluster_id,
                max_ring_transmitters: self.max_ring_transmitters,
                ring_size: n,
            });
        }
        if !self.strong_deviation_threshold.is_finite() {
            return Err(AssignmentError::InvalidThreshold {
                cluster_id,
                value: self.strong_deviation_threshold,
            });
        }
        let mut ids: Vec<UavId> = self.ring.iter().map(|u| u.id).collect();
        ids.push(self.centre_id);
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(AssignmentError::DuplicateId {
                cluster_id,
                id: w[0],
            });
        }
        let mut max_deviation = 0.0_f64;
        for u in &self.ring {
            if !u.deviation.is_finite() || u.deviation < 0.0 {
                return Err(AssignmentError::InvalidDeviation {
                    cluster_id,
                    id: u.id,
                    value: u.deviation,
                });
            }
            max_deviation = max_deviation.max(u.deviation);
        }
        // Every term is at most max_eps * n/2, a receiver has at most three,
        // there are fewer than n receivers; the factor 2 covers rounding and
        // the tie tolerance added on top of the optimum.
        let worst = max_deviation * (n / 2) as f64 * 3.0 * n as f64 * 2.0;
        if !worst.is_finite() {
            return Err(AssignmentError::ObjectiveOverflow {
                cluster_id,
                max_deviation,
                ring_size: n,
            });
        }
        Ok(())
    }
}

/// Who one receiver listens to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ListenPlan {
    /// The receiver.
    pub receiver_id: UavId,
    /// The centre first, then its ring transmitters in ring order.
    pub transmitter_ids: Vec<UavId>,
    /// `sum eps_a * xi_a,receiver` over its ring transmitters, added in
    /// ascending order.
    pub cost: f64,
}

/// One round's schedule for one cluster.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Assignment {
    /// Echo of [`AssignmentProblem::cluster_id`].
    pub cluster_id: u16,
    /// The centre first, then the ring transmitters in ring order.
    pub transmitter_ids: Vec<UavId>,
    /// One plan per served receiver, in ring order.
    pub plans: Vec<ListenPlan>,
    /// Receivers left without an admissible listen set, in ring order
    /// (always empty with [`Coverage::ServeAll`]).
    pub unserved_ids: Vec<UavId>,
    /// Sum of the plans' costs in ring order.
    pub objective: f64,
}

impl Assignment {
    /// Number of ring UAVs that transmit (the centre not counted).
    pub fn ring_transmitter_count(&self) -> usize {
        self.transmitter_ids.len().saturating_sub(1)
    }
}

/// Why a problem has no schedule.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AssignmentError {
    /// Fewer than three ring UAVs.
    #[error("cluster {cluster_id}: the ring has {ring_size} UAVs, at least 3 are needed")]
    RingTooSmall { cluster_id: u16, ring_size: usize },
    /// `K` outside `1..=n`.
    #[error(
        "cluster {cluster_id}: max_ring_transmitters is {max_ring_transmitters}, \
         must be between 1 and the ring size {ring_size}"
    )]
    InvalidMaxTransmitters {
        cluster_id: u16,
        max_ring_transmitters: usize,
        ring_size: usize,
    },
    /// Threshold NaN or infinite.
    #[error("cluster {cluster_id}: strong_deviation_threshold is {value}, must be finite")]
    InvalidThreshold { cluster_id: u16, value: f64 },
    /// The same id twice (ring or centre).
    #[error("cluster {cluster_id}: UAV id {id} appears more than once (centre included)")]
    DuplicateId { cluster_id: u16, id: UavId },
    /// A deviation factor NaN, infinite or negative.
    #[error("cluster {cluster_id}: deviation of UAV {id} is {value}, must be finite and >= 0")]
    InvalidDeviation {
        cluster_id: u16,
        id: UavId,
        value: f64,
    },
    /// Deviations so large that the objective could overflow to infinity.
    #[error(
        "cluster {cluster_id}: largest deviation {max_deviation} on a ring of {ring_size} \
         could overflow the objective"
    )]
    ObjectiveOverflow {
        cluster_id: u16,
        max_deviation: f64,
        ring_size: usize,
    },
    /// No transmitter set of at most `K` ring UAVs serves every receiver.
    /// `receiver_ids` are those the best schedule that serves as many as
    /// possible ([`Coverage::ServeMost`]) leaves unserved, in ring order.
    #[error(
        "cluster {cluster_id}: no set of at most {max_ring_transmitters} ring transmitters \
         serves every receiver; at best {receiver_ids:?} stay unserved"
    )]
    Unservable {
        cluster_id: u16,
        max_ring_transmitters: usize,
        receiver_ids: Vec<UavId>,
    },
}

/// Ring distance `xi_ij = min(|i - j|, n - |i - j|)`; indices are taken
/// modulo `n`, and `n = 0` gives 0.
pub fn ring_distance(i: usize, j: usize, n: usize) -> usize {
    if n == 0 {
        return 0;
    }
    let d = (i % n).abs_diff(j % n);
    d.min(n - d)
}

/// Whether ring UAVs `a != b` are mirror images about the line through the
/// centre and receiver `j`: `(a - j) ≡ -(b - j) (mod n)`. Indices are taken
/// modulo `n`; `a == b` is no pair, and `n = 0` gives false.
pub fn is_mirror_pair(a: usize, b: usize, j: usize, n: usize) -> bool {
    if n == 0 {
        return false;
    }
    let (a, b, j) = (a % n, b % n, j % n);
    // u128: no overflow whatever the caller passes.
    let (a, b, j, n) = (a as u128, b as u128, j as u128, n as u128);
    a != b && (a + b) % n == (2 * j) % n
}

/// Whether ring UAV `a` stands diametrically opposite receiver `j` (even rings
/// only): the centre and `a` then lie on one ray from `j`, their bearings are equal
/// and the fix from them is singular, so no receiver listens to the UAV behind the
/// centre. Indices are taken modulo `n`.
pub fn is_behind_centre(a: usize, j: usize, n: usize) -> bool {
    n > 0 && n % 2 == 0 && (a % n + n - j % n) % n == n / 2
}

/// [`is_mirror_pair`] for indices already below `n`, with `n` a ring size
/// (at most 65 535 distinct ids, so no overflow): the solver's inner loop.
/// Both sums are below `2n`, so one conditional subtraction reduces them
/// modulo `n` instead of two integer divisions (a few per cent of a 9-ring
/// solve, measured; docs/benchmarks.md, "Profile").
fn is_mirror_in_ring(a: usize, b: usize, j: usize, n: usize) -> bool {
    let reduce = |x: usize| if x >= n { x - n } else { x };
    a != b && reduce(a + b) == reduce(2 * j)
}

/// Ring transmitters a receiver with this deviation listens to: 3 if
/// `deviation > threshold`, else 2.
pub fn required_ring_transmitters(deviation: f64, threshold: f64) -> usize {
    if deviation > threshold {
        3
    } else {
        2
    }
}

/// Solves one cluster exactly; see the module documentation for the program
/// and the tie-breaking.
pub fn assign(problem: &AssignmentProblem) -> Result<Assignment, AssignmentError> {
    problem.validate()?;
    let solver = Solver::new(problem);
    let assignment = solver.build(&solver.solve());
    if problem.coverage == Coverage::ServeAll && !assignment.unserved_ids.is_empty() {
        return Err(AssignmentError::Unservable {
            cluster_id: problem.cluster_id,
            max_ring_transmitters: problem.max_ring_transmitters,
            receiver_ids: assignment.unserved_ids,
        });
    }
    Ok(assignment)
}

/// Solves independent clusters; element `k` is `assign(&problems[k])`.
pub fn assign_many(problems: &[AssignmentProblem]) -> Vec<Result<Assignment, AssignmentError>> {
    problems.iter().map(assign).collect()
}

/// Quality of a transmitter set: unserved receivers first, then the cost of
/// the served ones.
#[derive(Debug, Clone, Copy)]
struct Key {
    unserved: usize,
    cost: f64,
}

impl Key {
    fn compare(&self, other: &Key) -> Ordering {
        self.unserved
            .cmp(&other.unserved)
            .then(self.cost.total_cmp(&other.cost))
    }
}

/// Largest objective that still ties with the optimum `cost`.
fn tie_limit(cost: f64) -> f64 {
    cost + OBJECTIVE_TIE_RELATIVE_TOLERANCE * (1.0 + cost.abs())
}

/// Whether `key` counts as optimal next to the (best) key `best`: as few
/// unserved receivers, and an objective within the tie tolerance.
fn ties_with(key: Key, best: Key) -> bool {
    key.unserved < best.unserved
        || (key.unserved == best.unserved && key.cost <= tie_limit(best.cost))
}

/// A transmitter as one receiver sees it.
#[derive(Debug, Clone, Copy)]
struct Member {
    cost: f64,
    id: UavId,
    ring: usize,
}

/// A receiver's cheapest admissible listen set: the first `n_j` entries of
/// `rings` (ring indices, in no particular order) and of `ids` (ascending).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Choice {
    cost: f64,
    rings: [usize; 3],
    ids: [UavId; 3],
}

/// Whether `new` is a better listen set than `best`: cheaper exactly, then the
/// smaller ascending id list.
fn improves(best: &Option<Choice>, cost: f64, ids: &[UavId]) -> bool {
    match best {
        None => true,
        Some(b) => match cost.total_cmp(&b.cost) {
            Ordering::Less => true,
            Ordering::Equal => ids < &b.ids[..ids.len()],
            Ordering::Greater => false,
        },
    }
}

/// Three smallest candidate costs, ascending, `INFINITY` where missing.
type Smallest = [f64; 3];

/// Sum of two ascending runs, merged and added in ascending order.
fn merged_sum(a: &[f64], b: &[f64]) -> f64 {
    let (mut i, mut k, mut sum) = (0, 0, 0.0);
    while i < a.len() || k < b.len() {
        if k == b.len() || (i < a.len() && a[i] <= b[k]) {
            sum += a[i];
            i += 1;
        } else {
            sum += b[k];
            k += 1;
        }
    }
    sum
}

fn insert_smallest(s: &mut Smallest, c: f64) {
    if c < s[2] {
        s[2] = c;
        if s[2] < s[1] {
            s.swap(1, 2);
            if s[1] < s[0] {
                s.swap(0, 1);
            }
        }
    }
}

struct Solver<'p> {
    problem: &'p AssignmentProblem,
    n: usize,
    /// Ring indices of transmit-capable UAVs in ascending id order: combinations
    /// of positions in lexicographic order are then id lists in
    /// lexicographic order.
    capable: Vec<usize>,
    /// Position in `capable` per ring index.
    capable_pos: Vec<Option<usize>>,
    /// Ring indices of UAVs that need a fix, in ring order.
    candidates: Vec<usize>,
    /// `n_j` per ring index.
    need: Vec<usize>,
    /// `costs[j * n + a]` = `eps_a * xi_aj`, when small enough to tabulate.
    costs: Option<Vec<f64>>,
    /// `bounds[k * (m + 1) + p]`: three cheapest transmitters for candidate
    /// `k` among capable positions `>= p`.
    bounds: Option<Vec<Smallest>>,
    /// Per ring index `j`: the ring indices `j` may not listen to (behind the
    /// centre). Fixed by the problem, so found once here rather than on every
    /// listen-set search (which is where the solver spends its time).
    excluded: Vec<Vec<usize>>,
    /// Per ring index `j`, when the problem gives its mirror pairs: those of
    /// `j` as sorted `(smaller, larger)` ring indices.
    mirrors: Option<Vec<Vec<(usize, usize)>>>,
}

/// Whether ring indices `a` and `b` are a mirror pair for receiver `j`: the
/// evenly spaced ring's rule, or the pairs the problem gives for `j`.
fn mirrored(mirrors: Option<&[(usize, usize)]>, a: usize, b: usize, j: usize, n: usize) -> bool {
    match mirrors {
        None => is_mirror_in_ring(a, b, j, n),
        Some(pairs) => a != b && pairs.binary_search(&(a.min(b), a.max(b))).is_ok(),
    }
}

impl<'p> Solver<'p> {
    fn new(problem: &'p AssignmentProblem) -> Self {
        let n = problem.ring.len();
        let mut capable: Vec<usize> = (0..n).filter(|&i| problem.ring[i].can_transmit).collect();
        capable.sort_by_key(|&i| problem.ring[i].id);
        let mut capable_pos = vec![None; n];
        for (p, &i) in capable.iter().enumerate() {
            capable_pos[i] = Some(p);
        }
        let candidates: Vec<usize> = (0..n).filter(|&i| problem.ring[i].needs_fix).collect();
        let need = problem
            .ring
            .iter()
            .map(|u| required_ring_transmitters(u.deviation, problem.strong_deviation_threshold))
            .collect();
        let excluded = (0..n)
            .map(|j| match &problem.behind_centre {
                None => (0..n).filter(|&a| is_behind_centre(a, j, n)).collect(),
                Some(pairs) => {
                    let receiver = problem.ring[j].id;
                    pairs
                        .iter()
                        .filter(|(r, _)| *r == receiver)
                        .filter_map(|(_, t)| problem.ring.iter().position(|u| u.id == *t))
                        .collect()
                }
            })
            .collect();
        let mirrors = problem.mirror_pairs.as_ref().map(|triples| {
            let index = |id: UavId| problem.ring.iter().position(|u| u.id == id);
            let mut per: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
            for &(r, a, b) in triples {
                if let (Some(j), Some(a), Some(b)) = (index(r), index(a), index(b)) {
                    per[j].push((a.min(b), a.max(b)));
                }
            }
            for pairs in &mut per {
                pairs.sort_unstable();
                pairs.dedup();
            }
            per
        });
        let mut solver = Self {
            problem,
            n,
            capable,
            capable_pos,
            candidates,
            need,
            costs: None,
            bounds: None,
            excluded,
            mirrors,
        };
        solver.costs = n
            .checked_mul(n)
            .filter(|&e| e <= TABLE_MAX_ENTRIES)
            .map(|e| {
                let mut costs = vec![0.0; e];
                for j in 0..n {
                    for a in 0..n {
                        costs[j * n + a] = solver.cost(a, j);
                    }
                }
                costs
            });
        solver.bounds = solver.bound_table();
        solver
    }

    /// The mirror pairs the problem gives for receiver `j`, if it gives any.
    fn mirrors_of(&self, j: usize) -> Option<&[(usize, usize)]> {
        self.mirrors
            .as_ref()
            .map(|per| per.get(j).map_or(&[][..], Vec::as_slice))
    }

    /// `eps_a * xi_aj`: what receiver `j` pays for listening to `a`.
    fn cost(&self, a: usize, j: usize) -> f64 {
        match &self.costs {
            Some(costs) => costs[j * self.n + a],
            None => self.problem.ring[a].deviation * ring_distance(a, j, self.n) as f64,
        }
    }

    fn bound_table(&self) -> Option<Vec<Smallest>> {
        let m = self.capable.len();
        let entries = self.candidates.len().checked_mul(m + 1)?;
        if entries > TABLE_MAX_ENTRIES {
            return None;
        }
        let mut table = vec![[f64::INFINITY; 3]; entries];
        for (k, &j) in self.candidates.iter().enumerate() {
            let row = &mut table[k * (m + 1)..(k + 1) * (m + 1)];
            for p in (0..m).rev() {
                let mut s = row[p + 1];
                let a = self.capable[p];
                if a != j {
                    insert_smallest(&mut s, self.cost(a, j));
                }
                row[p] = s;
            }
        }
        Some(table)
    }

    /// Transmitters used per round at the optimum value.
    fn full_size(&self) -> usize {
        self.problem.max_ring_transmitters.min(self.capable.len())
    }

    /// Exact key of the transmitter set given by capable positions `set`;
    /// `in_set` marks their ring indices. Returns `None` as soon as the
    /// partial key `exceeds` (partial keys only grow, and `exceeds` is closed
    /// upwards, so the full key would exceed too).
    fn evaluate(
        &self,
        set: &[usize],
        in_set: &[bool],
        members: &mut Vec<Member>,
        exceeds: &dyn Fn(Key) -> bool,
    ) -> Option<Key> {
        let mut key = Key {
            unserved: 0,
            cost: 0.0,
        };
        for &j in &self.candidates {
            if in_set[j] {
                continue;
            }
            match self.listen_set(j, set, members) {
                Some(choice) => key.cost += choice.cost,
                None => key.unserved += 1,
            }
            if exceeds(key) {
                return None;
            }
        }
        (!exceeds(key)).then_some(key)
    }

    /// Receiver `j`'s best admissible listen set among capable positions
    /// `set`; `members` is scratch space and holds the candidates afterwards.
    fn listen_set(&self, j: usize, set: &[usize], members: &mut Vec<Member>) -> Option<Choice> {
        if set.len() <= 3 && (2..=3).contains(&self.need[j]) {
            return self.listen_set_small(j, set);
        }
        self.listen_set_search(j, set, members)
    }

    /// [`Self::listen_set`] by depth-first search over any number of members.
    fn listen_set_search(
        &self,
        j: usize,
        set: &[usize],
        members: &mut Vec<Member>,
    ) -> Option<Choice> {
        members.clear();
        members.extend(set.iter().map(|&p| {
            let a = self.capable[p];
            Member {
                cost: self.cost(a, j),
                id: self.problem.ring[a].id,
                ring: a,
            }
        }));
        members.sort_by(|x, y| x.cost.total_cmp(&y.cost).then(x.id.cmp(&y.id)));
        let mut best = None;
        let mut chosen = [0usize; 3];
        let need = self.need[j];
        let rules = Rules {
            j,
            n: self.n,
            exclude_mirror_pairs: self.problem.exclude_mirror_pairs,
            excluded: self.excluded.get(j).map_or(&[], Vec::as_slice),
            mirrors: self.mirrors_of(j),
        };
        choose(members, need, &rules, 0, &mut chosen, 0, 0.0, &mut best);
        best
    }

    /// [`Self::listen_set`] for at most three transmitters (every set when
    /// `K <= 3`, as in the contest): the one or three candidate subsets
    /// written out, with the search's costs and tie rules. A pair costs the
    /// same added in either order; a triple's terms are added in ascending
    /// order, as the search adds them.
    fn listen_set_small(&self, j: usize, set: &[usize]) -> Option<Choice> {
        let need = self.need[j];
        if need > set.len() {
            return None;
        }
        let excluded = self.excluded.get(j).map_or(&[][..], Vec::as_slice);
        let mut rings = [0usize; 3];
        let mut costs = [0.0f64; 3];
        let mut ids = [UavId::MAX; 3];
        let mut allowed = [false; 3];
        for (i, &p) in set.iter().enumerate() {
            let a = self.capable[p];
            rings[i] = a;
            costs[i] = self.cost(a, j);
            ids[i] = self.problem.ring[a].id;
            allowed[i] = !excluded.contains(&a);
        }
        let mirrors = self.mirrors_of(j);
        let apart = |x: usize, y: usize| {
            !(self.problem.exclude_mirror_pairs && mirrored(mirrors, rings[x], rings[y], j, self.n))
        };
        let mut best: Option<Choice> = None;
        if need == 3 {
            if allowed.iter().all(|&ok| ok) && apart(0, 1) && apart(0, 2) && apart(1, 2) {
                let mut sorted = costs;
                sorted.sort_unstable_by(f64::total_cmp);
                let mut sorted_ids = ids;
                sorted_ids.sort_unstable();
                best = Some(Choice {
                    cost: 0.0 + sorted[0] + sorted[1] + sorted[2],
                    rings,
                    ids: sorted_ids,
                });
            }
            return best;
        }
        for (x, y) in [(0, 1), (0, 2), (1, 2)] {
            if y >= set.len() || !allowed[x] || !allowed[y] || !apart(x, y) {
                continue;
            }
            let cost = 0.0 + costs[x] + costs[y];
            let pair = if ids[x] <= ids[y] {
                [ids[x], ids[y], UavId::MAX]
            } else {
                [ids[y], ids[x], UavId::MAX]
            };
            if improves(&best, cost, &pair[..2]) {
                best = Some(Choice {
                    cost,
                    rings: [rings[x], rings[y], 0],
                    ids: pair,
                });
            }
        }
        best
    }

    /// Lower bound on the key of every set `prefix ∪ S` with `S` a set of
    /// `remaining` positions from the pool `start..m` (`prefix` is marked in
    /// `in_set`; `own[k]` holds candidate `k`'s three cheapest prefix members). Mirror rule relaxed; a receiver in the pool may still
    /// transmit and counts 0; any other receiver takes at least
    /// `n_j - remaining` of its cheapest prefix members and the rest from its
    /// cheapest pool members. The pool shrinks as `start` grows, so the bound
    /// does not decrease with `start`.
    fn lower_bound(
        &self,
        bounds: &[Smallest],
        own: &[Smallest],
        start: usize,
        remaining: usize,
        in_set: &[bool],
    ) -> Key {
        let m = self.capable.len();
        let mut key = Key {
            unserved: 0,
            cost: 0.0,
        };
        for (k, &j) in self.candidates.iter().enumerate() {
            if in_set[j] || self.capable_pos[j].is_some_and(|p| p >= start) {
                continue;
            }
            let pool = &bounds[k * (m + 1) + start];
            let own = &own[k];
            let need = self.need[j];
            let mut best = f64::INFINITY;
            for from_prefix in need.saturating_sub(remaining)..=need {
                let from_pool = need - from_prefix;
                let prefix_short = from_prefix > 0 && !own[from_prefix - 1].is_finite();
                let pool_short = from_pool > 0 && !pool[from_pool - 1].is_finite();
                if prefix_short || pool_short {
                    continue;
                }
                best = best.min(merged_sum(&own[..from_prefix], &pool[..from_pool]));
            }
            if best.is_finite() {
                key.cost += best;
            } else {
                key.unserved += 1;
            }
        }
        key
    }

    /// Visits every set of `size` capable positions in lexicographic order,
    /// skipping subtrees whose lower bound `prunes`.
    fn walk(
        &self,
        size: usize,
        prunes: &dyn Fn(Key) -> bool,
        visit: &mut dyn FnMut(&[usize], Key) -> ControlFlow<()>,
    ) -> ControlFlow<()> {
        let mut state = Walk {
            prefix: Vec::with_capacity(size),
            in_set: vec![false; self.n],
            members: Vec::new(),
            own: vec![[f64::INFINITY; 3]; self.candidates.len() * (size + 1)],
        };
        self.walk_from(size, 0, &mut state, prunes, visit)
    }

    fn walk_from(
        &self,
        size: usize,
        start: usize,
        state: &mut Walk,
        prunes: &dyn Fn(Key) -> bool,
        visit: &mut dyn FnMut(&[usize], Key) -> ControlFlow<()>,
    ) -> ControlFlow<()> {
        if state.prefix.len() == size {
            return match self.evaluate(&state.prefix, &state.in_set, &mut state.members, prunes) {
                Some(key) => visit(&state.prefix, key),
                None => ControlFlow::Continue(()),
            };
        }
        let depth = state.prefix.len();
        let remaining = size - depth;
        let m = self.capable.len();
        let c = self.candidates.len();
        for p in start..=(m - remaining) {
            // The bound covers every completion whose next element is p or
            // later and only grows with p: once it prunes, the loop is done.
            if let Some(bounds) = self.bounds.as_deref() {
                let own = &state.own[depth * c..(depth + 1) * c];
                let lb = self.lower_bound(bounds, own, p, remaining, &state.in_set);
                if prunes(lb) {
                    break;
                }
            }
            let ring = self.capable[p];
            if remaining > 1 && self.bounds.is_some() {
                // The next level's cheapest prefix members: this level's plus p.
                let (this, next) = state.own.split_at_mut((depth + 1) * c);
                for (k, (&j, slot)) in self.candidates.iter().zip(&mut next[..c]).enumerate() {
                    *slot = this[depth * c + k];
                    insert_smallest(slot, self.cost(ring, j));
                }
            }
            state.prefix.push(p);
            state.in_set[ring] = true;
            let flow = self.walk_from(size, p + 1, state, prunes, visit);
            state.prefix.pop();
            state.in_set[ring] = false;
            flow?;
        }
        ControlFlow::Continue(())
    }

    /// The chosen transmitter set (capable positions). Falls back to the
    /// empty set, still an admissible schedule, if no set were visited,
    /// which cannot happen: the full-size walk visits at least one set.
    ///
    /// One walk over the full-size sets finds the optimum value and keeps,
    /// in tie-break order, every set that ties with the best seen so far;
    /// it prunes only what exceeds that tie limit. The best only falls, so
    /// every set that ties with the final optimum was kept. Smaller sets
    /// (fewer transmitters win a tie) are searched afterwards for one that
    /// ties too; they are rare and cheap, as most receivers go unserved.
    fn solve(&self) -> Vec<usize> {
        let full = self.full_size();
        let best = std::cell::Cell::new(self.greedy());
        let prunes = |k: Key| best.get().is_some_and(|b| !ties_with(k, b));
        let mut kept: Vec<(Vec<usize>, Key)> = Vec::new();
        let mut visit = |set: &[usize], key: Key| {
            if best.get().is_none_or(|b| key.compare(&b) == Ordering::Less) {
                best.set(Some(key));
            }
            kept.push((set.to_vec(), key));
            ControlFlow::Continue(())
        };
        let _ = self.walk(full, &prunes, &mut visit);
        let Some(best) = best.get() else {
            return Vec::new();
        };
        let exceeds = |k: Key| !ties_with(k, best);
        for size in 0..full {
            let mut found = None;
            let mut visit = |set: &[usize], key: Key| {
                if exceeds(key) {
                    ControlFlow::Continue(())
                } else {
                    found = Some(set.to_vec());
                    ControlFlow::Break(())
                }
            };
            let _ = self.walk(size, &exceeds, &mut visit);
            if let Some(set) = found {
                return set;
            }
        }
        kept.into_iter()
            .find(|(_, key)| ties_with(*key, best))
            .map(|(set, _)| set)
            .unwrap_or_default()
    }

    /// Greedy schedule of full size: a good first incumbent for the bound.
    fn greedy(&self) -> Option<Key> {
        let size = self.full_size();
        let mut set: Vec<usize> = Vec::with_capacity(size);
        let mut in_set = vec![false; self.n];
        let mut members = Vec::new();
        if size == 0 {
            return self.evaluate(&set, &in_set, &mut members, &|_| false);
        }
        let mut key = None;
        while set.len() < size {
            let mut round: Option<(Key, usize)> = None;
            for p in 0..self.capable.len() {
                let ring = self.capable[p];
                if in_set[ring] {
                    continue;
                }
                let incumbent = round.map(|(k, _)| k);
                let exceeds = |k: Key| incumbent.is_some_and(|b| k.compare(&b) != Ordering::Less);
                set.push(p);
                in_set[ring] = true;
                if let Some(k) = self.evaluate(&set, &in_set, &mut members, &exceeds) {
                    round = Some((k, p));
                }
                set.pop();
                in_set[ring] = false;
            }
            let (k, p) = round?;
            set.push(p);
            in_set[self.capable[p]] = true;
            key = Some(k);
        }
        key
    }

    /// The output for the transmitter set `set` (capable positions).
    fn build(&self, set: &[usize]) -> Assignment {
        let ring = &self.problem.ring;
        let mut in_set = vec![false; self.n];
        let mut transmitters: Vec<usize> = set.iter().map(|&p| self.capable[p]).collect();
        transmitters.sort_unstable();
        for &a in &transmitters {
            in_set[a] = true;
        }
        let mut transmitter_ids = vec![self.problem.centre_id];
        transmitter_ids.extend(transmitters.iter().map(|&a| ring[a].id));
        let mut plans = Vec::new();
        let mut unserved_ids = Vec::new();
        let mut objective = 0.0;
        let mut members = Vec::new();
        for &j in &self.candidates {
            if in_set[j] {
                continue;
            }
            match self.listen_set(j, set, &mut members) {
                Some(choice) => {
                    let mut picks: Vec<usize> = choice.rings[..self.need[j]].to_vec();
                    picks.sort_unstable();
                    let mut ids = vec![self.problem.centre_id];
                    ids.extend(picks.iter().map(|&a| ring[a].id));
                    objective += choice.cost;
                    plans.push(ListenPlan {
                        receiver_id: ring[j].id,
                        transmitter_ids: ids,
                        cost: choice.cost,
                    });
                }
                None => unserved_ids.push(ring[j].id),
            }
        }
        Assignment {
            cluster_id: self.problem.cluster_id,
            transmitter_ids,
            plans,
            unserved_ids,
            objective,
        }
    }
}

struct Walk {
    prefix: Vec<usize>,
    in_set: Vec<bool>,
    members: Vec<Member>,
    /// Per prefix length `d`, per candidate `k` (at `d * candidates + k`):
    /// the three cheapest members of the first `d` prefix entries.
    own: Vec<Smallest>,
}

/// The admissibility rules of one receiver's listen set.
struct Rules<'s> {
    /// Receiver ring index.
    j: usize,
    /// Ring size.
    n: usize,
    /// Whether mirror pairs are excluded.
    exclude_mirror_pairs: bool,
    /// Ring indices this receiver may not listen to (behind the centre).
    excluded: &'s [usize],
    /// Its mirror pairs when the problem gives them (else the ring's rule).
    mirrors: Option<&'s [(usize, usize)]>,
}

/// Depth-first search for the cheapest admissible `need`-subset of `members`
/// (sorted by ascending cost), ties to the smallest ascending id list.
/// `partial` is the ascending sum of the `depth` members in `chosen`.
#[allow(clippy::too_many_arguments)]
fn choose(
    members: &[Member],
    need: usize,
    rules: &Rules<'_>,
    start: usize,
    chosen: &mut [usize; 3],
    depth: usize,
    partial: f64,
    best: &mut Option<Choice>,
) {
    if depth == need {
        let mut ids = [UavId::MAX; 3];
        for (slot, &i) in ids.iter_mut().zip(&chosen[..need]) {
            *slot = members[i].id;
        }
        ids[..need].sort_unstable();
        if improves(best, partial, &ids[..need]) {
            let mut rings = [0usize; 3];
            for (slot, &i) in rings.iter_mut().zip(&chosen[..need]) {
                *slot = members[i].ring;
            }
            *best = Some(Choice {
                cost: partial,
                rings,
                ids,
            });
        }
        return;
    }
    let left = need - depth;
    for i in start..members.len() {
        if members.len() - i < left {
            break;
        }
        // Cheapest completion from here on: the next `left` members. Later
        // starts only see dearer members, so a bound above the best ends the
        // loop.
        let mut bound = partial;
        for x in &members[i..i + left] {
            bound += x.cost;
        }
        if best.is_some_and(|b| bound > b.cost) {
            break;
        }
        let ring = members[i].ring;
        let (j, n) = (rules.j, rules.n);
        if rules.excluded.contains(&ring) {
            continue;
        }
        if rules.exclude_mirror_pairs
            && chosen[..depth]
                .iter()
                .any(|&c| mirrored(rules.mirrors, members[c].ring, ring, j, n))
        {
            continue;
        }
        chosen[depth] = i;
        choose(
            members,
            need,
            rules,
            i + 1,
            chosen,
            depth + 1,
            partial + members[i].cost,
            best,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every set of at most three transmitters, every receiver, rings of 3 to
    /// 12 with tied, zero and distinct deviations, mirror rule on and off: the
    /// written-out small-set path returns exactly what the search returns.
    #[test]
    fn the_small_listen_set_path_agrees_with_the_search() {
        let levels = [0.0, 0.25, 0.5, 0.75, 1.0, 0.1669, 0.9997];
        let mut compared = 0usize;
        for n in 3..=12usize {
            for pattern in 0..6usize {
                for mirror in [true, false] {
                    let ring = (0..n)
                        .map(|i| {
                            let eps = levels[(i * (pattern + 2) + pattern) % levels.len()];
                            // Ids not in ring order, so that id ties differ from ring ties.
                            let id = ((i * 5 + pattern) % n + 1) as UavId;
                            RingUav::new(id, eps)
                        })
                        .collect();
                    let problem = AssignmentProblem {
                        exclude_mirror_pairs: mirror,
                        ..AssignmentProblem::new(0, 0, ring)
                    };
                    let solver = Solver::new(&problem);
                    let m = solver.capable.len();
                    let mut sets: Vec<Vec<usize>> = Vec::new();
                    // In any order: the greedy start builds its sets unsorted.
                    for a in 0..m {
                        sets.push(vec![a]);
                        for b in (0..m).filter(|&b| b != a) {
                            sets.push(vec![a, b]);
                            for c in (0..m).filter(|&c| c != a && c != b) {
                                sets.push(vec![a, b, c]);
                            }
                        }
                    }
                    let mut members = Vec::new();
                    for set in &sets {
                        for &j in &solver.candidates {
                            if set.iter().any(|&p| solver.capable[p] == j) {
                                continue;
                            }
                            let fast = solver.listen_set_small(j, set);
                            let searched = solver.listen_set_search(j, set, &mut members);
                            let same = match (fast, searched) {
                                (Some(f), Some(s)) => {
                                    let need = solver.need[j];
                                    let mut fr = f.rings[..need].to_vec();
                                    let mut sr = s.rings[..need].to_vec();
                                    fr.sort_unstable();
                                    sr.sort_unstable();
                                    f.cost.to_bits() == s.cost.to_bits()
                                        && f.ids == s.ids
                                        && fr == sr
                                }
                                (None, None) => true,
                                _ => false,
                            };
                            assert!(same, "n {n} pattern {pattern} mirror {mirror} j {j} set {set:?}: {fast:?} vs {searched:?}");
                            compared += 1;
                        }
                    }
                }
            }
        }
        assert!(compared > 10_000, "{compared} comparisons");
    }

    #[test]
    fn the_inner_loop_mirror_test_agrees_with_the_public_one() {
        for n in 3..=14 {
            for j in 0..n {
                for a in 0..n {
                    for b in 0..n {
                        assert_eq!(
                            is_mirror_in_ring(a, b, j, n),
                            is_mirror_pair(a, b, j, n),
                            "a {a} b {b} j {j} n {n}"
                        );
                    }
                }
            }
        }
    }
}
