//! `rover report`: one self-contained HTML page of a run (inline SVG, inline CSS, no
//! script, nothing fetched), from the run directory alone.
//!
//! Every plot is a `<figure class="plot" id="...">` holding one `<svg>`, in page order:
//! `resources-<k>` (one per resource), `modules`, `rewards`, `regions` (regions mode
//! only), `latency`, `faults`; the suite checks each is there and drawn.

pub mod data;
mod plots;

use std::fmt::Write;

use data::ReportData;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn figure(out: &mut String, id: &str, svg: &str, caption: &str) {
    let _ = write!(
        out,
        "<figure class=\"plot\" id=\"{id}\">{svg}<figcaption>{}</figcaption></figure>\n",
        esc(caption)
    );
}

pub fn render(d: &ReportData) -> anyhow::Result<String> {
    let mut body = String::new();
    let rewards: Vec<f64> = d.episodes.iter().filter_map(|e| e.reward).collect();
    let n = rewards.len() as f64;
    let mean = rewards.iter().sum::<f64>() / n.max(1.0);
    let se = if rewards.len() > 1 {
        (rewards.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt()
    } else {
        0.0
    };
    let fallbacks: u64 = d.by_source.iter().skip(1).map(|x| x.1).sum();
    let _ = write!(
        body,
        "<h1>{}</h1>\n<p class=\"state{}\">{}</p>\n<table class=\"facts\">\
         <tr><th>episodes</th><td>{}</td></tr>\
         <tr><th>mean reward</th><td>{mean:.4} ± {se:.4} (standard error)</td></tr>\
         <tr><th>expected value</th><td>{}</td></tr>\
         <tr><th>decisions</th><td>{} ({fallbacks} by fallback)</td></tr>\
         <tr><th>decision latency</th><td>{}</td></tr>\
         <tr><th>library</th><td>{} refreshes published, {} switches</td></tr>\
         <tr><th>faults</th><td>{} deaths, {} hangs, {} restarts</td></tr></table>\n",
        esc(&d.title),
        if d.live { " live" } else { "" },
        esc(&d.state),
        rewards.len(),
        d.expected_value
            .map(|v| format!("{v:.4} (exact evaluation of the policy)"))
            .unwrap_or_else(
                || "not known yet (written with the summary at the end of the run)".into()
            ),
        d.decisions,
        d.latency
            .map(|(a, b, c)| format!("p50 {a:.1} us, p99 {b:.1} us, max {c:.1} us"))
            .unwrap_or_else(|| "no controller answer".into()),
        d.refreshes.len(),
        d.switches.len(),
        d.faults.iter().filter(|f| f.kind == "died").count(),
        d.faults.iter().filter(|f| f.kind == "hung").count(),
        d.faults.iter().filter(|f| f.kind == "restarted").count(),
    );
    if d.truncated_bytes > 0 {
        let _ = write!(
            body,
            "<p class=\"warn\">The journal ends in {} byte(s) of a record not finished: shown up to the last whole record.</p>\n",
            d.truncated_bytes
        );
    }

    body.push_str("<h2>Resources along the plan</h2>\n");
    for k in 0..d.resource_names.len() {
        let svg = plots::resources(d, k)?;
        figure(
            &mut body,
            &format!("resources-{k}"),
            &svg,
            &format!(
                "{}: what was left after each activity, one line per episode",
                d.resource_names[k]
            ),
        );
    }

    body.push_str("<h2>Modules run</h2>\n");
    figure(
        &mut body,
        "modules",
        &plots::modules(d)?,
        "Share of each module at each (plan position, level): grey skip, then blue, orange, green, red, purple for the level's first, second, ... declared module (names in the table)",
    );
    body.push_str(&modules_table(d));

    body.push_str("<h2>Reward</h2>\n");
    figure(&mut body, "rewards", &plots::rewards(d)?, "Points: episodes; band: running mean ± 2 standard errors; dashed: the exact expected value");

    if d.regions_mode {
        body.push_str("<h2>Regions</h2>\n");
        let cap = d
            .oc_note
            .clone()
            .unwrap_or_else(|| "Top: region in force; green ticks: libraries published; red dots: switches. Bottom: the OC estimate".into());
        figure(&mut body, "regions", &plots::regions(d)?, &cap);
    }

    body.push_str("<h2>Decisions</h2>\n");
    figure(
        &mut body,
        "latency",
        &plots::latency(d)?,
        "Decision round trip of the controller's answers; green: p50, red: p99",
    );
    body.push_str("<table class=\"sources\"><tr><th>decided by</th><th>decisions</th></tr>");
    for (name, c) in &d.by_source {
        let _ = write!(body, "<tr><td>{}</td><td>{c}</td></tr>", esc(name));
    }
    body.push_str("</table>\n");

    body.push_str("<h2>Faults</h2>\n");
    figure(
        &mut body,
        "faults",
        &plots::faults(d)?,
        "Supervisor events per role over the run",
    );
    body.push_str(&faults_table(d));

    Ok(format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>rover report — {}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n{body}</body>\n</html>\n",
        esc(&d.title)
    ))
}

const STYLE: &str = "body{font-family:sans-serif;max-width:960px;margin:1em auto;color:#222}\
h1{font-size:1.3em}h2{font-size:1.1em;border-bottom:1px solid #ccc;margin-top:1.6em}\
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ddd;padding:2px 8px;text-align:left;font-size:.9em}\
figure{margin:.5em 0}figcaption{font-size:.85em;color:#555}.state{font-weight:bold}.live{color:#b00}.warn{color:#b00}\
details{font-size:.85em}";

fn modules_table(d: &ReportData) -> String {
    let mut t = String::from("<details><summary>Counts per plan position and level</summary><table class=\"modules\"><tr><th>position</th><th>activity</th><th>level</th><th>modules (runs)</th></tr>");
    for ((p, l), counts) in &d.modules {
        let cells: Vec<String> = counts
            .iter()
            .filter(|c| c.1 > 0)
            .map(|(name, c)| format!("{} {c}", esc(name)))
            .collect();
        let _ = write!(
            t,
            "<tr><td>{p}</td><td>{}</td><td>{l}</td><td>{}</td></tr>",
            esc(d.position_names.get(*p as usize).map_or("", |s| s.as_str())),
            cells.join(", ")
        );
    }
    t.push_str("</table></details>\n");
    t
}

fn faults_table(d: &ReportData) -> String {
    let rows: Vec<_> = d.faults.iter().filter(|f| f.kind != "started").collect();
    if rows.is_empty() {
        return "<p>No death, hang or restart.</p>\n".into();
    }
    let mut t = String::from("<table class=\"faults\"><tr><th>t (s)</th><th>role</th><th>event</th><th>detail</th><th>recovery</th></tr>");
    for f in rows {
        let _ = write!(
            t,
            "<tr><td>{:.3}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            f.t,
            esc(&f.role),
            esc(&f.kind),
            esc(&f.detail),
            f.recovery_ms
                .map(|m| format!("{m:.1} ms"))
                .unwrap_or_default()
        );
    }
    t.push_str("</table>\n");
    t
}
