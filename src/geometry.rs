//! Formation geometry: clusters, slots, the formation frame and angle arithmetic.
//!
//! A *cluster* is a centre UAV (the paper's FY00) and ring UAVs around it; its
//! *formation frame* has the origin at the centre's slot and the x axis towards
//! the *reference* UAV's slot (FY01 on the paper's circle). Both are anchors: they
//! are at their slots by definition, which is what fixes the scale and the
//! rotation of a formation that bearings alone cannot fix.
//!
//! This module knows nothing about time, noise, messages or middleware: it is
//! plain geometry on `f64`.

use nalgebra::Vector2;
use serde::Serialize;
use std::f64::consts::PI;
use thiserror::Error;

/// A UAV number (FY00 is 0, FY01 is 1, ...). `u16` is the wire type.
pub type UavId = u16;

/// `angle % turn`, bit for bit, without the `fmod` call when `|angle| < turn`
/// (the remainder is then `angle` itself, exactly, signed zero included).
/// Nearly every angle wrapped here is already within one turn, and `fmod` was
/// a seventh of the Monte Carlo target's instructions (docs/benchmarks.md).
#[inline]
fn remainder_of_turn(angle: f64, turn: f64) -> f64 {
    if angle.abs() < turn {
        angle
    } else {
        angle % turn
    }
}

/// `atan2(y, x)`, the angle of the vector `(x, y)`, faster for small angles:
/// when `x > 0` and `|y| <= x / 8` (the residual of a bearing near its
/// prediction, a sample near its slot's direction) the arctangent of `t = y /
/// x` is its odd Taylor polynomial, to as many terms as [`atan_terms`] says
/// `|t|` needs: 4 up to [`ATAN_4_TERMS_MAX`] (0.54 deg, where the residuals of
/// a converging fix with 0.1 deg bearings sit), 6 up to [`ATAN_6_TERMS_MAX`]
/// (2.6 deg), else all 9 (to t^17, whose remainder < t^19 / 19 < 6e-18 t at
/// 1/8). The first term left out stays under an eighth of the result's last
/// place, so the shorter Horner chains cost no accuracy. Elsewhere it is
/// `atan2`. Within a few ulp of `y.atan2(x)` everywhere (property tests check
/// it, also near each tier's bound).
#[inline]
pub fn atan2_fast(y: f64, x: f64) -> f64 {
    // The bound on the quotient itself: `|y| <= x / 8` can hold while y / x
    // rounds past 1/8 (x subnormal), and inf / inf is NaN, which fails it.
    let t = y / x;
    let a = t.abs();
    if x > 0.0 && a <= 0.125 {
        if a <= ATAN_4_TERMS_MAX {
            atan_taylor(t, 4, |c| c)
        } else if a <= ATAN_6_TERMS_MAX {
            atan_taylor(t, 6, |c| c)
        } else {
            atan_taylor(t, ATAN_TAYLOR.len(), |c| c)
        }
    } else {
        y.atan2(x)
    }
}

/// Largest `|t|` whose arctangent series [`atan_terms`] takes to 4 terms.
pub(crate) const ATAN_4_TERMS_MAX: f64 = 9.428e-3;
/// Largest `|t|` whose arctangent series [`atan_terms`] takes to 6 terms.
pub(crate) const ATAN_6_TERMS_MAX: f64 = 4.6018e-2;

/// Terms of the arctangent's series that `|t| <= t_max <= 1/8` needs: the first
/// left out, `|t|^(2k+1) / (2k+1) <= |t| t_max^(2k) / (2k+1)`, stays under
/// `2^-57 |t|`, an eighth of the result's last place. `None` past 1/8.
pub(crate) fn atan_terms(t_max: f64) -> Option<usize> {
    // NaN fails this too.
    if t_max.is_nan() || t_max > 0.125 {
        return None;
    }
    let t2 = t_max * t_max;
    let mut power = t2;
    for k in 1..ATAN_TAYLOR.len() {
        if power <= f64::EPSILON / 32.0 * (2 * k + 1) as f64 {
            return Some(k);
        }
        power *= t2;
    }
    Some(ATAN_TAYLOR.len())
}

/// Odd Taylor coefficients of the arctangent, `(-1)^j / (2j + 1)`, to t^17.
pub(crate) const ATAN_TAYLOR: [f64; 9] = [
    1.0,
    -1.0 / 3.0,
    1.0 / 5.0,
    -1.0 / 7.0,
    1.0 / 9.0,
    -1.0 / 11.0,
    1.0 / 13.0,
    -1.0 / 15.0,
    1.0 / 17.0,
];

/// The arctangent's Taylor polynomial to its first `terms` terms (1..=9),
/// by Horner in t^2, for a scalar or a vector `T` (`splat` makes a
/// coefficient a `T`): the same IEEE operations in the same order for both,
/// so a vector lane equals the scalar bit for bit.
#[inline(always)]
pub(crate) fn atan_taylor<T>(t: T, terms: usize, splat: impl Fn(f64) -> T) -> T
where
    T: Copy + std::ops::Add<Output = T> + std::ops::Mul<Output = T>,
{
    let t2 = t * t;
    let mut q = splat(ATAN_TAYLOR[terms - 1]);
    for j in (0..terms - 1).rev() {
        q = splat(ATAN_TAYLOR[j]) + t2 * q;
    }
    t * q
}

/// `x.sin_cos()`, faster: for `|x| <= 1/8` (a heading step of the passive
/// fix) the Taylor polynomials to x^11 and x^12, whose remainders (< x^13 /
/// 13! and x^14 / 14!, below 1e-21 relative) are below the rounding of the
/// results; up to `|x| <= 8 pi` (a bearing) the same polynomials to r^17 and
/// r^18 of `r = x - k pi/2`, `|r| <= pi/4` (remainders below 1e-19), with
/// `pi/2` in three parts (Cody and Waite) so that `r` is exact to far below
/// its rounding; elsewhere `sin_cos`. Within a few ulp of `x.sin_cos()` (a
/// property test checks it).
#[inline]
pub fn sin_cos_fast(x: f64) -> (f64, f64) {
    if x.abs() <= 0.125 {
        // Terms to x^11 and x^12 suffice here.
        taylor_sin_cos(x, 3)
    } else if x.abs() <= 8.0 * PI {
        sin_cos_reduced(x)
    } else {
        x.sin_cos()
    }
}

/// `pi/2` in three parts: 33 bits, the next 33 bits, the rest (fdlibm's
/// `pio2_1`, `pio2_2`, `pio2_2t`). `k * PIO2_1` and `k * PIO2_2` are exact for
/// `|k| < 2^20`.
const PIO2_1: f64 = 1.570_796_326_734_125_6;
const PIO2_2: f64 = 6.077_100_506_303_966e-11;
const PIO2_2T: f64 = 2.022_266_248_795_950_6e-21;

/// [`sin_cos_fast`] for `1/8 < |x| <= 8 pi`: reduced by quarter turns.
fn sin_cos_reduced(x: f64) -> (f64, f64) {
    // Round to the nearest integer by the 1.5 * 2^52 shift (no libm call).
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let kf = (x * std::f64::consts::FRAC_2_PI + SHIFT) - SHIFT;
    let r = ((x - kf * PIO2_1) - kf * PIO2_2) - kf * PIO2_2T;
    let (s, c) = taylor_sin_cos(r, 0);
    // |kf| <= 16 here; the quadrant is kf mod 4.
    match (kf as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// The Taylor polynomials of `sin x` and `cos x` by Horner in `x^2`, from
/// their highest terms (`x^17`, `x^18`) or, with `skip` = 3, from `x^11` and
/// `x^12`.
fn taylor_sin_cos(x: f64, skip: usize) -> (f64, f64) {
    let x2 = x * x;
    // sin r = r (1 - r^2/3! + ... + r^16/17!), cos r = 1 - r^2/2! + ... - r^18/18!.
    const SIN: [f64; 8] = [
        1.0 / 355_687_428_096_000.0,
        -1.0 / 1_307_674_368_000.0,
        1.0 / 6_227_020_800.0,
        -1.0 / 39_916_800.0,
        1.0 / 362_880.0,
        -1.0 / 5_040.0,
        1.0 / 120.0,
        -1.0 / 6.0,
    ];
    const COS: [f64; 9] = [
        -1.0 / 6_402_373_705_728_000.0,
        1.0 / 20_922_789_888_000.0,
        -1.0 / 87_178_291_200.0,
        1.0 / 479_001_600.0,
        -1.0 / 3_628_800.0,
        1.0 / 40_320.0,
        -1.0 / 720.0,
        1.0 / 24.0,
        -1.0 / 2.0,
    ];
    let mut ps = 0.0;
    for c in SIN.iter().skip(skip) {
        ps = c + x2 * ps;
    }
    let mut pc = 0.0;
    for c in COS.iter().skip(skip) {
        pc = c + x2 * pc;
    }
    (x + x * x2 * ps, 1.0 + x2 * pc)
}

/// Wraps an angle to (-pi, pi].
///
/// Angle differences are always wrapped before taking absolute values: a UAV
/// at 359.9 deg whose slot is at 0 deg is 0.1 deg off, not 359.9.
pub fn wrap_angle_rad(angle_rad: f64) -> f64 {
    let two_pi = 2.0 * PI;
    let mut a = remainder_of_turn(angle_rad, two_pi);
    if a <= -PI {
        a += two_pi;
    } else if a > PI {
        a -= two_pi;
    }
    a
}

/// Wraps an angle to (-180, 180] degrees.
pub fn wrap_angle_deg(angle_deg: f64) -> f64 {
    let mut a = remainder_of_turn(angle_deg, 360.0);
    if a <= -180.0 {
        a += 360.0;
    } else if a > 180.0 {
        a -= 360.0;
    }
    a
}

/// Normalises an angle to [0, 360) degrees, the range messages use for polar angles.
pub fn normalize_deg(angle_deg: f64) -> f64 {
    let a = remainder_of_turn(angle_deg, 360.0);
    let a = if a < 0.0 { a + 360.0 } else { a };
    // -1e-17 % 360 + 360 rounds to 360.0 exactly; keep the half-open range.
    if a >= 360.0 {
        0.0
    } else {
        a
    }
}

/// A point in polar coordinates of the formation frame (radius in metres,
/// angle in radians, counter-clockwise from the x axis).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Polar {
    /// Distance from the cluster centre, metres.
    pub rho_m: f64,
    /// Polar angle, radians.
    pub theta_rad: f64,
}

impl Polar {
    /// Builds a polar point from metres and degrees, the units of the paper's tables.
    pub fn from_deg(rho_m: f64, theta_deg: f64) -> Self {
        Self {
            rho_m,
            theta_rad: theta_deg.to_radians(),
        }
    }

    /// The Cartesian point.
    pub fn to_cartesian(self) -> Vector2<f64> {
        Vector2::new(
            self.rho_m * self.theta_rad.cos(),
            self.rho_m * self.theta_rad.sin(),
        )
    }

    /// The polar angle in degrees, in [0, 360).
    pub fn theta_deg(self) -> f64 {
        normalize_deg(self.theta_rad.to_degrees())
    }
}

/// Polar coordinates of a Cartesian point (angle in (-pi, pi]).
pub fn to_polar(point_m: Vector2<f64>) -> Polar {
    Polar {
        rho_m: point_m.norm(),
        theta_rad: point_m.y.atan2(point_m.x),
    }
}

/// Where one UAV should be, in its cluster's formation frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Slot {
    /// The UAV's number.
    pub id: UavId,
    /// The slot position, metres, formation frame.
    pub position_m: Vector2<f64>,
}

impl Slot {
    /// The slot in polar coordinates about the cluster centre.
    pub fn polar(&self) -> Polar {
        to_polar(self.position_m)
    }
}

/// The shape a cluster was built from; kept so reports can say what it is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "shape", rename_all = "snake_case")]
pub enum Shape {
    /// A centre UAV and `n` ring UAVs evenly on a circle.
    Circle {
        /// Circle radius, metres.
        radius_m: f64,
    },
    /// The CUMCM problem 2 cone: rows of 1-2-3-4-5 UAVs, neighbours `spacing_m` apart.
    Cone {
        /// Distance between neighbours along every line of the triangle, metres.
        spacing_m: f64,
    },
    /// Any explicit list of slots.
    Explicit,
}

/// Errors building a cluster or a formation; each names the offending value.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GeometryError {
    /// A ring needs at least three UAVs to define a formation that bearings can fix.
    #[error("a ring needs at least 3 UAVs, got {ring_size}")]
    RingTooSmall {
        /// The ring size asked for.
        ring_size: usize,
    },
    /// Radii and spacings must be positive and finite.
    #[error("{name} must be finite and > 0, got {value}")]
    NonPositiveLength {
        /// Which length.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// Slot coordinates must be finite.
    #[error("slot of FY{id:02} has a non-finite coordinate ({x}, {y})")]
    NonFiniteSlot {
        /// The UAV.
        id: UavId,
        /// x, metres.
        x: f64,
        /// y, metres.
        y: f64,
    },
    /// A UAV number used twice (in a cluster or across clusters).
    #[error("UAV number {id} is used twice")]
    DuplicateId {
        /// The repeated number.
        id: UavId,
    },
    /// The UAV numbers would not fit in the wire type.
    #[error("UAV numbers from {first_id} for {count} UAVs exceed {max}", max = UavId::MAX - 1)]
    IdOverflow {
        /// First number asked for.
        first_id: u32,
        /// How many numbers.
        count: u32,
    },
    /// The centre or reference UAV is not a member of the cluster.
    #[error("{role} FY{id:02} is not a member of the cluster")]
    UnknownAnchor {
        /// "centre" or "reference".
        role: &'static str,
        /// The UAV.
        id: UavId,
    },
    /// The reference UAV must stand away from the centre to define the x axis.
    #[error("reference FY{reference:02} coincides with centre FY{centre:02}")]
    ReferenceAtCentre {
        /// Centre UAV.
        centre: UavId,
        /// Reference UAV.
        reference: UavId,
    },
    /// Two slots at the same place cannot both be flown.
    #[error("slots of FY{a:02} and FY{b:02} coincide")]
    CoincidentSlots {
        /// First UAV.
        a: UavId,
        /// Second UAV.
        b: UavId,
    },
}

/// One cluster: a centre UAV and its ring, each with a slot in the formation frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cluster {
    /// The cluster's number (unique in a formation).
    pub cluster_id: u16,
    /// What the cluster was built from.
    pub shape: Shape,
    /// The centre UAV (the paper's FY00): origin of the formation frame.
    pub centre: Slot,
    /// The ring UAVs in ring order (counter-clockwise from the reference, which is first).
    pub ring: Vec<Slot>,
}

impl Cluster {
    /// The paper's circle: centre `first_id`, ring `first_id + 1 ..= first_id + ring_size`
    /// evenly on radius `radius_m`, the first ring UAV on the x axis.
    pub fn circle(
        cluster_id: u16,
        first_id: UavId,
        ring_size: usize,
        radius_m: f64,
    ) -> Result<Self, GeometryError> {
        if ring_size < 3 {
            return Err(GeometryError::RingTooSmall { ring_size });
        }
        check_length("radius_m", radius_m)?;
        check_id_range(first_id, ring_size + 1)?;
        let ring = (0..ring_size)
            .map(|k| Slot {
                id: first_id + 1 + k as UavId,
                position_m: Polar {
                    rho_m: radius_m,
                    theta_rad: 2.0 * PI * k as f64 / ring_size as f64,
                }
                .to_cartesian(),
            })
            .collect();
        Ok(Self {
            cluster_id,
            shape: Shape::Circle { radius_m },
            centre: Slot {
                id: first_id,
                position_m: Vector2::zeros(),
            },
            ring,
        })
    }

    /// The CUMCM problem 2 cone: 15 UAVs numbered `first_id ..= first_id + 14` row by
    /// row (1-2-3-4-5, apex first, left to right), neighbours `spacing_m` apart along
    /// every line of the triangle.
    ///
    /// The centre is the middle UAV of the third row (FY05 for `first_id = 1`): its six
    /// neighbours stand on a hexagon of radius `spacing_m` about it, the nearest this
    /// triangle has to the paper's circle. The reference is the apex (FY01), so the
    /// formation frame's x axis points along the direction of flight.
    pub fn cone(cluster_id: u16, first_id: UavId, spacing_m: f64) -> Result<Self, GeometryError> {
        check_length("spacing_m", spacing_m)?;
        check_id_range(first_id, 15)?;
        let row_step_m = spacing_m * (3.0_f64).sqrt() / 2.0;
        let mut slots = Vec::with_capacity(15);
        let mut id = first_id;
        for row in 0..5_usize {
            for k in 0..=row {
                // Centre of the third row (row 2, k 1) at the origin; the apex ahead on +x;
                // within a row, left to right is +y to -y as seen flying along +x.
                let x = (2.0 - row as f64) * row_step_m;
                let y = (row as f64 / 2.0 - k as f64) * spacing_m;
                slots.push(Slot {
                    id,
                    position_m: Vector2::new(x, y),
                });
                id += 1;
            }
        }
        let mut cluster = Self::from_slots(cluster_id, slots, first_id + 4, first_id)?;
        cluster.shape = Shape::Cone { spacing_m };
        Ok(cluster)
    }

    /// A cluster from any explicit list of slots (any frame): `centre` becomes the origin
    /// and `reference` the x axis; the ring is ordered by polar angle from the reference.
    pub fn from_slots(
        cluster_id: u16,
        slots: Vec<Slot>,
        centre: UavId,
        reference: UavId,
    ) -> Result<Self, GeometryError> {
        for s in &slots {
            if !s.position_m.x.is_finite() || !s.position_m.y.is_finite() {
                return Err(GeometryError::NonFiniteSlot {
                    id: s.id,
                    x: s.position_m.x,
                    y: s.position_m.y,
                });
            }
        }
        let mut ids: Vec<UavId> = slots.iter().map(|s| s.id).collect();
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(GeometryError::DuplicateId { id: w[0] });
        }
        if slots.len() < 4 {
            return Err(GeometryError::RingTooSmall {
                ring_size: slots.len().saturating_sub(1),
            });
        }
        let find = |role: &'static str, id: UavId| {
            slots
                .iter()
                .find(|s| s.id == id)
                .copied()
                .ok_or(GeometryError::UnknownAnchor { role, id })
        };
        let centre_slot = find("centre", centre)?;
        let reference_slot = find("reference", reference)?;
        let axis = reference_slot.position_m - centre_slot.position_m;
        if axis.norm() == 0.0 {
            return Err(GeometryError::ReferenceAtCentre { centre, reference });
        }
        // Rotate so that the reference lies on +x; translate so that the centre is the origin.
        let angle = axis.y.atan2(axis.x);
        let (s, c) = (-angle).sin_cos();
        let to_frame = |p: Vector2<f64>| {
            let d = p - centre_slot.position_m;
            Vector2::new(c * d.x - s * d.y, s * d.x + c * d.y)
        };
        let mut ring: Vec<Slot> = slots
            .iter()
            .filter(|s| s.id != centre)
            .map(|s| Slot {
                id: s.id,
                position_m: if s.id == reference {
                    // Exactly on the axis, so the reference's slot angle is exactly 0.
                    Vector2::new(axis.norm(), 0.0)
                } else {
                    to_frame(s.position_m)
                },
            })
            .collect();
        for (i, a) in ring.iter().enumerate() {
            if a.position_m.norm() == 0.0 {
                return Err(GeometryError::CoincidentSlots { a: centre, b: a.id });
            }
            if let Some(b) = ring[i + 1..].iter().find(|b| b.position_m == a.position_m) {
                return Err(GeometryError::CoincidentSlots { a: a.id, b: b.id });
            }
        }
        // Ring order: the reference first, then polar angle in [0, 2 pi) from it,
        // then radius, then id (a slot on the axis nearer the centre than the
        // reference must not take its place).
        ring.sort_by(|a, b| {
            let key = |s: &Slot| {
                let t = s.position_m.y.atan2(s.position_m.x);
                let t = if t < 0.0 { t + 2.0 * PI } else { t };
                (s.id != reference, t, s.position_m.norm(), s.id)
            };
            key(a)
                .partial_cmp(&key(b))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        Ok(Self {
            cluster_id,
            shape: Shape::Explicit,
            centre: Slot {
                id: centre,
                position_m: Vector2::zeros(),
            },
            ring,
        })
    }

    /// The reference UAV (second anchor): the first ring UAV.
    pub fn reference(&self) -> Slot {
        // `from_slots` and `circle` both put the reference first; a cluster has a ring of >= 3.
        self.ring.first().copied().unwrap_or(self.centre)
    }

    /// Number of ring UAVs.
    pub fn ring_size(&self) -> usize {
        self.ring.len()
    }

    /// All members, centre first then ring order.
    pub fn members(&self) -> impl Iterator<Item = &Slot> {
        std::iter::once(&self.centre).chain(self.ring.iter())
    }

    /// The slot of a member, if it belongs to this cluster.
    pub fn slot(&self, id: UavId) -> Option<Slot> {
        self.members().find(|s| s.id == id).copied()
    }

    /// Ring index (0 = reference) of a ring member.
    pub fn ring_index(&self, id: UavId) -> Option<usize> {
        self.ring.iter().position(|s| s.id == id)
    }

    /// True for the two anchors, which are at their slots by definition.
    pub fn is_anchor(&self, id: UavId) -> bool {
        id == self.centre.id || id == self.reference().id
    }
}

/// `(receiver, transmitter)` pairs of ring UAVs in which, from the receiver's slot,
/// the transmitter's slot lies in the same direction as the centre: their bearings
/// coincide, so the pair adds no information to the receiver's fix.
pub fn behind_centre_pairs(cluster: &Cluster) -> Vec<(UavId, UavId)> {
    // Directions within a microradian count as one.
    const SAME_DIRECTION_RAD: f64 = 1e-6;
    let mut pairs = Vec::new();
    for r in &cluster.ring {
        let to_centre = -r.position_m;
        for t in &cluster.ring {
            if t.id == r.id {
                continue;
            }
            let to_t = t.position_m - r.position_m;
            let angle = to_centre.perp(&to_t).atan2(to_centre.dot(&to_t)).abs();
            if angle < SAME_DIRECTION_RAD {
                pairs.push((r.id, t.id));
            }
        }
    }
    pairs
}

/// `(receiver, a, b)` triples of ring UAVs, `a < b`, whose slots are mirror
/// images about the line through the centre and the receiver's slot: with
/// unsigned angles (or unnumbered transmitters) the position reflected about
/// that line explains the measurements with `a` and `b` swapped. On an evenly
/// spaced ring these are the pairs of [`crate::assignment::is_mirror_pair`];
/// on other slots (the cone) ring indices say nothing about it. Sorted.
pub fn mirror_pairs(cluster: &Cluster) -> Vec<(UavId, UavId, UavId)> {
    let mut triples = Vec::new();
    for r in &cluster.ring {
        let Some(u) = r.position_m.try_normalize(0.0) else {
            continue;
        };
        for a in &cluster.ring {
            if a.id == r.id {
                continue;
            }
            // Reflection of `a` about the line through the origin along `u`.
            let reflected = 2.0 * a.position_m.dot(&u) * u - a.position_m;
            for b in &cluster.ring {
                if b.id <= a.id || b.id == r.id {
                    continue;
                }
                // Slots of a regular shape agree to rounding of their sines
                // and cosines: a billionth of their distance from the centre.
                let tolerance_m = 1e-9 * (1.0 + a.position_m.norm());
                if (reflected - b.position_m).norm() <= tolerance_m {
                    triples.push((r.id, a.id, b.id));
                }
            }
        }
    }
    triples.sort_unstable();
    triples
}

/// Several clusters flown at once; UAV numbers are unique across all of them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Formation {
    /// The clusters, in order.
    pub clusters: Vec<Cluster>,
}

impl Formation {
    /// Checks that UAV numbers and cluster numbers are unique across clusters.
    pub fn new(clusters: Vec<Cluster>) -> Result<Self, GeometryError> {
        let mut ids: Vec<UavId> = clusters
            .iter()
            .flat_map(|c| c.members().map(|s| s.id))
            .collect();
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(GeometryError::DuplicateId { id: w[0] });
        }
        let mut cluster_ids: Vec<u16> = clusters.iter().map(|c| c.cluster_id).collect();
        cluster_ids.sort_unstable();
        if let Some(w) = cluster_ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(GeometryError::DuplicateId { id: w[0] });
        }
        Ok(Self { clusters })
    }

    /// `count` circles of `ring_size` ring UAVs, numbered consecutively (cluster `c`
    /// starts at `c * (ring_size + 1)`, so one cluster of nine is FY00..FY09).
    pub fn circles(count: usize, ring_size: usize, radius_m: f64) -> Result<Self, GeometryError> {
        let per = ring_size + 1;
        check_id_range(0, count.saturating_mul(per))?;
        let clusters = (0..count)
            .map(|c| Cluster::circle(c as u16, (c * per) as UavId, ring_size, radius_m))
            .collect::<Result<Vec<_>, _>>()?;
        Self::new(clusters)
    }

    /// `count` CUMCM cones, numbered consecutively from FY01.
    pub fn cones(count: usize, spacing_m: f64) -> Result<Self, GeometryError> {
        check_id_range(1, count.saturating_mul(15))?;
        let clusters = (0..count)
            .map(|c| Cluster::cone(c as u16, (1 + 15 * c) as UavId, spacing_m))
            .collect::<Result<Vec<_>, _>>()?;
        Self::new(clusters)
    }

    /// The cluster a UAV belongs to.
    pub fn cluster_of(&self, id: UavId) -> Option<&Cluster> {
        self.clusters.iter().find(|c| c.slot(id).is_some())
    }

    /// Total number of UAVs.
    pub fn uav_count(&self) -> usize {
        self.clusters.iter().map(|c| c.ring.len() + 1).sum()
    }
}

fn check_length(name: &'static str, value: f64) -> Result<(), GeometryError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(GeometryError::NonPositiveLength { name, value })
    }
}

fn check_id_range(first_id: UavId, count: usize) -> Result<(), GeometryError> {
    // UavId::MAX is the wire's UNKNOWN_ID, so the last usable number is MAX - 1.
    let last = first_id as u64 + count as u64;
    if count == 0 || last > UavId::MAX as u64 {
        return Err(GeometryError::IdOverflow {
            first_id: first_id as u32,
            count: count.min(u32::MAX as usize) as u32,
        });
    }
    Ok(())
}

/// The CUMCM 1(3) initial positions, paper Table A1 (polar, metres and degrees),
/// FY00..FY09 in order.
pub const TABLE_A1_POLAR_DEG: [(f64, f64); 10] = [
    (0.0, 0.0),
    (100.0, 0.0),
    (98.0, 40.10),
    (112.0, 80.21),
    (105.0, 119.75),
    (98.0, 159.86),
    (112.0, 199.96),
    (105.0, 240.07),
    (98.0, 280.17),
    (112.0, 320.28),
];

/// Table A1 as Cartesian points in the formation frame, FY00..FY09.
pub fn table_a1_positions_m() -> Vec<Vector2<f64>> {
    TABLE_A1_POLAR_DEG
        .iter()
        .map(|&(rho, theta)| Polar::from_deg(rho, theta).to_cartesian())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// The fast arctangent is atan2 to a few ulp, in the series region
        /// (|y| <= x / 8) and out of it, on every scale.
        #[test]
        fn atan2_fast_is_atan2(
            x in -1e6f64..1e6,
            y in -1e6f64..1e6,
            t in -0.125f64..=0.125,
            scale_exp in -200i32..200,
        ) {
            let scale = 2f64.powi(scale_exp);
            for (yy, xx) in [(y, x), (t * x.abs(), x.abs()), (t * scale, scale), (y * scale, x * scale)] {
                let want = yy.atan2(xx);
                let got = atan2_fast(yy, xx);
                proptest::prop_assert!(
                    (got - want).abs() <= 4.0 * f64::EPSILON * want.abs() + f64::MIN_POSITIVE,
                    "atan2_fast({yy}, {xx}) = {got}, atan2 = {want}"
                );
            }
        }
    }

    proptest::proptest! {
        /// Each of the fast arctangent's tiers (4, 6 and 9 terms) is atan to
        /// 2 ulp, on every scale of small angle and right at and past each
        /// tier's bound, where its first omitted term is largest.
        #[test]
        fn atan2_fast_tiers_are_atan(
            log2_t in -40.0f64..-3.0,
            negative in proptest::bool::ANY,
            nudge in -1e-6f64..1e-6,
        ) {
            let sign = if negative { -1.0 } else { 1.0 };
            let candidates = [
                sign * 2f64.powf(log2_t),
                sign * ATAN_4_TERMS_MAX * (1.0 + nudge),
                sign * ATAN_6_TERMS_MAX * (1.0 + nudge),
                sign * 0.125 * (1.0 - nudge.abs()),
            ];
            for t in candidates {
                // x = 1: y / x is t exactly, so both see the same argument.
                let (got, want) = (atan2_fast(t, 1.0), t.atan());
                let ulps = (got.to_bits() as i64 - want.to_bits() as i64).unsigned_abs();
                proptest::prop_assert!(ulps <= 2, "atan2_fast({t}, 1) = {got}, atan = {want}: {ulps} ulp");
            }
        }
    }

    #[test]
    fn atan2_fast_tiers_are_the_terms_their_bounds_need() {
        // Each tier's bound needs no more terms than the tier takes, and a
        // little past it the next term is needed: the bounds are tight.
        assert_eq!(atan_terms(ATAN_4_TERMS_MAX), Some(4));
        assert_eq!(atan_terms(ATAN_4_TERMS_MAX * 1.001), Some(5));
        assert_eq!(atan_terms(ATAN_6_TERMS_MAX), Some(6));
        assert_eq!(atan_terms(ATAN_6_TERMS_MAX * 1.001), Some(7));
    }

    proptest::proptest! {
        /// The fast sine and cosine are `sin_cos` to a few ulp, in the series
        /// region and out of it.
        #[test]
        fn sin_cos_fast_is_sin_cos(
            x in -10.0f64..10.0,
            t in -0.125f64..=0.125,
            e in -300i32..-3,
            wide in -26.0f64..26.0,
            k in -16i32..=16,
            near in -1e-3f64..1e-3,
        ) {
            // Near a multiple of pi/2 too, where the reduction cancels.
            let quarter = f64::from(k) * std::f64::consts::FRAC_PI_2;
            let closer = quarter + near * 2f64.powi(e / 10);
            for a in [x, t, 2f64.powi(e), -(2f64.powi(e)), wide, quarter + near, closer] {
                let (s, c) = sin_cos_fast(a);
                let (ws, wc) = a.sin_cos();
                proptest::prop_assert!((s - ws).abs() <= 2.0 * f64::EPSILON * ws.abs() + f64::MIN_POSITIVE, "sin {a}: {s} vs {ws}");
                proptest::prop_assert!((c - wc).abs() <= 2.0 * f64::EPSILON, "cos {a}: {c} vs {wc}");
            }
        }
    }

    #[test]
    fn atan2_fast_edges() {
        assert_eq!(atan2_fast(0.0, 1.0), 0.0);
        assert_eq!(atan2_fast(1.0, 8.0), 1.0f64.atan2(8.0));
        assert!(atan2_fast(f64::NAN, 1.0).is_nan());
        assert!(atan2_fast(1.0, f64::NAN).is_nan());
        assert_eq!(atan2_fast(1.0, f64::INFINITY), 0.0);
        assert_eq!(atan2_fast(0.0, -1.0), PI);
        // Infinite both: atan2's answer, not the series of a NaN quotient.
        assert_eq!(atan2_fast(f64::INFINITY, f64::INFINITY), PI / 4.0);
        assert_eq!(atan2_fast(-f64::INFINITY, f64::INFINITY), -PI / 4.0);
        // Subnormal x: |y| <= x / 8 by a rounded x / 8, but y / x is 0.2.
        let (y, x) = (f64::from_bits(1), f64::from_bits(5));
        assert_eq!(atan2_fast(y, x), y.atan2(x));
    }

    #[test]
    fn remainder_of_turn_is_the_float_remainder_bit_for_bit() {
        let turns = [2.0 * PI, 360.0];
        for turn in turns {
            let mut edges = vec![0.0, -0.0, turn, -turn, f64::INFINITY, f64::NEG_INFINITY];
            for k in -3..=3 {
                let x = f64::from(k) * turn;
                edges.extend([
                    x,
                    x * (1.0 + f64::EPSILON),
                    x * (1.0 - f64::EPSILON),
                    x + 0.5 * turn,
                ]);
            }
            let sweep = (-4000..=4000).map(|i| f64::from(i) * turn * 1.37e-3);
            for x in edges.into_iter().chain(sweep) {
                assert_eq!(
                    remainder_of_turn(x, turn).to_bits(),
                    (x % turn).to_bits(),
                    "{x}"
                );
            }
            assert!(remainder_of_turn(f64::NAN, turn).is_nan());
        }
    }

    #[test]
    fn wraps_into_half_open_ranges() {
        assert_eq!(wrap_angle_deg(359.9 - 0.0), 359.9 - 360.0);
        assert_eq!(wrap_angle_deg(180.0), 180.0);
        assert_eq!(wrap_angle_deg(-180.0), 180.0);
        assert_eq!(wrap_angle_rad(PI), PI);
        assert_eq!(wrap_angle_rad(-PI), PI);
        assert!((wrap_angle_rad(3.0 * PI + 0.1) - (-PI + 0.1)).abs() < 1e-12);
        assert_eq!(normalize_deg(-1e-17), 0.0);
        assert_eq!(normalize_deg(-90.0), 270.0);
    }
}
