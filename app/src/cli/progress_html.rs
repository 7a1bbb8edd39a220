//! `tonus progress PSEUDONYM --html OUT`: the progress as one self-contained, printable HTML
//! file — the patient's pseudonym and date range, per stage an inline SVG plot of the tracking
//! error per session (± its standard error from the movement-to-movement spread) and of SPARC,
//! the trend with its noise verdict, and the table of sessions. No script, no external asset: a
//! clinic can file it or print it to PDF.

use crate::disk::registry::progress::{ProgressJson, Trend};
use std::fmt::Write as _;

/// `text` safe inside HTML text and attribute values.
#[must_use]
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c if c.is_control() && c != '\n' => out.push('\u{fffd}'),
            c => out.push(c),
        }
    }
    out
}

/// One series of a plot: per session (by its number from 1), a value and an optional ± bar.
struct Series<'a> {
    colour: &'a str,
    points: Vec<(usize, f64, Option<f64>)>,
}

/// A line plot over the session numbers `1..=sessions`, in `unit`.
fn plot(title: &str, unit: &str, sessions: usize, series: &[Series<'_>]) -> String {
    const W: f64 = 640.0;
    const H: f64 = 210.0;
    const L: f64 = 56.0;
    const R: f64 = 12.0;
    const T: f64 = 26.0;
    const B: f64 = 34.0;
    let (lo, hi) = value_range(series);
    let x = |i: usize| {
        if sessions <= 1 { L + (W - L - R) / 2.0 } else { L + (W - L - R) * (i - 1) as f64 / (sessions - 1) as f64 }
    };
    let y = |v: f64| T + (H - T - B) * (hi - v) / (hi - lo);
    let mut svg = String::new();
    let _ = write!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {W} {H}" width="{W}" height="{H}" role="img" aria-label="{t}">"#,
        t = escape(title)
    );
    let _ = write!(svg, r#"<text x="{L}" y="16" class="pt">{}</text>"#, escape(title));
    // Axes and a grid of five values.
    let _ = write!(svg, r#"<line x1="{L}" y1="{T}" x2="{L}" y2="{}" class="ax"/>"#, H - B);
    let _ = write!(svg, r#"<line x1="{L}" y1="{b}" x2="{}" y2="{b}" class="ax"/>"#, W - R, b = H - B);
    for k in 0..=4 {
        let v = lo + (hi - lo) * f64::from(k) / 4.0;
        let yy = y(v);
        let _ = write!(svg, r#"<line x1="{L}" y1="{yy:.1}" x2="{}" y2="{yy:.1}" class="gr"/>"#, W - R);
        let _ = write!(svg, r#"<text x="{}" y="{:.1}" class="tk" text-anchor="end">{v:.2}</text>"#, L - 6.0, yy + 4.0);
    }
    let step = sessions.div_ceil(10).max(1);
    for i in (1..=sessions).step_by(step) {
        let _ = write!(svg, r#"<text x="{:.1}" y="{}" class="tk" text-anchor="middle">{i}</text>"#, x(i), H - B + 16.0);
    }
    let _ = write!(
        svg,
        r#"<text x="{:.1}" y="{}" class="tk" text-anchor="middle">session</text><text x="12" y="{:.1}" class="tk" transform="rotate(-90 12 {:.1})" text-anchor="middle">{}</text>"#,
        L + (W - L - R) / 2.0,
        H - 4.0,
        T + (H - T - B) / 2.0,
        T + (H - T - B) / 2.0,
        escape(unit)
    );
    for s in series {
        draw_series(&mut svg, s, &x, &y);
    }
    svg.push_str("</svg>");
    svg
}

/// The values' range of a plot of `series` (their ± bars in it), padded by 8 % each way; a
/// plot of one value or none gets a range around it.
fn value_range(series: &[Series<'_>]) -> (f64, f64) {
    let values =
        series.iter().flat_map(|s| s.points.iter().flat_map(|&(_, v, e)| [v - e.unwrap_or(0.0), v + e.unwrap_or(0.0)]));
    let (mut lo, mut hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !lo.is_finite() || !hi.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        (lo, hi) = (lo - 0.5, hi + 0.5);
    }
    let pad = (hi - lo) * 0.08;
    (lo - pad, hi + pad)
}

/// One series drawn into `svg`: its line, its ± bars and its points, at `x(session)`, `y(value)`.
fn draw_series(svg: &mut String, s: &Series<'_>, x: &impl Fn(usize) -> f64, y: &impl Fn(f64) -> f64) {
    let pts: Vec<String> = s.points.iter().map(|&(i, v, _)| format!("{:.1},{:.1}", x(i), y(v))).collect();
    if pts.len() > 1 {
        let _ = write!(
            svg,
            r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="1.6"/>"#,
            pts.join(" "),
            s.colour
        );
    }
    for &(i, v, e) in &s.points {
        if let Some(e) = e.filter(|e| *e > 0.0) {
            let _ = write!(
                svg,
                r#"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="{}" stroke-width="1"/>"#,
                y(v - e),
                y(v + e),
                s.colour,
                x = x(i)
            );
        }
        let _ = write!(svg, r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{}"/>"#, x(i), y(v), s.colour);
    }
}

fn verdict(t: &Trend) -> &'static str {
    match t.exceeds_noise {
        Some(true) if t.change_m < 0.0 => "improved beyond the measurement noise",
        Some(true) => "worse beyond the measurement noise",
        Some(false) => "within the measurement noise",
        None => "noise unknown (fewer than two whole movements in a session)",
    }
}

/// One stage's section: the trend sentence and its plots.
fn stage_section(h: &mut String, p: &ProgressJson, stage: &str, t: &Trend) {
    let mut err = Series { colour: "#1f5fa8", points: Vec::new() };
    let mut sparc = Series { colour: "#b5562b", points: Vec::new() };
    let mut assistance = Series { colour: "#2f7d3a", points: Vec::new() };
    for (i, s) in p.sessions.iter().enumerate() {
        if let Some(st) = s.stages.get(stage) {
            let se = st.movement.error_movement_m_sd.map(|sd| sd / (st.movement.movements.max(1) as f64).sqrt() * 1e3);
            err.points.push((i + 1, st.mean_abs_error_movement_m * 1e3, se));
            if let Some(v) = st.movement.sparc_mean {
                sparc.points.push((i + 1, v, None));
            }
            if let Some(d) = st.dead_band_end_n {
                assistance.points.push((i + 1, d, None));
            }
        }
    }
    let _ = write!(h, "<h2>{}</h2>", escape(stage));
    let _ = write!(
        h,
        r"<div>Tracking error {:.2} mm in the first {k} session(s), {:.2} mm in the last {k}: change {:+.2} mm{}, {} (trend {} mm per session over {} session(s)).</div>",
        t.first_m * 1e3,
        t.last_m * 1e3,
        t.change_m * 1e3,
        t.noise_sd_m.map(|s| format!(" (noise σ<sub>Δ</sub> {:.2} mm)", s * 1e3)).unwrap_or_default(),
        verdict(t),
        t.slope_per_session_m.map_or_else(|| "—".to_owned(), |v| format!("{:+.3}", v * 1e3)),
        t.sessions,
        k = t.compared_sessions
    );
    h.push_str(&plot(&format!("{stage}: error along the movement (± standard error)"), "mm", p.sessions.len(), &[err]));
    if !sparc.points.is_empty() {
        h.push_str(&plot(
            &format!("{stage}: smoothness (SPARC, nearer 0 is smoother)"),
            "SPARC",
            p.sessions.len(),
            &[sparc],
        ));
    }
    // The assistance, when it changed from session to session (a plan's progression).
    let (lo, hi) =
        assistance.points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| (l.min(p.1), h.max(p.1)));
    if hi - lo > 1e-6 {
        h.push_str(&plot(
            &format!("{stage}: force dead band (the assistance: lower is more help)"),
            "N",
            p.sessions.len(),
            &[assistance],
        ));
    }
}

/// The table of sessions, a row per stage of each.
fn sessions_table(h: &mut String, p: &ProgressJson) {
    h.push_str(
        r#"<h2>Sessions</h2><table><tr><th>#</th><th class="l">date (UTC)</th><th>length s</th><th class="l">stage</th><th>error mm</th><th>± s.d. mm</th><th>movements</th><th>SPARC</th><th>speed peaks</th><th>assessments</th></tr>"#,
    );
    let opt = |v: Option<f64>, k: f64, d: usize| v.map_or_else(|| "—".to_owned(), |v| format!("{:.d$}", v * k));
    for (i, s) in p.sessions.iter().enumerate() {
        let rows = s.stages.len().max(1);
        for (j, st) in s.stages.values().enumerate() {
            h.push_str("<tr>");
            if j == 0 {
                let _ = write!(
                    h,
                    r#"<td rowspan="{rows}">{}</td><td class="l" rowspan="{rows}">{}</td><td rowspan="{rows}">{:.0}</td>"#,
                    i + 1,
                    escape(&s.date),
                    s.duration_secs
                );
            }
            let _ = write!(
                h,
                r#"<td class="l">{}</td><td>{:.2}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>"#,
                escape(&st.stage),
                st.mean_abs_error_movement_m * 1e3,
                opt(st.movement.error_movement_m_sd, 1e3, 2),
                st.movement.movements,
                opt(st.movement.sparc_mean, 1.0, 2),
                opt(st.movement.speed_peaks_mean, 1.0, 1),
            );
            if j == 0 {
                let _ = write!(h, r#"<td rowspan="{rows}">{}</td>"#, s.assessments.len());
            }
            h.push_str("</tr>\n");
        }
    }
    h.push_str("</table>\n");
}

/// The HTML document of `p`, made on `generated` (UTC, `YYYY-MM-DD HH:MM`).
#[must_use]
pub fn html(p: &ProgressJson, generated: &str) -> String {
    let mut h = String::new();
    let name = escape(&p.pseudonym);
    let range = match (&p.first_session, &p.last_session) {
        (Some(a), Some(b)) => format!("{} to {} (UTC)", escape(a), escape(b)),
        _ => "no sessions yet".to_owned(),
    };
    let _ = write!(
        h,
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Progress of {name}</title>
<style>
body {{ font-family: "DejaVu Sans", Arial, sans-serif; color: #222; margin: 24px auto; max-width: 980px; font-size: 13px; }}
h1 {{ font-size: 20px; margin: 0 0 4px; }} h2 {{ font-size: 15px; margin: 22px 0 6px; border-bottom: 1px solid #ccc; }}
.meta {{ color: #555; }} table {{ border-collapse: collapse; width: 100%; margin-top: 6px; }}
th, td {{ border: 1px solid #ccc; padding: 3px 6px; text-align: right; }} th {{ background: #f2f2f2; }}
td.l, th.l {{ text-align: left; }} .pt {{ font-size: 13px; font-weight: bold; fill: #222; }}
.tk {{ font-size: 10px; fill: #444; }} .ax {{ stroke: #444; }} .gr {{ stroke: #e4e4e4; }}
.note {{ color: #555; font-size: 11px; }} svg {{ display: block; margin: 6px 0; }}
@media print {{ body {{ margin: 0; max-width: none; }} h2 {{ page-break-after: avoid; }} svg, tr {{ page-break-inside: avoid; }} }}
</style></head><body>
<h1>Progress of {name}</h1>
<div class="meta">Affected side: {side} · {n} session(s), {range} · generated {gen} by Tonus {ver}</div>
"#,
        side = p.affected_side.unwrap_or("not recorded"),
        n = p.sessions.len(),
        gen = escape(generated),
        ver = env!("CARGO_PKG_VERSION"),
    );
    if !p.notes.is_empty() {
        let _ = write!(h, r#"<div class="meta">Notes: {}</div>"#, escape(&p.notes).replace('\n', "<br>"));
    }
    for (stage, t) in &p.trend {
        stage_section(&mut h, p, stage, t);
    }
    sessions_table(&mut h, p);
    h.push_str(
        r#"<p class="note">The error is the mean |hand − target| along the movement direction. Whether a change exceeds the noise: each session's mean over its m whole movements has the standard error s/√m (s the movement-to-movement s.d.); the change from the mean of the first k sessions to that of the last k is judged against σ<sub>Δ</sub> = √(Σ se²)/k, exceeding it when |Δ| &gt; 2σ<sub>Δ</sub>. Neighbouring movements are correlated and day-to-day variation is not in σ<sub>Δ</sub>: it is a lower bound of the noise. SPARC: Balasubramanian et al. 2015.</p>
</body></html>
"#,
    );
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn user_text_cannot_make_markup() {
        assert_eq!(
            escape(r#"<script>alert("x")</script> & 'y'"#),
            "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt; &amp; &#39;y&#39;"
        );
        assert_eq!(escape("a\u{1b}b"), "a\u{fffd}b");
    }

    #[test]
    fn the_document_is_self_contained_and_names_the_patient() {
        let p = ProgressJson {
            pseudonym: "P-<1>".into(),
            affected_side: Some("left"),
            notes: "n".into(),
            first_session: None,
            last_session: None,
            sessions: Vec::new(),
            trend: std::collections::BTreeMap::new(),
        };
        let h = html(&p, "2026-12-18 10:00");
        assert!(h.contains("Progress of P-&lt;1&gt;") && !h.contains("P-<1>"));
        for external in ["<script", "src=", "href=", "@import", "url("] {
            assert!(!h.contains(external), "{external}");
        }
    }
}
