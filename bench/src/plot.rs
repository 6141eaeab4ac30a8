//! The Figure 2 plot: for each unit size, policy construction time (ms, log scale) and
//! the value loss (%), side by side as in the paper.

use std::path::Path;

use plotters::prelude::*;

use super::figure2::SweepRow;

pub fn figure2_svg(rows: &[SweepRow], path: &Path) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (900, 420)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(450);
    let n = rows.len() as i32;
    let labels: Vec<String> = rows.iter().map(|r| r.unit.to_string()).collect();
    let max_ms = rows.iter().map(|r| r.seconds * 1e3).fold(1.0, f64::max) * 2.0;
    let min_ms = rows
        .iter()
        .map(|r| r.seconds * 1e3)
        .fold(f64::INFINITY, f64::min)
        .max(1e-3)
        / 2.0;
    {
        let mut c = ChartBuilder::on(&left)
            .caption("policy construction time (ms, log)", ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d(0..n, (min_ms..max_ms).log_scale())?;
        c.configure_mesh()
            .x_labels(rows.len())
            .x_label_formatter(&|i| labels.get(*i as usize).cloned().unwrap_or_default())
            .x_desc("unit size")
            .draw()?;
        c.draw_series(rows.iter().enumerate().map(|(i, r)| {
            Rectangle::new(
                [(i as i32, min_ms), (i as i32 + 1, r.seconds * 1e3)],
                BLUE.mix(0.8).filled(),
            )
        }))?;
    }
    {
        let max_loss = rows
            .iter()
            .map(|r| r.value_loss * 100.0)
            .fold(1.0, f64::max)
            * 1.2;
        let mut c = ChartBuilder::on(&right)
            .caption("value loss vs precise policy (%)", ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d(0..n, 0.0..max_loss)?;
        c.configure_mesh()
            .x_labels(rows.len())
            .x_label_formatter(&|i| labels.get(*i as usize).cloned().unwrap_or_default())
            .x_desc("unit size")
            .draw()?;
        c.draw_series(rows.iter().enumerate().map(|(i, r)| {
            Rectangle::new(
                [(i as i32, 0.0), (i as i32 + 1, r.value_loss * 100.0)],
                RED.mix(0.5).filled(),
            )
        }))?;
    }
    root.present()?;
    Ok(())
}
