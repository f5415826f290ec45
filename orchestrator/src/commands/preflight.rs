//! `orchestrator preflight FILE`: before the trial, whether the plan will work on its site.

use std::path::PathBuf;

use anyhow::Context;

use crate::preflight::Verdict;

#[derive(clap::Args)]
pub(super) struct PreflightArgs {
    file: PathBuf,
    #[arg(long, default_value = "out/preflight")]
    out: PathBuf,
}

pub(super) fn preflight(args: PreflightArgs) -> anyhow::Result<()> {
    let PreflightArgs { file, out } = args;
    let loaded = super::load(&file)?;
    let report = crate::preflight::check(&loaded)?;
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::write(out.join("preflight.json"), serde_json::to_string_pretty(&report)?)?;
    crate::preflight::draw_map(&loaded, &report, &out.join("preflight.svg"))?;
    print!("{}", report.text());
    println!("wrote {}/{{preflight.svg, preflight.json}}", out.display());
    let failed: Vec<&str> = report.checks.iter().filter(|c| c.verdict == Verdict::Fail).map(|c| c.name.as_str()).collect();
    anyhow::ensure!(failed.is_empty(), "preflight failed: {}", failed.join(", "));
    println!("preflight passed");
    Ok(())
}
