//! `qpstack bench` follows its interface: a table on stdout, the JSON report
//! with every field, and the dense backend as the accuracy reference.

use crate::{qpstack, scratch_dir, spec_path};

#[test]
fn bench_reports_every_backend_in_the_contract_format() {
    let json = scratch_dir("bench").join("bench.json");
    let spec = spec_path("pr2_vkc");
    let out = qpstack(&[
        "bench",
        spec.to_str().unwrap(),
        "--ticks",
        "300",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(out.success, "{}", String::from_utf8_lossy(&out.stderr));
    let table = String::from_utf8(out.stdout).unwrap();
    assert!(
        table.contains("| dense |") && table.contains("| clarabel |"),
        "{table}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["spec"], "pr2_vkc");
    assert_eq!(report["ticks"], 300);
    assert!(report["machine"].is_string());
    for (name, b) in report["backends"].as_object().unwrap() {
        for key in ["tick_us", "kinematics_us", "build_us", "solve_us"] {
            for q in ["p50", "p90", "p99", "max"] {
                assert!(b[key][q].as_f64().unwrap() >= 0.0, "{name}.{key}.{q}");
            }
        }
        for key in ["max_abs_dq", "max_objective_gap", "max_violation"] {
            assert!(b[key].is_number(), "{name}.{key}");
        }
        assert!(
            b["max_objective_gap"].as_f64().unwrap() < 1e-6,
            "{name} reaches the dense optimum"
        );
        assert!(b["max_violation"].as_f64().unwrap() < 1e-7, "{name}");
        // docs/commands.md: over 300 ticks, every level's answer and the command sent
        // (after every level) agree with dense's on the same states to 1e-11.
        let dq = b["max_abs_dq"].as_f64().unwrap();
        assert!(dq < 1e-11, "{name}: level answers {dq:e} from dense's");
        let command = b["max_abs_command_diff"].as_f64().unwrap();
        assert!(command < 1e-11, "{name}: command {command:e} from dense's");
    }
    // BENCHMARKS' target: the dense backend's largest iteration count at
    // most 4× its median (8 against 6 measured over 3000 ticks).
    let it = &report["backends"]["dense"]["iterations"];
    let (p50, max) = (it["p50"].as_f64().unwrap(), it["max"].as_f64().unwrap());
    assert!(
        p50 >= 1.0 && max <= 4.0 * p50,
        "iterations p50 {p50}, max {max}"
    );
    assert_eq!(report["backends"]["dense"]["max_abs_dq"], 0.0);
    assert_eq!(report["backends"]["dense"]["max_abs_command_diff"], 0.0);
}

#[test]
fn bench_takes_a_backend_list_and_refuses_an_unknown_one() {
    let spec = spec_path("pr2_naive");
    let out = qpstack(&[
        "bench",
        spec.to_str().unwrap(),
        "--ticks",
        "5",
        "--solvers",
        "dense",
    ]);
    assert!(out.success);
    let table = String::from_utf8(out.stdout).unwrap();
    assert!(table.contains("| dense |") && !table.contains("| clarabel |"));
    let bad = qpstack(&[
        "bench",
        spec.to_str().unwrap(),
        "--solvers",
        "dense,qpoases",
    ]);
    assert!(
        !bad.success
            && String::from_utf8(bad.stderr)
                .unwrap()
                .contains("no solver backend named `qpoases`")
    );
}
