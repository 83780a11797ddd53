//! A small, dependency-free SVG plot writer for the report.
//!
//! The report shows results the way papers on drag-free control show them:
//! root PSDs on log-log axes with the requirement mask drawn over them, plus
//! the odd linear time series. Pulling in a plotting stack for that would
//! bring fonts, native libraries and non-deterministic output; instead this
//! module writes a fixed-size SVG (800 x 500 px) directly:
//!
//! * axes with tick labels: every decade on a log axis, labelled `10^k`
//!   (superscript exponent), with minor grid lines at 2..9 when few decades
//!   are shown; "nice" 1/2/5 steps on a linear axis;
//! * grid lines, a legend, a title and axis labels;
//! * data lines (solid) and requirement masks (dashed, piecewise-linear or
//!   stepped).
//!
//! The ranges come from the data: log axes are widened to whole decades,
//! linear axes to whole tick steps (the y axis also gets a small margin so
//! a flat line never hides in the frame). Points that cannot be drawn are
//! skipped rather than plotted wrong: non-finite coordinates everywhere, and
//! zero or negative coordinates on a log axis; a line is broken where such
//! a point was. The output never contains `NaN` or `inf`, all text is
//! XML-escaped, and it is deterministic: every number is written with a
//! fixed precision, so the same plot always gives the same bytes (which
//! keeps report diffs readable and lets tests compare output).

use std::fmt::Write as _;
use std::path::Path;

use crate::WriteFile;

/// Width of the SVG canvas in pixels.
pub const WIDTH: f64 = 800.0;
/// Height of the SVG canvas in pixels.
pub const HEIGHT: f64 = 500.0;

const LEFT: f64 = 90.0;
const RIGHT: f64 = 20.0;
const TOP: f64 = 45.0;
const BOTTOM: f64 = 65.0;
const X0: f64 = LEFT;
const X1: f64 = WIDTH - RIGHT;
const Y0: f64 = TOP;
const Y1: f64 = HEIGHT - BOTTOM;

/// Colours of data lines, cycled in series order.
const LINE_COLOURS: [&str; 6] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#17becf",
];
/// Colours of requirement masks, cycled in mask order.
const MASK_COLOURS: [&str; 3] = ["#d62728", "#000000", "#7f7f7f"];

/// How an axis maps values to positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Scale {
    /// Position proportional to the value.
    #[default]
    Linear,
    /// Position proportional to `log10(value)`; only positive values are
    /// drawn.
    Log10,
}

/// How a requirement mask joins its points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MaskShape {
    /// Straight segments between consecutive points (straight in the
    /// plotted coordinates, so a power law on log-log axes).
    Piecewise,
    /// Level `ys[i]` holds from `xs[i]` to `xs[i + 1]`, then the mask jumps
    /// to `ys[i + 1]`; the last point only ends the previous level, so
    /// repeat the final level at the upper band edge to draw it.
    Stepped,
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// A measured or simulated curve: solid line, colours cycling through a
    /// palette.
    Line,
    /// A requirement mask: thicker dashed line in a warning colour.
    Mask(MaskShape),
}

/// One named curve of a [`Plot`].
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// Abscissae; paired with `ys` in order (extra values of the longer
    /// vector are ignored).
    pub xs: Vec<f64>,
    /// Ordinates.
    pub ys: Vec<f64>,
    /// Line or mask.
    pub style: Style,
}

impl Series {
    /// A data line.
    pub fn line(name: impl Into<String>, xs: Vec<f64>, ys: Vec<f64>) -> Self {
        Self {
            name: name.into(),
            xs,
            ys,
            style: Style::Line,
        }
    }

    /// A requirement mask of the given shape.
    pub fn mask(name: impl Into<String>, xs: Vec<f64>, ys: Vec<f64>, shape: MaskShape) -> Self {
        Self {
            name: name.into(),
            xs,
            ys,
            style: Style::Mask(shape),
        }
    }
}

/// A two-dimensional plot, rendered with [`Plot::to_svg`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Plot {
    /// Title above the plot area.
    pub title: String,
    /// Label under the x axis.
    pub x_label: String,
    /// Label beside the y axis.
    pub y_label: String,
    /// Scale of the x axis.
    pub x_scale: Scale,
    /// Scale of the y axis.
    pub y_scale: Scale,
    /// Curves, drawn in order (later ones on top) and listed in the legend.
    pub series: Vec<Series>,
}

impl Plot {
    /// An empty plot with linear axes.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Self::default()
        }
    }

    /// Sets both axis scales.
    pub fn scales(mut self, x_scale: Scale, y_scale: Scale) -> Self {
        self.x_scale = x_scale;
        self.y_scale = y_scale;
        self
    }

    /// Makes both axes logarithmic, as for a PSD figure.
    pub fn log_log(self) -> Self {
        self.scales(Scale::Log10, Scale::Log10)
    }

    /// Adds a series (builder form of [`push`](Self::push)).
    pub fn with_series(mut self, series: Series) -> Self {
        self.series.push(series);
        self
    }

    /// Adds a series.
    pub fn push(&mut self, series: Series) {
        self.series.push(series);
    }

    /// Writes [`to_svg`](Self::to_svg) and a final newline to `path` with `write`.
    ///
    /// # Errors
    ///
    /// Any I/O error from writing the file.
    pub fn save(&self, path: impl AsRef<Path>, write: WriteFile) -> std::io::Result<()> {
        let mut text = self.to_svg();
        text.push('\n');
        write(path.as_ref(), text.as_bytes())
    }

    /// Renders the plot as a standalone SVG document, starting with `<svg`
    /// and ending with `</svg>`.
    pub fn to_svg(&self) -> String {
        // Only points drawable on *both* axes decide the ranges.
        let drawable: Vec<(f64, f64)> = self
            .series
            .iter()
            .flat_map(Series::points)
            .filter(|&(x, y)| {
                transform(self.x_scale, x).is_some() && transform(self.y_scale, y).is_some()
            })
            .collect();
        let keep_x: Vec<f64> = drawable.iter().map(|p| p.0).collect();
        let keep_y: Vec<f64> = drawable.iter().map(|p| p.1).collect();
        let x_axis = Axis::fit(self.x_scale, &keep_x, false);
        let y_axis = Axis::fit(self.y_scale, &keep_y, true);

        let mut out = String::with_capacity(16 * 1024);
        let _ = write!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#,
            w = WIDTH,
            h = HEIGHT
        );
        out.push('\n');
        let _ = writeln!(
            out,
            r#"<rect x="0" y="0" width="{}" height="{}" fill="white"/>"#,
            WIDTH, HEIGHT
        );
        let _ = writeln!(
            out,
            r#"<defs><clipPath id="plot-area"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath></defs>"#,
            num(X0),
            num(Y0),
            num(X1 - X0),
            num(Y1 - Y0)
        );

        self.write_grid_and_ticks(&mut out, &x_axis, &y_axis);
        let _ = writeln!(
            out,
            r#"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="black" stroke-width="1"/>"#,
            num(X0),
            num(Y0),
            num(X1 - X0),
            num(Y1 - Y0)
        );

        let styles = self.series_styles();
        for (series, style) in self.series.iter().zip(&styles) {
            let d = series.path(&x_axis, &y_axis, self.x_scale, self.y_scale);
            if d.is_empty() {
                continue;
            }
            let _ = writeln!(
                out,
                r#"<path d="{d}" fill="none" stroke="{}" stroke-width="{}"{} stroke-linejoin="round" clip-path="url(#plot-area)"/>"#,
                style.colour, style.width, style.dash
            );
        }

        self.write_legend(&mut out, &styles);

        let _ = writeln!(
            out,
            r#"<text x="{}" y="{}" text-anchor="middle" font-size="16" font-weight="bold">{}</text>"#,
            num((X0 + X1) / 2.0),
            num(TOP / 2.0 + 6.0),
            escape(&self.title)
        );
        let _ = writeln!(
            out,
            r#"<text x="{}" y="{}" text-anchor="middle" font-size="13">{}</text>"#,
            num((X0 + X1) / 2.0),
            num(HEIGHT - 18.0),
            escape(&self.x_label)
        );
        let (yx, yy) = (20.0, (Y0 + Y1) / 2.0);
        let _ = writeln!(
            out,
            r#"<text x="{x}" y="{y}" text-anchor="middle" font-size="13" transform="rotate(-90 {x} {y})">{}</text>"#,
            escape(&self.y_label),
            x = num(yx),
            y = num(yy)
        );
        out.push_str("</svg>");
        out
    }

    fn series_styles(&self) -> Vec<DrawStyle> {
        let (mut lines, mut masks) = (0, 0);
        self.series
            .iter()
            .map(|s| match s.style {
                Style::Line => {
                    lines += 1;
                    DrawStyle {
                        colour: LINE_COLOURS[(lines - 1) % LINE_COLOURS.len()],
                        width: "1.5",
                        dash: "",
                    }
                }
                Style::Mask(_) => {
                    masks += 1;
                    DrawStyle {
                        colour: MASK_COLOURS[(masks - 1) % MASK_COLOURS.len()],
                        width: "2",
                        dash: r#" stroke-dasharray="8 4""#,
                    }
                }
            })
            .collect()
    }

    fn write_grid_and_ticks(&self, out: &mut String, x_axis: &Axis, y_axis: &Axis) {
        for t in x_axis.minor_ticks() {
            let px = x_axis.to_px(t, X0, X1);
            let _ = writeln!(
                out,
                r##"<line x1="{p}" y1="{}" x2="{p}" y2="{}" stroke="#eeeeee" stroke-width="1"/>"##,
                num(Y0),
                num(Y1),
                p = num(px)
            );
        }
        for t in y_axis.minor_ticks() {
            let py = y_axis.to_px(t, Y1, Y0);
            let _ = writeln!(
                out,
                r##"<line x1="{}" y1="{p}" x2="{}" y2="{p}" stroke="#eeeeee" stroke-width="1"/>"##,
                num(X0),
                num(X1),
                p = num(py)
            );
        }
        for (t, label) in x_axis.major_ticks() {
            let px = num(x_axis.to_px(t, X0, X1));
            let _ = writeln!(
                out,
                r##"<line x1="{px}" y1="{}" x2="{px}" y2="{}" stroke="#cccccc" stroke-width="1"/>"##,
                num(Y0),
                num(Y1)
            );
            let _ = writeln!(
                out,
                r#"<line x1="{px}" y1="{}" x2="{px}" y2="{}" stroke="black" stroke-width="1"/>"#,
                num(Y1),
                num(Y1 + 5.0)
            );
            let _ = writeln!(
                out,
                r#"<text x="{px}" y="{}" text-anchor="middle">{}</text>"#,
                num(Y1 + 20.0),
                label
            );
        }
        for (t, label) in y_axis.major_ticks() {
            let py = num(y_axis.to_px(t, Y1, Y0));
            let _ = writeln!(
                out,
                r##"<line x1="{}" y1="{py}" x2="{}" y2="{py}" stroke="#cccccc" stroke-width="1"/>"##,
                num(X0),
                num(X1)
            );
            let _ = writeln!(
                out,
                r#"<line x1="{}" y1="{py}" x2="{}" y2="{py}" stroke="black" stroke-width="1"/>"#,
                num(X0 - 5.0),
                num(X0)
            );
            let _ = writeln!(
                out,
                r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
                num(X0 - 8.0),
                num(y_axis.to_px(t, Y1, Y0) + 4.0),
                label
            );
        }
    }

    fn write_legend(&self, out: &mut String, styles: &[DrawStyle]) {
        if self.series.is_empty() {
            return;
        }
        const ROW: f64 = 18.0;
        const SAMPLE: f64 = 28.0;
        // Rough width of a 12 px sans-serif character; the box only needs
        // to be about right.
        let longest = self
            .series
            .iter()
            .map(|s| s.name.chars().count())
            .max()
            .unwrap_or(0) as f64;
        let w = (SAMPLE + 18.0 + 7.0 * longest).min(X1 - X0 - 20.0);
        let h = ROW * self.series.len() as f64 + 8.0;
        let (lx, ly) = (X1 - 10.0 - w, Y0 + 10.0);
        let _ = writeln!(
            out,
            r##"<rect x="{}" y="{}" width="{}" height="{}" fill="white" fill-opacity="0.85" stroke="#999999" stroke-width="1"/>"##,
            num(lx),
            num(ly),
            num(w),
            num(h)
        );
        for (i, (series, style)) in self.series.iter().zip(styles).enumerate() {
            let cy = ly + 4.0 + ROW * (i as f64 + 0.5);
            let _ = writeln!(
                out,
                r#"<line x1="{}" y1="{y}" x2="{}" y2="{y}" stroke="{}" stroke-width="{}"{}/>"#,
                num(lx + 6.0),
                num(lx + 6.0 + SAMPLE),
                style.colour,
                style.width,
                style.dash,
                y = num(cy)
            );
            let _ = writeln!(
                out,
                r#"<text x="{}" y="{}">{}</text>"#,
                num(lx + 12.0 + SAMPLE),
                num(cy + 4.0),
                escape(&series.name)
            );
        }
    }
}

/// Resolved drawing attributes of one series.
struct DrawStyle {
    colour: &'static str,
    width: &'static str,
    dash: &'static str,
}

impl Series {
    fn points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.xs.iter().copied().zip(self.ys.iter().copied())
    }

    /// SVG path data; a sub-path is broken at every undrawable point.
    fn path(&self, x_axis: &Axis, y_axis: &Axis, xs: Scale, ys: Scale) -> String {
        let mut d = String::new();
        let mut prev: Option<(f64, f64)> = None;
        for (x, y) in self.points() {
            let p = match (transform(xs, x), transform(ys, y)) {
                (Some(tx), Some(ty)) => {
                    let p = (x_axis.to_px(tx, X0, X1), y_axis.to_px(ty, Y1, Y0));
                    (p.0.is_finite() && p.1.is_finite()).then_some(p)
                }
                _ => None,
            };
            let Some((px, py)) = p else {
                prev = None;
                continue;
            };
            match prev {
                None => {
                    if !d.is_empty() {
                        d.push(' ');
                    }
                    let _ = write!(d, "M{} {}", num(px), num(py));
                }
                Some((_, prev_py)) => {
                    if self.style == Style::Mask(MaskShape::Stepped) {
                        let _ = write!(d, " L{} {}", num(px), num(prev_py));
                    }
                    let _ = write!(d, " L{} {}", num(px), num(py));
                }
            }
            prev = Some((px, py));
        }
        d
    }
}

/// A fitted axis, in transformed units (`log10(value)` for a log axis).
struct Axis {
    scale: Scale,
    lo: f64,
    hi: f64,
    /// Linear tick step (unused on log axes).
    step: f64,
}

impl Axis {
    /// Fits the axis to the (already drawable) values. `margin` leaves a
    /// little room so that extreme values do not sit on the frame.
    fn fit(scale: Scale, values: &[f64], margin: bool) -> Self {
        let ts = values.iter().filter_map(|&v| transform(scale, v));
        let (min, max) = ts.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
            (a.min(t), b.max(t))
        });
        let fitted = match scale {
            Scale::Log10 => Self::fit_log(min, max, margin),
            Scale::Linear => Self::fit_linear(min, max, margin),
        };
        fitted
            .filter(|a| {
                a.lo.is_finite()
                    && a.hi.is_finite()
                    && (a.hi - a.lo).is_finite()
                    && a.hi > a.lo
                    && a.step.is_finite()
                    && a.step > 0.0
            })
            .unwrap_or(match scale {
                // Nothing drawable (or absurd values): a neutral frame.
                Scale::Log10 => Self {
                    scale,
                    lo: 0.0,
                    hi: 1.0,
                    step: 1.0,
                },
                Scale::Linear => Self {
                    scale,
                    lo: 0.0,
                    hi: 1.0,
                    step: 0.2,
                },
            })
    }

    fn fit_log(min: f64, max: f64, margin: bool) -> Option<Self> {
        if !(min.is_finite() && max.is_finite()) {
            return None;
        }
        let mut lo = min.floor();
        let mut hi = max.ceil();
        if margin {
            // Values within 5 % of a decade of the frame get one more decade.
            if min - lo < 0.05 {
                lo -= 1.0;
            }
            if hi - max < 0.05 {
                hi += 1.0;
            }
        }
        if hi <= lo {
            hi = lo + 1.0;
        }
        Some(Self {
            scale: Scale::Log10,
            lo,
            hi,
            step: 1.0,
        })
    }

    fn fit_linear(min: f64, max: f64, margin: bool) -> Option<Self> {
        if !(min.is_finite() && max.is_finite()) {
            return None;
        }
        let (mut min, mut max) = (min, max);
        if max - min <= 0.0 {
            let pad = if min == 0.0 { 1.0 } else { 0.5 * min.abs() };
            min -= pad;
            max += pad;
        } else if margin {
            let pad = 0.05 * (max - min);
            min -= pad;
            max += pad;
        }
        let step = nice_step((max - min) / 6.0)?;
        let lo = (min / step).floor() * step;
        let hi = (max / step).ceil() * step;
        Some(Self {
            scale: Scale::Linear,
            lo,
            hi,
            step,
        })
    }

    /// Pixel position of transformed value `t` on a span from `a` (at `lo`)
    /// to `b` (at `hi`).
    fn to_px(&self, t: f64, a: f64, b: f64) -> f64 {
        a + (t - self.lo) / (self.hi - self.lo) * (b - a)
    }

    /// Major ticks (transformed position, SVG label markup).
    fn major_ticks(&self) -> Vec<(f64, String)> {
        match self.scale {
            Scale::Log10 => {
                let (lo, hi) = (self.lo as i64, self.hi as i64);
                // At most about 10 labelled decades.
                let stride = ((hi - lo) / 10 + 1).max(1);
                (lo..=hi)
                    .filter(|k| (k - lo) % stride == 0)
                    .map(|k| {
                        (
                            k as f64,
                            format!(r#"10<tspan dy="-7" font-size="9">{k}</tspan>"#),
                        )
                    })
                    .collect()
            }
            Scale::Linear => {
                let first = (self.lo / self.step).round() as i64;
                let last = (self.hi / self.step).round() as i64;
                if last - first > 100 {
                    return Vec::new();
                }
                let labels = LinearLabels::new(self.lo, self.hi, self.step);
                (first..=last)
                    .map(|i| {
                        let t = i as f64 * self.step;
                        (t, labels.format(t))
                    })
                    .collect()
            }
        }
    }

    /// Minor grid positions: 2..9 times each decade on log axes showing at
    /// most 8 decades; none on linear axes.
    fn minor_ticks(&self) -> Vec<f64> {
        if self.scale != Scale::Log10 || self.hi - self.lo > 8.0 {
            return Vec::new();
        }
        let (lo, hi) = (self.lo as i64, self.hi as i64);
        (lo..hi)
            .flat_map(|k| (2..10).map(move |m| k as f64 + f64::from(m).log10()))
            .collect()
    }
}

/// Fixed-format labels for one linear axis.
struct LinearLabels {
    exponential: bool,
    digits: usize,
    step: f64,
}

impl LinearLabels {
    fn new(lo: f64, hi: f64, step: f64) -> Self {
        let biggest = lo.abs().max(hi.abs());
        let step_mag = step.log10().floor();
        if !(1e-3..1e6).contains(&biggest) {
            let digits = (biggest.log10().floor() - step_mag).clamp(0.0, 6.0) as usize;
            Self {
                exponential: true,
                digits,
                step,
            }
        } else {
            Self {
                exponential: false,
                digits: (-step_mag).clamp(0.0, 10.0) as usize,
                step,
            }
        }
    }

    fn format(&self, t: f64) -> String {
        // Snap rounding residue (e.g. 3 * 0.1) and avoid "-0".
        let t = if t.abs() < 1e-9 * self.step { 0.0 } else { t };
        if self.exponential && t == 0.0 {
            "0".to_owned()
        } else if self.exponential {
            format!("{:.*e}", self.digits, t)
        } else {
            format!("{:.*}", self.digits, t)
        }
    }
}

/// Smallest 1, 2 or 5 times a power of ten that is at least `raw`.
fn nice_step(raw: f64) -> Option<f64> {
    if !(raw.is_finite() && raw > 0.0) {
        return None;
    }
    let mag = 10f64.powf(raw.log10().floor());
    let norm = raw / mag;
    let mult = if norm <= 1.0 {
        1.0
    } else if norm <= 2.0 {
        2.0
    } else if norm <= 5.0 {
        5.0
    } else {
        10.0
    };
    Some(mult * mag)
}

/// Value in plot coordinates, or `None` if it cannot be drawn on `scale`.
fn transform(scale: Scale, v: f64) -> Option<f64> {
    match scale {
        Scale::Linear => v.is_finite().then_some(v),
        Scale::Log10 => (v.is_finite() && v > 0.0).then(|| v.log10()),
    }
}

/// Fixed-precision coordinate (two decimals, never `-0.00`).
fn num(v: f64) -> String {
    let s = format!("{v:.2}");
    if s == "-0.00" {
        "0.00".to_owned()
    } else {
        s
    }
}

/// Escapes the five XML special characters (for text written into SVG or XML).
pub fn escape(text: &str) -> String {
    quick_xml::escape::escape(text).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escape_writes_the_five_entities_the_executive_writes_too() {
        assert_eq!(escape("plain 1.5 mN"), "plain 1.5 mN");
        assert_eq!(escape(r#"<a&'b">"#), "&lt;a&amp;&apos;b&quot;&gt;");
    }

    /// Checks that tags nest properly (a crude well-formedness test: no
    /// attribute value in this writer's output contains '<' or '>').
    fn assert_balanced(svg: &str) {
        let mut stack: Vec<&str> = Vec::new();
        let mut rest = svg;
        while let Some(start) = rest.find('<') {
            let end = rest[start..].find('>').expect("unclosed tag") + start;
            let tag = &rest[start + 1..end];
            if let Some(name) = tag.strip_prefix('/') {
                assert_eq!(stack.pop(), Some(name), "mismatched </{name}>");
            } else if !tag.ends_with('/') {
                let name = tag.split_whitespace().next().unwrap();
                stack.push(name);
            }
            rest = &rest[end + 1..];
        }
        assert!(stack.is_empty(), "unclosed: {stack:?}");
    }

    fn psd_plot() -> Plot {
        let f: Vec<f64> = (0..200).map(|k| k as f64 * 0.005).collect();
        let root: Vec<f64> = f
            .iter()
            .map(|&x| 1e-12 * (1.0 + 0.01 / (x + 1e-9)))
            .collect();
        Plot::new(
            "Drag-free residual <acc> & mask",
            "Frequency [Hz]",
            "ASD [m/s^2/√Hz]",
        )
        .log_log()
        .with_series(Series::line("x axis \"common\"", f.clone(), root))
        .with_series(Series::mask(
            "requirement",
            vec![0.005, 0.1, 0.1, 0.5],
            vec![3e-12, 3e-12, 1e-10, 1e-10],
            MaskShape::Piecewise,
        ))
    }

    #[test]
    fn output_is_well_formed_and_labelled() {
        let svg = psd_plot().to_svg();
        assert!(svg.starts_with("<svg"));
        assert!(svg.ends_with("</svg>"));
        assert_balanced(&svg);
        assert!(svg.contains("Drag-free residual &lt;acc&gt; &amp; mask"));
        assert!(svg.contains("x axis &quot;common&quot;"));
        assert!(svg.contains(">requirement<"));
        assert!(svg.contains("Frequency [Hz]"));
        assert!(svg.contains("ASD [m/s^2/√Hz]"));
        assert!(svg.contains(r#"stroke-dasharray="8 4""#));
        assert!(!svg.contains("NaN") && !svg.to_lowercase().contains("inf"));
    }

    #[test]
    fn invalid_points_are_skipped_on_log_axes() {
        let xs = vec![f64::NAN, 0.0, -1.0, 0.01, 0.1, f64::INFINITY, 1.0, 10.0];
        let ys = vec![1.0, 2.0, 3.0, -5.0, 1e-3, 4.0, f64::NAN, 1e-1];
        let plot = Plot::new("bad data", "f", "y")
            .log_log()
            .with_series(Series::line("dirty", xs.clone(), ys.clone()))
            .with_series(Series::mask(
                "all bad",
                vec![0.0, -2.0],
                vec![1.0, 2.0],
                MaskShape::Stepped,
            ))
            .with_series(Series::line("empty", vec![], vec![]));
        let svg = plot.to_svg();
        assert_balanced(&svg);
        for bad in ["NaN", "nan", "inf", "Inf"] {
            assert!(!svg.contains(bad), "{bad} in output");
        }
        for name in ["dirty", "all bad", "empty"] {
            assert!(svg.contains(name));
        }
        // Only (0.1, 1e-3) and (10, 0.1) are drawable and they are not
        // adjacent, so the line is two single-point sub-paths.
        let path = svg.lines().find(|l| l.starts_with("<path")).unwrap();
        assert_eq!(path.matches('M').count(), 2, "{path}");
        assert_eq!(path.matches('L').count(), 0, "{path}");
        assert_eq!(svg.matches("<path").count(), 1);

        // The same data on linear axes keeps the zero and negative points.
        let lin = Plot::new("lin", "x", "y").with_series(Series::line("dirty", xs, ys));
        let svg = lin.to_svg();
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
        assert_balanced(&svg);

        // Nothing at all to draw still gives a valid frame.
        let svg = Plot::new("nothing", "x", "y").log_log().to_svg();
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
    }

    #[test]
    fn log_ticks_are_decades() {
        let plot = Plot::new("t", "x", "y")
            .scales(Scale::Log10, Scale::Linear)
            .with_series(Series::line("s", vec![0.003, 0.2], vec![1.0, 2.0]));
        let svg = plot.to_svg();
        let label = |k: i32| format!(r#">10<tspan dy="-7" font-size="9">{k}</tspan></text>"#);
        for k in -3..=0 {
            assert!(svg.contains(&label(k)), "missing 10^{k}");
        }
        assert!(!svg.contains(&label(-4)) && !svg.contains(&label(1)));
        // The four decades are evenly spaced over the plot width (690 px).
        let axis = Axis::fit(Scale::Log10, &[0.003, 0.2], false);
        assert_eq!((axis.lo, axis.hi), (-3.0, 0.0));
        let px: Vec<f64> = axis
            .major_ticks()
            .iter()
            .map(|(t, _)| axis.to_px(*t, X0, X1))
            .collect();
        assert_eq!(px, vec![90.0, 320.0, 550.0, 780.0]);
        // Minor grid at 2..9 x each decade.
        assert_eq!(axis.minor_ticks().len(), 3 * 8);
        assert!((axis.minor_ticks()[0] - (-3.0 + 2f64.log10())).abs() < 1e-15);

        // The y axis pads values sitting on a decade by one decade.
        let y = Axis::fit(Scale::Log10, &[1e-12, 3e-11], true);
        assert_eq!((y.lo, y.hi), (-13.0, -10.0));
        // Many decades are labelled with a stride.
        let wide = Axis::fit(Scale::Log10, &[1e-30, 1e30], false);
        let ticks = wide.major_ticks();
        assert!(ticks.len() <= 11 && ticks.len() >= 6, "{}", ticks.len());
        assert!(wide.minor_ticks().is_empty());
    }

    #[test]
    fn linear_ticks_are_nice() {
        let axis = Axis::fit(Scale::Linear, &[0.0, 9.3], false);
        let labels: Vec<String> = axis.major_ticks().into_iter().map(|(_, l)| l).collect();
        assert_eq!(labels, ["0", "2", "4", "6", "8", "10"]);
        let axis = Axis::fit(Scale::Linear, &[-0.25, 0.3], false);
        let labels: Vec<String> = axis.major_ticks().into_iter().map(|(_, l)| l).collect();
        assert_eq!(labels, ["-0.3", "-0.2", "-0.1", "0.0", "0.1", "0.2", "0.3"]);
        let axis = Axis::fit(Scale::Linear, &[1e-9, 4e-9], false);
        let labels: Vec<String> = axis.major_ticks().into_iter().map(|(_, l)| l).collect();
        assert_eq!(labels.first().map(String::as_str), Some("1.0e-9"));
        assert_eq!(labels.last().map(String::as_str), Some("4.0e-9"));
        let axis = Axis::fit(Scale::Linear, &[-2e-9, 2e-9], false);
        let labels: Vec<String> = axis.major_ticks().into_iter().map(|(_, l)| l).collect();
        assert!(labels.contains(&"0".to_owned()), "{labels:?}");
        // A constant series still gets a non-empty range.
        let axis = Axis::fit(Scale::Linear, &[5.0, 5.0], true);
        assert!(axis.lo < 5.0 && axis.hi > 5.0);
        // Absurd spans fall back instead of producing non-finite output.
        let svg = Plot::new("huge", "x", "y")
            .with_series(Series::line("h", vec![-f64::MAX, f64::MAX], vec![0.0, 1.0]))
            .to_svg();
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
    }

    #[test]
    fn stepped_mask_draws_levels() {
        let plot = Plot::new("m", "x", "y").with_series(Series::mask(
            "req",
            vec![0.0, 1.0, 2.0],
            vec![1.0, 3.0, 3.0],
            MaskShape::Stepped,
        ));
        let svg = plot.to_svg();
        let path = svg.lines().find(|l| l.starts_with("<path")).unwrap();
        // M p0, then for each later point a horizontal and a vertical leg.
        assert_eq!(path.matches('M').count(), 1);
        assert_eq!(path.matches(" L").count(), 4);
    }

    #[test]
    fn output_is_deterministic() {
        let a = psd_plot().to_svg();
        let b = psd_plot().clone().to_svg();
        assert_eq!(a, b);
        assert_eq!(a, psd_plot().to_svg());
        let dir = std::env::temp_dir().join(format!("svg-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("plot.svg");
        psd_plot().save(&file, |p, b| std::fs::write(p, b)).unwrap();
        assert_eq!(std::fs::read_to_string(&file).unwrap(), format!("{a}\n"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
