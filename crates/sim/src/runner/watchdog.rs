//! The watchdog stage: after the log, the step's state is checked against the scenario's
//! `[watchdog]` limits, and a limit crossed becomes a typed [`StopReason`]. The caller words
//! it ([`StopReason`]'s `Display`; [`Stepper::stop_reason`](super::Stepper::stop_reason)
//! appends the stability check's prediction once, outside the step loop).
//!
//! The checks, first match wins: a non-finite state, a contact force above `max_force`, an
//! offset `|x_dc|` above `max_offset` (a divergence, or a limit reached by a steady drift
//! with the force error bounded, see [`OffsetTrend`]), a penetration deeper than `max_depth`, a joint beyond its
//! URDF limits by more than [`JOINT_LIMIT_SLACK`].

use std::fmt;

use forcetrack_control::error::ControlError;

use crate::scenario::WatchdogSpec;

/// How far beyond its URDF limits a joint may go before the watchdog stops the run \[rad\].
pub const JOINT_LIMIT_SLACK: f64 = 1e-3;

/// The control ticks of evidence [`OffsetTrend`] keeps to tell a divergence from an offset
/// limit reached while the force error stayed bounded.
pub const TREND_TICKS: usize = 16;

/// Why a run stopped before its duration. `Display` words it as a run's summary does,
/// without the stability check's prediction (times with four decimals, in seconds).
#[derive(Debug, Clone, PartialEq)]
pub enum StopReason {
    /// A joint position, the contact force or an offset is not finite at `t` \[s\].
    NonFinite {
        /// The time \[s\].
        t: f64,
    },
    /// The contact force's magnitude `force` \[N\] above `watchdog.max_force` = `limit`.
    ForceLimit {
        /// |F| \[N\].
        force: f64,
        /// `watchdog.max_force` \[N\].
        limit: f64,
        /// The time \[s\].
        t: f64,
    },
    /// An offset `|x_dc|` above `watchdog.max_offset` that the run's own evidence shows
    /// diverging (growing geometrically, oscillating, or with the force error beyond bounds:
    /// see [`OffsetTrend::is_tracked_drift`]).
    Diverged {
        /// The task axis (0: x, 1: y, 2: z).
        axis: usize,
        /// `|x_dc|` on that axis \[m\].
        offset: f64,
        /// `watchdog.max_offset` \[m\].
        limit: f64,
        /// The time \[s\].
        t: f64,
    },
    /// An offset `|x_dc|` that reached `watchdog.max_offset` drifting one way at a bounded
    /// rate while the force error stayed bounded (e.g. the wall moved away and the contact
    /// was lost: `e_f = f_d`, the filter following at a steady rate): the surface or the
    /// target moved beyond the offset limit, the controller did not diverge.
    OffsetLimit {
        /// The task axis (0: x, 1: y, 2: z).
        axis: usize,
        /// `|x_dc|` on that axis \[m\].
        offset: f64,
        /// `watchdog.max_offset` \[m\].
        limit: f64,
        /// The time \[s\].
        t: f64,
        /// The largest `|e_f|` over the last [`TREND_TICKS`] control ticks \[N\].
        force_error: f64,
    },
    /// A penetration `depth` \[m\] beyond `watchdog.max_depth` = `limit`: the tool went
    /// through the wall.
    DepthLimit {
        /// The penetration depth \[m\].
        depth: f64,
        /// `watchdog.max_depth` \[m\].
        limit: f64,
        /// The time \[s\].
        t: f64,
    },
    /// A joint beyond its URDF limits by more than [`JOINT_LIMIT_SLACK`].
    JointLimit {
        /// The joint's name.
        joint: String,
        /// Its position \[rad\].
        q: f64,
        /// The time \[s\].
        t: f64,
    },
    /// The F/T reading was bad for longer than `watchdog.hold_bad_readings_for` (the last
    /// valid one held meanwhile).
    BadReading {
        /// What was wrong with it.
        reading: BadReading,
        /// How long it has been bad \[s\].
        held_for: f64,
        /// `watchdog.hold_bad_readings_for` \[s\].
        limit: f64,
        /// The time \[s\].
        t: f64,
    },
    /// The controller refused its measurements at the tick at `t`.
    ControllerError {
        /// The time \[s\].
        t: f64,
        /// Its error.
        error: ControlError,
    },
    /// The sink ended the run ([`SimError::Interrupted`](crate::SimError::Interrupted)).
    Interrupted,
}

/// What was wrong with an F/T reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BadReading {
    /// No reading came.
    Missing,
    /// A component was NaN or infinite.
    NonFinite,
}

impl StopReason {
    /// Whether the summary appends the stability check's prediction to the wording (every
    /// stop but [`Interrupted`](Self::Interrupted), which says nothing about the loop).
    pub fn wants_prediction(&self) -> bool {
        !matches!(self, Self::Interrupted)
    }
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFinite { t } => write!(f, "non-finite state at t = {t:.4} s"),
            Self::ForceLimit { force, limit, t } => write!(
                f,
                "contact force {force:.1} N above watchdog.max_force = {limit} N at t = {t:.4} s"
            ),
            Self::Diverged {
                offset, limit, t, ..
            } => write!(
                f,
                "controller diverged: |x_dc| = {offset:.3e} m above watchdog.max_offset = {limit} m at t = {t:.4} s"
            ),
            Self::OffsetLimit {
                axis,
                offset,
                limit,
                t,
                force_error,
            } => write!(
                f,
                "compliant offset |x_dc| = {offset:.3e} m on the {} axis reached watchdog.max_offset = {limit} m at t = {t:.4} s while the force error stayed bounded (|e_f| ≤ {force_error:.3} N over the last {TREND_TICKS} control ticks, the offset drifting at a steady rate): the surface or the target moved beyond the offset limit, not a divergence",
                ["x", "y", "z"].get(*axis).copied().unwrap_or("?")
            ),
            Self::DepthLimit { depth, limit, t } => write!(
                f,
                "tool through the wall: penetration {depth:.4} m beyond watchdog.max_depth = {limit} m at t = {t:.4} s"
            ),
            Self::JointLimit { joint, q, t } => {
                write!(
                    f,
                    "joint '{joint}' at {q:.4} rad beyond its limits at t = {t:.4} s"
                )
            }
            Self::BadReading {
                reading, limit, t, ..
            } => write!(
                f,
                "F/T reading {} for more than watchdog.hold_bad_readings_for = {limit} s at t = {t:.4} s",
                match reading {
                    BadReading::Missing => "missing",
                    BadReading::NonFinite => "non-finite",
                }
            ),
            Self::ControllerError { t, error } => {
                write!(f, "controller stopped at t = {t:.4} s: {error}")
            }
            Self::Interrupted => f.write_str("interrupted"),
        }
    }
}

/// The last [`TREND_TICKS`] control ticks' offsets and force errors, oldest overwritten: the
/// evidence that tells an offset limit reached by a steady drift from a divergence. Fixed size,
/// allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffsetTrend {
    offsets: [[f64; 3]; TREND_TICKS],
    force_errors: [f64; TREND_TICKS],
    len: usize,
    next: usize,
}

impl Default for OffsetTrend {
    fn default() -> Self {
        Self {
            offsets: [[0.0; 3]; TREND_TICKS],
            force_errors: [0.0; TREND_TICKS],
            len: 0,
            next: 0,
        }
    }
}

/// A drift's increments in its newer half may be at most this many times those of its older
/// half (the halves' centres are 8 ticks apart: geometric growth faster than `2^(1/8)` ≈
/// 1.09 a tick is a divergence).
pub const DRIFT_GROWTH: f64 = 2.0;

/// A drift's net travel over the window is at least this fraction of its path (Σ|Δx_dc|):
/// an offset that goes back and forth oscillates.
pub const DRIFT_STRAIGHTNESS: f64 = 0.5;

impl OffsetTrend {
    /// Records one control tick: the offsets in force \[m\] and the force error `e_f` \[N\].
    pub fn record(&mut self, offset: [f64; 3], force_error: f64) {
        self.offsets[self.next] = offset;
        self.force_errors[self.next] = force_error;
        self.next = (self.next + 1) % TREND_TICKS;
        self.len = (self.len + 1).min(TREND_TICKS);
    }

    /// The ticks recorded (at most [`TREND_TICKS`]).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no tick is recorded.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The recorded ticks' indices, oldest first.
    fn order(&self) -> impl Iterator<Item = usize> + '_ {
        let start = (self.next + TREND_TICKS - self.len) % TREND_TICKS;
        (0..self.len).map(move |i| (start + i) % TREND_TICKS)
    }

    /// The largest `|e_f|` recorded \[N\] (NaN propagates: a NaN force error is not tracked).
    pub fn max_force_error(&self) -> f64 {
        let mut max = 0.0_f64;
        for i in self.order() {
            let e = self.force_errors[i].abs();
            if e.is_nan() {
                return f64::NAN;
            }
            max = max.max(e);
        }
        max
    }

    /// Whether the offset on `axis` reached its limit as a tracked drift rather than a
    /// divergence. The criterion, on the last [`TREND_TICKS`] control ticks `x_0 … x_{N−1}`
    /// (oldest first) with increments `Δ_i = x_i − x_{i−1}`:
    /// 1. the window is full (a stop within the first [`TREND_TICKS`] ticks has no evidence
    ///    of tracking: a divergence);
    /// 2. the force error stayed bounded: every `|e_f| ≤ |f_d| + max(|f_d|/2, 1 N)`
    ///    (`desired_force` = `f_d`), i.e. the force within `[−m, 2·f_d + m]`, `m` that
    ///    margin: a lost contact (`f = 0`) passes, the force spikes of a diverging loop do not;
    /// 3. a bounded rate, not geometric growth: the mean `|Δ|` over the newer half of the
    ///    increments is at most [`DRIFT_GROWTH`] times that over the older half (plus 1 nm);
    /// 4. one way, not an oscillation: `|x_{N−1} − x_0| ≥` [`DRIFT_STRAIGHTNESS`]` · Σ|Δ|`.
    ///
    /// All four: a drift (the surface or the target moved beyond the offset limit); any one
    /// failing, or a non-finite value: a divergence. The stability check's prediction plays
    /// no part.
    pub fn is_tracked_drift(&self, axis: usize, desired_force: f64) -> bool {
        if self.len < TREND_TICKS || axis >= 3 {
            return false;
        }
        let tolerance = desired_force.abs() + (0.5 * desired_force.abs()).max(1.0);
        let force_error = self.max_force_error();
        if force_error.is_nan() || force_error > tolerance {
            return false;
        }
        let mut xs = [0.0; TREND_TICKS];
        for (slot, i) in xs.iter_mut().zip(self.order()) {
            *slot = self.offsets[i][axis];
        }
        let half = (TREND_TICKS - 1) / 2;
        let steps = xs.windows(2).map(|w| (w[1] - w[0]).abs());
        let (mut older, mut newer, mut path) = (0.0, 0.0, 0.0);
        for (i, d) in steps.enumerate() {
            path += d;
            if i < half {
                older += d;
            } else if i >= TREND_TICKS - 1 - half {
                newer += d;
            }
        }
        let bounded = newer <= DRIFT_GROWTH * older + 1e-9 * half as f64;
        let net = (xs[TREND_TICKS - 1] - xs[0]).abs();
        let one_way = net >= DRIFT_STRAIGHTNESS * path;
        bounded && one_way && path.is_finite()
    }
}

/// What the watchdog checks after a step's log: the state at `t`.
#[derive(Debug, Clone, Copy)]
pub struct Checked<'a> {
    /// The time \[s\].
    pub t: f64,
    /// Joint positions \[rad\].
    pub q: &'a [f64],
    /// The contact force's magnitude \[N\].
    pub force: f64,
    /// The offsets `x_dc` in force \[m\].
    pub offset: [f64; 3],
    /// Penetration depth \[m\].
    pub depth: f64,
}

/// The watchdog of a run: the scenario's limits, the joints' limits, the offset trend.
#[derive(Debug, Clone)]
pub struct Watchdog {
    spec: WatchdogSpec,
    desired_force: f64,
    limits: Vec<(f64, f64)>,
    trend: OffsetTrend,
}

impl Watchdog {
    /// The watchdog of `spec` for a run tracking `desired_force` \[N\], with the joints'
    /// `(lower, upper)` limits \[rad\].
    pub fn new(spec: WatchdogSpec, desired_force: f64, limits: Vec<(f64, f64)>) -> Self {
        Self {
            spec,
            desired_force,
            limits,
            trend: OffsetTrend::default(),
        }
    }

    /// Records a control tick's offsets and force error (see [`OffsetTrend::record`]).
    pub fn record_tick(&mut self, offset: [f64; 3], force_error: f64) {
        self.trend.record(offset, force_error);
    }

    /// The evidence kept for the offset check.
    pub fn trend(&self) -> &OffsetTrend {
        &self.trend
    }

    /// The first limit `state` crosses, or `None`. `joint_name` names a joint by its index
    /// (called only when one is beyond its limits).
    pub fn check(
        &self,
        state: &Checked<'_>,
        joint_name: impl FnOnce(usize) -> String,
    ) -> Option<StopReason> {
        let s = &self.spec;
        let t = state.t;
        let (q, force, offset) = (state.q, state.force, state.offset);
        if !q.iter().all(|v| v.is_finite())
            || !force.is_finite()
            || !offset.iter().all(|v| v.is_finite())
        {
            Some(StopReason::NonFinite { t })
        } else if force > s.max_force {
            Some(StopReason::ForceLimit {
                force,
                limit: s.max_force,
                t,
            })
        } else if let Some(axis) = offset.iter().position(|o| o.abs() > s.max_offset) {
            let (offset, limit) = (offset[axis].abs(), s.max_offset);
            Some(if self.trend.is_tracked_drift(axis, self.desired_force) {
                StopReason::OffsetLimit {
                    axis,
                    offset,
                    limit,
                    t,
                    force_error: self.trend.max_force_error(),
                }
            } else {
                StopReason::Diverged {
                    axis,
                    offset,
                    limit,
                    t,
                }
            })
        } else if state.depth > s.max_depth {
            Some(StopReason::DepthLimit {
                depth: state.depth,
                limit: s.max_depth,
                t,
            })
        } else {
            q.iter()
                .zip(&self.limits)
                .position(|(&q, &(lower, upper))| {
                    q < lower - JOINT_LIMIT_SLACK || q > upper + JOINT_LIMIT_SLACK
                })
                .map(|i| StopReason::JointLimit {
                    joint: joint_name(i),
                    q: q[i],
                    t,
                })
        }
    }
}

#[cfg(test)]
// Exact comparisons: the values compared are copied through, not computed.
#[allow(clippy::float_cmp)]
mod tests {
    use super::*;

    const F_D: f64 = 10.0;

    fn watchdog() -> Watchdog {
        Watchdog::new(WatchdogSpec::default(), F_D, vec![(-1.0, 1.0), (-2.0, 2.0)])
    }

    fn checked(q: &[f64], force: f64, offset: [f64; 3], depth: f64) -> Checked<'_> {
        Checked {
            t: 1.25,
            q,
            force,
            offset,
            depth,
        }
    }

    /// `w` with `TREND_TICKS` ticks of the force axis's offset `x(i)` and force error `e(i)`.
    fn fed(x: impl Fn(usize) -> f64, e: impl Fn(usize) -> f64) -> Watchdog {
        let mut w = watchdog();
        for i in 0..TREND_TICKS {
            w.record_tick([x(i), 0.0, 0.0], e(i));
        }
        w
    }

    #[test]
    fn a_state_within_the_limits_passes() {
        let w = watchdog();
        assert_eq!(
            w.check(
                &checked(&[0.5, -1.5], 20.0, [0.01, 0.0, 0.0], 0.001),
                |_| { unreachable!() }
            ),
            None
        );
    }

    #[test]
    fn each_limit_has_its_reason_first_match_wins() {
        let w = watchdog();
        let name = |i: usize| format!("j{i}");
        let q = [0.0, 0.0];
        assert_eq!(
            w.check(&checked(&[f64::NAN, 0.0], 2000.0, [0.0; 3], 0.0), name),
            Some(StopReason::NonFinite { t: 1.25 })
        );
        assert_eq!(
            w.check(&checked(&q, 2000.0, [1.0, 0.0, 0.0], 0.0), name),
            Some(StopReason::ForceLimit {
                force: 2000.0,
                limit: 1000.0,
                t: 1.25
            })
        );
        assert!(matches!(
            w.check(&checked(&q, 5.0, [0.0, -0.2, 0.0], 1.0), name),
            Some(StopReason::Diverged { axis: 1, offset, limit, .. }) if offset == 0.2 && limit == 0.1
        ));
        assert_eq!(
            w.check(&checked(&q, 5.0, [0.0; 3], 0.06), name),
            Some(StopReason::DepthLimit {
                depth: 0.06,
                limit: 0.05,
                t: 1.25
            })
        );
        assert_eq!(
            w.check(&checked(&[0.0, 2.0 + 2e-3], 5.0, [0.0; 3], 0.0), name),
            Some(StopReason::JointLimit {
                joint: "j1".into(),
                q: 2.002,
                t: 1.25
            })
        );
        // Within the slack: no stop.
        assert_eq!(
            w.check(&checked(&[1.0 + 5e-4, 0.0], 5.0, [0.0; 3], 0.0), name),
            None
        );
    }

    #[test]
    fn an_offset_limit_without_history_is_a_divergence() {
        let mut w = watchdog();
        w.record_tick([87.62, 0.0, 0.0], F_D);
        let stop = w.check(&checked(&[0.0, 0.0], 0.0, [87.62, 0.0, 0.0], 0.0), |_| {
            String::new()
        });
        assert_eq!(
            stop.map(|s| s.to_string()).as_deref(),
            Some(
                "controller diverged: |x_dc| = 8.762e1 m above watchdog.max_offset = 0.1 m at t = 1.2500 s"
            )
        );
    }

    #[test]
    fn a_steady_drift_to_the_limit_is_an_offset_limit() {
        // The surface retreats at a steady 1 mm a tick, the force error stays ~0.2 N.
        let w = fed(
            |i| -0.085 - 0.001 * i as f64,
            |i| 0.2 * (-1.0_f64).powi(i as i32),
        );
        assert!(w.trend().is_tracked_drift(0, F_D));
        let stop = w.check(&checked(&[0.0, 0.0], 9.8, [-0.1001, 0.0, 0.0], 0.0), |_| {
            String::new()
        });
        let Some(
            stop @ StopReason::OffsetLimit {
                axis: 0,
                force_error,
                ..
            },
        ) = stop
        else {
            panic!("{stop:?}");
        };
        assert!((force_error - 0.2).abs() < 1e-12);
        assert!(stop.to_string().starts_with(
            "compliant offset |x_dc| = 1.001e-1 m on the x axis reached watchdog.max_offset = 0.1 m at t = 1.2500 s while the force error stayed bounded (|e_f| ≤ 0.200 N"
        ));
        assert!(stop.to_string().contains("not a divergence"));
    }

    #[test]
    fn a_geometric_growth_is_a_divergence_even_with_the_force_tracked() {
        let w = fed(|i| -1e-4 * 1.5_f64.powi(i as i32), |_| 0.1);
        assert!(!w.trend().is_tracked_drift(0, F_D));
    }

    #[test]
    fn an_oscillation_is_a_divergence() {
        // Constant amplitude back and forth: a bounded rate, but no net travel.
        let w = fed(|i| 0.05 * (-1.0_f64).powi(i as i32), |_| 0.1);
        assert!(!w.trend().is_tracked_drift(0, F_D));
    }

    #[test]
    fn a_drift_after_a_lost_contact_is_an_offset_limit_a_force_spike_a_divergence() {
        // Contact lost: f = 0, e_f = f_d throughout.
        let lost = fed(|i| -0.085 - 0.001 * i as f64, |_| F_D);
        assert!(lost.trend().is_tracked_drift(0, F_D));
        // The bound is |f_d| + max(|f_d|/2, 1 N) = 15 N: a 20 N spike is beyond it.
        let w = fed(
            |i| -0.085 - 0.001 * i as f64,
            |i| if i == 9 { -20.0 } else { 0.1 },
        );
        assert!(!w.trend().is_tracked_drift(0, F_D));
        // ... and within it with f_d = 20 N (bound 30 N).
        assert!(w.trend().is_tracked_drift(0, 20.0));
        let nan = fed(
            |i| -0.085 - 0.001 * i as f64,
            |i| if i == 3 { f64::NAN } else { 0.1 },
        );
        assert!(!nan.trend().is_tracked_drift(0, F_D));
    }

    #[test]
    fn the_trend_keeps_the_last_ticks_oldest_first() {
        let mut trend = OffsetTrend::default();
        assert!(trend.is_empty());
        for i in 0..TREND_TICKS + 5 {
            // An oscillation first, then a clean drift over the last TREND_TICKS ticks.
            let x = if i < 5 {
                (-1.0_f64).powi(i as i32)
            } else {
                0.01 * i as f64
            };
            trend.record([x, 0.0, 0.0], if i < 5 { 100.0 } else { 0.1 });
        }
        assert_eq!(trend.len(), TREND_TICKS);
        assert!((trend.max_force_error() - 0.1).abs() < 1e-12);
        assert!(trend.is_tracked_drift(0, F_D));
        assert!(!trend.is_tracked_drift(3, F_D));
    }

    #[test]
    fn the_wording_of_the_bundled_stops_is_kept() {
        assert_eq!(
            StopReason::BadReading {
                reading: BadReading::Missing,
                held_for: 0.051,
                limit: 0.05,
                t: 9.55
            }
            .to_string(),
            "F/T reading missing for more than watchdog.hold_bad_readings_for = 0.05 s at t = 9.5500 s"
        );
        assert_eq!(
            StopReason::ForceLimit {
                force: 1234.56,
                limit: 1000.0,
                t: 0.5
            }
            .to_string(),
            "contact force 1234.6 N above watchdog.max_force = 1000 N at t = 0.5000 s"
        );
        assert_eq!(StopReason::Interrupted.to_string(), "interrupted");
        assert!(!StopReason::Interrupted.wants_prediction());
        assert!(StopReason::NonFinite { t: 0.0 }.wants_prediction());
    }
}
