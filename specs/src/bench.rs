//! `qpstack bench`: a spec's closed loop run with each backend, timed per
//! tick (kinematics, building and solving each stage, the whole tick), and
//! each backend's answers compared with the dense backend's on the same QPs.

use crate::controller::{Controller, Tick};
use crate::load::LoadedSpec;
use crate::registry::Registry;
use crate::scenario::Scenario;
use crate::summary::percentiles;
use qpstack_core::numeric::{nan_max, objective_gap, NanAmax};
use qpstack_solvers::Backend;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::time::Instant;

/// `{p50, p90, p99, max}` in microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quantiles {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

impl Quantiles {
    /// `None` when no tick was timed.
    fn of(v: &[f64]) -> Option<Self> {
        let [p50, p90, p99, max] = percentiles(v, [0.5, 0.9, 0.99, 1.0])?;
        Some(Self { p50, p90, p99, max })
    }
}

/// One backend's numbers; the timings are absent when no tick solved.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BackendBench {
    /// Whole tick.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tick_us: Option<Quantiles>,
    /// Kinematics and virtual-chain update.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kinematics_us: Option<Quantiles>,
    /// Building every stage's QP (tasks evaluated), summed over stages.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub build_us: Option<Quantiles>,
    /// Solving every stage (all levels), summed over stages.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub solve_us: Option<Quantiles>,
    /// Backend iterations per tick, summed over stages and levels.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iterations: Option<Quantiles>,
    /// Per stage: `{build_us, solve_us}`.
    pub stages: BTreeMap<String, StageBench>,
    /// Largest `|q̇ − q̇_dense|` over every stage's first-level QP.
    pub max_abs_dq: f64,
    /// Largest `|q̇ − q̇_dense|` of the command sent (every stage, every
    /// priority level), against a dense controller fed the same measured
    /// states.
    pub max_abs_command_diff: f64,
    /// Largest objective gap to the dense backend (relative where the
    /// objective exceeds 1 in magnitude, absolute below).
    pub max_objective_gap: f64,
    /// Largest constraint violation of this backend's answers.
    pub max_violation: f64,
    /// Ticks whose solve failed.
    pub failed_ticks: usize,
}

/// One stage's timing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StageBench {
    /// Building its QP.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub build_us: Option<Quantiles>,
    /// Solving it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub solve_us: Option<Quantiles>,
}

/// The whole report (`--json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    /// The spec's name.
    pub spec: String,
    /// Ticks per backend.
    pub ticks: usize,
    /// Where it ran.
    pub machine: String,
    /// Per backend.
    pub backends: BTreeMap<String, BackendBench>,
}

/// Runs `ticks` ticks of `loaded` with each of `backends`.
pub fn bench(
    loaded: &LoadedSpec,
    backends: &[Backend],
    ticks: usize,
    registry: &Registry,
) -> Result<BenchReport, String> {
    let mut out = BTreeMap::new();
    let scenario = Scenario::new(loaded, "bench").map_err(|e| e.to_string())?;
    let dt = scenario.dt;
    for &backend in backends {
        let name = backend.name();
        let mut c = Controller::from_spec(loaded, registry).map_err(|e| e.to_string())?;
        c.set_backend(backend).map_err(|e| e.to_string())?;
        let mut q = c.initial_positions();
        let (mut tick_us, mut kin_us, mut build_us, mut solve_us, mut iters) =
            (vec![], vec![], vec![], vec![], vec![]);
        let mut per_stage: BTreeMap<String, (Vec<f64>, Vec<f64>)> = BTreeMap::new();
        let (mut max_dq, mut max_gap, mut max_violation, mut failed) =
            (0.0f64, 0.0f64, 0.0f64, 0usize);
        let mut reference = Backend::Dense.solver().map_err(|e| e.to_string())?;
        let mut own = backend.solver().map_err(|e| e.to_string())?;
        // One tick rewritten in place: the allocation-free path a robot loop uses.
        let mut tick = Tick::default();
        // The dense controller on the same measured states, for the command's accuracy.
        let mut shadow = Controller::from_spec(loaded, registry).map_err(|e| e.to_string())?;
        shadow
            .set_backend(Backend::Dense)
            .map_err(|e| e.to_string())?;
        let mut shadow_tick = Tick::default();
        let mut max_command = 0.0f64;
        for k in 0..ticks {
            let t = k as f64 * dt;
            let started = Instant::now();
            let result = c.step_into(q.as_slice(), t, Some(&scenario.wrench.at(t)), &mut tick);
            let elapsed = started.elapsed().as_secs_f64() * 1e6;
            if result.is_err() {
                failed += 1;
                continue;
            }
            tick_us.push(elapsed);
            kin_us.push(tick.kinematics_time.as_secs_f64() * 1e6);
            let (mut b, mut s, mut it) = (0.0, 0.0, 0.0);
            for st in &tick.stack.stages {
                let (sb, ss) = (
                    st.build_time.as_secs_f64() * 1e6,
                    st.solve_time().as_secs_f64() * 1e6,
                );
                b += sb;
                s += ss;
                it += st
                    .solutions
                    .iter()
                    .map(|x| f64::from(x.iterations))
                    .sum::<f64>();
                let e = per_stage.entry(st.name.clone()).or_default();
                e.0.push(sb);
                e.1.push(ss);
            }
            build_us.push(b);
            solve_us.push(s);
            iters.push(it);
            // Accuracy on the same states and QPs, outside the timing (the
            // dense controller is its own reference: no shadow to run, so
            // that a dense bench runs one controller tick per tick).
            let h = scenario.wrench.at(t);
            if backend != Backend::Dense
                && shadow
                    .step_into(q.as_slice(), t, Some(&h), &mut shadow_tick)
                    .is_ok()
            {
                let d = (&tick.stack.velocities - &shadow_tick.stack.velocities).nan_amax();
                max_command = nan_max(max_command, d);
            }
            for (_, qp) in c.stage_problems(&tick).map_err(|e| e.to_string())? {
                let (Ok(mine), Ok(exact)) = (own.solve(&qp), reference.solve(&qp)) else {
                    continue;
                };
                max_dq = nan_max(max_dq, (&mine.x - &exact.x).nan_amax());
                max_gap = nan_max(max_gap, objective_gap(mine.objective, exact.objective));
                max_violation = nan_max(max_violation, qp.violation(&mine.x));
            }
            q += tick.joint_velocities() * dt;
        }
        let stages = per_stage
            .into_iter()
            .map(|(n, (b, s))| {
                (
                    n,
                    StageBench {
                        build_us: Quantiles::of(&b),
                        solve_us: Quantiles::of(&s),
                    },
                )
            })
            .collect();
        out.insert(
            name.to_string(),
            BackendBench {
                tick_us: Quantiles::of(&tick_us),
                kinematics_us: Quantiles::of(&kin_us),
                build_us: Quantiles::of(&build_us),
                solve_us: Quantiles::of(&solve_us),
                iterations: Quantiles::of(&iters),
                stages,
                max_abs_dq: max_dq,
                max_abs_command_diff: max_command,
                max_objective_gap: max_gap,
                max_violation,
                failed_ticks: failed,
            },
        );
    }
    let cpus = std::thread::available_parallelism().map_or(0, |n| n.get());
    Ok(BenchReport {
        spec: loaded.spec.name.clone(),
        ticks,
        machine: format!(
            "{} {}, {cpus} logical CPUs",
            std::env::consts::ARCH,
            std::env::consts::OS
        ),
        backends: out,
    })
}

/// The report as a table (medians and 99th percentiles, µs).
pub fn table(r: &BenchReport) -> String {
    let mut s = format!(
        "{}: {} ticks per backend on {}\n",
        r.spec, r.ticks, r.machine
    );
    s += "| backend | tick p50 | tick p90 | tick p99 | tick max | kinematics p50 | build p50 | solve p50 | iterations p50 | max abs dq vs dense | max abs command diff vs dense | max objective gap | max violation | failed ticks |\n";
    s += "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (name, b) in &r.backends {
        let q = |v: Option<Quantiles>, f: fn(&Quantiles) -> f64, digits: usize| {
            v.map_or_else(|| "—".to_string(), |v| format!("{:.digits$}", f(&v)))
        };
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} | {} | {} | {} | {} | {} | {:.1e} | {:.1e} | {:.1e} | {:.1e} | {} |",
            q(b.tick_us, |v| v.p50, 1),
            q(b.tick_us, |v| v.p90, 1),
            q(b.tick_us, |v| v.p99, 1),
            q(b.tick_us, |v| v.max, 1),
            q(b.kinematics_us, |v| v.p50, 2),
            q(b.build_us, |v| v.p50, 1),
            q(b.solve_us, |v| v.p50, 1),
            q(b.iterations, |v| v.p50, 0),
            b.max_abs_dq,
            b.max_abs_command_diff,
            b.max_objective_gap,
            b.max_violation,
            b.failed_ticks
        );
    }
    s
}
