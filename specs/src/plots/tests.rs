//! The figures drawn and read back.

#![allow(clippy::unwrap_used)] // tests fail by panicking
use super::run::joint_figure;
use super::*;

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("qpstack-plots-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn a_run_whose_ticks_all_failed_gets_a_figure_that_says_so() {
    let mut s = Timeseries::new(vec![
        "t".into(),
        "failed".into(),
        "arm/tool/residual".into(),
    ]);
    for k in 0..10 {
        s.push(vec![k as f64 * 0.1, 1.0, f64::NAN]);
    }
    let dir = scratch("failed");
    assert_eq!(
        plot_run(&dir, "x", &s, &[], &[], false, &[]).unwrap(),
        ["tasks"]
    );
    let svg = std::fs::read_to_string(dir.join("tasks.svg")).unwrap();
    assert!(svg.contains("all 10 ticks failed: no data"), "{svg}");
    assert!(std::fs::read(dir.join("tasks.png"))
        .unwrap()
        .starts_with(b"\x89PNG"));
}

#[test]
fn a_continuous_joint_has_its_velocity_drawn_and_no_position() {
    let mut s = Timeseries::new(vec![
        "t".into(),
        "q/roll_joint".into(),
        "qd/roll_joint".into(),
        "q/elbow_joint".into(),
        "qd/elbow_joint".into(),
    ]);
    for k in 0..10 {
        let t = k as f64 * 0.1;
        s.push(vec![t, 5.0 * t, 1.0, 0.1 * t, 0.1]);
    }
    let limits = [
        ("roll_joint".into(), f64::NEG_INFINITY, f64::INFINITY, 2.0),
        ("elbow_joint".into(), -1.0, 1.0, 1.0),
    ];
    let dir = scratch("continuous");
    let t = s.column("t").unwrap();
    assert!(joint_figure(&dir, "x", &Notes::default(), &s, &limits, &t).unwrap());
    let svg = std::fs::read_to_string(dir.join("joints.svg")).unwrap();
    // The legend names the elbow twice (both panels), the roll joint once.
    let named = |n: &str| svg.lines().filter(|l| l.trim() == n).count();
    assert_eq!(named("elbow_joint"), 2, "{svg}");
    assert_eq!(named("roll_joint"), 1, "{svg}");
}

/// The points of every polyline drawn in `colour` with more than two.
fn lines_in(svg: &str, colour: RGBColor) -> Vec<Vec<(f64, f64)>> {
    let stroke = format!(
        "stroke=\"#{:02X}{:02X}{:02X}\"",
        colour.0, colour.1, colour.2
    );
    svg.lines()
        .filter(|l| l.starts_with("<polyline") && l.contains(&stroke))
        .filter_map(|l| l.split("points=\"").nth(1)?.split('"').next())
        .map(|points| {
            points
                .split_whitespace()
                .map(|p| {
                    let (x, y) = p.split_once(',').unwrap();
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect::<Vec<(f64, f64)>>()
        })
        .filter(|points| points.len() > 2)
        .collect()
}

#[test]
fn a_mark_is_a_vertical_line_through_every_panel_labelled_in_the_first() {
    let t: Vec<f64> = (0..101).map(|k| k as f64 / 100.0).collect();
    let panel = |name: &str| Panel::new(name, "y", vec![(name.into(), t.clone())]);
    let dir = scratch("marks");
    let marks = [(0.25, "carry".to_string())];
    let notes = Notes {
        note: None,
        marks: &marks,
    };
    assert!(figure_noted(&dir.join("f"), "f", &notes, &t, &[panel("a"), panel("b")]).unwrap());
    let svg = std::fs::read_to_string(dir.join("f.svg")).unwrap();
    // The series y = t is a diagonal: its pixel x at t = 0.25 is where the mark must be.
    let line = &lines_in(&svg, style(0).0)[0];
    let x = line[0].0 + 0.25 * (line[100].0 - line[0].0);
    let stroke = format!(
        "stroke=\"#{:02X}{:02X}{:02X}\"",
        MARK_COLOUR.0, MARK_COLOUR.1, MARK_COLOUR.2
    );
    let dashes: Vec<&str> = svg
        .lines()
        .filter(|l| l.starts_with("<polyline") && l.contains(&stroke))
        .collect();
    assert!(dashes.len() > 10, "{} dashes", dashes.len());
    for d in &dashes {
        let points = d
            .split("points=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap();
        for p in points.split_whitespace() {
            let px: f64 = p.split_once(',').unwrap().0.parse().unwrap();
            assert!((px - x).abs() <= 1.0, "a dash at x = {px}, the mark at {x}");
        }
    }
    // Through both panels, named once.
    let ys: Vec<f64> = dashes
        .iter()
        .flat_map(|d| {
            d.split("points=\"")
                .nth(1)
                .unwrap()
                .split_whitespace()
                .next()
        })
        .map(|p| {
            p.split_once(',')
                .unwrap()
                .1
                .trim_end_matches('"')
                .parse()
                .unwrap()
        })
        .collect();
    let (top, bottom) = ys
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), y| (a.min(*y), b.max(*y)));
    assert!(bottom - top > 300.0, "the dashes span {top}..{bottom} px");
    let labels = svg.lines().filter(|l| l.trim() == "carry").count();
    assert_eq!(labels, 1, "labelled once");
}

#[test]
fn a_figure_draws_its_data_on_one_affine_axis_per_panel() {
    // Two series on one panel, sin(2πt) and −½ sin(2πt), and a limit.
    let t: Vec<f64> = (0..200).map(|k| k as f64 / 199.0).collect();
    let a: Vec<f64> = t
        .iter()
        .map(|t| (std::f64::consts::TAU * t).sin())
        .collect();
    let b: Vec<f64> = a.iter().map(|v| -0.5 * v).collect();
    let panel = Panel::new(
        "p",
        "y",
        vec![("a".into(), a.clone()), ("b".into(), b.clone())],
    )
    .limit("bound", 0.8);
    let dir = scratch("affine");
    assert!(figure(&dir.join("f"), "f", &t, &[panel]).unwrap());
    let svg = std::fs::read_to_string(dir.join("f.svg")).unwrap();
    let (drawn_a, drawn_b) = (lines_in(&svg, style(0).0), lines_in(&svg, style(1).0));
    assert_eq!(
        (drawn_a.len(), drawn_b.len()),
        (1, 1),
        "one line per series"
    );
    let (pa, pb) = (&drawn_a[0], &drawn_b[0]);
    // The pixel map from the first series' extremes: x from t, y from the value.
    let (lo, hi) = (pa[149], pa[49]); // sin = −1 at t ≈ 0.75, +1 at t ≈ 0.25
    let y_of = |v: f64| lo.1 + (v - a[149]) * (hi.1 - lo.1) / (a[49] - a[149]);
    let x_of = |s: f64| pa[0].0 + s * (pa[199].0 - pa[0].0);
    assert!(hi.1 < lo.1, "larger values are drawn higher");
    for (points, values) in [(pa, &a), (pb, &b)] {
        assert_eq!(points.len(), values.len());
        for ((x, y), (s, v)) in points.iter().zip(t.iter().zip(values.iter())) {
            assert!((x - x_of(*s)).abs() <= 1.0, "x {x} for t = {s}");
            assert!((y - y_of(*v)).abs() <= 1.0, "y {y} for value {v}");
        }
    }
    // The limit is a horizontal line at the value's height.
    let grey = svg
        .lines()
        .filter(|l| l.starts_with("<polyline") && l.contains("points="))
        .filter_map(|l| {
            let p = l.split("points=\"").nth(1)?.split('"').next()?;
            let ys: Vec<f64> = p
                .split_whitespace()
                .map(|q| q.split_once(',').unwrap().1.parse().unwrap())
                .collect();
            (ys.len() >= 2 && ys.iter().all(|y| *y == ys[0])).then_some(ys[0])
        })
        .any(|y| (y - y_of(0.8)).abs() <= 1.0);
    assert!(grey, "a horizontal line at the limit 0.8");
    assert!(
        svg.contains(">a<") || svg.lines().any(|l| l.trim() == "a"),
        "legend"
    );
}

#[test]
fn every_symbol_of_the_figures_is_drawn_in_the_png() {
    // Each symbol alone, large: its glyph covers some pixels, and differs
    // from the font's missing-glyph box (drawn for a private-use character).
    let ink = |text: &str| {
        let svg = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"60\" height=\"60\">\
             <text x=\"10\" y=\"45\" font-family=\"sans-serif\" font-size=\"40\">{text}</text></svg>"
        );
        let png = rasterise(&svg).unwrap();
        let pixmap = tiny_skia::Pixmap::decode_png(&png).unwrap();
        pixmap
            .pixels()
            .iter()
            .map(|p| u32::from(255 - p.red()))
            .collect::<Vec<u32>>()
    };
    let missing = ink("\u{E000}");
    for symbol in [
        "₁", "₂", "ₘ", "ᵥ", "q\u{307}", "‖", "∩", "ν", "γ", "χ", "⋈", "−",
    ] {
        let drawn = ink(symbol);
        assert!(drawn.iter().sum::<u32>() > 2000, "{symbol} draws nothing");
        assert_ne!(drawn, missing, "{symbol} is the missing-glyph box");
    }
}
