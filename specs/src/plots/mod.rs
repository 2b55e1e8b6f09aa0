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

mod run;
#[cfg(test)]
mod tests;

pub use run::plot_run;
