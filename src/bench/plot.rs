//! One SVG histogram per measured path (plotters, SVG backend: no fonts or
//! native libraries needed). The x axis stops at the p99.9 so the body of the
//! distribution stays readable; slower samples are counted in the last bar and the
//! caption says how many there were and what the max was.

use std::path::Path;

use anyhow::{Context, Result};
use plotters::prelude::*;

use super::report::Recorder;

const BINS: usize = 60;

/// Bins (lower edge us, upper edge us, count) between the min and the p99.9.
fn bins(rec: &Recorder) -> (Vec<(f64, f64, u64)>, u64) {
    let h = rec.histogram();
    if h.is_empty() {
        return (Vec::new(), 0);
    }
    let lo = h.min() as f64 / 1e3;
    let hi = (h.value_at_quantile(0.999) as f64 / 1e3).max(lo * 1.01 + 0.01);
    let width = (hi - lo) / BINS as f64;
    let mut out: Vec<(f64, f64, u64)> = (0..BINS)
        .map(|i| (lo + width * i as f64, lo + width * (i + 1) as f64, 0))
        .collect();
    let mut beyond = 0;
    for v in h.iter_recorded() {
        let us = h.highest_equivalent(v.value_iterated_to()) as f64 / 1e3;
        let n = v.count_at_value();
        let idx = ((us - lo) / width).floor();
        if idx >= BINS as f64 {
            beyond += n;
            out[BINS - 1].2 += n;
        } else {
            out[idx.max(0.0) as usize].2 += n;
        }
    }
    (out, beyond)
}

/// Write `dir/<name>.svg`: a histogram of `rec` titled `title`.
pub fn histogram_svg(dir: &Path, name: &str, title: &str, rec: &Recorder) -> Result<()> {
    let path = dir.join(format!("{name}.svg"));
    let (bins, beyond) = bins(rec);
    let s = rec.summary();
    let caption = format!(
        "{title}: n={} p50={:.1}us p99={:.1}us max={:.1}us ({beyond} beyond p99.9 in last bar)",
        s.count, s.p50_us, s.p99_us, s.max_us
    );
    let root = SVGBackend::new(&path, (960, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (x0, x1) = match (bins.first(), bins.last()) {
        (Some(a), Some(b)) => (a.0, b.1),
        _ => (0.0, 1.0),
    };
    let ymax = bins.iter().map(|b| b.2).max().unwrap_or(1).max(1);
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, 0u64..ymax + ymax / 10 + 1)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc("round trip (us)")
        .y_desc("samples")
        .draw()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    chart
        .draw_series(
            bins.iter()
                .map(|&(a, b, c)| Rectangle::new([(a, 0), (b, c)], BLUE.mix(0.7).filled())),
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    root.present()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("{e}")
}

/// Write `dir/refresh.svg`: refresh latency (p50, p99, max) against library size,
/// both axes logarithmic, with the 1 ms target drawn.
pub fn refresh_svg(dir: &Path, rows: &[super::output::RefreshRow]) -> Result<()> {
    let path = dir.join("refresh.svg");
    if rows.is_empty() {
        return Ok(());
    }
    let root = SVGBackend::new(&path, (960, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let x0 = rows.iter().map(|r| r.bytes).min().unwrap_or(1).max(1) as f64 / 2.0;
    let x1 = rows.iter().map(|r| r.bytes).max().unwrap_or(1).max(1) as f64 * 2.0;
    let ymax = rows
        .iter()
        .map(|r| r.latency.max_us)
        .fold(1000.0f64, f64::max)
        * 2.0;
    let ymin = rows
        .iter()
        .map(|r| r.latency.p50_us)
        .fold(f64::MAX, f64::min)
        .clamp(0.1, 1000.0)
        / 2.0;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "library refresh: publish -> controller's first answer from it (1 ms target dashed)",
            ("sans-serif", 16),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d((x0..x1).log_scale(), (ymin..ymax).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("library size (bytes)")
        .y_desc("latency (us)")
        .draw()
        .map_err(err)?;
    type Stat = fn(&super::report::Summary) -> f64;
    let series: [(&str, RGBColor, Stat); 3] = [
        ("p50", BLUE, |s| s.p50_us),
        ("p99", RED, |s| s.p99_us),
        ("max", BLACK, |s| s.max_us),
    ];
    for (name, color, get) in series {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .map(|r| (r.bytes as f64, get(&r.latency).max(ymin)))
            .collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        chart
            .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, color.filled())))
            .map_err(err)?;
    }
    chart
        .draw_series(DashedLineSeries::new(
            vec![(x0, 1000.0), (x1, 1000.0)],
            6,
            4,
            GREEN.stroke_width(1),
        ))
        .map_err(err)?;
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present()
        .map_err(err)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Write `dir/step.svg`: the percentiles of one plan step end to end (the step
/// times come from `rover up`'s journal summary, so percentiles are all there is).
pub fn step_svg(dir: &Path, s: &super::report::Summary) -> Result<()> {
    let path = dir.join("step.svg");
    let bars = [
        ("p50", s.p50_us),
        ("p90", s.p90_us),
        ("p99", s.p99_us),
        ("p99.9", s.p999_us),
        ("max", s.max_us),
    ];
    let root = SVGBackend::new(&path, (960, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let ymax = bars.iter().map(|b| b.1).fold(1.0f64, f64::max) * 1.1;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "plan step end to end (decision, command, outcome, journal fsync), n={}",
                s.count
            ),
            ("sans-serif", 16),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0..bars.len(), 0.0..ymax)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(bars.len())
        .x_label_formatter(&|i| bars.get(*i).map(|b| b.0.to_string()).unwrap_or_default())
        .x_desc("percentile")
        .y_desc("step time (us)")
        .draw()
        .map_err(err)?;
    chart
        .draw_series(bars.iter().enumerate().map(|(i, &(_, v))| {
            let mut r = Rectangle::new([(i, 0.0), (i + 1, v)], BLUE.mix(0.7).filled());
            r.set_margin(0, 0, 20, 20);
            r
        }))
        .map_err(err)?;
    root.present()
        .map_err(err)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_hold_every_sample() {
        let mut r = Recorder::new();
        for i in 0..5000u64 {
            r.record_ns(1000 + (i % 97) * 50);
        }
        r.record_ns(10_000_000); // one far outlier lands in the last bar
        let (b, beyond) = bins(&r);
        assert_eq!(b.len(), BINS);
        assert_eq!(b.iter().map(|x| x.2).sum::<u64>(), r.count());
        assert!(beyond >= 1);
    }
}
