//! Line plots of a run, as SVG and PNG. Each figure is drawn once, as SVG
//! (plotters), and the PNG is that SVG rasterised by resvg with text
//! shaping, so the two show the same thing. The only font is DejaVu Sans,
//! built into the program (no system fonts): it has the figures' Greek
//! letters, sub- and superscripts (`₁ ₂ ₘ ᵥ`), the combining dot of `q̇`
//! and the operators (`‖ ∩ ⋈ −`).
//!
//! Ten colours keep ten series apart; beyond ten the colours repeat with
//! dashes. Legends stand to the right of the plotted area, limits are
//! dashed grey lines, a panel without data is left out, and a run whose
//! ticks all failed gets figures that say so instead of flat lines.

use crate::record::{RecordedTask, Timeseries};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{register_font, FontStyle};
use resvg::{tiny_skia, usvg};
use std::path::Path;
use std::sync::{Arc, Once, OnceLock};

/// One panel of a figure: a title, a y-axis label, named series and
/// horizontal limit lines.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// The panel's title.
    pub title: String,
    /// The y-axis label.
    pub y_label: String,
    /// `(name, values)` per line, one value per time.
    pub series: Vec<(String, Vec<f64>)>,
    /// `(name, y)` of each limit, drawn as a dashed grey line.
    pub limits: Vec<(String, f64)>,
}

impl Panel {
    /// A panel without limit lines.
    pub fn new(title: &str, y_label: &str, series: Vec<(String, Vec<f64>)>) -> Self {
        Self {
            title: title.into(),
            y_label: y_label.into(),
            series,
            limits: Vec::new(),
        }
    }

    /// The panel with a limit line at `y`.
    pub fn limit(mut self, name: &str, y: f64) -> Self {
        self.limits.push((name.into(), y));
        self
    }
}

/// Ten colours that stay apart (the Tableau 10 cycle).
const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Dash and gap lengths (px) for each round of ten series: solid, dashed,
/// dotted, long dashes.
const DASHES: [Option<(u32, u32)>; 4] = [None, Some((9, 5)), Some((2, 4)), Some((16, 5))];

const LIMIT_COLOUR: RGBColor = RGBColor(90, 90, 90);
const MARK_COLOUR: RGBColor = RGBColor(200, 90, 0);
const WIDTH: u32 = 1100;
const LEGEND_WIDTH: u32 = 270;
const LEGEND_ROW: u32 = 18;

/// Series `i`'s colour and dash pattern.
fn style(i: usize) -> (RGBColor, Option<(u32, u32)>) {
    (COLOURS[i % 10], DASHES[(i / 10) % DASHES.len()])
}

/// The font plotters measures text with: the one the PNG is drawn in.
fn fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is a valid TrueType file, so registering cannot
        // fail; were it to, text would only be measured less well.
        let _ = register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

/// The rasteriser's fonts: DejaVu Sans alone, as every family.
fn font_database() -> Arc<usvg::fontdb::Database> {
    static DB: OnceLock<Arc<usvg::fontdb::Database>> = OnceLock::new();
    DB.get_or_init(|| {
        let mut db = usvg::fontdb::Database::new();
        db.load_font_data(dejavu::sans::regular().to_vec());
        db.set_sans_serif_family("DejaVu Sans");
        db.set_serif_family("DejaVu Sans");
        Arc::new(db)
    })
    .clone()
}

/// `svg` rasterised to PNG bytes.
pub fn rasterise(svg: &str) -> Result<Vec<u8>, String> {
    let options = usvg::Options {
        font_family: "DejaVu Sans".into(),
        fontdb: font_database(),
        ..usvg::Options::default()
    };
    let tree = usvg::Tree::from_str(svg, &options).map_err(|e| e.to_string())?;
    let size = tree.size().to_int_size();
    let mut pixmap = tiny_skia::Pixmap::new(size.width(), size.height())
        .ok_or_else(|| format!("cannot draw a {}×{} image", size.width(), size.height()))?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(&tree, tiny_skia::Transform::default(), &mut pixmap.as_mut());
    pixmap.encode_png().map_err(|e| e.to_string())
}

/// Writes `stem.svg` and `stem.png` from one SVG text.
fn write_both(stem: &Path, svg: &str) -> Result<(), String> {
    let svg_path = stem.with_extension("svg");
    std::fs::write(&svg_path, svg).map_err(|e| format!("{}: {e}", svg_path.display()))?;
    let png_path = stem.with_extension("png");
    let png = rasterise(svg).map_err(|e| format!("{}: {e}", png_path.display()))?;
    std::fs::write(&png_path, png).map_err(|e| format!("{}: {e}", png_path.display()))
}

/// Writes `stem.png` and `stem.svg`: the panels stacked, over time `t`.
/// A series with no finite value is left out, and so is a panel left with
/// no series; a figure left with no panel is not written (returns false).
pub fn figure(stem: &Path, title: &str, t: &[f64], panels: &[Panel]) -> Result<bool, String> {
    figure_noted(stem, title, &Notes::default(), t, panels)
}

/// What a figure marks beyond its data.
#[derive(Debug, Clone, Copy, Default)]
pub struct Notes<'a> {
    /// A note under the title (e.g. how many ticks failed).
    pub note: Option<&'a str>,
    /// `(time, label)` of each event, drawn as a vertical line through
    /// every panel and labelled in the first (a program's transitions,
    /// labelled with the phase entered).
    pub marks: &'a [(f64, String)],
}

/// [`figure`] with [`Notes`].
pub fn figure_noted(
    stem: &Path,
    title: &str,
    notes: &Notes,
    t: &[f64],
    panels: &[Panel],
) -> Result<bool, String> {
    let note = notes.note;
    fonts();
    let panels: Vec<Panel> = panels
        .iter()
        .map(|p| Panel {
            series: p
                .series
                .iter()
                .filter(|(_, v)| v.iter().any(|x| x.is_finite()))
                .cloned()
                .collect(),
            ..p.clone()
        })
        .filter(|p| !p.series.is_empty())
        .collect();
    if panels.is_empty() {
        return Ok(false);
    }
    let heights: Vec<u32> = panels
        .iter()
        .map(|p| {
            let rows = (p.series.len() + p.limits.len()) as u32;
            (70 + LEGEND_ROW * rows).max(260)
        })
        .collect();
    let head = if note.is_some() { 70 } else { 50 };
    let height = head + heights.iter().sum::<u32>();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        draw(root, title, notes, head, t, &panels, &heights).map_err(|e| e.to_string())?;
    }
    write_both(stem, &svg)?;
    Ok(true)
}

/// Writes a figure that only says `message` (a run without data).
pub fn message_figure(stem: &Path, title: &str, message: &str) -> Result<(), String> {
    fonts();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 300)).into_drawing_area();
        let draw = || -> Result<(), DrawingAreaErrorKind<_>> {
            root.fill(&WHITE)?;
            let centre = Pos::new(HPos::Center, VPos::Center);
            root.draw(&Text::new(
                title.to_string(),
                (WIDTH as i32 / 2, 30),
                ("sans-serif", 24)
                    .into_font()
                    .into_text_style(&root)
                    .pos(centre),
            ))?;
            root.draw(&Text::new(
                message.to_string(),
                (WIDTH as i32 / 2, 160),
                ("sans-serif", 20)
                    .into_font()
                    .into_text_style(&root)
                    .color(&RGBColor(180, 30, 30))
                    .pos(centre),
            ))?;
            root.present()
        };
        draw().map_err(|e| e.to_string())?;
    }
    write_both(stem, &svg)
}

/// An axis label with as many digits as the axis's span needs.
fn tick_label(v: f64, span: f64) -> String {
    if v == 0.0 || v.abs() < 1e-9 * span.abs() {
        return "0".into();
    }
    let scale = v.abs().max(span.abs());
    if !(1e-3..1e4).contains(&scale) {
        format!("{v:.2e}")
    } else {
        let digits = (2.0 - span.abs().max(1e-12).log10().floor()).clamp(0.0, 6.0) as usize;
        format!("{v:.digits$}")
    }
}

/// A legend's line sample from `x0` to `x1` at `y`, dashed like its series.
fn sample_line<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (x0, x1, y): (i32, i32, i32),
    colour: RGBColor,
    dash: Option<(u32, u32)>,
    width: u32,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let style = colour.stroke_width(width);
    match dash {
        None => area.draw(&PathElement::new(vec![(x0, y), (x1, y)], style)),
        Some((on, off)) => {
            let mut x = x0;
            while x < x1 {
                let end = (x + on as i32).min(x1);
                area.draw(&PathElement::new(vec![(x, y), (end, y)], style))?;
                x = end + off as i32;
            }
            Ok(())
        }
    }
}

/// Shortens `s` to `n` characters with an ellipsis.
fn shorten(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        let mut out: String = s.chars().take(n - 1).collect();
        out.push('…');
        out
    }
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    notes: &Notes,
    head: u32,
    t: &[f64],
    panels: &[Panel],
    heights: &[u32],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let centre = Pos::new(HPos::Center, VPos::Center);
    root.draw(&Text::new(
        title.to_string(),
        (WIDTH as i32 / 2, 24),
        ("sans-serif", 24)
            .into_font()
            .into_text_style(&root)
            .pos(centre),
    ))?;
    if let Some(note) = notes.note {
        root.draw(&Text::new(
            note.to_string(),
            (WIDTH as i32 / 2, 52),
            ("sans-serif", 16)
                .into_font()
                .into_text_style(&root)
                .color(&RGBColor(180, 30, 30))
                .pos(centre),
        ))?;
    }
    let (_, mut rest) = root.split_vertically(head);
    let (t0, t1) = (
        t.first().copied().unwrap_or(0.0),
        t.last().copied().unwrap_or(1.0),
    );
    for (k, (panel, &h)) in panels.iter().zip(heights).enumerate() {
        let (area, below) = rest.split_vertically(h);
        rest = below;
        let (plot, legend) = area.split_horizontally(WIDTH - LEGEND_WIDTH);
        let finite = panel
            .series
            .iter()
            .flat_map(|(_, v)| v.iter().copied())
            .chain(panel.limits.iter().map(|(_, y)| *y))
            .filter(|v| v.is_finite());
        let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
        let pad = ((hi - lo) * 0.05).max(1e-9 * hi.abs().max(1.0));
        let mut chart = ChartBuilder::on(&plot)
            .caption(&panel.title, ("sans-serif", 17))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(t0..t1.max(t0 + 1e-9), (lo - pad)..(hi + pad))?;
        chart
            .configure_mesh()
            .y_label_formatter(&|v| tick_label(*v, hi - lo))
            .x_desc("t (s)")
            .y_desc(panel.y_label.as_str())
            .label_style(("sans-serif", 13))
            .light_line_style(RGBColor(246, 246, 246))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()?;
        for (_, y) in &panel.limits {
            chart.draw_series(DashedLineSeries::new(
                [(t0, *y), (t1, *y)],
                7,
                5,
                LIMIT_COLOUR.stroke_width(1),
            ))?;
        }
        for (at, label) in notes.marks {
            let (bottom, top) = (lo - pad, hi + pad);
            chart.draw_series(DashedLineSeries::new(
                [(*at, bottom), (*at, top)],
                4,
                4,
                MARK_COLOUR.stroke_width(1),
            ))?;
            if k == 0 {
                let style = ("sans-serif", 12)
                    .into_font()
                    .into_text_style(&plot)
                    .color(&MARK_COLOUR)
                    .pos(Pos::new(HPos::Left, VPos::Top));
                chart.draw_series(std::iter::once(Text::new(
                    format!(" {label}"),
                    (*at, top),
                    style,
                )))?;
            }
        }
        for (i, (_, values)) in panel.series.iter().enumerate() {
            let points: Vec<(f64, f64)> = t
                .iter()
                .zip(values)
                .filter(|(_, v)| v.is_finite())
                .map(|(a, b)| (*a, *b))
                .collect();
            let (colour, dash) = style(i);
            match dash {
                None => {
                    chart.draw_series(LineSeries::new(points, colour.stroke_width(2)))?;
                }
                Some((on, off)) => {
                    chart.draw_series(DashedLineSeries::new(
                        points,
                        on,
                        off,
                        colour.stroke_width(2),
                    ))?;
                }
            }
        }
        let left = Pos::new(HPos::Left, VPos::Center);
        let text = ("sans-serif", 14)
            .into_font()
            .into_text_style(&legend)
            .pos(left);
        let mut y = 45;
        for (i, (name, _)) in panel.series.iter().enumerate() {
            let (colour, dash) = style(i);
            sample_line(&legend, (6, 36, y), colour, dash, 2)?;
            legend.draw(&Text::new(shorten(name, 34), (44, y), text.clone()))?;
            y += LEGEND_ROW as i32;
        }
        for (k, (name, _)) in panel.limits.iter().enumerate() {
            if panel.limits[..k].iter().any(|(n, _)| n == name) {
                continue;
            }
            sample_line(&legend, (6, 36, y), LIMIT_COLOUR, Some((7, 5)), 1)?;
            legend.draw(&Text::new(shorten(name, 34), (44, y), text.clone()))?;
            y += LEGEND_ROW as i32;
        }
    }
    root.present()?;
    Ok(())
}

/// The figures of one run, into `dir`; returns the stems written. Every
/// run: `tasks` (each task's value against its desired value, its residual
/// and score) and `joints` (positions and velocities within their limits,
/// normalised to [-1, 1]). With a grasp, the paper's: `fig3_velocity_norms`
/// (`‖J_i q̇_i‖`), `fig4_manipulability` ((9) and (12)) and
/// `fig5_constraints` (velocities, scores, obstacle distance and heights,
/// with the obstacle's radius and the height limits).
///
/// `limits` are the robot's joints, `(name, soft lower, soft upper,
/// velocity limit)`, a limit a joint does not have infinite (a continuous
/// joint's velocity is drawn, its position not); `grasp` says whether the
/// spec has one. A run whose
/// ticks all failed gets a `tasks` figure that says so and no other; one
/// where some failed says how many under each title.
pub fn plot_run(
    dir: &Path,
    name: &str,
    s: &Timeseries,
    tasks: &[RecordedTask],
    limits: &[(String, f64, f64, f64)],
    grasp: bool,
    marks: &[(f64, String)],
) -> Result<Vec<&'static str>, String> {
    let t = s.column("t").unwrap_or_default();
    let failed = s
        .column("failed")
        .unwrap_or_default()
        .iter()
        .filter(|f| **f > 0.5)
        .count();
    if failed > 0 && failed == s.rows.len() {
        message_figure(
            &dir.join("tasks"),
            &format!("{name}: tasks"),
            &format!("all {failed} ticks failed: no data (summary.json's first_failure says why)"),
        )?;
        return Ok(vec!["tasks"]);
    }
    let note = (failed > 0).then(|| {
        format!(
            "{failed} of {} ticks failed (the robot was stopped; no task data then)",
            s.rows.len()
        )
    });
    let note = &Notes {
        note: note.as_deref(),
        marks,
    };
    let mut written = Vec::new();
    let mut keep = |stem: &'static str, wrote: bool| {
        if wrote {
            written.push(stem);
        }
    };
    keep("tasks", task_figure(dir, name, note, s, tasks, &t)?);
    keep("joints", joint_figure(dir, name, note, s, limits, &t)?);
    if !grasp {
        return Ok(written);
    }
    let c = |n: &str| s.column(n).unwrap_or_default();
    let series = |pairs: &[(&str, &str)]| {
        pairs
            .iter()
            .map(|(label, col)| (label.to_string(), c(col)))
            .collect()
    };
    let wrote = figure_noted(
        &dir.join("fig3_velocity_norms"),
        &format!("{name}: ‖J₁q̇₁‖ and ‖J₂q̇₂‖ (Fig. 3)"),
        note,
        &t,
        &[
            Panel::new(
                "spatial twists in the torso frame (rigid-body consistent)",
                "‖J q̇‖",
                series(&[
                    ("‖J₁q̇₁‖ (left)", "j1_qdot1_spatial"),
                    ("‖J₂q̇₂‖ (right)", "j2_qdot2_spatial"),
                ]),
            ),
            Panel::new(
                "each gripper origin's own velocity",
                "‖J q̇‖",
                series(&[
                    ("‖J₁q̇₁‖ (left)", "j1_qdot1_origin"),
                    ("‖J₂q̇₂‖ (right)", "j2_qdot2_origin"),
                ]),
            ),
        ],
    )?;
    keep("fig3_velocity_norms", wrote);
    let wrote = figure_noted(
        &dir.join("fig4_manipulability"),
        &format!("{name}: manipulability (Fig. 4)"),
        note,
        &t,
        &[
            Panel::new(
                "per arm, (9) in the torso frame",
                "γₘ",
                series(&[
                    ("left", "manipulability_left"),
                    ("right", "manipulability_right"),
                ]),
            ),
            Panel::new(
                "dual-arm (12), 6-D",
                "vol(E₁∩E₂)",
                series(&[("6-D", "dual_arm_manipulability")]),
            ),
            Panel::new(
                "dual-arm (12), translational",
                "vol(E₁∩E₂)",
                series(&[("3-D", "dual_arm_manipulability_translational")]),
            ),
        ],
    )?;
    keep("fig4_manipulability", wrote);
    let mut obstacles = Panel::new(
        "obstacle distance (world floor plane)",
        "m",
        s.ending_with("/distance"),
    );
    let mut heights = Panel::new(
        "gripper heights (world z)",
        "m",
        series(&[
            ("height left", "height_left"),
            ("height right", "height_right"),
        ]),
    );
    for task in tasks {
        if let Some(y) = task.limit {
            if task.obstacle {
                obstacles = obstacles.limit(&format!("{} radius", task.name), y);
            } else {
                heights = heights.limit(&format!("{} max", task.name), y);
            }
        }
    }
    let wrote = figure_noted(
        &dir.join("fig5_constraints"),
        &format!("{name}: constraints (Fig. 5)"),
        note,
        &t,
        &[
            Panel::new(
                "virtual joint and base velocities",
                "norm",
                series(&[("‖χ̇‖", "chi_dot_norm"), ("base speed", "base_speed")]),
            ),
            Panel::new("constraint scores ‖w ν‖", "score", s.ending_with("/score")),
            obstacles,
            heights,
        ],
    )?;
    keep("fig5_constraints", wrote);
    Ok(written)
}

/// Each task's value (a scalar, else the norm) against its desired value,
/// its residual, and the soft tasks' scores.
fn task_figure(
    dir: &Path,
    name: &str,
    note: &Notes,
    s: &Timeseries,
    tasks: &[RecordedTask],
    t: &[f64],
) -> Result<bool, String> {
    let c = |n: &str| s.column(n).unwrap_or_default();
    let mut panels: Vec<Panel> = tasks
        .iter()
        .filter(|task| task.comparable)
        .map(|task| {
            Panel::new(
                &format!("{}: value γ and desired value γ_d", task.column),
                "γ (a norm for several rows)",
                vec![
                    ("γ".into(), c(&format!("{}/value", task.column))),
                    ("γ_d".into(), c(&format!("{}/desired", task.column))),
                ],
            )
        })
        .collect();
    panels.push(Panel::new(
        "residuals: how far each task is from holding γ ⋈ γ_d",
        "residual",
        s.ending_with("/residual"),
    ));
    let scores = s
        .ending_with("/score")
        .into_iter()
        .filter(|(_, v)| v.iter().any(|x| x.abs() > 1e-9))
        .collect();
    panels.push(Panel::new(
        "scores ‖w ν‖ of the soft tasks",
        "score",
        scores,
    ));
    let title = format!("{name}: tasks");
    figure_noted(&dir.join("tasks"), &title, note, t, &panels)
}

/// Joint positions within their soft limits (the joints with both finite)
/// and velocities within their limits (every joint with a finite one,
/// continuous joints included), both normalised to [-1, 1], with the
/// limits drawn.
fn joint_figure(
    dir: &Path,
    name: &str,
    note: &Notes,
    s: &Timeseries,
    limits: &[(String, f64, f64, f64)],
    t: &[f64],
) -> Result<bool, String> {
    let mut positions = Vec::new();
    let mut velocities = Vec::new();
    for (joint, lo, hi, vmax) in limits {
        let bounded = lo.is_finite() && hi.is_finite() && hi > lo;
        if let Some(q) = bounded.then(|| s.column(&format!("q/{joint}"))).flatten() {
            let mid = 0.5 * (lo + hi);
            let half = 0.5 * (hi - lo);
            positions.push((joint.clone(), q.iter().map(|x| (x - mid) / half).collect()));
        }
        let limited = vmax.is_finite() && *vmax > 0.0;
        if let Some(v) = limited.then(|| s.column(&format!("qd/{joint}"))).flatten() {
            velocities.push((joint.clone(), v.iter().map(|x| x / vmax).collect()));
        }
    }
    let title = format!("{name}: joints");
    figure_noted(
        &dir.join("joints"),
        &title,
        note,
        t,
        &[
            Panel::new(
                "positions in their soft limits (−1 lower, 1 upper)",
                "normalised q",
                positions,
            )
            .limit("soft limit", 1.0)
            .limit("soft limit", -1.0),
            Panel::new(
                "velocities in their limits (±1 at the limit)",
                "q̇ / q̇_max",
                velocities,
            )
            .limit("velocity limit", 1.0)
            .limit("velocity limit", -1.0),
        ],
    )
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests fail by panicking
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
}
