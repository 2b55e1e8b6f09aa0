//! `qpstack solve-qp`: the JSON contract, a closed-form optimum, and
//! malformed problems rejected with a message naming the problem.

use crate::{qpstack, scratch_dir};
use serde_json::Value;

fn write(name: &str, text: &str) -> String {
    let path = scratch_dir("solveqp").join(name);
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

#[test]
fn solve_qp_prints_the_optimum_in_the_contract_format() {
    // min ½‖x − c‖² with c = (1, 2, −1): x₁ + x₂ ≤ 1 active, x₃ = 0.5 fixed,
    // x₂ ≥ −5 inactive. Closed form: x = (0, 1, 0.5).
    let path = write(
        "projection.json",
        r#"{"P": [[1,0,0],[0,1,0],[0,0,1]], "q": [-1,-2,1],
            "A": [[1,1,0],[0,0,1],[0,1,0]], "l": [null, 0.5, -5], "u": [1, 0.5, null]}"#,
    );
    let out = qpstack(&["solve-qp", &path, "--solver", "clarabel"]);
    assert!(out.success, "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let x: Vec<f64> = v["x"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e.as_f64().unwrap())
        .collect();
    for (got, want) in x.iter().zip([0.0, 1.0, 0.5]) {
        assert!((got - want).abs() < 1e-8, "x = {x:?}");
    }
    // f = ½‖x‖² + qᵀx = ½(0 + 1 + 0.25) + (0 − 2 + 0.5).
    assert!((v["objective"].as_f64().unwrap() - (0.625 - 1.5)).abs() < 1e-8);
    assert_eq!(v["status"], "solved");
    assert!(v["iterations"].as_u64().unwrap() > 0);
    assert!(v["solve_time_us"].as_f64().unwrap() > 0.0);
}

#[test]
fn malformed_problems_are_rejected_with_the_reason() {
    let cases = [
        (
            "ragged.json",
            r#"{"P": [[1,0],[0]], "q": [0,0]}"#,
            "P row 1",
        ),
        (
            "length.json",
            r#"{"P": [[1]], "q": [0], "A": [[1]], "l": [0, 1], "u": [1]}"#,
            "l",
        ),
        (
            "crossed.json",
            r#"{"P": [[1]], "q": [0], "A": [[1]], "l": [2], "u": [1]}"#,
            "row 0",
        ),
        (
            "asym.json",
            r#"{"P": [[1,1],[0,1]], "q": [0,0]}"#,
            "symmetric",
        ),
        (
            "indefinite.json",
            r#"{"P": [[1,0],[0,-1]], "q": [0,0]}"#,
            "convex",
        ),
        (
            "syntax.json",
            "{\"P\": [[1]],\n \"q\": [0,]}",
            "syntax.json:2:",
        ),
        (
            "unknown.json",
            r#"{"P": [[1]], "q": [0], "R": 1}"#,
            "unknown field",
        ),
    ];
    for (name, text, needle) in cases {
        let out = qpstack(&["solve-qp", &write(name, text)]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.success && err.contains(needle), "{name}: {err}");
    }
    let infeasible = write(
        "infeasible.json",
        r#"{"P": [[1]], "q": [0], "A": [[1],[1]], "l": [1, null], "u": [null, -1]}"#,
    );
    let out = qpstack(&["solve-qp", &infeasible]);
    assert!(!out.success && String::from_utf8_lossy(&out.stderr).contains("infeasible"));
    let out = qpstack(&["solve-qp", &infeasible, "--solver", "gurobi"]);
    assert!(!out.success && String::from_utf8_lossy(&out.stderr).contains("clarabel"));
}
