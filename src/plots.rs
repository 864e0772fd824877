//! Figures (plotters), each written as SVG and PNG: line plots with bands
//! and threshold lines, heatmaps with counts, histograms. Colours: the
//! Okabe–Ito palette for lines (colour-blind safe), viridis for heatmaps.
//! Text uses the bundled DejaVu Sans, so PNGs render the same everywhere.

use std::path::Path;
use std::sync::Once;

use anyhow::Context;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontStyle;

/// Okabe & Ito (2008), colour-blind safe, black first.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
    RGBColor(240, 228, 66),
];

static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
static INIT: Once = Once::new();

fn init_fonts() {
    INIT.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
        let _ = plotters::style::register_font("sans-serif", FontStyle::Bold, FONT);
    });
}

/// A rendered figure: its file stem, caption and SVG text (for inlining).
pub struct Figure {
    pub name: String,
    pub caption: String,
    pub svg: String,
}

type Res = anyhow::Result<()>;

/// Something that draws itself on any backend.
pub trait Plot {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Res
    where
        DB::ErrorType: 'static;
}

/// Renders `plot` to DIR/NAME.svg and DIR/NAME.png.
pub fn save(dir: &Path, name: &str, caption: &str, size: (u32, u32), plot: &impl Plot) -> anyhow::Result<Figure> {
    init_fonts();
    if std::fs::symlink_metadata(dir).is_ok_and(|m| m.file_type().is_symlink()) {
        return Err(crate::exit::BadInput(format!(
            "{}: is a symbolic link; tcs never writes its figures through a link: remove it",
            dir.display()
        ))
        .into());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        plot.draw(&root)?;
        root.present()?;
    }
    tcs_campaign::fsio::write_file(&dir.join(format!("{name}.svg")), svg.as_bytes()).map_err(crate::input::fs_error)?;
    let png = dir.join(format!("{name}.png"));
    let tmp = tcs_campaign::fsio::temp_path_for(&png).map_err(crate::input::fs_error)?;
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        plot.draw(&root)?;
        root.present()?;
    }
    tcs_campaign::fsio::persist(tmp, &png).map_err(crate::input::fs_error)?;
    Ok(Figure { name: name.to_string(), caption: caption.to_string(), svg })
}

/// Grey of threshold lines.
const THRESHOLD: RGBColor = RGBColor(120, 120, 120);

/// A legend swatch: a short line in `c`.
fn swatch(c: RGBColor, width: u32) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(width))
}

/// The legend box every figure uses.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    pos: SeriesLabelPosition,
) -> Res
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .label_font(("sans-serif", 14))
        .position(pos)
        .draw()?;
    Ok(())
}

fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    // Values beyond ±1e300 are left out: a span over f64::MAX would make
    // the axis infinite (and the tick search endless).
    for v in vals.filter(|v| v.is_finite() && v.abs() <= 1e300) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 * (1.0 + lo.abs()) {
        let pad = 0.5 * (1.0 + lo.abs());
        return (lo - pad, hi + pad);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// A named polyline.
pub type Series = (String, Vec<(f64, f64)>);
/// A band (x, lo, hi) drawn in the colour of series `usize`.
pub type Band = (usize, Vec<(f64, f64, f64)>);

/// Lines (x, y) with optional shaded bands (x, lo, hi) and horizontal
/// threshold lines.
pub struct Lines {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    pub bands: Vec<Band>,
    pub thresholds: Vec<(String, f64)>,
    /// Draw markers at the points (for sparse data).
    pub markers: bool,
    /// Fixed y range.
    pub y_range: Option<(f64, f64)>,
    /// Legend in the lower right corner instead of the upper right.
    pub legend_lower: bool,
    /// Vertical markers at event times (a run's first-risk times and its
    /// end), labelled at the top; labels of nearby events are merged.
    pub events: Vec<(String, f64)>,
}

/// A run's events as markers: the first time of each risk, and why it
/// ended when that was not its planned duration.
pub fn run_events(metrics: &serde_json::Value) -> Vec<(String, f64)> {
    let mut ev: Vec<(String, f64)> = metrics["risks"]
        .as_object()
        .into_iter()
        .flatten()
        .filter_map(|(k, v)| Some((k.replace('_', " "), v.as_f64()?)))
        .collect();
    if let (Some(r), Some(t)) = (metrics["end_reason"].as_str(), metrics["final"]["t_s"].as_f64()) {
        let r = r.replace('_', " ");
        match ev.iter_mut().find(|e| e.0 == r) {
            // A mission-ending risk ends the run where it occurs.
            Some(e) => e.0 += ", end of run",
            None if r != "duration" => ev.push((format!("end: {r}"), t)),
            None => {}
        }
    }
    ev.sort_by(|a, b| a.1.total_cmp(&b.1));
    ev
}

/// Event markers: black dashes, apart from the series' colours and the grey
/// threshold lines.
const EVENT: RGBColor = RGBColor(0, 0, 0);

impl Plot for Lines {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Res
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let xs = self.series.iter().flat_map(|s| s.1.iter().map(|p| p.0));
        let (x0, x1) = range(xs);
        let (y0, y1) = self.y_range.unwrap_or_else(|| {
            range(
                self.series
                    .iter()
                    .flat_map(|s| s.1.iter().map(|p| p.1))
                    .chain(self.bands.iter().flat_map(|b| b.1.iter().flat_map(|p| [p.1, p.2])))
                    .chain(self.thresholds.iter().map(|t| t.1)),
            )
        });
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(72)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        for (si, band) in &self.bands {
            let c = PALETTE[si % PALETTE.len()].mix(0.1);
            let mut poly: Vec<(f64, f64)> = band.iter().map(|p| (p.0, p.2)).collect();
            poly.extend(band.iter().rev().map(|p| (p.0, p.1)));
            chart.draw_series(std::iter::once(Polygon::new(poly, c.filled())))?;
        }
        for (i, (name, pts)) in self.series.iter().enumerate() {
            let c = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))?
                .label(name.as_str())
                .legend(swatch(c, 2));
            if self.markers {
                chart.draw_series(pts.iter().map(|p| Circle::new(*p, 3, c.filled())))?;
            }
        }
        for (name, y) in &self.thresholds {
            chart
                .draw_series(LineSeries::new(vec![(x0, *y), (x1, *y)], THRESHOLD.stroke_width(1)))?
                .label(name.as_str())
                .legend(swatch(THRESHOLD, 1));
        }
        // Event markers: dashed verticals, labels merged when closer than
        // 6% of the time axis, stacked downwards from the top.
        let mut groups: Vec<(f64, Vec<String>)> = Vec::new();
        for (name, t) in &self.events {
            if !(*t >= x0 && *t <= x1) {
                continue;
            }
            match groups.last_mut() {
                Some((t0, names)) if (t - *t0) < 0.06 * (x1 - x0) => names.push(name.clone()),
                _ => groups.push((*t, vec![name.clone()])),
            }
        }
        for (gi, (t, names)) in groups.iter().enumerate() {
            let n = 40;
            let dashes = (0..n).step_by(2).map(|k| {
                let ya = y0 + (y1 - y0) * k as f64 / n as f64;
                let yb = y0 + (y1 - y0) * (k + 1) as f64 / n as f64;
                PathElement::new(vec![(*t, ya), (*t, yb)], EVENT.stroke_width(1))
            });
            // A number at the top of the marker (left of it near the right
            // edge), the words in the legend.
            let right = *t > x0 + 0.9 * (x1 - x0);
            let h = if right { HPos::Right } else { HPos::Left };
            let font = ("sans-serif", 15).into_font().color(&EVENT).pos(Pos::new(h, VPos::Top));
            let tag = format!(" {} ", gi + 1);
            chart.draw_series(std::iter::once(Text::new(tag, (*t, y1 - 0.01 * (y1 - y0)), font)))?;
            chart
                .draw_series(dashes)?
                .label(format!("{}: {} ({})", gi + 1, names.join(", "), fmt_time(*t)))
                .legend(swatch(EVENT, 1));
        }
        draw_legend(
            &mut chart,
            if self.legend_lower { SeriesLabelPosition::LowerRight } else { SeriesLabelPosition::UpperRight },
        )?;
        Ok(())
    }
}

/// A time for a label: "1.81 s", "428 s".
fn fmt_time(t: f64) -> String {
    if t < 10.0 {
        format!("{t:.2} s")
    } else if t < 100.0 {
        format!("{t:.1} s")
    } else {
        format!("{t:.0} s")
    }
}

/// A heatmap of probabilities on bin edges, each cell labelled.
pub struct Heat {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_edges: Vec<f64>,
    pub y_edges: Vec<f64>,
    /// values[ix][iy]: probability (None: no runs), and the cell's label.
    pub values: Vec<Vec<(Option<f64>, String)>>,
}

impl Plot for Heat {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Res
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let (main, bar) = root.split_horizontally(root.dim_in_pixel().0.saturating_sub(90));
        let (x0, x1) = (self.x_edges[0], *self.x_edges.last().unwrap());
        let (y0, y1) = (self.y_edges[0], *self.y_edges.last().unwrap());
        let mut chart = ChartBuilder::on(&main)
            .caption(&self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(72)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .draw()?;
        for (ix, col) in self.values.iter().enumerate() {
            for (iy, (p, label)) in col.iter().enumerate() {
                let (a, b) = ((self.x_edges[ix], self.y_edges[iy]), (self.x_edges[ix + 1], self.y_edges[iy + 1]));
                let color = match p {
                    Some(p) => ViridisRGB::get_color(*p),
                    None => RGBColor(230, 230, 230),
                };
                chart.draw_series(std::iter::once(Rectangle::new([a, b], color.filled())))?;
                chart.draw_series(std::iter::once(Rectangle::new([a, b], WHITE.stroke_width(1))))?;
                let text_color = if p.is_some_and(|p| p > 0.6) { BLACK } else { WHITE };
                let text_color = if p.is_none() { BLACK } else { text_color };
                let center = (0.5 * (a.0 + b.0), 0.5 * (a.1 + b.1));
                chart.draw_series(std::iter::once(Text::new(
                    label.clone(),
                    center,
                    ("sans-serif", 13).into_font().color(&text_color).pos(plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    )),
                )))?;
            }
        }
        // Colour bar 0..1.
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(50)
            .margin_bottom(60)
            .margin_right(10)
            .y_label_area_size(45)
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc("probability")
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .draw()?;
        let n = 50;
        cb.draw_series((0..n).map(|i| {
            let (a, b) = (i as f64 / n as f64, (i + 1) as f64 / n as f64);
            Rectangle::new([(0.0, a), (1.0, b)], ViridisRGB::get_color(0.5 * (a + b)).filled())
        }))?;
        Ok(())
    }
}

/// Histograms of several samples on shared bins, with a threshold line.
pub struct Hist {
    pub title: String,
    pub x_label: String,
    pub samples: Vec<(String, Vec<f64>)>,
    pub bins: usize,
    pub threshold: Option<(String, f64)>,
}

impl Plot for Hist {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Res
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let (x0, x1) =
            range(self.samples.iter().flat_map(|s| s.1.iter().copied()).chain(self.threshold.iter().map(|t| t.1)));
        let w = (x1 - x0) / self.bins as f64;
        let counts: Vec<Vec<u64>> = self
            .samples
            .iter()
            .map(|(_, v)| {
                let mut c = vec![0u64; self.bins];
                for x in v.iter().filter(|x| x.is_finite()) {
                    let k = (((x - x0) / w) as usize).min(self.bins - 1);
                    c[k] += 1;
                }
                c
            })
            .collect();
        let ymax = counts.iter().flat_map(|c| c.iter().copied()).max().unwrap_or(1).max(1) as f64 * 1.1;
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, 0.0..ymax)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc("runs")
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        for (i, ((name, _), c)) in self.samples.iter().zip(&counts).enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            // Outlined step histograms so that overlapping samples stay readable.
            let mut pts = vec![(x0, 0.0)];
            for (k, n) in c.iter().enumerate() {
                let (a, b) = (x0 + k as f64 * w, x0 + (k + 1) as f64 * w);
                pts.push((a, *n as f64));
                pts.push((b, *n as f64));
            }
            pts.push((x1, 0.0));
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))?
                .label(name.as_str())
                .legend(swatch(color, 2));
        }
        if let Some((name, t)) = &self.threshold {
            chart
                .draw_series(LineSeries::new(vec![(*t, 0.0), (*t, ymax)], THRESHOLD.stroke_width(2)))?
                .label(name.as_str())
                .legend(swatch(THRESHOLD, 2));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    }
}

/// (input label, first, total, first interval, total interval).
pub type TornadoRow = (String, f64, f64, [f64; 2], [f64; 2]);

/// A tornado chart: per input a horizontal bar of its total Sobol' index
/// and, inside it, its first-order index, each with its 95% interval;
/// inputs sorted by total index, largest on top.
pub struct Tornado {
    pub title: String,
    pub x_label: String,
    pub rows: Vec<TornadoRow>,
}

impl Plot for Tornado {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Res
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let mut rows = self.rows.clone();
        rows.sort_by(|a, b| b.2.total_cmp(&a.2).then(a.0.cmp(&b.0)));
        let n = rows.len().max(1);
        let xmax = rows
            .iter()
            .flat_map(|r| [r.2, r.4[1], r.1, r.3[1]])
            .filter(|x| x.is_finite())
            .fold(0.0_f64, f64::max)
            .clamp(0.1, 1.2)
            * 1.05;
        let label_width = rows.iter().map(|r| r.0.chars().count()).max().unwrap_or(10) as u32 * 8 + 16;
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(label_width.min(360))
            .build_cartesian_2d(0.0..xmax, 0.0..n as f64)?;
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(0)
            .x_desc(&self.x_label)
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        // Input names left of their bars, right-aligned at the axis.
        let font = ("sans-serif", 14).into_font().color(&BLACK).pos(Pos::new(HPos::Right, VPos::Center));
        for (i, r) in rows.iter().enumerate() {
            let (px, py) = chart.backend_coord(&(0.0, (n - i) as f64 - 0.5));
            root.draw(&Text::new(r.0.clone(), (px - 8, py), font.clone()))?;
        }
        let (total_c, first_c) = (PALETTE[0], PALETTE[1]);
        for (i, r) in rows.iter().enumerate() {
            let top = (n - i) as f64 - 0.15;
            let bottom = (n - i - 1) as f64 + 0.15;
            let mid = 0.5 * (top + bottom);
            let total = r.2.max(0.0);
            let first = r.1.max(0.0);
            let bar = chart.draw_series(std::iter::once(Rectangle::new(
                [(0.0, bottom), (total, top)],
                total_c.mix(0.35).filled(),
            )))?;
            if i == 0 {
                bar.label("total index S_T")
                    .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], total_c.mix(0.35).filled()));
            }
            let inner = chart.draw_series(std::iter::once(Rectangle::new(
                [(0.0, mid - 0.15), (first, mid + 0.15)],
                first_c.filled(),
            )))?;
            if i == 0 {
                inner
                    .label("first-order index S")
                    .legend(move |(x, y)| Rectangle::new([(x, y - 3), (x + 20, y + 3)], first_c.filled()));
            }
            for (ci, y, c) in [(r.4, mid + 0.25, total_c), (r.3, mid, BLACK)] {
                if ci[0].is_finite() && ci[1].is_finite() {
                    let (a, b) = (ci[0].clamp(0.0, xmax), ci[1].clamp(0.0, xmax));
                    chart.draw_series(std::iter::once(PathElement::new(vec![(a, y), (b, y)], c.stroke_width(2))))?;
                    for x in [a, b] {
                        chart.draw_series(std::iter::once(PathElement::new(
                            vec![(x, y - 0.06), (x, y + 0.06)],
                            c.stroke_width(2),
                        )))?;
                    }
                }
            }
        }
        draw_legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        Ok(())
    }
}
