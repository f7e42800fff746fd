//! The rollover chart as the paper draws it: a polar chart (σ around, 0° = front
//! uphill at the top, clockwise positive; β radial) and the Cartesian β-vs-σ chart side
//! by side. SVG or PNG by the file's extension. An adapter at the edge: it writes files.

pub use rollwatch_io::event_file::{EventRow, EventSeries};
use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use rollwatch_core::envelope::Envelope;

const WIDTH: u32 = 1500;
const HEIGHT: u32 = 760;
const FONT: &str = "sans-serif";
const BETA1_COLOUR: RGBColor = RGBColor(200, 30, 30);
const BETA2_COLOUR: RGBColor = RGBColor(20, 70, 190);
const GRID_COLOUR: RGBColor = RGBColor(200, 200, 200);

/// Why a chart could not be drawn.
#[derive(Debug)]
pub struct PlotError(pub String);

impl std::fmt::Display for PlotError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for PlotError {}

fn err<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError(e.to_string())
}

/// A value-against-value chart's grid and axis labels, drawn in the charts' one style
/// (whole-number labels, no minor lines).
fn draw_grid<DB: DrawingBackend>(
    mut mesh: plotters::chart::MeshStyle<
        '_,
        '_,
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
        DB,
    >,
) -> Result<(), PlotError> {
    mesh.x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(GRID_COLOUR)
        .draw()
        .map_err(err)
}

/// The top of a chart's y axis with room above `data_top` for a legend of `entries`
/// lines in its upper corner, on a plot about `plot_px` high: the legend sits in that
/// band, where no curve is (it sat on β1/β2 near σ = ±180° and on the suspension's
/// curves).
fn with_legend_room(data_top: f64, entries: usize, plot_px: f64) -> f64 {
    // Each entry about 20 px, the box's padding 24 px; at most half the plot.
    let frac = ((entries as f64 * 20.0 + 24.0) / plot_px).min(0.5);
    data_top / (1.0 - frac)
}

/// The charts' legend box, where `at` says.
fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    at: SeriesLabelPosition,
) -> Result<(), PlotError> {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 14))
        .draw()
        .map_err(err)
}

/// A chart file that could not be written, named.
fn written<E: std::fmt::Display>(path: &Path, e: E) -> PlotError {
    PlotError(format!("{}: cannot write the chart: {e}", path.display()))
}

/// Draws with `$draw(&root)` on an SVG or a PNG backend of `$size`, by the path's
/// extension, and writes the file: the one dispatch every chart shares.
macro_rules! render {
    ($path:expr, $size:expr, $draw:expr) => {{
        let path: &Path = $path;
        let format = chart_format(path)?;
        ensure_font()?;
        match format {
            ChartFormat::Svg => {
                let root = SVGBackend::new(path, $size).into_drawing_area();
                $draw(&root)?;
                root.present().map_err(|e| written(path, e))
            }
            ChartFormat::Png => {
                let root = BitMapBackend::new(path, $size).into_drawing_area();
                $draw(&root)?;
                root.present().map_err(|e| written(path, e))
            }
        }
    }};
}

/// Fonts looked for, in order, when `ROLLWATCH_FONT` does not name one.
const FONT_PATHS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/freefont/FreeSans.ttf",
];

/// Registers a TrueType font with plotters once per process (text layout needs one).
fn ensure_font() -> Result<(), PlotError> {
    static LOADED: OnceLock<Result<(), String>> = OnceLock::new();
    LOADED
        .get_or_init(|| {
            let env = std::env::var("ROLLWATCH_FONT").ok();
            let candidates = env.iter().map(String::as_str).chain(FONT_PATHS.iter().copied());
            for path in candidates {
                if let Ok(bytes) = std::fs::read(path) {
                    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                    for style in [FontStyle::Normal, FontStyle::Bold] {
                        plotters::style::register_font(FONT, style, bytes)
                            .map_err(|_| format!("{path}: not a usable TrueType font"))?;
                    }
                    return Ok(());
                }
            }
            Err(format!(
                "plotting needs a TrueType font and none was found (looked in {}); install fonts-dejavu-core or set ROLLWATCH_FONT=/path/to/font.ttf",
                FONT_PATHS.join(", ")
            ))
        })
        .clone()
        .map_err(PlotError)
}

/// The chart formats, by file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChartFormat {
    Svg,
    Png,
}

/// The format a plot path asks for; an error naming the path otherwise. Checked before
/// any work is done, so a typo does not cost an envelope generation.
/// The chart's format by its file's extension, once its folder is known to exist (said
/// before any work is done).
pub fn chart_format(path: &Path) -> Result<ChartFormat, PlotError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if !dir.is_dir() {
            return Err(PlotError(format!(
                "{}: cannot write the chart: no folder {}",
                path.display(),
                dir.display()
            )));
        }
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("svg") => Ok(ChartFormat::Svg),
        Some("png") => Ok(ChartFormat::Png),
        _ => Err(PlotError(format!(
            "{}: the plot file must end in .svg or .png",
            path.display()
        ))),
    }
}

/// Draws the envelope to `path` (.svg or .png).
/// The envelope's chart; `state` names the implement's state in the title (a stateful
/// implement: "hitch 100 %, fill 100 %", "state unknown …").
pub fn write_chart(env: &Envelope, state: Option<&str>, path: &Path) -> Result<(), PlotError> {
    let title = chart_title(env, state);
    render!(path, (WIDTH, HEIGHT), |root| draw(env, &title, root))
}

/// A title naming what is drawn, the implement's state with it.
pub fn chart_title(env: &Envelope, state: Option<&str>) -> String {
    let m = &env.meta;
    let model = match m.model {
        rollwatch_core::vehicle::ModelKind::A => format!(
            "model A (rigid tyres; β2 with the body {})",
            match m.pivot {
                rollwatch_core::model::rigid::PivotCase::Stop => "at the bump stop",
                rollwatch_core::model::rigid::PivotCase::Zero => "not pivoted",
            }
        ),
        rollwatch_core::vehicle::ModelKind::B => "model B (deformable tyres)".to_string(),
        rollwatch_core::vehicle::ModelKind::C => "model C (suspended front axle)".to_string(),
        rollwatch_core::vehicle::ModelKind::Triangle => "stability triangle".to_string(),
    };
    format!(
        "Rollover envelope — {} — {} — implement: {}{}",
        m.vehicle_name,
        model,
        m.implement.as_deref().unwrap_or("none"),
        state.map_or(String::new(), |s| format!(" ({s})"))
    )
}

fn draw<DB: DrawingBackend>(
    env: &Envelope,
    title: &str,
    root: &DrawingArea<DB, Shift>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let root = root
        .titled(title, (FONT, 22).into_font().style(FontStyle::Bold))
        .map_err(err)?;
    let (left, right) = root.split_horizontally(HEIGHT - 40);
    draw_polar(env, &left)?;
    draw_cartesian(env, &right)?;
    Ok(())
}

/// Radial extent of the polar chart: the largest β2 rounded up to 10°.
fn beta_extent(env: &Envelope) -> f64 {
    let max = env
        .nodes()
        .map(|(_, n)| n.beta1_deg.max(n.beta2_deg))
        .fold(0.0, f64::max);
    ((max / 10.0).ceil() * 10.0).clamp(10.0, 90.0)
}

/// Chart coordinates of (σ, β) as the operator's display draws them, seen from the seat:
/// σ = 0 (front uphill) up, σ = +90° (left side uphill) on the left.
fn polar_xy(sigma_deg: f64, beta_deg: f64) -> (f64, f64) {
    let s = sigma_deg.to_radians();
    (-beta_deg * s.sin(), beta_deg * s.cos())
}

/// The spoke along which the ring labels stand clear of both curves: the one whose
/// nearest curve, within ±8° of it (a label's width), is farthest from every ring.
fn quiet_spoke(env: &Envelope, r: f64) -> f64 {
    let rings: Vec<f64> = (1..=(r / 10.0) as usize).map(|k| 10.0 * k as f64).collect();
    let gap_at = |s: f64| {
        let l = env.limits_at(s);
        rings
            .iter()
            .flat_map(|ring| [(l.beta1_deg - ring).abs(), (l.beta2_deg - ring).abs()])
            .fold(f64::INFINITY, f64::min)
    };
    (0..72)
        .map(|k| -177.5 + 5.0 * k as f64)
        .map(|s| {
            let gap = (-16..=16)
                .map(|d| gap_at(s + 0.5 * d as f64))
                .fold(f64::INFINITY, f64::min);
            (s, gap)
        })
        .fold((22.5, f64::NEG_INFINITY), |best, c| {
            if c.1 > best.1 { c } else { best }
        })
        .0
}

fn draw_polar<DB: DrawingBackend>(
    env: &Envelope,
    area: &DrawingArea<DB, Shift>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let r = beta_extent(env);
    let pad = r * 0.16;
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .caption(
            "polar, seen from the seat: 0° front uphill, +90° left side uphill",
            (FONT, 16),
        )
        .build_cartesian_2d(-r - pad..r + pad, -r - pad..r + pad)
        .map_err(err)?;
    let grid = ShapeStyle::from(&GRID_COLOUR).stroke_width(1);
    let label = (FONT, 13).into_font().color(&BLACK);

    // Rings every 10° of slope, labelled along the spoke where no curve passes near.
    let label_spoke = quiet_spoke(env, r);
    let mut ring = 10.0;
    while ring <= r + 1e-9 {
        let pts: Vec<(f64, f64)> = (0..=360).map(|d| polar_xy(d as f64, ring)).collect();
        chart.draw_series(LineSeries::new(pts, grid)).map_err(err)?;
        let (x, y) = polar_xy(label_spoke, ring);
        chart
            .draw_series(std::iter::once(Text::new(
                format!("{ring:.0}°"),
                (x, y),
                label.clone().pos(Pos::new(HPos::Center, VPos::Center)),
            )))
            .map_err(err)?;
        ring += 10.0;
    }
    // Spokes every 30° of orientation, labelled at the rim.
    for k in 0..12 {
        let s = -180.0 + 30.0 * k as f64;
        chart
            .draw_series(LineSeries::new(vec![(0.0, 0.0), polar_xy(s, r)], grid))
            .map_err(err)?;
        let (x, y) = polar_xy(s, r + pad * 0.55);
        let text = if k == 0 {
            "±180°".to_string()
        } else {
            format!("{s:+.0}°")
        };
        chart
            .draw_series(std::iter::once(Text::new(
                text,
                (x - pad * 0.3, y + pad * 0.1),
                label.clone(),
            )))
            .map_err(err)?;
    }

    let curve = |which: fn(&rollwatch_core::envelope::NodeLimits) -> f64| -> Vec<(f64, f64)> {
        env.nodes().map(|(s, n)| polar_xy(s, which(n))).collect()
    };
    // The minima are dots on the curves and words in the legend (a label on the chart
    // would cross the other curve).
    let (m1, m2) = (env.min_beta1(), env.min_beta2());
    chart
        .draw_series(LineSeries::new(
            curve(|n| n.beta2_deg),
            BETA2_COLOUR.stroke_width(2),
        ))
        .map_err(err)?
        .label(format!(
            "β2: second wheel lifts (min {:.1}° at σ {:+.1}°)",
            m2.beta_deg, m2.sigma_deg
        ))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BETA2_COLOUR.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(
            curve(|n| n.beta1_deg),
            BETA1_COLOUR.stroke_width(2),
        ))
        .map_err(err)?
        .label(format!(
            "β1: first wheel lifts (min {:.1}° at σ {:+.1}°)",
            m1.beta_deg, m1.sigma_deg
        ))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BETA1_COLOUR.stroke_width(2)));
    for (min, colour) in [(m1, BETA1_COLOUR), (m2, BETA2_COLOUR)] {
        let (x, y) = polar_xy(min.sigma_deg, min.beta_deg);
        chart
            .draw_series(std::iter::once(Circle::new((x, y), 5, colour.filled())))
            .map_err(err)?;
    }
    legend(&mut chart, SeriesLabelPosition::LowerRight)
}

fn draw_cartesian<DB: DrawingBackend>(
    env: &Envelope,
    area: &DrawingArea<DB, Shift>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    // Two legend entries above the curves (the plot is about 480 px high).
    let top = with_legend_room(beta_extent(env), 2, 480.0);
    let mut chart = ChartBuilder::on(area)
        .margin(20)
        .caption("limit slope vs orientation", (FONT, 16))
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(-180.0..180.0, 0.0..top)
        .map_err(err)?;
    let mut mesh = chart.configure_mesh();
    mesh.x_desc("orientation on the slope σ (deg; 0 = front uphill, +90 = left side uphill)")
        .y_desc("slope angle β (deg)")
        .x_labels(13)
        .y_labels(10);
    draw_grid(mesh)?;
    chart
        .draw_series(LineSeries::new(
            env.nodes().map(|(s, n)| (s, n.beta1_deg)),
            BETA1_COLOUR.stroke_width(2),
        ))
        .map_err(err)?
        .label("β1: first wheel lifts")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BETA1_COLOUR.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(
            env.nodes().map(|(s, n)| (s, n.beta2_deg)),
            BETA2_COLOUR.stroke_width(2),
        ))
        .map_err(err)?
        .label("β2: second wheel lifts")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BETA2_COLOUR.stroke_width(2)));
    for (min, colour) in [
        (env.min_beta1(), BETA1_COLOUR),
        (env.min_beta2(), BETA2_COLOUR),
    ] {
        chart
            .draw_series(std::iter::once(Circle::new(
                (min.sigma_deg, min.beta_deg),
                5,
                colour.filled(),
            )))
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(Text::new(
                format!("{:.1}° at {:+.1}°", min.beta_deg, min.sigma_deg),
                (min.sigma_deg + 4.0, min.beta_deg - 1.0),
                (FONT, 13).into_font().color(&colour),
            )))
            .map_err(err)?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)
}

/// Min β1 of an envelope family against the hitch position, one line per fill (or one
/// line against the fill when the implement has no hitch): what the state costs.
pub fn write_family_chart(
    fam: &rollwatch_core::envelope::EnvelopeFamily,
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    render!(path, (1000, 650), |root| draw_family(fam, title, root))
}

fn draw_family<DB: DrawingBackend>(
    fam: &rollwatch_core::envelope::EnvelopeFamily,
    title: &str,
    root: &DrawingArea<DB, Shift>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let g = fam.grid();
    // x: the hitch when it has one, else the fill; one line per value of the other.
    let by_hitch = g.hitch_nodes > 1;
    let (lines, points) = if by_hitch {
        (g.fill_nodes, g.hitch_nodes)
    } else {
        (1, g.fill_nodes)
    };
    let at = |line: usize, k: usize| if by_hitch { (k, line) } else { (0, k) };
    let values: Vec<Vec<(f64, f64)>> = (0..lines)
        .map(|l| {
            (0..points)
                .map(|k| {
                    let (i, j) = at(l, k);
                    let st = g.state(i, j);
                    let x = if by_hitch { st.hitch_pct } else { st.fill_pct };
                    (x, fam.member_minima(i, j).0.beta_deg)
                })
                .collect()
        })
        .collect();
    let all = values.iter().flatten().map(|p| p.1);
    let lo = all.clone().fold(f64::INFINITY, f64::min);
    let hi = all.fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = ((lo - 1.0).floor(), (hi + 1.0).ceil());
    let mut chart = ChartBuilder::on(root)
        .margin(25)
        .caption(title, (FONT, 20))
        .x_label_area_size(50)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..100.0, lo..hi)
        .map_err(err)?;
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(if by_hitch {
        "hitch position (%; 0 = fully lowered, 100 = fully raised)"
    } else {
        "payload fill (%)"
    })
    .y_desc("smallest slope at which a wheel lifts, min β1 over σ (deg)");
    draw_grid(mesh)?;
    for (l, pts) in values.iter().enumerate() {
        let shade = if lines > 1 {
            l as f64 / (lines - 1) as f64
        } else {
            1.0
        };
        let colour = RGBColor(
            (40.0 + 160.0 * shade) as u8,
            (110.0 - 80.0 * shade) as u8,
            (190.0 - 160.0 * shade) as u8,
        );
        let label = if by_hitch && g.fill_nodes > 1 {
            format!("payload {:.0} % full", g.state(0, l).fill_pct)
        } else {
            "min β1".to_string()
        };
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))
            .map_err(err)?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))
            .map_err(err)?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)
}

/// Renders a terminal screen (a ratatui buffer) to a PNG, cell by cell: for screenshots
/// of the display in the documentation and its tests.
pub fn write_terminal_png(buf: &ratatui::buffer::Buffer, path: &Path) -> Result<(), PlotError> {
    use ratatui::style::Color as C;
    ensure_font()?;
    let (cw, ch) = (10i32, 20i32);
    let area = buf.area;
    let (w, h) = (
        area.width as u32 * cw as u32,
        area.height as u32 * ch as u32,
    );
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    let rgb = |c: C, default: RGBColor| -> RGBColor {
        match c {
            C::Reset => default,
            C::Black => RGBColor(0, 0, 0),
            C::Red => RGBColor(220, 30, 30),
            C::Green => RGBColor(30, 170, 60),
            C::Yellow => RGBColor(240, 210, 20),
            C::Blue => RGBColor(60, 110, 230),
            C::Magenta => RGBColor(190, 40, 190),
            C::Cyan => RGBColor(30, 180, 190),
            C::Gray => RGBColor(190, 190, 190),
            C::DarkGray => RGBColor(110, 110, 110),
            C::White => RGBColor(250, 250, 250),
            C::Rgb(r, g, b) => RGBColor(r, g, b),
            _ => default,
        }
    };
    root.fill(&RGBColor(20, 20, 20)).map_err(err)?;
    for y in 0..area.height {
        for x in 0..area.width {
            let cell = &buf[(x, y)];
            let reversed = cell.modifier.contains(ratatui::style::Modifier::REVERSED);
            let (mut fg, mut bg) = (
                rgb(cell.fg, RGBColor(230, 230, 230)),
                rgb(cell.bg, RGBColor(20, 20, 20)),
            );
            if reversed {
                std::mem::swap(&mut fg, &mut bg);
            }
            let (px, py) = (x as i32 * cw, y as i32 * ch);
            root.draw(&Rectangle::new([(px, py), (px + cw, py + ch)], bg.filled()))
                .map_err(err)?;
            let sym = cell.symbol();
            if sym == "█" {
                root.draw(&Rectangle::new([(px, py), (px + cw, py + ch)], fg.filled()))
                    .map_err(err)?;
            } else if !sym.trim().is_empty() {
                let style = (FONT, 17).into_font().color(&fg);
                root.draw(&Text::new(sym.to_string(), (px, py + 1), style))
                    .map_err(err)?;
            }
        }
    }
    root.present().map_err(err)
}

/// One curve of the suspension chart: its label and (roll deg, moment kN·m) points.
pub struct MomentCurve {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Dashed: the other heave reading, drawn for comparison.
    pub dashed: bool,
}

/// The roll characteristic of the front suspension, moment against relative roll for
/// several front loads — the paper's Figure 15 — to `path` (.svg or .png).
pub fn write_suspension_chart(
    title: &str,
    curves: &[MomentCurve],
    path: &Path,
) -> Result<(), PlotError> {
    render!(path, (1000, 700), |root| draw_moments(title, curves, root))
}

fn draw_moments<DB: DrawingBackend>(
    title: &str,
    curves: &[MomentCurve],
    area: &DrawingArea<DB, Shift>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    area.fill(&WHITE).map_err(err)?;
    let x_max = curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.0))
        .fold(0.0f64, f64::max);
    let y_max = with_legend_room(
        curves
            .iter()
            .flat_map(|c| c.points.iter().map(|p| p.1))
            .fold(0.0f64, f64::max)
            * 1.05,
        curves.len(),
        560.0,
    );
    let mut chart = ChartBuilder::on(area)
        .margin(20)
        .caption(title, (FONT, 18))
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..x_max.max(0.1), 0.0..y_max.max(0.1))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("roll of the body relative to the front wheels (deg)")
        .y_desc("suspension roll moment (kN·m)")
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(GRID_COLOUR)
        .draw()
        .map_err(err)?;
    let palette = [
        RGBColor(20, 70, 190),
        RGBColor(200, 30, 30),
        RGBColor(30, 140, 60),
        RGBColor(150, 60, 170),
        RGBColor(210, 120, 0),
        RGBColor(60, 60, 60),
    ];
    let mut solid = 0;
    for c in curves {
        let colour = palette[solid % palette.len()];
        let style = colour.stroke_width(2);
        if c.dashed {
            // The comparison curve shares the colour of the solid one before it.
            let colour = palette[(solid + palette.len() - 1) % palette.len()];
            chart
                .draw_series(DashedLineSeries::new(
                    c.points.iter().copied(),
                    6,
                    4,
                    colour.stroke_width(1),
                ))
                .map_err(err)?
                .label(c.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(1))
                });
        } else {
            solid += 1;
            chart
                .draw_series(LineSeries::new(c.points.iter().copied(), style))
                .map_err(err)?
                .label(c.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    Ok(())
}

/// Draws an event (.svg or .png): β, β_eff and β1 against time above, the margin and the
/// level below, every trigger a vertical line with its name — the picture an
/// investigator wants first.
pub fn write_event_chart(ev: &EventSeries, path: &Path) -> Result<(), PlotError> {
    render!(path, (WIDTH, HEIGHT), |root| draw_event(ev, root))
}

fn draw_event<DB: DrawingBackend>(
    ev: &EventSeries,
    root: &DrawingArea<DB, Shift>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let root = root
        .titled(&ev.title, (FONT, 22).into_font().style(FontStyle::Bold))
        .map_err(err)?;
    let (top, bottom) = root.split_vertically(HEIGHT * 3 / 5);
    let t_max = ev.rows.last().map_or(1.0, |r| r.0).max(1.0);
    let finite = |v: f64| v.is_finite().then_some(v);
    let angle_max = ev
        .rows
        .iter()
        .flat_map(|r| [r.1, r.2, r.3])
        .filter(|v| v.is_finite())
        .fold(10.0f64, f64::max);
    let angle_max = ((angle_max / 10.0).ceil() * 10.0).min(180.0);
    let mut chart = ChartBuilder::on(&top)
        .margin(12)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, 0.0..angle_max)
        .map_err(err)?;
    let mut mesh = chart.configure_mesh();
    mesh.x_desc("t (s)").y_desc("slope (°)");
    draw_grid(mesh)?;
    let series = |f: fn(&EventRow) -> f64| -> Vec<Vec<(f64, f64)>> {
        // Gaps (NaN: blind) split a line.
        let mut out = vec![Vec::new()];
        for r in &ev.rows {
            match finite(f(r)) {
                Some(v) => out.last_mut().unwrap().push((r.0, v)),
                None if !out.last().unwrap().is_empty() => out.push(Vec::new()),
                None => {}
            }
        }
        out
    };
    for (name, colour, f) in [
        (
            "β (slope)",
            BLUE,
            (|r: &(f64, f64, f64, f64, f64, u8)| r.1) as fn(&_) -> f64,
        ),
        ("β_eff (turning, braking)", RGBColor(0, 140, 0), |r| r.2),
        ("β1 (first wheel lifts)", RED, |r| r.3),
    ] {
        let mut first = true;
        for part in series(f) {
            let s = chart
                .draw_series(LineSeries::new(part, colour.stroke_width(2)))
                .map_err(err)?;
            if first {
                s.label(name).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
                first = false;
            }
        }
    }
    for (t, what) in &ev.triggers {
        chart
            .draw_series(LineSeries::new(
                vec![(*t, 0.0), (*t, angle_max)],
                BLACK.stroke_width(1),
            ))
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(Text::new(
                what.clone(),
                (*t, angle_max * 0.97),
                (FONT, 14).into_font(),
            )))
            .map_err(err)?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    let margin_max = ev
        .rows
        .iter()
        .map(|r| r.4)
        .filter(|v| v.is_finite())
        .fold(5.0f64, |a, b| a.max(b.abs()));
    let mut low = ChartBuilder::on(&bottom)
        .margin(12)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, -margin_max..margin_max)
        .map_err(err)?;
    let mut mesh = low.configure_mesh();
    mesh.x_desc("t (s)").y_desc("margin to lift (°)");
    draw_grid(mesh)?;
    for part in series(|r| r.4) {
        low.draw_series(LineSeries::new(part, BLACK.stroke_width(2)))
            .map_err(err)?;
    }
    // The level as a band along the bottom: OK green … DANGER red, FAULT grey, SETTLING blue.
    let colour = |l: u8| match l {
        0 => RGBColor(60, 170, 60),
        1 => RGBColor(230, 200, 0),
        2 => RGBColor(255, 140, 0),
        3 => RGBColor(220, 0, 0),
        5 => RGBColor(60, 110, 220),
        _ => RGBColor(140, 140, 140),
    };
    let h = margin_max * 0.08;
    low.draw_series(ev.rows.windows(2).map(|w| {
        Rectangle::new(
            [(w[0].0, -margin_max), (w[1].0, -margin_max + h)],
            colour(w[0].5).filled(),
        )
    }))
    .map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    /// The ring labels stand clear of both curves: on the paper's envelopes (bare and
    /// with the sprayer) no curve comes within a label's half height of any ring, ±8°
    /// of σ around the labels' spoke (a 13-px label is about 3° of slope tall at this
    /// chart's 4.3 px per degree).
    #[test]
    fn ring_labels_stand_clear_of_the_curves() {
        let cfg =
            rollwatch_io::config_source::load_from(&rollwatch_io::config_source::Origin::BuiltIn)
                .unwrap();
        for implement in [None, Some("sprayer".to_string())] {
            let env = rollwatch_core::envelope::Envelope::generate(
                &cfg,
                &rollwatch_core::envelope::EnvelopeRequest {
                    implement,
                    ..Default::default()
                },
            )
            .unwrap();
            let r = super::beta_extent(&env);
            let s = super::quiet_spoke(&env, r);
            let gap = (-16..=16)
                .map(|d| env.limits_at(s + 0.5 * f64::from(d)))
                .flat_map(|l| {
                    (1..=(r / 10.0) as usize).flat_map(move |k| {
                        let ring = 10.0 * k as f64;
                        [(l.beta1_deg - ring).abs(), (l.beta2_deg - ring).abs()]
                    })
                })
                .fold(f64::INFINITY, f64::min);
            assert!(gap >= 1.5, "spoke {s}: a curve {gap:.2}° from a ring label");
        }
    }
}
