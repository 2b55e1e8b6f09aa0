//! The scenario's external wrench `h^v(t)`: sinusoids (the paper's 6-D
//! waves), steps, ramps and measured CSV files, summed.

use crate::load::{LoadedSpec, SpecError};
use crate::spec::WrenchSpec;
use qpstack_core::spatial::Wrench;
use std::f64::consts::PI;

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
    /// The spec's wrench input; a CSV file is read now.
    pub fn new(loaded: &LoadedSpec) -> Result<Self, SpecError> {
        let mut parts = Vec::new();
        for w in &loaded.spec.scenario.wrench {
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
    let file = loaded.resolve(path);
    let here = format!("\"{path}\"");
    let bad = |m: String| {
        loaded.error(
            &here,
            format!("wrench file `{}`: {m}", file.display()),
            None,
        )
    };
    let mut reader = csv::Reader::from_path(&file).map_err(|e| bad(e.to_string()))?;
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| bad(e.to_string()))?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    let expected = ["t", "fx", "fy", "fz", "tx", "ty", "tz"];
    if header != expected {
        return Err(bad(format!(
            "the header must be `{}`, got `{}`",
            expected.join(","),
            header.join(",")
        )));
    }
    let mut samples: Vec<(f64, Wrench)> = Vec::new();
    for (row, record) in reader.records().enumerate() {
        let line = row + 2;
        let record = record.map_err(|e| bad(format!("line {line}: {e}")))?;
        let values: Vec<f64> = record
            .iter()
            .map(|v| v.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect::<Option<Vec<f64>>>()
            .ok_or_else(|| bad(format!("line {line}: every entry must be a finite number")))?;
        if let Some((t_prev, _)) = samples.last() {
            if values[0] <= *t_prev {
                return Err(bad(format!("line {line}: times must increase")));
            }
        }
        samples.push((values[0], Wrench::from_row_slice(&values[1..7])));
    }
    if samples.is_empty() {
        return Err(bad("no samples".into()));
    }
    Ok(samples)
}
