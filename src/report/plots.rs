//! The report's plots, each an SVG string (plotters, SVG backend: text stays text,
//! no fonts or native libraries needed, nothing fetched by the page).

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::data::ReportData;

type R<T> = anyhow::Result<T>;

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing a plot: {e}")
}

const W: u32 = 900;
const H: u32 = 320;

/// Module colours: index 0 is skip (grey), then a qualitative palette.
fn module_color(j: usize) -> RGBColor {
    const P: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(188, 189, 34),
    ];
    if j == 0 {
        RGBColor(200, 200, 200)
    } else {
        P[(j - 1) % P.len()]
    }
}

/// Resources left along the plan: one line per episode, the limit dashed.
pub fn resources(d: &ReportData, k: usize) -> R<String> {
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let limit = d.limits[k].max(1) as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "{} left along the plan ({} episodes; limit {} {})",
                    d.resource_names[k],
                    d.episodes.len(),
                    d.limits[k],
                    d.resource_units[k]
                ),
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(70)
            .build_cartesian_2d(0f64..d.plan_len.max(1) as f64, 0f64..limit * 1.08)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("plan position (activities done)")
            .y_desc(d.resource_units[k].as_str())
            .draw()
            .map_err(err)?;
        let alpha = (8.0 / d.episodes.len().max(1) as f64).clamp(0.08, 0.8);
        for e in &d.episodes {
            chart
                .draw_series(LineSeries::new(
                    e.resources.iter().map(|(x, r)| (*x, r[k] as f64)),
                    BLUE.mix(alpha).stroke_width(1),
                ))
                .map_err(err)?;
        }
        chart
            .draw_series(DashedLineSeries::new(
                [(0.0, limit), (d.plan_len as f64, limit)],
                6,
                4,
                RED.stroke_width(2),
            ))
            .map_err(err)?
            .label("limit")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], RED));
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.8))
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    Ok(s)
}

/// Which module ran at each level of each plan position: one stacked column per
/// (position, level), shares of the episodes that reached it.
pub fn modules(d: &ReportData) -> R<String> {
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (W, H + 40)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Module run at each level of each plan position (share of runs; grey = skip)",
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.5f64..d.plan_len.max(1) as f64 - 0.5, 0f64..1.0)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(d.plan_len.clamp(2, 40))
            .x_label_formatter(&|x| format!("{x:.0}"))
            .x_desc("plan position (one column per level, first level left)")
            .y_desc("share")
            .draw()
            .map_err(err)?;
        let levels_at = |p: u32| d.modules.keys().filter(|(q, _)| *q == p).count().max(1);
        for ((p, l), counts) in &d.modules {
            let total: u64 = counts.iter().map(|c| c.1).sum();
            if total == 0 {
                continue;
            }
            let w = 0.9 / levels_at(*p) as f64;
            let x0 = *p as f64 - 0.45 + w * *l as f64;
            let mut y = 0.0;
            for (j, (_, c)) in counts.iter().enumerate() {
                if *c == 0 {
                    continue;
                }
                let h = *c as f64 / total as f64;
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x0 + w * 0.08, y), (x0 + w * 0.92, y + h)],
                        module_color(j).filled(),
                    )))
                    .map_err(err)?;
                y += h;
            }
        }
        root.present().map_err(err)?;
    }
    Ok(s)
}

/// Reward per episode, the running mean and its ±2 standard-error band, and the exact
/// expected value of the policy.
pub fn rewards(d: &ReportData) -> R<String> {
    let r: Vec<f64> = d.episodes.iter().filter_map(|e| e.reward).collect();
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (mut lo, mut hi) = r
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        if let Some(ev) = d.expected_value {
            lo = lo.min(ev);
            hi = hi.max(ev);
        }
        if r.is_empty() {
            (lo, hi) = (0.0, 1.0);
        }
        let pad = ((hi - lo) * 0.1).max(1.0);
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Reward per episode, running mean ± 2 SE, exact expected value",
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..r.len().max(1) as f64, (lo - pad)..(hi + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("episode")
            .y_desc("reward")
            .draw()
            .map_err(err)?;
        let (mut sum, mut sq) = (0.0, 0.0);
        let mut band = Vec::new();
        let mut mean = Vec::new();
        for (i, &x) in r.iter().enumerate() {
            sum += x;
            sq += x * x;
            let n = (i + 1) as f64;
            let m = sum / n;
            let var = if i > 0 {
                ((sq - n * m * m) / (n - 1.0)).max(0.0)
            } else {
                0.0
            };
            let se = (var / n).sqrt();
            mean.push((n - 0.5, m));
            band.push((n - 0.5, m - 2.0 * se, m + 2.0 * se));
        }
        if band.len() > 1 {
            let poly: Vec<(f64, f64)> = band
                .iter()
                .map(|b| (b.0, b.2))
                .chain(band.iter().rev().map(|b| (b.0, b.1)))
                .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(poly, BLUE.mix(0.15).filled())))
                .map_err(err)?
                .label("±2 SE")
                .legend(|(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 16, y + 5)], BLUE.mix(0.15).filled())
                });
        }
        chart
            .draw_series(
                r.iter()
                    .enumerate()
                    .map(|(i, &x)| Circle::new((i as f64 + 0.5, x), 2, BLACK.mix(0.6).filled())),
            )
            .map_err(err)?
            .label("episode reward")
            .legend(|(x, y)| Circle::new((x + 8, y), 3, BLACK.filled()));
        chart
            .draw_series(LineSeries::new(mean, BLUE.stroke_width(2)))
            .map_err(err)?
            .label("running mean")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], BLUE));
        if let Some(ev) = d.expected_value {
            chart
                .draw_series(DashedLineSeries::new(
                    [(0.0, ev), (r.len().max(1) as f64, ev)],
                    6,
                    4,
                    RED.stroke_width(2),
                ))
                .map_err(err)?
                .label(format!("exact expected value {ev:.3}"))
                .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], RED));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .border_style(BLACK)
            .background_style(WHITE.mix(0.8))
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    Ok(s)
}

/// Regions mode: the region in force and the OC estimate at each activity start over
/// time, the compiler's refreshes (ticks at the top) and the executive's switches.
pub fn regions(d: &ReportData) -> R<String> {
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (W, H + 120)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (top, bottom) = root.split_vertically((H + 120) / 2);
        let x1 = d.regions.len().max(1) as f64;
        let nreg = d
            .regions
            .iter()
            .filter_map(|p| p.region)
            .chain(d.refreshes.iter().map(|r| r.2))
            .max()
            .unwrap_or(0) as f64
            + 1.0;
        let mut c = ChartBuilder::on(&top)
            .caption(
                format!(
                    "Region in force at each activity start ({} refreshes ▼, {} switches ●)",
                    d.refreshes.len(),
                    d.switches.len()
                ),
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5f64..x1, -0.5f64..nreg + 0.5)
            .map_err(err)?;
        c.configure_mesh().y_desc("region").draw().map_err(err)?;
        let pts: Vec<(f64, f64)> = d
            .regions
            .iter()
            .filter_map(|p| p.region.map(|r| (p.x, r as f64)))
            .collect();
        let mut stair = Vec::new();
        for w in pts.windows(2) {
            stair.push(w[0]);
            stair.push((w[1].0, w[0].1));
        }
        if let Some(l) = pts.last() {
            stair.push(*l);
        }
        c.draw_series(LineSeries::new(stair, BLUE.stroke_width(1)))
            .map_err(err)?;
        let region_at = |x: f64| {
            d.regions
                .iter()
                .take_while(|p| p.x <= x)
                .last()
                .and_then(|p| p.region)
                .unwrap_or(0) as f64
        };
        c.draw_series(d.switches.iter().map(|(t, e)| {
            let x = d
                .regions
                .iter()
                .find(|p| p.epoch == *e)
                .map_or(d.x_at(*t) + 0.5, |p| p.x);
            Circle::new((x, region_at(x)), 3, RED.filled())
        }))
        .map_err(err)?;
        c.draw_series(d.refreshes.iter().map(|(t, e, _)| {
            TriangleMarker::new((d.refresh_x(*t, *e), nreg + 0.2), 4, GREEN.filled())
        }))
        .map_err(err)?;
        let oc: Vec<(f64, f64)> = d
            .regions
            .iter()
            .filter_map(|p| p.oc.map(|v| (p.x, v)))
            .collect();
        let (lo, hi) = oc
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &(_, v)| (a.min(v), b.max(v)));
        let (lo, hi) = if oc.is_empty() {
            (0.0, 1.0)
        } else {
            (lo.min(0.0), hi.max(lo + 1.0))
        };
        let mut c2 = ChartBuilder::on(&bottom)
            .caption(
                "OC estimate: the estimator's value of the rest of the plan at each activity start",
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5f64..x1, lo..hi * 1.05)
            .map_err(err)?;
        c2.configure_mesh()
            .x_desc("activity starts along the run (episode after episode)")
            .y_desc("V̂")
            .draw()
            .map_err(err)?;
        c2.draw_series(LineSeries::new(
            oc.iter().copied(),
            BLUE.mix(0.5).stroke_width(1),
        ))
        .map_err(err)?;
        c2.draw_series(
            oc.iter()
                .map(|&(x, v)| Circle::new((x, v), 2, BLUE.filled())),
        )
        .map_err(err)?;
        if oc.is_empty() {
            let msg = d.oc_note.clone().unwrap_or_else(|| "no OC estimate".into());
            bottom
                .draw(&Text::new(
                    msg,
                    ((W / 2) as i32, (H / 2 + 30) as i32),
                    ("sans-serif", 14)
                        .into_font()
                        .color(&BLACK)
                        .pos(Pos::new(HPos::Center, VPos::Center)),
                ))
                .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    Ok(s)
}

/// Decision latency (controller answers), the x axis stopping at the p99.9.
pub fn latency(d: &ReportData) -> R<String> {
    let mut v = d.latency_ns.clone();
    v.sort_unstable();
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let caption = match d.latency {
            Some((p50, p99, max)) => format!(
                "Decision latency: {} answers, p50 {p50:.1} us, p99 {p99:.1} us, max {max:.1} us",
                v.len()
            ),
            None => "Decision latency: no controller answer".into(),
        };
        const BINS: usize = 50;
        let lo = v.first().copied().unwrap_or(0) as f64 / 1e3;
        let hi = v
            .get(((v.len() as f64 * 0.999) as usize).min(v.len().saturating_sub(1)))
            .map_or(1.0, |&x| x as f64 / 1e3)
            .max(lo + 1.0);
        let w = (hi - lo) / BINS as f64;
        let mut bins = vec![0u64; BINS];
        for &x in &v {
            let i = ((x as f64 / 1e3 - lo) / w).floor().max(0.0) as usize;
            bins[i.min(BINS - 1)] += 1;
        }
        let ymax = bins.iter().copied().max().unwrap_or(1).max(1);
        let mut chart = ChartBuilder::on(&root)
            .caption(caption, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(lo..hi, 0u64..ymax + ymax / 10 + 1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("round trip (us; slower than the p99.9 in the last bar)")
            .y_desc("decisions")
            .draw()
            .map_err(err)?;
        chart
            .draw_series(
                bins.iter()
                    .enumerate()
                    .filter(|(_, c)| **c > 0)
                    .map(|(i, &c)| {
                        let a = lo + w * i as f64;
                        Rectangle::new([(a, 0), (a + w, c)], BLUE.mix(0.7).filled())
                    }),
            )
            .map_err(err)?;
        if let Some((p50, p99, _)) = d.latency {
            for (x, c) in [(p50, GREEN), (p99.min(hi), RED)] {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        [(x, 0), (x, ymax)],
                        c.stroke_width(2),
                    )))
                    .map_err(err)?;
            }
        }
        root.present().map_err(err)?;
    }
    Ok(s)
}

/// Faults on a time line: one row per role; starts, deaths (by cause), hangs,
/// restarts, and the recovery (death to first heartbeat) as a bar.
pub fn faults(d: &ReportData) -> R<String> {
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (W, 80 + 50 * d.roles.len().max(1) as u32))
            .into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let t1 = d
            .faults
            .iter()
            .map(|f| f.t)
            .fold(d.duration_s, f64::max)
            .max(0.001);
        let nroles = d.roles.len().max(1) as f64;
        let kills = d.faults.iter().filter(|f| f.kind == "died").count();
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "Faults: {kills} deaths, {} hangs, {} restarts (▲ start, ✕ death, ◆ hang, ● recovered)",
                    d.faults.iter().filter(|f| f.kind == "hung").count(),
                    d.faults.iter().filter(|f| f.kind == "restarted").count()
                ),
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(90)
            .build_cartesian_2d(0f64..t1 * 1.02, -0.5f64..nroles - 0.5)
            .map_err(err)?;
        let roles = d.roles.clone();
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(roles.len().max(1))
            .y_label_formatter(&|y| {
                let i = y.round();
                if (y - i).abs() < 1e-6 && i >= 0.0 {
                    roles.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .x_desc("seconds since the start of the run")
            .draw()
            .map_err(err)?;
        let row = |r: &str| d.roles.iter().position(|x| x == r).unwrap_or(0) as f64;
        for (i, _) in d.roles.iter().enumerate() {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    [(0.0, i as f64), (t1, i as f64)],
                    BLACK.mix(0.2),
                )))
                .map_err(err)?;
        }
        for f in &d.faults {
            let y = row(&f.role);
            let p = (f.t, y);
            match f.kind.as_str() {
                "started" | "restarted" => chart
                    .draw_series(std::iter::once(TriangleMarker::new(
                        p,
                        5,
                        if f.kind == "started" { GREEN } else { BLUE }.filled(),
                    )))
                    .map(|_| ()),
                "died" => chart
                    .draw_series(std::iter::once(Cross::new(p, 6, RED.stroke_width(2))))
                    .map(|_| ()),
                "hung" => chart
                    .draw_series(std::iter::once(
                        EmptyElement::at(p)
                            + Polygon::new(
                                vec![(0, -6), (6, 0), (0, 6), (-6, 0)],
                                MAGENTA.filled(),
                            ),
                    ))
                    .map(|_| ()),
                "recovered" => {
                    let from = f.t - f.recovery_ms.unwrap_or(0.0) / 1e3;
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(from, y - 0.12), (f.t, y + 0.12)],
                            RED.mix(0.3).filled(),
                        )))
                        .map_err(err)?;
                    chart
                        .draw_series(std::iter::once(Circle::new(p, 4, BLUE.filled())))
                        .map(|_| ())
                }
                _ => chart
                    .draw_series(std::iter::once(Circle::new(p, 4, BLACK.filled())))
                    .map(|_| ()),
            }
            .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    Ok(s)
}
