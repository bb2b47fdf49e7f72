//! Live training curves as SVG: one line chart per metric (success rate,
//! TD loss), x in batch steps. Plain strings, so they are tested natively
//! and dropped into the page as they are.

use std::fmt::Write;

const W: f32 = 420.0;
const H: f32 = 180.0;
const PAD_L: f32 = 48.0;
const PAD_R: f32 = 10.0;
const PAD_T: f32 = 22.0;
const PAD_B: f32 = 28.0;

/// A line chart of `points` (x, y); `y_range` fixes the y axis (e.g. 0–1
/// for a success rate), else it spans the data.
pub fn line_chart(title: &str, points: &[(f64, f64)], y_range: Option<(f64, f64)>) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {W} {H}" class="chart" role="img" aria-label="{t}">"#,
        t = escape(title)
    );
    let _ = write!(s, r#"<text x="{PAD_L}" y="15" class="chart-title">{}</text>"#, escape(title));
    let finite: Vec<(f64, f64)> = points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
    if finite.is_empty() {
        let _ =
            write!(s, r#"<text x="{}" y="{}" class="chart-empty">no data yet</text></svg>"#, W / 2.0 - 30.0, H / 2.0);
        return s;
    }
    let (x0, x1) = span(finite.iter().map(|p| p.0));
    let (y0, y1) = y_range.unwrap_or_else(|| span(finite.iter().map(|p| p.1)));
    let px = |x: f64| PAD_L as f64 + (x - x0) / (x1 - x0) * f64::from(W - PAD_L - PAD_R);
    let py = |y: f64| f64::from(H - PAD_B) - (y - y0) / (y1 - y0) * f64::from(H - PAD_T - PAD_B);
    let _ = write!(
        s,
        r#"<rect x="{PAD_L}" y="{PAD_T}" width="{}" height="{}" class="chart-frame"/>"#,
        W - PAD_L - PAD_R,
        H - PAD_T - PAD_B
    );
    for (y, anchor) in [(y0, H - PAD_B), (y1, PAD_T + 8.0)] {
        let _ = write!(
            s,
            r#"<text x="{}" y="{anchor}" class="chart-tick" text-anchor="end">{}</text>"#,
            PAD_L - 4.0,
            tick(y)
        );
    }
    for (x, anchor) in [(x0, "start"), (x1, "end")] {
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{}" class="chart-tick" text-anchor="{anchor}">{}</text>"#,
            px(x),
            H - 8.0,
            tick(x)
        );
    }
    let path: Vec<String> = finite.iter().map(|&(x, y)| format!("{:.1},{:.1}", px(x), py(y.clamp(y0, y1)))).collect();
    let _ = write!(s, r#"<polyline points="{}" class="chart-line"/>"#, path.join(" "));
    if let Some(&(x, y)) = finite.last() {
        let _ = write!(s, r#"<circle cx="{:.1}" cy="{:.1}" r="3" class="chart-dot"/>"#, px(x), py(y.clamp(y0, y1)));
    }
    s.push_str("</svg>");
    s
}

/// `(min, max)` of `values`, widened when flat.
fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if hi - lo < 1e-12 {
        (lo - 0.5, hi + 0.5)
    } else {
        (lo, hi)
    }
}

fn tick(v: f64) -> String {
    if v.abs() >= 1000.0 || v == v.round() {
        format!("{v:.0}")
    } else if v.abs() >= 0.01 {
        format!("{v:.2}")
    } else {
        format!("{v:.1e}")
    }
}

pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chart_draws_every_point_inside_its_frame() {
        let svg = line_chart("success <rate>", &[(0.0, 0.0), (10.0, 0.5), (20.0, 1.0)], Some((0.0, 1.0)));
        assert!(svg.contains("success &lt;rate&gt;"));
        let pts = svg.split("points=\"").nth(1).and_then(|s| s.split('"').next()).expect("a polyline");
        let pts: Vec<(f32, f32)> = pts
            .split(' ')
            .map(|p| {
                let (x, y) = p.split_once(',').expect("x,y");
                (x.parse().expect("x"), y.parse().expect("y"))
            })
            .collect();
        assert_eq!(pts.len(), 3);
        assert_eq!(pts[0], (PAD_L, H - PAD_B));
        assert_eq!(pts[2], (W - PAD_R, PAD_T));
    }

    #[test]
    fn no_data_and_flat_data_still_draw() {
        assert!(line_chart("loss", &[], None).contains("no data yet"));
        assert!(line_chart("loss", &[(f64::NAN, 1.0)], None).contains("no data yet"));
        let flat = line_chart("loss", &[(1.0, 2.0), (2.0, 2.0)], None);
        assert!(flat.contains("polyline") && !flat.contains("NaN"), "{flat}");
    }
}
