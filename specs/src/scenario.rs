//! What a spec's `scenario` simulates: the tick rate, the duration, and the
//! external wrench `h^v(t)` (sinusoids — the paper's 6-D waves —, steps,
//! ramps and measured CSV files, summed). Only `run`, `compare` and `bench`
//! need one; a controller does not. And the measured states a run may be
//! fed instead of its integrated command ([`States`], `run --states`).

use crate::load::{LoadedSpec, SpecError};
use crate::output::RunError;
use crate::spec::{ScenarioSpec, WrenchSpec};
use qpstack_core::spatial::Wrench;
use std::f64::consts::PI;
use std::path::Path;

/// The most ticks a scenario may have (10⁷: 14 h at 200 Hz); `check` and
/// `run` refuse more with the number.
pub const MAX_TICKS: usize = 10_000_000;

/// A spec's scenario, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Tick period (s).
    pub dt: f64,
    /// Ticks to run.
    pub ticks: usize,
    /// The wrench input (zero when the spec gives none).
    pub wrench: WrenchInput,
    /// Whether the spec gives a wrench input.
    pub has_wrench: bool,
}

impl Scenario {
    /// The scenario of `loaded`; `command` names what needs it when it is missing.
    pub fn new(loaded: &LoadedSpec, command: &str) -> Result<Self, SpecError> {
        loaded.blame_overrides(|l| Self::checked(l, command))
    }

    fn checked(loaded: &LoadedSpec, command: &str) -> Result<Self, SpecError> {
        let s = Self::spec(loaded, command)?;
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(s.rate) || !positive(s.duration) {
            return Err(loaded.error(
                "scenario",
                format!(
                    "`rate` and `duration` must be finite numbers > 0, got {} and {}",
                    s.rate, s.duration
                ),
                None,
            ));
        }
        let ticks = (s.duration * s.rate).round();
        if ticks < 1.0 {
            return Err(loaded.error(
                "scenario",
                format!("{} s at {} Hz is no tick at all", s.duration, s.rate),
                Some("make `duration` × `rate` at least 1".into()),
            ));
        }
        if ticks > MAX_TICKS as f64 {
            return Err(loaded.error(
                "scenario",
                format!(
                    "{} s at {} Hz is {ticks:.3e} ticks, more than the {MAX_TICKS} a run may have",
                    s.duration, s.rate
                ),
                Some("shorten `duration` or lower `rate`".into()),
            ));
        }
        Ok(Self {
            dt: 1.0 / s.rate,
            // A finite number in 1..=MAX_TICKS, rounded: the cast is exact.
            ticks: ticks as usize,
            wrench: WrenchInput::new(loaded, s)?,
            has_wrench: !s.wrench.is_empty(),
        })
    }

    /// The spec's `scenario` field.
    pub fn spec<'a>(loaded: &'a LoadedSpec, command: &str) -> Result<&'a ScenarioSpec, SpecError> {
        loaded.spec.scenario.as_ref().ok_or_else(|| {
            loaded.error(
                "Spec(",
                format!("`{command}` simulates the spec's `scenario`, and this spec has none"),
                Some("add `scenario: (rate: 200, duration: 10)` (see specs/README.md)".into()),
            )
        })
    }
}

/// A wrench as a function of time.
#[derive(Debug, Clone, PartialEq)]
pub struct WrenchInput {
    parts: Vec<Part>,
}

#[derive(Debug, Clone, PartialEq)]
enum Part {
    Sinusoid {
        amplitude: Wrench,
        period: Wrench,
        phase: Wrench,
    },
    Step {
        at: f64,
        value: Wrench,
    },
    Ramp {
        start: f64,
        end: f64,
        value: Wrench,
    },
    Samples(Vec<(f64, Wrench)>),
}

impl WrenchInput {
    /// The wrench input of `scenario`; a CSV file is read now.
    pub fn new(loaded: &LoadedSpec, scenario: &ScenarioSpec) -> Result<Self, SpecError> {
        let mut parts = Vec::new();
        for w in &scenario.wrench {
            let v = |a: &[f64; 6]| Wrench::from_row_slice(a);
            let finite = |a: &[f64; 6], what: &str| {
                if a.iter().all(|x| x.is_finite()) {
                    Ok(())
                } else {
                    Err(loaded.error(what, format!("`{what}` must be six finite numbers"), None))
                }
            };
            parts.push(match w {
                WrenchSpec::Sinusoid {
                    amplitude,
                    period,
                    phase,
                } => {
                    finite(amplitude, "amplitude")?;
                    finite(period, "period")?;
                    finite(phase, "phase")?;
                    Part::Sinusoid {
                        amplitude: v(amplitude),
                        period: v(period),
                        phase: v(phase),
                    }
                }
                WrenchSpec::Step { at, value } => {
                    finite(value, "value")?;
                    if !at.is_finite() {
                        return Err(loaded.error(
                            "Step",
                            format!("a step needs a finite time `at`, got {at}"),
                            None,
                        ));
                    }
                    Part::Step {
                        at: *at,
                        value: v(value),
                    }
                }
                WrenchSpec::Ramp { start, end, value } => {
                    finite(value, "value")?;
                    if end.is_nan() || start.is_nan() || end <= start {
                        return Err(loaded.error(
                            "Ramp",
                            format!("a ramp needs end > start, got {start} and {end}"),
                            None,
                        ));
                    }
                    Part::Ramp {
                        start: *start,
                        end: *end,
                        value: v(value),
                    }
                }
                WrenchSpec::Csv(path) => Part::Samples(read_csv(loaded, path)?),
            });
        }
        Ok(Self { parts })
    }

    /// `h^v(t)`.
    pub fn at(&self, t: f64) -> Wrench {
        self.parts.iter().map(|p| p.at(t)).sum()
    }
}

impl Part {
    fn at(&self, t: f64) -> Wrench {
        match self {
            Part::Sinusoid {
                amplitude,
                period,
                phase,
            } => Wrench::from_fn(|i, _| {
                if period[i] == 0.0 {
                    0.0
                } else {
                    amplitude[i] * (2.0 * PI * t / period[i] + phase[i]).sin()
                }
            }),
            Part::Step { at, value } => {
                if t >= *at {
                    *value
                } else {
                    Wrench::zeros()
                }
            }
            Part::Ramp { start, end, value } => {
                value * ((t - start) / (end - start)).clamp(0.0, 1.0)
            }
            Part::Samples(s) => interpolate(s, t),
        }
    }
}

fn interpolate(samples: &[(f64, Wrench)], t: f64) -> Wrench {
    let i = samples.partition_point(|(ts, _)| *ts <= t);
    match (
        i.checked_sub(1).map(|k| samples[k]),
        samples.get(i).copied(),
    ) {
        (Some((t0, w0)), Some((t1, w1))) => w0 + (w1 - w0) * ((t - t0) / (t1 - t0)),
        (Some((_, w)), None) | (None, Some((_, w))) => w,
        (None, None) => Wrench::zeros(),
    }
}

fn read_csv(loaded: &LoadedSpec, path: &str) -> Result<Vec<(f64, Wrench)>, SpecError> {
    let rows = crate::table::read_table(loaded, path, "wrench", &WRENCH_HEADER)?;
    Ok(rows
        .iter()
        .map(|r| (r[0], Wrench::from_row_slice(&r[1..7])))
        .collect())
}

/// The header of a CSV of measured wrenches.
const WRENCH_HEADER: [&str; 7] = ["t", "fx", "fy", "fz", "tx", "ty", "tz"];

/// Measured states to replay: per tick, the time and the robot's joint
/// positions, read from the `t` and `q/<joint>` columns of a run's
/// `timeseries.csv` ([`States::read`]).
#[derive(Debug, Clone, PartialEq)]
pub struct States {
    /// Each tick's time (s).
    pub t: Vec<f64>,
    /// Each tick's joint positions, in the controller's `q` order.
    pub q: Vec<Vec<f64>>,
}

impl States {
    /// The states in `path` for the joints `joints` (in `q` order).
    pub fn read(path: &Path, joints: &[String]) -> Result<Self, RunError> {
        let bad = |e: String| RunError::States(format!("{}: {e}", path.display()));
        let mut reader = csv::Reader::from_path(path).map_err(|e| bad(e.to_string()))?;
        let head = reader.headers().map_err(|e| bad(e.to_string()))?.clone();
        let column = |name: &str| {
            head.iter().position(|h| h == name).ok_or_else(|| {
                bad(format!(
                    "no column `{name}` (a run's timeseries.csv has one)"
                ))
            })
        };
        let t_at = column("t")?;
        let q_at: Vec<usize> = joints
            .iter()
            .map(|j| column(&format!("q/{j}")))
            .collect::<Result<_, _>>()?;
        let mut states = Self {
            t: Vec::new(),
            q: Vec::new(),
        };
        for (row, record) in reader.records().enumerate() {
            let record = record.map_err(|e| bad(e.to_string()))?;
            let number = |i: usize| {
                record
                    .get(i)
                    .and_then(|v| v.parse::<f64>().ok())
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        bad(format!(
                            "line {}: `{}` is not a finite number",
                            row + 2,
                            &head[i]
                        ))
                    })
            };
            states.t.push(number(t_at)?);
            states
                .q
                .push(q_at.iter().map(|&i| number(i)).collect::<Result<_, _>>()?);
        }
        if states.t.is_empty() {
            return Err(bad("no ticks".into()));
        }
        Ok(states)
    }
}
