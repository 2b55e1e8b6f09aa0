//! Every built backend reaches the same optimum on the stages of the five
//! PR2 paper specs at 3 N (objective within 1e-6 · max(|f*|, 1) of the
//! best, constraints to 1e-7), through the library and through `qpstack
//! solve-qp`. (Every shipped spec's whole run on every backend:
//! `smooth_motion.rs`.)

use crate::{load, qpstack, scratch_dir};
use qpstack_core::numeric::objective_gap;
use qpstack_core::QpProblem;
use qpstack_solvers::Backend;
use qpstack_specs::controller::Controller;
use qpstack_specs::problem_file::problem_to_json;
use qpstack_specs::registry::Registry;
use qpstack_specs::scenario::Scenario;

/// Stage QPs of `name` at a few ticks along its scenario at 3 N.
fn stage_problems(name: &str) -> Vec<(String, QpProblem)> {
    let spec = load(name, &[crate::amplitude(3.0)]);
    let mut c = Controller::from_spec(&spec, &Registry::new()).unwrap();
    let wrench = Scenario::new(&spec, "test").unwrap().wrench;
    let mut q = c.initial_positions();
    let mut out = Vec::new();
    for k in 0..600 {
        let t = k as f64 * 0.005;
        let tick = c.step(q.as_slice(), t, Some(&wrench.at(t))).unwrap();
        if k % 150 == 149 {
            for (stage, qp) in c.stage_problems(&tick).unwrap() {
                out.push((format!("{name}/{stage} at t = {t:.3}"), qp));
            }
        }
        q += tick.joint_velocities() * 0.005;
    }
    out
}

#[test]
fn every_backend_finds_the_same_optimum_on_the_pr2_paper_stages_at_3_n() {
    let backends: Vec<_> = Backend::built().collect();
    let mut checked = 0;
    for name in [
        "pr2_vkc",
        "pr2_master_slave",
        "pr2_master_slave_sequential",
        "pr2_naive",
        "pr2_constraints",
    ] {
        for (what, qp) in stage_problems(name) {
            let answers: Vec<_> = backends
                .iter()
                .map(|backend| {
                    let b = backend.name();
                    (
                        b,
                        backend
                            .solver()
                            .unwrap()
                            .solve(&qp)
                            .unwrap_or_else(|e| panic!("{b} on {what}: {e}")),
                    )
                })
                .collect();
            let best = answers
                .iter()
                .map(|(_, s)| s.objective)
                .fold(f64::INFINITY, f64::min);
            for (b, s) in &answers {
                let gap = objective_gap(s.objective, best);
                assert!(
                    gap < 1e-6,
                    "{b} on {what}: objective {} vs best {best} (gap {gap:e})",
                    s.objective
                );
                assert!(
                    qp.violation(&s.x) < 1e-7,
                    "{b} on {what}: violation {:e}",
                    qp.violation(&s.x)
                );
            }
            checked += 1;
        }
    }
    assert!(checked >= 20, "{checked} stage QPs");
}

#[test]
fn solve_qp_gives_every_backend_s_optimum_on_a_real_stage() {
    let (what, qp) = stage_problems("pr2_vkc").swap_remove(1);
    let path = scratch_dir("stage-qp").join("arms.json");
    std::fs::write(&path, problem_to_json(&qp)).unwrap();
    let mut objectives = Vec::new();
    for backend in Backend::built() {
        let name = backend.name();
        let out = qpstack(&["solve-qp", path.to_str().unwrap(), "--solver", name]);
        assert!(
            out.success,
            "{name} on {what}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["x"].as_array().unwrap().len(), qp.n());
        objectives.push(v["objective"].as_f64().unwrap());
    }
    let best = objectives.iter().copied().fold(f64::INFINITY, f64::min);
    for f in objectives {
        assert!(objective_gap(f, best) < 1e-6);
    }
}
