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
