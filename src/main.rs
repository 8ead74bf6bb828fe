use anyhow::{bail, Context};
use clap::{Parser, Subcommand};
use dct_bench::{lockstep, rundir};
use dct_scenario::{PlantSpec, Scenario};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

/// dct-bench: a real-time hardware-in-the-loop test bench for dual-clutch transmission TCUs.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario in lockstep (virtual time, as fast as possible) with the built-in TCU.
    Sim {
        /// Scenario file (bench-configs/scenarios/*.toml).
        scenario: PathBuf,
        /// Run directory to write (created).
        #[arg(long, default_value = "runs/sim")]
        out: PathBuf,
        /// Write every N-th tick to the time series.
        #[arg(long, default_value_t = 1)]
        series_every: usize,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
}

fn progress_bar(quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(1000);
    pb.set_style(
        ProgressStyle::with_template(
            "{bar:40} {percent:>3}% sim  elapsed {elapsed_precise} eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb
}

fn sim(scenario_path: &Path, out: &Path, series_every: usize, quiet: bool) -> anyhow::Result<()> {
    let scenario = Scenario::load(scenario_path)?;
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create run directory {}", out.display()))?;
    rundir::write_json(&out.join("config.json"), &scenario)?;
    let pb = progress_bar(quiet);
    let mut tick = |f: f64| pb.set_position((f * 1000.0) as u64);
    match &scenario.plant {
        PlantSpec::DriveLine { .. } => {
            let run =
                lockstep::run_driveline(&scenario, true, &mut tick).map_err(anyhow::Error::msg)?;
            pb.finish_and_clear();
            rundir::write_summary(out, &run.summary)?;
            rundir::write_series_csv(&out.join("series.csv"), &run.recording, series_every)?;
            dct_bench::plots::driveline_plots(out, &scenario, &run).context("writing plots")?;
            print_summary(&run.summary, out);
        }
        PlantSpec::Rig { params } => {
            let (summary, rec) =
                lockstep::run_rig(&scenario, &mut tick).map_err(anyhow::Error::msg)?;
            pb.finish_and_clear();
            rundir::write_summary(out, &summary)?;
            rundir::write_rig_csv(&out.join("series.csv"), &rec)?;
            dct_bench::plots::rig_plots(out, params, &rec).context("writing plots")?;
            print_summary(&summary, out);
        }
    }
    Ok(())
}

fn print_summary(s: &dct_bench::summary::RunSummary, out: &Path) {
    println!(
        "{}: {:.2} s simulated in {:.2} s wall ({:.1}x real time)",
        s.scenario,
        s.duration_s,
        s.wall_s,
        s.duration_s / s.wall_s.max(1e-9)
    );
    for sh in &s.shifts {
        println!(
            "  shift {}->{} {:.2}-{:.2} s, shaft-speed oscillation {:.2} rad/s rms",
            sh.from, sh.to, sh.t_start_s, sh.t_end_s, sh.speed_oscillation_rms_rad_s
        );
    }
    for p in &s.phases {
        println!(
            "  {:>14} {:5.2}-{:5.2} s  rattling: {}",
            p.name,
            p.t0_s,
            p.t1_s,
            p.rattling.join(" ")
        );
    }
    println!("run directory: {}", out.display());
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Sim {
            scenario,
            out,
            series_every,
            quiet,
        } => {
            if series_every == 0 {
                bail!("--series-every must be at least 1");
            }
            sim(&scenario, &out, series_every, quiet)
        }
    }
}
