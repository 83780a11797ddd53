//! The campaign's figures as SVG. Histograms are drawn with the report's plot writer
//! (`dfac_report::svg`, a stepped outline); scatter plots and heat maps, which it does not
//! draw, are small writers here in the same spirit: fixed size, fixed number precision, so
//! the same data always give the same bytes.

use std::fmt::Write as _;

use dfac::report::svg::{escape as esc, Plot, Series};

const W: f64 = 800.0;
const H: f64 = 500.0;
const X0: f64 = 90.0;
const X1: f64 = 780.0;
const Y0: f64 = 45.0;
const Y1: f64 = 435.0;

/// The finite range of `v`, widened when it is a point.
fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 * lo.abs().max(1.0) {
        let d = 0.5 * lo.abs().max(1.0) * 1e-3 + 0.5;
        return (lo - d, hi + d);
    }
    (lo, hi)
}

/// A histogram of `values` (finite ones), as a stepped outline.
pub fn histogram(title: &str, x_label: &str, values: &[f64]) -> String {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    let (lo, hi) = range(v.iter().copied());
    let bins = ((v.len() as f64).sqrt().ceil() as usize).clamp(5, 40);
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0u64; bins];
    for x in &v {
        let k = (((x - lo) / width) as usize).min(bins - 1);
        counts[k] += 1;
    }
    let (mut xs, mut ys) = (vec![lo], vec![0.0]);
    for (k, c) in counts.iter().enumerate() {
        let (a, b) = (lo + k as f64 * width, lo + (k + 1) as f64 * width);
        xs.extend([a, b]);
        ys.extend([*c as f64, *c as f64]);
    }
    xs.push(hi);
    ys.push(0.0);
    Plot::new(title, x_label, "runs")
        .with_series(Series::line(format!("{} runs", v.len()), xs, ys))
        .to_svg()
}

/// Linear axis ticks: about five at 1/2/5 steps.
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let raw = (hi - lo) / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + 1e-9 * step && out.len() < 20 {
        out.push(if t.abs() < 1e-12 * step { 0.0 } else { t });
        t += step;
    }
    out
}

fn frame(out: &mut String, title: &str, x_label: &str, y_label: &str) {
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(
        out,
        r#"<rect x="0" y="0" width="{W}" height="{H}" fill="white"/>"#
    );
    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="28" text-anchor="middle" font-size="16" font-weight="bold">{}</text>"#,
        (X0 + X1) / 2.0,
        esc(title)
    );
    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="13">{}</text>"#,
        (X0 + X1) / 2.0,
        H - 18.0,
        esc(x_label)
    );
    let yy = (Y0 + Y1) / 2.0;
    let _ = writeln!(
        out,
        r#"<text x="20" y="{yy:.1}" text-anchor="middle" font-size="13" transform="rotate(-90 20 {yy:.1})">{}</text>"#,
        esc(y_label)
    );
}

/// A scatter plot of `(x, y)` points: passes blue, the rest red; a dashed line at y = 0
/// when the y range holds it.
pub fn scatter(title: &str, x_label: &str, y_label: &str, pts: &[(f64, f64, bool)]) -> String {
    let ok: Vec<_> = pts
        .iter()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    let (xl, xh) = range(ok.iter().map(|p| p.0));
    let (yl, yh) = range(ok.iter().map(|p| p.1));
    let (xl, xh) = (xl - 0.03 * (xh - xl), xh + 0.03 * (xh - xl));
    let (yl, yh) = (yl - 0.05 * (yh - yl), yh + 0.05 * (yh - yl));
    let px = |x: f64| X0 + (x - xl) / (xh - xl) * (X1 - X0);
    let py = |y: f64| Y1 - (y - yl) / (yh - yl) * (Y1 - Y0);
    let mut out = String::new();
    frame(&mut out, title, x_label, y_label);
    for t in ticks(xl, xh) {
        let _ = writeln!(
            out,
            r##"<line x1="{x:.2}" y1="{Y0}" x2="{x:.2}" y2="{Y1}" stroke="#dddddd"/><text x="{x:.2}" y="{:.1}" text-anchor="middle">{}</text>"##,
            Y1 + 16.0,
            fmt(t),
            x = px(t)
        );
    }
    for t in ticks(yl, yh) {
        let _ = writeln!(
            out,
            r##"<line x1="{X0}" y1="{y:.2}" x2="{X1}" y2="{y:.2}" stroke="#dddddd"/><text x="{:.1}" y="{:.2}" text-anchor="end">{}</text>"##,
            X0 - 6.0,
            py(t) + 4.0,
            fmt(t),
            y = py(t)
        );
    }
    if yl < 0.0 && yh > 0.0 {
        let _ = writeln!(
            out,
            r##"<line x1="{X0}" y1="{y:.2}" x2="{X1}" y2="{y:.2}" stroke="#d62728" stroke-width="1.5" stroke-dasharray="8 4"/>"##,
            y = py(0.0)
        );
    }
    for (x, y, pass) in ok {
        let _ = writeln!(
            out,
            r#"<circle cx="{:.2}" cy="{:.2}" r="3" fill="{}" fill-opacity="0.7"/>"#,
            px(*x),
            py(*y),
            if *pass { "#1f77b4" } else { "#d62728" }
        );
    }
    let _ = writeln!(
        out,
        r#"<rect x="{X0}" y="{Y0}" width="{:.1}" height="{:.1}" fill="none" stroke="black"/>"#,
        X1 - X0,
        Y1 - Y0
    );
    let _ = writeln!(
        out,
        r##"<circle cx="{:.1}" cy="{:.1}" r="3" fill="#1f77b4"/><text x="{:.1}" y="{:.1}">TABLE 1 met</text><circle cx="{:.1}" cy="{:.1}" r="3" fill="#d62728"/><text x="{:.1}" y="{:.1}">not met</text>"##,
        X1 - 190.0,
        Y0 - 8.0,
        X1 - 182.0,
        Y0 - 4.0,
        X1 - 80.0,
        Y0 - 8.0,
        X1 - 72.0,
        Y0 - 4.0
    );
    out.push_str("</svg>\n");
    out
}

/// A number for a label: few digits.
fn fmt(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// A heat map: `z[row][col]` over `xs` (columns) and `ys` (rows), each cell labelled with its
/// value; blue low, red high (`high_bad = false` swaps them); empty cells grey.
pub fn heatmap(
    title: &str,
    x_label: &str,
    xs: &[f64],
    y_label: &str,
    ys: &[f64],
    z: &[Vec<Option<f64>>],
    high_bad: bool,
) -> String {
    let (lo, hi) = range(z.iter().flatten().flatten().copied());
    let (nx, ny) = (xs.len().max(1), ys.len().max(1));
    let (cw, ch) = ((X1 - X0) / nx as f64, (Y1 - Y0) / ny as f64);
    let mut out = String::new();
    frame(&mut out, title, x_label, y_label);
    for (r, row) in z.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            let (x, y) = (X0 + c as f64 * cw, Y1 - (r + 1) as f64 * ch);
            let (fill, label) = match v {
                Some(v) if v.is_finite() => {
                    let mut t = ((v - lo) / (hi - lo)).clamp(0.0, 1.0);
                    if !high_bad {
                        t = 1.0 - t;
                    }
                    // Blue (good) to red (bad) through white.
                    let (rr, gg, bb) = if t < 0.5 {
                        let s = t / 0.5;
                        (
                            (49.0 + s * 206.0) as u8,
                            (130.0 + s * 125.0) as u8,
                            (189.0 + s * 66.0) as u8,
                        )
                    } else {
                        let s = (t - 0.5) / 0.5;
                        (255, (255.0 - s * 200.0) as u8, (255.0 - s * 210.0) as u8)
                    };
                    (format!("#{rr:02x}{gg:02x}{bb:02x}"), format!("{v:.2}"))
                }
                _ => ("#cccccc".into(), "-".into()),
            };
            let _ = writeln!(
                out,
                r#"<rect x="{x:.2}" y="{y:.2}" width="{cw:.2}" height="{ch:.2}" fill="{fill}" stroke="white"/><text x="{:.2}" y="{:.2}" text-anchor="middle">{}</text>"#,
                x + cw / 2.0,
                y + ch / 2.0 + 4.0,
                esc(&label)
            );
        }
    }
    for (c, v) in xs.iter().enumerate() {
        let _ = writeln!(
            out,
            r#"<text x="{:.2}" y="{:.1}" text-anchor="middle">{}</text>"#,
            X0 + (c as f64 + 0.5) * cw,
            Y1 + 16.0,
            fmt(*v)
        );
    }
    for (r, v) in ys.iter().enumerate() {
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.2}" text-anchor="end">{}</text>"#,
            X0 - 6.0,
            Y1 - (r as f64 + 0.5) * ch + 4.0,
            fmt(*v)
        );
    }
    out.push_str("</svg>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_are_deterministic_and_finite() {
        let v = [1.0, 2.5, -3.0, f64::NAN, 4.0];
        assert_eq!(histogram("h", "x", &v), histogram("h", "x", &v));
        let pts = [(1.0, -2.0, false), (2.0, 3.0, true), (f64::NAN, 1.0, true)];
        let s = scatter("s", "x", "y", &pts);
        assert!(s.starts_with("<svg") && !s.contains("NaN") && s.contains("<circle"));
        let z = vec![vec![Some(1.0), None], vec![Some(-2.0), Some(3.0)]];
        let h = heatmap("m", "x", &[1.0, 2.0], "y", &[10.0, 20.0], &z, false);
        assert!(h.contains("#cccccc") && !h.contains("NaN"));
        // One value or none: still a figure.
        assert!(histogram("h", "x", &[]).starts_with("<svg"));
        assert!(scatter("s", "x", "y", &[(1.0, 1.0, true)]).contains("<circle"));
    }
}
