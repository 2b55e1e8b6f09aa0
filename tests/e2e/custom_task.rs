//! `examples/custom_task.rs` end to end: its task passes the checker, solves
//! in a stage, and runs from a spec after registration.

#[allow(dead_code)] // its `main` is the example's, not ours
#[path = "../../examples/custom_task.rs"]
mod example;

#[test]
fn the_custom_task_example_runs_end_to_end() {
    let report = example::run().unwrap();
    assert!(report.contains("finite-difference check"), "{report}");
    let spec_line = report.lines().find(|l| l.starts_with("spec:")).unwrap();
    let nums: Vec<f64> = spec_line
        .split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .filter_map(|w| w.parse().ok())
        .collect();
    let (start, end) = (nums[0], nums[1]);
    assert!(
        (end - 0.30).abs() < 1e-3 && (start - 0.30).abs() > 0.02,
        "{spec_line}"
    );
}
