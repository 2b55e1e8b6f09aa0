//! The dense backend on real stage QPs of the shipped specs: against
//! Clarabel (same optimum), and warm against fresh.

use crate::load;
use qpstack_core::{QpProblem, QpSolver};
use qpstack_solvers::dense::Dense;
use qpstack_solvers::Backend;
use qpstack_specs::controller::Controller;
use qpstack_specs::registry::Registry;
use qpstack_specs::scenario::Scenario;

/// Every stage's first-level QP at every third of 300 closed-loop ticks of `name`.
fn stage_qps(name: &str) -> Vec<QpProblem> {
    let spec = load(name, &[]);
    let mut c = Controller::from_spec(&spec, &Registry::new()).unwrap();
    let wrench = Scenario::new(&spec, "bench").unwrap().wrench;
    let mut q = c.initial_positions();
    let mut out = Vec::new();
    for k in 0..300 {
        let t = k as f64 * 0.005;
        let tick = c.step(q.as_slice(), t, Some(&wrench.at(t))).unwrap();
        if k % 3 == 0 {
            out.extend(
                c.stage_problems(&tick)
                    .unwrap()
                    .into_iter()
                    .map(|(_, qp)| qp),
            );
        }
        q += tick.joint_velocities() * 0.005;
    }
    out
}

const SPECS: [&str; 2] = ["pr2_vkc", "pr2_constraints"];

#[test]
fn dense_reaches_clarabels_optimum_on_recorded_stage_qps_warm_and_fresh() {
    let Ok(clarabel) = Backend::Clarabel.solver() else {
        return;
    };
    let mut clarabel = clarabel;
    let mut checked = 0;
    for name in SPECS {
        let mut warm = Dense::default();
        for (i, qp) in stage_qps(name).iter().enumerate() {
            let s = warm
                .solve(qp)
                .unwrap_or_else(|e| panic!("{name} #{i}: {e}"));
            let fresh = Dense::default().solve(qp).unwrap();
            let reference = clarabel.solve(qp).unwrap();
            let scale = reference.objective.abs().max(1.0);
            // Clarabel stops at 1e-12 (1e-8 where it stalls): the exact
            // method may not be worse by more than 1e-8.
            for (what, f) in [("warm", s.objective), ("fresh", fresh.objective)] {
                let gap = (f - reference.objective) / scale;
                assert!(gap < 1e-8, "{name} #{i}: {what} dense gap {gap:e}");
            }
            assert!(
                (s.objective - fresh.objective).abs() / scale < 1e-9,
                "{name} #{i}: warm {} fresh {}",
                s.objective,
                fresh.objective
            );
            assert!(qp.violation(&s.x) < 1e-9, "{name} #{i}");
            checked += 1;
        }
    }
    assert!(checked >= 300, "{checked} QPs");
}
