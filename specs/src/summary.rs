//! What `summary.json` says of a run, and the running statistics it is
//! computed from. A measure that does not apply to the spec, or that no
//! tick produced, is absent, never a 0.

use serde::Serialize;
use std::collections::BTreeMap;

/// `{mean, std, min, max}` of a series.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub std: f64,
    /// Minimum.
    pub min: f64,
    /// Maximum.
    pub max: f64,
}

impl Stats {
    /// The statistics of `v`'s finite values; `None` when there are none.
    pub fn of(v: &[f64]) -> Option<Self> {
        let mut acc = Accumulator::default();
        v.iter().for_each(|x| acc.add(*x));
        acc.stats()
    }
}

/// Running statistics of a stream (Welford's update), so a run keeps no
/// series in memory to summarise it; non-finite values are skipped.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Accumulator {
    count: u64,
    mean: f64,
    m2: f64,
    min: f64,
    max: f64,
}

impl Accumulator {
    /// Takes in `x` (a NaN or infinity is left out).
    pub fn add(&mut self, x: f64) {
        if !x.is_finite() {
            return;
        }
        if self.count == 0 {
            (self.min, self.max) = (x, x);
        }
        self.count += 1;
        let d = x - self.mean;
        self.mean += d / self.count as f64;
        self.m2 += d * (x - self.mean);
        self.min = self.min.min(x);
        self.max = self.max.max(x);
    }

    /// `{mean, std, min, max}` so far; `None` before the first finite value.
    pub fn stats(&self) -> Option<Stats> {
        (self.count > 0).then(|| Stats {
            mean: self.mean,
            std: (self.m2 / self.count as f64).sqrt(),
            min: self.min,
            max: self.max,
        })
    }
}

/// `{p50, p99, max}` in microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

/// The nearest-rank percentiles `ps` (fractions) of `v`; `None` for an empty `v`.
pub fn percentiles<const N: usize>(v: &[f64], ps: [f64; N]) -> Option<[f64; N]> {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let last = s.len().checked_sub(1)?;
    // The rank is within 0..=last: p is a fraction in [0, 1].
    Some(ps.map(|p| s[((last as f64 * p).round() as usize).min(last)]))
}

impl Percentiles {
    /// Percentiles of `v` (nearest rank); `None` for an empty `v`.
    pub fn of(v: &[f64]) -> Option<Self> {
        let [p50, p99, max] = percentiles(v, [0.5, 0.99, 1.0])?;
        Some(Self { p50, p99, max })
    }
}

/// The tick times of a run in a fixed-size histogram (a few hundred kB
/// however many ticks): the p-th percentile is the tick of rank ⌈p·n⌉ to
/// 0.1 % (three significant digits), the maximum exact.
pub struct TickTimes {
    histogram: hdrhistogram::Histogram<u32>,
    max: std::time::Duration,
}

impl TickTimes {
    /// The longest tick the histogram resolves; a longer one counts as this.
    const LONGEST_NS: u64 = 3_600_000_000_000;

    /// An empty record.
    pub fn new() -> Self {
        // Bounds 1 ns ..= 1 h and 3 significant digits are within the
        // crate's limits (low ≥ 1, high ≥ 2·low, digits ≤ 5).
        #[allow(clippy::expect_used)]
        let histogram = hdrhistogram::Histogram::new_with_bounds(1, Self::LONGEST_NS, 3)
            .expect("valid histogram bounds");
        Self {
            histogram,
            max: std::time::Duration::ZERO,
        }
    }

    /// Records one tick.
    pub fn push(&mut self, tick: std::time::Duration) {
        let ns = u64::try_from(tick.as_nanos()).unwrap_or(u64::MAX);
        self.histogram
            .saturating_record(ns.clamp(1, Self::LONGEST_NS));
        self.max = self.max.max(tick);
    }

    /// `{p50, p99, max}` in µs; `None` when no tick was recorded.
    pub fn percentiles(&self) -> Option<Percentiles> {
        (!self.histogram.is_empty()).then(|| Percentiles {
            p50: self.histogram.value_at_quantile(0.5) as f64 * 1e-3,
            p99: self.histogram.value_at_quantile(0.99) as f64 * 1e-3,
            max: self.max.as_secs_f64() * 1e6,
        })
    }
}

impl Default for TickTimes {
    fn default() -> Self {
        Self::new()
    }
}

/// Per-arm manipulability statistics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PerArm {
    /// Arm 1 (the grasp's `left`).
    pub left: Stats,
    /// Arm 2.
    pub right: Stats,
}

/// The closed-loop error's maxima.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClosedLoopError {
    /// m.
    pub translation_max: f64,
    /// rad.
    pub rotation_max: f64,
}

/// A constraint at the end of the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ConstraintEnd {
    /// `γ` (a scalar task's value, else the norm).
    pub final_value: f64,
    /// `γ_d` (a scalar, else the norm).
    pub desired: f64,
    /// `‖w ν‖` of a soft task (absent for a hard constraint).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_score: Option<f64>,
    /// How far `γ ⋈ γ_d` is from holding (0 when it does).
    pub final_residual: f64,
    /// The largest residual over the run.
    pub max_residual: f64,
    /// Whether `γ ⋈ γ_d` holds to 1e-3.
    pub satisfied_at_end: bool,
}

/// `{mean, max}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanMax {
    /// Mean.
    pub mean: f64,
    /// Maximum.
    pub max: f64,
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The spec's name.
    pub spec: String,
    /// The backend.
    pub solver: String,
    /// Ticks run.
    pub ticks: usize,
    /// Tick period (s).
    pub dt: f64,
    /// (12), 6-D (with a grasp).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dual_arm_manipulability: Option<Stats>,
    /// (12), translational (with a grasp).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dual_arm_manipulability_translational: Option<Stats>,
    /// (9) per arm (with a grasp).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub manipulability: Option<PerArm>,
    /// Closed-loop error (with a grasp).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub closed_loop_error: Option<ClosedLoopError>,
    /// Per task name (`stage/task` where two stages share a name).
    pub constraints: BTreeMap<String, ConstraintEnd>,
    /// Difference between the base commands of two stages, wherever two
    /// stages solve one variable (absent with one base command: there is
    /// nothing to disagree).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub base_command_disagreement: Option<MeanMax>,
    /// The largest change of one joint's command from one tick to the next
    /// (rad/s or m/s; the first from rest, a failed tick's the stop), for
    /// every run; with acceleration limits at most `a Δt`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_command_change: Option<f64>,
    /// The motion measures of the robot's joint command (see
    /// [`crate::motion`]; absent when no tick ran).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motion: Option<crate::motion::Motion>,
    /// Ticks × joints outside their soft limits.
    pub joint_limit_violations: usize,
    /// Ticks whose solve failed (the robot was stopped).
    pub failed_ticks: usize,
    /// The first failure, if any.
    pub first_failure: Option<String>,
    /// Ticks where a lower priority level failed and the higher levels' solution was sent.
    pub degraded_ticks: usize,
    /// The first degraded tick's stage, level and reason, if any.
    pub first_degradation: Option<String>,
    /// Whole-tick time of the ticks that solved ([`TickTimes`]: p50 and p99
    /// to 0.1 %, max exact; absent when none did).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tick_time_us: Option<Percentiles>,
    /// Whether every tick of the scenario ran (`false` after Ctrl-C).
    pub complete: bool,
    /// The `--set` overrides and the `--solver` the run was made with.
    pub overrides: Vec<String>,
    /// The program's course, when the spec has `phases`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub program: Option<ProgramCourse>,
}

/// How a program went.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProgramCourse {
    /// The phases, in the spec's order (the `phase` column's indices).
    pub phases: Vec<String>,
    /// The transitions taken, in order.
    pub transitions: Vec<crate::program::Transition>,
    /// The phase the run ended in.
    pub final_phase: String,
    /// Whether that phase is final (it has no transition or timeout out).
    pub finished: bool,
    /// Why the program failed, if it did (a phase timed out).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn tick_times_give_the_percentiles_to_a_thousandth() {
        let mut times = TickTimes::new();
        assert_eq!(times.percentiles(), None);
        // 1 µs ..= 1000 µs, shuffled: ranks 500 and 990 are 500 and 990 µs.
        let mut v: Vec<f64> = (1..=1000).map(f64::from).collect();
        v.reverse();
        v.swap(3, 700);
        for us in &v {
            times.push(Duration::from_secs_f64(us * 1e-6));
        }
        let p = times.percentiles().unwrap();
        for (got, want) in [(p.p50, 500.0), (p.p99, 990.0)] {
            assert!((got - want).abs() <= 1e-3 * want, "{got} vs {want}");
        }
        assert_eq!(p.max, 1000.0);
        // A tick beyond the histogram's hour still counts, and is the max.
        times.push(Duration::from_secs(7200));
        assert_eq!(times.percentiles().unwrap().max, 7.2e9);
    }
}
