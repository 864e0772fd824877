//! Figures (plotters), each written as SVG and PNG with its data as JSON:
//! line plots with error bars or bands, dashed threshold lines and event
//! markers, small multiples over a shared time axis, heatmaps (probability
//! or a margin diverging at its threshold), tornado charts. Legends lie in a
//! column beside the plot. Colours: the Okabe–Ito palette for lines
//! (colour-blind safe), viridis for probability heatmaps. Text uses the
//! bundled DejaVu Sans, so PNGs render the same everywhere.

use std::path::Path;
use std::sync::Once;

use crate::{ReportError, Result};

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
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

/// A bitmap backend whose text puts each glyph at its pen position plus its
/// left side bearing. plotters 0.3.7's ab_glyph renderer drops the bearing
/// (each glyph's box starts at the pen), which opens visible gaps after
/// narrow letters ("Ti me (s)"); everything else is the wrapped backend's.
pub struct TextFix<B>(pub B);

type DErr<B> = plotters_backend::DrawingErrorKind<<B as DrawingBackend>::ErrorType>;
type Coord = plotters_backend::BackendCoord;

impl<B: DrawingBackend> DrawingBackend for TextFix<B> {
    type ErrorType = B::ErrorType;
    fn get_size(&self) -> (u32, u32) {
        self.0.get_size()
    }
    fn ensure_prepared(&mut self) -> std::result::Result<(), DErr<B>> {
        self.0.ensure_prepared()
    }
    fn present(&mut self) -> std::result::Result<(), DErr<B>> {
        self.0.present()
    }
    fn draw_pixel(&mut self, p: Coord, c: plotters_backend::BackendColor) -> std::result::Result<(), DErr<B>> {
        self.0.draw_pixel(p, c)
    }
    fn draw_line<S: plotters_backend::BackendStyle>(
        &mut self,
        a: Coord,
        b: Coord,
        s: &S,
    ) -> std::result::Result<(), DErr<B>> {
        self.0.draw_line(a, b, s)
    }
    fn draw_rect<S: plotters_backend::BackendStyle>(
        &mut self,
        a: Coord,
        b: Coord,
        s: &S,
        fill: bool,
    ) -> std::result::Result<(), DErr<B>> {
        self.0.draw_rect(a, b, s, fill)
    }
    fn draw_path<S: plotters_backend::BackendStyle, I: IntoIterator<Item = Coord>>(
        &mut self,
        path: I,
        s: &S,
    ) -> std::result::Result<(), DErr<B>> {
        self.0.draw_path(path, s)
    }
    fn draw_circle<S: plotters_backend::BackendStyle>(
        &mut self,
        c: Coord,
        r: u32,
        s: &S,
        fill: bool,
    ) -> std::result::Result<(), DErr<B>> {
        self.0.draw_circle(c, r, s, fill)
    }
    fn fill_polygon<S: plotters_backend::BackendStyle, I: IntoIterator<Item = Coord>>(
        &mut self,
        vert: I,
        s: &S,
    ) -> std::result::Result<(), DErr<B>> {
        self.0.fill_polygon(vert, s)
    }
    fn blit_bitmap(&mut self, pos: Coord, size: (u32, u32), src: &[u8]) -> std::result::Result<(), DErr<B>> {
        self.0.blit_bitmap(pos, size, src)
    }
    fn draw_text<T: plotters_backend::BackendTextStyle>(
        &mut self,
        text: &str,
        style: &T,
        pos: Coord,
    ) -> std::result::Result<(), DErr<B>> {
        use ab_glyph::{Font, ScaleFont};
        use plotters_backend::text_anchor::{HPos, VPos};
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        // The same box and anchoring as plotters' own draw_text.
        let ((min_x, min_y), (max_x, max_y)) =
            style.layout_box(text).map_err(|e| plotters_backend::DrawingErrorKind::FontError(Box::new(e)))?;
        let (width, height) = (max_x - min_x, max_y - min_y);
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let font = ab_glyph::FontRef::try_from_slice(FONT).expect("the bundled font parses");
        let size = style.size() as f32;
        let scaled = font.as_scaled(size);
        let mut pixels = Vec::new();
        let (mut pen, mut prev) = (0f32, None);
        for c in text.chars() {
            let id = font.glyph_id(c);
            if let Some(p) = prev {
                pen += scaled.kern(p, id);
            }
            prev = Some(id);
            if let Some(q) = font.outline_glyph(id.with_scale_and_position(size, ab_glyph::point(pen, 0.0))) {
                let r = q.px_bounds();
                // Vertical placement as plotters' (its text boxes assume it).
                let (x0, y0) = (r.min.x.round() as i32, (size / 2.0 + r.min.y) as i32);
                q.draw(|x, y, a| pixels.push((x0 + x as i32, y0 + y as i32, a)));
            }
            pen += scaled.h_advance(id);
        }
        let trans = style.transform();
        let (w, h) = self.get_size();
        for (x, y, a) in pixels {
            let (x, y) = trans.transform(x + dx - min_x, y + dy - min_y);
            let (x, y) = (pos.0 + x, pos.1 + y);
            if x >= 0 && x < w as i32 && y >= 0 && y < h as i32 {
                self.0.draw_pixel((x, y), color.mix(a as f64))?;
            }
        }
        Ok(())
    }
}

/// A rendered figure: its file stem, caption and SVG text (for inlining).
pub struct Figure {
    pub name: String,
    pub caption: String,
    pub svg: String,
}

type Res = Result<()>;

/// Something that draws itself on any backend.
pub trait Plot {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Res
    where
        DB::ErrorType: 'static;
}

/// A figure's file stem from a name that may carry an output's values (a
/// thrust level, a risk name): ASCII letters, digits, `_` and `-` kept,
/// anything else `_` (no `/`, `..` or control character reaches a path),
/// and a stem longer than 80 bytes cut to 64 plus a hash of the whole
/// name (a thrust of 1e308 printed in full made a 300-byte file name,
/// refused by the file system). Names made of those characters and at
/// most 80 long, every name tcs makes from a valid output, are unchanged.
pub fn file_stem(name: &str) -> String {
    let clean: String =
        name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' || c == '-' { c } else { '_' }).collect();
    if clean.len() <= 80 {
        return clean;
    }
    // FNV-1a 64 of the original name: stable across runs and builds.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{}_{h:016x}", &clean[..64])
}

/// Renders `plot` to DIR/NAME.svg and DIR/NAME.png, and its data to
/// DIR/NAME.json.
pub fn save(dir: &Path, name: &str, caption: &str, size: (u32, u32), plot: &(impl Plot + Data)) -> Result<Figure> {
    let name = &file_stem(name);
    init_fonts();
    if std::fs::symlink_metadata(dir).is_ok_and(|m| m.file_type().is_symlink()) {
        return Err(ReportError::bad(format!(
            "{}: is a symbolic link; tcs never writes its figures through a link: remove it",
            dir.display()
        )));
    }
    if std::fs::symlink_metadata(dir).is_ok_and(|m| !m.is_dir()) {
        return Err(ReportError::bad(format!(
            "{}: exists and is not a folder; tcs writes its figures into a folder of that name: move it",
            dir.display()
        )));
    }
    std::fs::create_dir_all(dir).map_err(|e| ReportError::io(format!("creating {}: {e}", dir.display())))?;
    let data = serde_json::to_vec_pretty(&plot.data())?;
    refuse_foreign_figure(dir, name, size, &data)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        plot.draw(&root)?;
        root.present()?;
    }
    tcs_io::fsio::write_file(&dir.join(format!("{name}.svg")), svg.as_bytes())?;
    let png = dir.join(format!("{name}.png"));
    let tmp = tcs_io::fsio::temp_path_for(&png)?;
    {
        let root = TextFix(BitMapBackend::new(&tmp, size)).into_drawing_area();
        plot.draw(&root)?;
        root.present()?;
    }
    tcs_io::fsio::persist(tmp, &png)?;
    tcs_io::fsio::write_file(&dir.join(format!("{name}.json")), &data)?;
    Ok(Figure { name: name.to_string(), caption: caption.to_string(), svg })
}

/// Refuses to replace a figure file (`NAME.svg`, `.png`, `.json`) that tcs
/// did not write: its SVG begins as plotters writes one of this figure's
/// size, its PNG is a PNG of this size (the signature, then the IHDR
/// chunk's width and height), its data begins with the first member this
/// figure's data has. A user's file of that name is never replaced.
fn refuse_foreign_figure(dir: &Path, name: &str, size: (u32, u32), data: &[u8]) -> Result<()> {
    let svg = format!("<svg width=\"{}\" height=\"{}\"", size.0, size.1).into_bytes();
    let mut png = b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR".to_vec();
    png.extend(size.0.to_be_bytes());
    png.extend(size.1.to_be_bytes());
    // `{` and the first member's name, up to its colon.
    let first = data.iter().position(|b| *b == b':').map_or(data, |i| &data[..=i]);
    let starts: [(&str, &[u8]); 3] = [("svg", &svg), ("png", &png), ("json", first)];
    for (ext, start) in starts {
        let p = dir.join(format!("{name}.{ext}"));
        if tcs_io::fsio::begins_with(&p, start)? == Some(false) {
            return Err(ReportError::bad(format!(
                "{}: not a figure tcs drew: tcs does not replace a file it did not write; move it",
                p.display()
            )));
        }
    }
    Ok(())
}

/// Threshold lines: black, long dashes, wider than the axes' lines, so that
/// they never read as grid lines.
const THRESHOLD: RGBColor = RGBColor(0, 0, 0);
/// Event markers: dark grey, short dashes, thin.
const EVENT: RGBColor = RGBColor(90, 90, 90);
/// Verdict colours of sweep points: Okabe–Ito vermillion (risk) and blue.
pub const RISK: RGBColor = RGBColor(213, 94, 0);
pub const NO_RISK: RGBColor = RGBColor(0, 114, 178);

/// The legend box the tornado chart uses (inside its empty corner).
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

/// A number for a label: at most 5 significant digits ("2607.5").
pub fn num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return tick(&v);
    }
    let digits = 4 - v.abs().log10().floor() as i32;
    let f = 10f64.powi(digits.max(0));
    tick(&((v * f).round() / f))
}

/// A tick label: the shortest decimal that names the tick ("500", not
/// "500.0"; "0.25"), never "-0".
pub fn tick(v: &f64) -> String {
    let v = *v;
    if !v.is_finite() {
        return String::new();
    }
    // Round-off residue of a tick at zero (-5.551e-17) is zero.
    if v.abs() < 1e-10 {
        return "0".into();
    }
    if v != 0.0 && (v.abs() >= 1e6 || v.abs() < 1e-4) {
        let s = format!("{v:.3e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let m = if m.contains('.') { m.trim_end_matches('0').trim_end_matches('.') } else { m };
        return format!("{m}e{e}");
    }
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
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

/// How one series is drawn.
#[derive(Clone, Copy, Default)]
pub struct Style {
    /// None: the palette colour of the series' position.
    pub color: Option<RGBColor>,
    /// Markers only, no connecting line.
    pub scatter: bool,
    /// A thin line (a connection drawn under markers).
    pub thin: bool,
}

/// What a legend entry shows.
#[derive(Clone)]
enum Mark {
    Line(RGBColor, u32),
    Dashed(RGBColor, u32),
    Dot(RGBColor),
    LineDot(RGBColor),
    Fill(RGBAColor),
}

/// Lines (x, y) with optional bands (x, lo, hi) or error bars, threshold
/// lines (horizontal and vertical, dashed) and event markers; the legend
/// lies beside the plot, never over the data. Series with an empty name
/// have no legend entry.
#[derive(Default)]
pub struct Lines {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Per series (missing: default).
    pub styles: Vec<Style>,
    pub bands: Vec<Band>,
    /// Draw the bands as error bars at each point instead of shading.
    pub whiskers: bool,
    /// Horizontal thresholds y = value.
    pub thresholds: Vec<(String, f64)>,
    /// Vertical thresholds x = value.
    pub vthresholds: Vec<(String, f64)>,
    /// Draw markers at the points (for sparse data).
    pub markers: bool,
    /// Fixed ranges.
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    /// Vertical markers at event times (a run's first-risk times and its
    /// end), numbered at the top and named in the legend; events closer
    /// than 6% of the axis share a marker.
    pub events: Vec<(String, f64)>,
    /// Shaded polygons (data coordinates) with their legend names, drawn
    /// first (the unsafe region of an envelope plane).
    pub regions: Vec<(String, Vec<(f64, f64)>)>,
    /// A note under the legend (e.g. a threshold off the axis).
    pub note: String,
    /// Break a series where consecutive values differ by more than this
    /// (a wrapped angle's jump from +180° to −180° is not motion).
    pub break_jumps: Option<f64>,
    /// Name the horizontal thresholds on the plot, not in the legend.
    pub inline_labels: bool,
}

/// The data behind a figure, written as NAME.json next to it (what the
/// tests compare, and what an analyst can replot).
pub trait Data {
    fn data(&self) -> serde_json::Value;
}

impl Data for Lines {
    fn data(&self) -> serde_json::Value {
        let ((x0, x1), (y0, y1)) = self.frame();
        serde_json::json!({
            "title": self.title, "x_label": self.x_label, "y_label": self.y_label,
            "x_range": [x0, x1], "y_range": [y0, y1],
            "series": self.series.iter().map(|(n, p)| serde_json::json!({"name": n, "points": p})).collect::<Vec<_>>(),
            "bands": self.bands.iter().map(|(i, b)| serde_json::json!({"series": i, "points": b})).collect::<Vec<_>>(),
            "thresholds": self.thresholds, "vthresholds": self.vthresholds, "events": self.events,
            "note": self.note,
        })
    }
}

impl Lines {
    fn style(&self, i: usize) -> (RGBColor, Style) {
        let s = self.styles.get(i).copied().unwrap_or_default();
        (s.color.unwrap_or(PALETTE[i % PALETTE.len()]), s)
    }

    /// The axes' ranges.
    fn frame(&self) -> ((f64, f64), (f64, f64)) {
        let x = self.x_range.unwrap_or_else(|| {
            range(
                self.series
                    .iter()
                    .flat_map(|s| s.1.iter().map(|p| p.0))
                    .chain(self.vthresholds.iter().map(|t| t.1))
                    .chain(self.regions.iter().flat_map(|r| r.1.iter().map(|p| p.0))),
            )
        });
        let y = self.y_range.unwrap_or_else(|| {
            range(
                self.series
                    .iter()
                    .flat_map(|s| s.1.iter().map(|p| p.1))
                    .chain(self.bands.iter().flat_map(|b| b.1.iter().flat_map(|p| [p.1, p.2])))
                    .chain(self.thresholds.iter().map(|t| t.1))
                    .chain(self.regions.iter().flat_map(|r| r.1.iter().map(|p| p.1))),
            )
        });
        (x, y)
    }

    /// Events inside the x range, merged when close.
    fn event_groups(&self, (x0, x1): (f64, f64)) -> Vec<(f64, Vec<String>)> {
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
        groups
    }

    fn legend(&self, groups: &[(f64, Vec<String>)]) -> Vec<(String, Mark)> {
        let mut e = Vec::new();
        for (name, _) in &self.regions {
            if !name.is_empty() {
                e.push((name.clone(), Mark::Fill(RISK.mix(0.18))));
            }
        }
        for (i, (name, _)) in self.series.iter().enumerate() {
            if name.is_empty() {
                continue;
            }
            let (c, s) = self.style(i);
            let m = if s.scatter {
                Mark::Dot(c)
            } else if self.markers {
                Mark::LineDot(c)
            } else {
                Mark::Line(c, 2)
            };
            e.push((name.clone(), m));
        }
        let h: &[(String, f64)] = if self.inline_labels { &[] } else { &self.thresholds };
        for (name, _) in h.iter().chain(&self.vthresholds) {
            if !name.is_empty() {
                e.push((name.clone(), Mark::Dashed(THRESHOLD, 2)));
            }
        }
        for (gi, (t, names)) in groups.iter().enumerate() {
            e.push((format!("{}: {} ({})", gi + 1, names.join(", "), fmt_time(*t)), Mark::Dashed(EVENT, 1)));
        }
        e
    }

    /// Draws the chart (no caption, no legend) on `area`.
    fn draw_chart<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        (x0, x1): (f64, f64),
        (y0, y1): (f64, f64),
        groups: &[(f64, Vec<String>)],
        x_axis: bool,
    ) -> Res
    where
        DB::ErrorType: 'static,
    {
        let mut chart = ChartBuilder::on(area)
            .margin(10)
            .margin_right(16)
            .x_label_area_size(if x_axis { 48 } else { 8 })
            .y_label_area_size(78)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        let no_tick = |_: &f64| String::new();
        // Fewer y ticks on a short panel, so that its labels do not crowd.
        let y_ticks = if area.dim_in_pixel().1 < 260 { 5 } else { 10 };
        chart
            .configure_mesh()
            .y_labels(y_ticks)
            .x_desc(if x_axis { self.x_label.as_str() } else { "" })
            .y_desc(&self.y_label)
            .x_label_formatter(if x_axis { &tick } else { &no_tick })
            .y_label_formatter(&tick)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 16))
            .bold_line_style(BLACK.mix(0.08))
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        for (_, poly) in &self.regions {
            chart.draw_series(std::iter::once(Polygon::new(poly.clone(), RISK.mix(0.18).filled())))?;
        }
        for (si, band) in &self.bands {
            let (c, _) = self.style(*si);
            if self.whiskers {
                for (x, lo, hi) in band {
                    let w = 0.006 * (x1 - x0);
                    chart.draw_series([
                        PathElement::new(vec![(*x, *lo), (*x, *hi)], c.stroke_width(2)),
                        PathElement::new(vec![(x - w, *lo), (x + w, *lo)], c.stroke_width(2)),
                        PathElement::new(vec![(x - w, *hi), (x + w, *hi)], c.stroke_width(2)),
                    ])?;
                }
            } else {
                let mut poly: Vec<(f64, f64)> = band.iter().map(|p| (p.0, p.2)).collect();
                poly.extend(band.iter().rev().map(|p| (p.0, p.1)));
                chart.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.12).filled())))?;
            }
        }
        // Thresholds: dashed (named at their right end after the data, or in
        // the legend).
        let small = |v| ("sans-serif", 13).into_font().color(&THRESHOLD).pos(Pos::new(HPos::Right, v));
        for (_, y) in &self.thresholds {
            chart.draw_series(DashedLineSeries::new(vec![(x0, *y), (x1, *y)], 9, 5, THRESHOLD.stroke_width(2)))?;
        }
        for (_, x) in &self.vthresholds {
            chart.draw_series(DashedLineSeries::new(vec![(*x, y0), (*x, y1)], 9, 5, THRESHOLD.stroke_width(2)))?;
        }
        for (i, (_, pts)) in self.series.iter().enumerate() {
            let (c, s) = self.style(i);
            if !s.scatter {
                let w = if s.thin { 1 } else { 2 };
                let px: Vec<(i32, i32)> = pts.iter().map(|p| chart.backend_coord(p)).collect();
                for piece in pieces(pts, &px, self.break_jumps) {
                    chart.draw_series(LineSeries::new(piece.iter().copied(), c.stroke_width(w)))?;
                }
            }
            if self.markers || s.scatter {
                chart.draw_series(pts.iter().map(|p| Circle::new(*p, 4, c.filled())))?;
            }
        }
        // Threshold names over the data, on a pale box.
        for (name, y) in self.thresholds.iter().filter(|t| self.inline_labels && !t.0.is_empty()) {
            let (_, py) = chart.backend_coord(&(x1, *y));
            let (_, top) = chart.backend_coord(&(x1, y1));
            let (pos, dy) = if py - top < 18 { (VPos::Top, 3) } else { (VPos::Bottom, -3) };
            let w = 7 * name.chars().count() as i32 + 6;
            let (a, b) = if dy > 0 { (dy - 1, dy + 15) } else { (dy - 15, dy + 1) };
            chart.draw_series(std::iter::once(
                EmptyElement::at((x1, *y))
                    + Rectangle::new([(-6 - w, a), (-2, b)], WHITE.mix(0.8).filled())
                    + Text::new(name.clone(), (-4, dy), small(pos)),
            ))?;
        }
        for (gi, (t, _)) in groups.iter().enumerate() {
            chart.draw_series(DashedLineSeries::new(vec![(*t, y0), (*t, y1)], 4, 4, EVENT.stroke_width(1)))?;
            // The number at the top of the marker (left of it near the
            // right edge).
            let right = *t > x0 + 0.9 * (x1 - x0);
            let h = if right { HPos::Right } else { HPos::Left };
            let font = ("sans-serif", 15).into_font().color(&EVENT).pos(Pos::new(h, VPos::Top));
            chart.draw_series(std::iter::once(Text::new(
                format!(" {} ", gi + 1),
                (*t, y1 - 0.01 * (y1 - y0)),
                font,
            )))?;
        }
        Ok(())
    }
}

/// A polyline cut into pieces: at jumps larger than `jump` (not drawn),
/// and at every turn sharper than 90° on the page (the piece ends and the
/// next starts there), since a wide line's mitred join at a near-reversal
/// draws a spike far past the data in the PNG.
fn pieces<'a>(pts: &'a [(f64, f64)], px: &[(i32, i32)], jump: Option<f64>) -> Vec<&'a [(f64, f64)]> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..pts.len() {
        if jump.is_some_and(|j| (pts[i].1 - pts[i - 1].1).abs() > j) {
            out.push(&pts[start..i]);
            start = i;
            continue;
        }
        if i + 1 < pts.len() {
            let a = (px[i].0 - px[i - 1].0, px[i].1 - px[i - 1].1);
            let b = (px[i + 1].0 - px[i].0, px[i + 1].1 - px[i].1);
            if a.0 * b.0 + a.1 * b.1 < 0 {
                out.push(&pts[start..=i]);
                start = i;
            }
        }
    }
    out.push(&pts[start..]);
    out
}

/// The width of a legend column for these labels (DejaVu Sans 14 px).
fn legend_width(labels: impl Iterator<Item = usize>) -> u32 {
    (labels.max().unwrap_or(0) as u32 * 8 + 48).clamp(120, 390)
}

/// A legend column: one entry per line, with a note under it.
fn side_legend<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, entries: &[(String, Mark)], note: &str) -> Res
where
    DB::ErrorType: 'static,
{
    let font = ("sans-serif", 14).into_font().color(&BLACK).pos(Pos::new(HPos::Left, VPos::Center));
    let mut y = 22;
    let w = area.dim_in_pixel().0 as i32;
    let max_chars = ((w - 40) / 8).max(8) as usize;
    for (label, mark) in entries {
        let (a, b) = (4, 30);
        match mark {
            Mark::Line(c, s) => area.draw(&PathElement::new(vec![(a, y), (b, y)], c.stroke_width(*s)))?,
            Mark::Dashed(c, s) => area.draw(&DashedPathElement::new(vec![(a, y), (b, y)], 7, 4, c.stroke_width(*s)))?,
            Mark::Dot(c) => area.draw(&Circle::new((17, y), 4, c.filled()))?,
            Mark::LineDot(c) => {
                area.draw(&PathElement::new(vec![(a, y), (b, y)], c.stroke_width(2)))?;
                area.draw(&Circle::new((17, y), 4, c.filled()))?;
            }
            Mark::Fill(c) => area.draw(&Rectangle::new([(a, y - 7), (b, y + 7)], c.filled()))?,
        }
        // Long labels wrap at spaces.
        for line in wrap(label, max_chars) {
            area.draw(&Text::new(line, (36, y), font.clone()))?;
            y += 18;
        }
        y += 4;
    }
    let grey = ("sans-serif", 13).into_font().color(&RGBColor(70, 70, 70)).pos(Pos::new(HPos::Left, VPos::Center));
    for line in wrap(note, max_chars + 3) {
        y += 16;
        area.draw(&Text::new(line, (4, y), grey.clone()))?;
    }
    Ok(())
}

fn wrap(s: &str, n: usize) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for word in s.split(' ').filter(|w| !w.is_empty()) {
        match out.last_mut() {
            Some(l) if l.chars().count() + 1 + word.chars().count() <= n => {
                l.push(' ');
                l.push_str(word);
            }
            _ => out.push(word.to_string()),
        }
    }
    out
}

/// A figure's plot area and its legend column.
type PlotAndLegend<DB> = (DrawingArea<DB, Shift>, Option<DrawingArea<DB, Shift>>);

/// Splits a figure into its plot and a legend column (when there is a
/// legend), under the caption.
fn layout<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    entries: &[(String, Mark)],
    note: &str,
) -> Result<PlotAndLegend<DB>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let body = root.titled(title, ("sans-serif", 21))?;
    if entries.is_empty() && note.is_empty() {
        return Ok((body, None));
    }
    let w = legend_width(entries.iter().map(|e| e.0.chars().count().min(42)));
    let w = if note.is_empty() { w } else { w.max(230) };
    let (plot, leg) = body.split_horizontally(body.dim_in_pixel().0.saturating_sub(w));
    Ok((plot, Some(leg)))
}

impl Plot for Lines {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Res
    where
        DB::ErrorType: 'static,
    {
        let (x, y) = self.frame();
        let groups = self.event_groups(x);
        let entries = self.legend(&groups);
        let (plot, leg) = layout(root, &self.title, &entries, &self.note)?;
        self.draw_chart(&plot, x, y, &groups, true)?;
        if let Some(leg) = leg {
            side_legend(&leg, &entries, &self.note)?;
        }
        Ok(())
    }
}

/// Small multiples: panels stacked over one shared x axis, one legend
/// (the series names and thresholds of every panel, each named once).
pub struct Panels {
    pub title: String,
    pub panels: Vec<Lines>,
    pub note: String,
}

impl Data for Panels {
    fn data(&self) -> serde_json::Value {
        serde_json::json!({
            "title": self.title, "note": self.note,
            "panels": self.panels.iter().map(Data::data).collect::<Vec<_>>(),
        })
    }
}

impl Plot for Panels {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Res
    where
        DB::ErrorType: 'static,
    {
        let xs = self.panels.iter().map(|p| p.frame().0).collect::<Vec<_>>();
        let x = (
            xs.iter().map(|r| r.0).fold(f64::INFINITY, f64::min),
            xs.iter().map(|r| r.1).fold(f64::NEG_INFINITY, f64::max),
        );
        let mut entries: Vec<(String, Mark)> = Vec::new();
        for p in &self.panels {
            for e in p.legend(&[]) {
                if !entries.iter().any(|f| f.0 == e.0) {
                    entries.push(e);
                }
            }
        }
        let (plot, leg) = layout(root, &self.title, &entries, &self.note)?;
        let n = self.panels.len().max(1);
        let h = plot.dim_in_pixel().1 as i32;
        let row = (h - 40) / n as i32;
        let mut rest = plot;
        for (i, p) in self.panels.iter().enumerate() {
            let last = i + 1 == n;
            let (area, below) = if last { (rest.clone(), rest.clone()) } else { rest.split_vertically(row) };
            p.draw_chart(&area, x, p.frame().1, &[], last)?;
            rest = below;
        }
        if let Some(leg) = leg {
            side_legend(&leg, &entries, &self.note)?;
        }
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

/// How a heatmap colours its cells.
pub enum Scale {
    /// Probabilities 0..1, viridis.
    Probability,
    /// A margin, diverging around its threshold: blue on the safe side,
    /// vermillion on the risk side, white at the threshold.
    Diverging { label: String, threshold: f64, risk_above: bool },
}

/// A heatmap on bin edges, each cell labelled.
pub struct Heat {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_edges: Vec<f64>,
    pub y_edges: Vec<f64>,
    /// values[ix][iy]: the value (None: no runs), and the cell's label.
    pub values: Vec<Vec<(Option<f64>, String)>>,
    pub scale: Scale,
    /// risk[ix][iy]: the cell's run had the risk (a diverging scale's side,
    /// whatever the value: a mission-ending risk stops its run exactly at
    /// the threshold).
    pub risk: Vec<Vec<bool>>,
}

impl Data for Heat {
    fn data(&self) -> serde_json::Value {
        serde_json::json!({
            "title": self.title, "x_label": self.x_label, "y_label": self.y_label,
            "x_edges": self.x_edges, "y_edges": self.y_edges,
            "values": self.values.iter().map(|c| c.iter().map(|v| v.0).collect::<Vec<_>>()).collect::<Vec<_>>(),
        })
    }
}

fn lerp(a: RGBColor, b: RGBColor, t: f64) -> RGBColor {
    let m = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * t.clamp(0.0, 1.0)).round() as u8;
    RGBColor(m(a.0, b.0), m(a.1, b.1), m(a.2, b.2))
}

impl Heat {
    /// The colour bar's range, and the colour of a value.
    fn bar_range(&self) -> (f64, f64) {
        match &self.scale {
            Scale::Probability => (0.0, 1.0),
            Scale::Diverging { threshold, .. } => {
                range(self.values.iter().flatten().filter_map(|v| v.0).chain([*threshold]))
            }
        }
    }

    /// The colour of value `v` (on the risk side when `risk`): pale at the
    /// threshold, full at the far end of the value range on each side.
    fn color(&self, v: f64, risk: Option<bool>) -> RGBColor {
        match &self.scale {
            Scale::Probability => ViridisRGB::get_color(v),
            Scale::Diverging { threshold, risk_above, .. } => {
                let (lo, hi) = self.bar_range();
                let above = v >= *threshold;
                let t = if above { (v - threshold) / (hi - threshold) } else { (threshold - v) / (threshold - lo) };
                let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
                let risky = risk.unwrap_or(above == *risk_above);
                let (pale, full) =
                    if risky { (lerp(WHITE, RISK, 0.3), RISK) } else { (lerp(WHITE, NO_RISK, 0.3), NO_RISK) };
                lerp(pale, full, t)
            }
        }
    }
}

impl Plot for Heat {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Res
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let body = root.titled(&self.title, ("sans-serif", 20))?;
        let (main, bar) = body.split_horizontally(body.dim_in_pixel().0.saturating_sub(150));
        let (x0, x1) = (self.x_edges[0], *self.x_edges.last().unwrap());
        let (y0, y1) = (self.y_edges[0], *self.y_edges.last().unwrap());
        let mut chart = ChartBuilder::on(&main)
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(78)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        for (ix, col) in self.values.iter().enumerate() {
            for (iy, (p, label)) in col.iter().enumerate() {
                let (a, b) = ((self.x_edges[ix], self.y_edges[iy]), (self.x_edges[ix + 1], self.y_edges[iy + 1]));
                let risk = self.risk.get(ix).and_then(|c| c.get(iy)).copied();
                let color = match p {
                    Some(p) => self.color(*p, risk),
                    None => RGBColor(230, 230, 230),
                };
                chart.draw_series(std::iter::once(Rectangle::new([a, b], color.filled())))?;
                chart.draw_series(std::iter::once(Rectangle::new([a, b], WHITE.stroke_width(1))))?;
                let dark = (color.0 as f64 * 0.299 + color.1 as f64 * 0.587 + color.2 as f64 * 0.114) < 110.0;
                let text_color = if dark { WHITE } else { BLACK };
                let center = (0.5 * (a.0 + b.0), 0.5 * (a.1 + b.1));
                chart.draw_series(std::iter::once(Text::new(
                    label.clone(),
                    center,
                    ("sans-serif", 13).into_font().color(&text_color).pos(Pos::new(HPos::Center, VPos::Center)),
                )))?;
            }
        }
        let (lo, hi) = self.bar_range();
        let label = match &self.scale {
            Scale::Probability => "probability".to_string(),
            Scale::Diverging { label, .. } => label.clone(),
        };
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(20)
            .margin_bottom(60)
            .margin_left(6)
            .margin_right(32)
            .y_label_area_size(84)
            .build_cartesian_2d(0.0..1.0, lo..hi)?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(label)
            .y_label_formatter(&tick)
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .draw()?;
        let n = 60;
        cb.draw_series((0..n).map(|i| {
            let (a, b) = (lo + (hi - lo) * i as f64 / n as f64, lo + (hi - lo) * (i + 1) as f64 / n as f64);
            Rectangle::new([(0.0, a), (1.0, b)], self.color(0.5 * (a + b), None).filled())
        }))?;
        if let Scale::Diverging { threshold, .. } = &self.scale {
            cb.draw_series(DashedLineSeries::new(
                vec![(0.0, *threshold), (1.0, *threshold)],
                5,
                3,
                THRESHOLD.stroke_width(2),
            ))?;
        }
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

impl Data for Tornado {
    fn data(&self) -> serde_json::Value {
        serde_json::json!({"title": self.title, "x_label": self.x_label, "rows": self.rows})
    }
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
            .x_label_formatter(&tick)
            .light_line_style(WHITE.mix(0.0))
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
/// A run's events as markers: the first time of each risk, and why it
/// ended when that was not its planned duration.
pub fn run_events(metrics: &tcs_core::Metrics) -> Vec<(String, f64)> {
    // By name (as metrics.json lists them), then by time: a tie keeps
    // that order.
    let by_name: std::collections::BTreeMap<&str, Option<f64>> =
        metrics.risks.iter().map(|(r, t)| (r.name(), t)).collect();
    let mut ev: Vec<(String, f64)> =
        by_name.into_iter().filter_map(|(k, t)| Some((k.replace('_', " "), t.filter(|t| t.is_finite())?))).collect();
    let t = metrics.final_state.t_s;
    if t.is_finite() {
        let r = metrics.end_reason.name().replace('_', " ");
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

#[cfg(test)]
mod tests {
    use super::file_stem;

    #[test]
    fn file_stems_are_safe_short_and_stable() {
        for n in ["heatmap_intertwist_0p5", "binned_10", "cdf_distance_min_m_-2"] {
            assert_eq!(file_stem(n), n);
        }
        assert_eq!(file_stem("heatmap_../../x_2"), "heatmap_______x_2");
        let long = format!("binned_{}", "1".repeat(309));
        let a = file_stem(&long);
        assert_eq!(a.len(), 64 + 1 + 16);
        assert_eq!(a, file_stem(&long));
        assert_ne!(a, file_stem(&format!("binned_{}", "1".repeat(310))));
    }
}
