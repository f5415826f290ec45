//! `orchestrator ctl RUN COMMAND`: the operator's commands to a running run, on its control
//! socket.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Subcommand, ValueEnum};
use swarm_scenario::operator::{CommandKind, OperatorEntry};

#[derive(clap::Args)]
pub(super) struct CtlArgs {
    run: PathBuf,
    #[command(subcommand)]
    command: CtlCommand,
}

pub(super) fn ctl(args: CtlArgs) -> anyhow::Result<()> {
    let entry = args.command.entry()?;
    // Before it goes: JSON carries no NaN, and a command is refused here for its form, by the
    // same check the run makes (the run checks it again, against its fleet and its length).
    if let Err((field, message)) = entry.check_form() {
        anyhow::bail!("{}: {field}: {message}", entry.command.name());
    }
    // A run that is not going on is told for what it is: ended, crashed (its summary then
    // rewritten as crashed, with the time its recording reached), or none at all.
    match crate::runtime::outdir::state(&args.run) {
        crate::runtime::outdir::RunState::Running { .. } => {}
        crate::runtime::outdir::RunState::Ended => anyhow::bail!("{}: its run has ended (summary.json says how); there is nothing to command", args.run.display()),
        crate::runtime::outdir::RunState::Crashed { pid, reached_s } => anyhow::bail!(
            "{}: its run crashed (its orchestrator, pid {pid}, is gone) at {}: there is nothing to command; its summary now says so, and `orchestrator recover {}` makes its cut recording readable",
            args.run.display(),
            reached_s.map_or_else(|| "an unknown time".to_owned(), |t| format!("t = {t:.1} s")),
            args.run.join("run.mcap").display()
        ),
        crate::runtime::outdir::RunState::NoRun => anyhow::bail!("{}: no run's output directory (no {})", args.run.display(), crate::runtime::outdir::MARKER),
    }
    println!("{}", crate::operator::send(&args.run, &entry)?);
    Ok(())
}

#[derive(Subcommand)]
pub(super) enum CtlCommand {
    /// A new target area, covered from now: an [area] table from a file, or its keys here.
    Area {
        /// A TOML file with an [area] table (a scenario will do).
        #[arg(long, conflicts_with_all = ["shape"])]
        file: Option<PathBuf>,
        #[arg(long, value_enum)]
        shape: Option<ShapeArg>,
        #[arg(long)]
        radius_m: Option<f64>,
        #[arg(long)]
        r0_m: Option<f64>,
        /// East,north, m.
        #[arg(long, value_delimiter = ',', num_args = 2)]
        center_m: Option<Vec<f64>>,
        #[arg(long)]
        axis_deg: Option<f64>,
        #[arg(long)]
        omega_rad_per_s: Option<f64>,
    },
    /// Every buoy back to its launch point.
    Recall,
    /// Every buoy holds station where the order finds it.
    Hold,
    /// Back to covering the area in force.
    Resume,
    /// Thrusters off.
    Stop,
    /// Kill a buoy's agent process.
    Kill { buoy: String },
    /// Kill a buoy's agent process and start it again, with no memory: it rejoins the run
    /// --boot-s simulated seconds later (default 10) and must find the mission again.
    Restart {
        buoy: String,
        #[arg(long, allow_negative_numbers = true)]
        boot_s: Option<f64>,
    },
    /// A buoy's GPS gives no fix for SECONDS.
    GpsOutage {
        buoy: String,
        #[arg(allow_negative_numbers = true)]
        seconds: f64,
    },
    /// Jam the radio for SECONDS (everywhere, or within --radius-m of --center-m).
    Jam {
        #[arg(allow_negative_numbers = true)]
        seconds: f64,
        #[arg(long, value_delimiter = ',', num_args = 2, allow_negative_numbers = true)]
        center_m: Option<Vec<f64>>,
        #[arg(long, allow_negative_numbers = true)]
        radius_m: Option<f64>,
    },
    /// Split the radio into GROUPS for SECONDS: `b0,b1,gs/b2,b3`.
    Partition {
        groups: String,
        #[arg(allow_negative_numbers = true)]
        seconds: f64,
    },
}

#[derive(Clone, Copy, ValueEnum)]
pub(super) enum ShapeArg {
    Peanut,
    Disk,
}

impl CtlCommand {
    fn entry(self) -> anyhow::Result<OperatorEntry> {
        let pair = |v: Option<Vec<f64>>| v.map(|v| [v[0], v[1]]);
        Ok(match self {
            CtlCommand::Area { file: Some(file), .. } => {
                #[derive(serde::Deserialize)]
                struct WithArea {
                    area: swarm_scenario::AreaSection,
                }
                let text = std::fs::read_to_string(&file).with_context(|| format!("cannot read {}", file.display()))?;
                let table: toml::Table = text.parse().with_context(|| format!("{}: not TOML", file.display()))?;
                let area = toml::Table::from_iter(table.get("area").cloned().map(|a| ("area".to_owned(), a)));
                let with: WithArea = area.try_into().with_context(|| format!("{}: no valid [area] table", file.display()))?;
                OperatorEntry { area: Some(with.area), ..OperatorEntry::new(CommandKind::Area) }
            }
            CtlCommand::Area { file: None, shape, radius_m, r0_m, center_m, axis_deg, omega_rad_per_s } => {
                let shape = shape.ok_or_else(|| anyhow::anyhow!("give --file or --shape"))?;
                let area = swarm_scenario::AreaSection {
                    shape: match shape {
                        ShapeArg::Peanut => swarm_scenario::Shape::Peanut,
                        ShapeArg::Disk => swarm_scenario::Shape::Disk,
                    },
                    r0_m,
                    axis_deg: axis_deg.unwrap_or(0.0),
                    center_m: pair(center_m).unwrap_or_default(),
                    alpha: None,
                    omega_rad_per_s,
                    radius_m,
                    vertices_m: None,
                };
                OperatorEntry { area: Some(area), ..OperatorEntry::new(CommandKind::Area) }
            }
            CtlCommand::Recall => OperatorEntry::new(CommandKind::Recall),
            CtlCommand::Hold => OperatorEntry::new(CommandKind::Hold),
            CtlCommand::Resume => OperatorEntry::new(CommandKind::Resume),
            CtlCommand::Stop => OperatorEntry::new(CommandKind::Stop),
            CtlCommand::Kill { buoy } => OperatorEntry { buoy: Some(buoy), ..OperatorEntry::new(CommandKind::Kill) },
            CtlCommand::Restart { buoy, boot_s } => OperatorEntry { buoy: Some(buoy), seconds: boot_s, ..OperatorEntry::new(CommandKind::Restart) },
            CtlCommand::GpsOutage { buoy, seconds } => OperatorEntry { buoy: Some(buoy), seconds: Some(seconds), ..OperatorEntry::new(CommandKind::GpsOutage) },
            CtlCommand::Jam { seconds, center_m, radius_m } => OperatorEntry { seconds: Some(seconds), center_m: pair(center_m), radius_m, ..OperatorEntry::new(CommandKind::Jam) },
            CtlCommand::Partition { groups, seconds } => OperatorEntry {
                groups: Some(groups.split('/').map(|g| g.split(',').map(|n| n.trim().to_owned()).filter(|n| !n.is_empty()).collect()).collect()),
                seconds: Some(seconds),
                ..OperatorEntry::new(CommandKind::Partition)
            },
        })
    }
}
