//! A run recorded to its run directory as it goes (lockstep, and the writer thread of
//! wall-clock and virtual-time runs), in memory that does not grow with the simulated
//! duration: `series.csv` and `driver.csv` are written row by row (the same
//! format as from a recording in memory), the time plots keep a bounded min/max envelope, the
//! scalograms are transformed block by block. An 1800 s drive cycle with its series costs the
//! memory of a 10 s run-up (docs/design.md, "Streaming runs").

use crate::driver_trace::{self, DriverRow};
use crate::plots::{self, PlotData, PlotEnvelope, SCALOGRAM_GEARS};
use crate::recording::{SeriesRow, TickSink};
use crate::series_csv::SeriesCsv;
use crate::summary::RunSummary;
use dct_report::wavelet::StreamingScalogram;
use dct_scenario::Scenario;
use dct_tcu::TcuOutputs;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// What a streamed run writes: the series (every `series_every`-th tick) and the plots.
/// `series.csv` and `driver.csv` carry a `.partial` suffix until [`Self::finish`]: a run that
/// stops midway leaves them so.
pub struct StreamingRecorder {
    dir: PathBuf,
    series: Option<SeriesCsv>,
    driver: Option<BufWriter<std::fs::File>>,
    envelope: PlotEnvelope,
    scalograms: Vec<StreamingScalogram>,
}

impl StreamingRecorder {
    /// For a driveline `scenario` writing into `dir` (which exists); `series_every`: None
    /// writes no `series.csv` (the plots still come).
    pub fn create(
        dir: &Path,
        scenario: &Scenario,
        series_every: Option<usize>,
    ) -> anyhow::Result<StreamingRecorder> {
        let mut rec = Self::without_scalograms(dir, scenario, series_every)?;
        let first = plots::scalogram_stream(scenario, scenario.ticks())?;
        rec.scalograms = SCALOGRAM_GEARS[1..]
            .iter()
            .map(|_| first.sibling())
            .collect();
        rec.scalograms.insert(0, first);
        Ok(rec)
    }

    /// [`Self::create`] without the scalograms: a wall-clock run's writer thread, which must
    /// keep its CPU share small (the scalograms are left to a lockstep `sim` of the scenario).
    pub fn without_scalograms(
        dir: &Path,
        scenario: &Scenario,
        series_every: Option<usize>,
    ) -> anyhow::Result<StreamingRecorder> {
        let ticks = scenario.ticks();
        let series = series_every
            .map(|every| SeriesCsv::create(&dir.join("series.csv"), every))
            .transpose()?;
        let scalograms = Vec::new();
        Ok(StreamingRecorder {
            dir: dir.to_path_buf(),
            series,
            driver: None,
            envelope: PlotEnvelope::new(ticks),
            scalograms,
        })
    }

    /// Closes the files and writes the plots of the run that `summary` sums up.
    pub fn finish(self, scenario: &Scenario, summary: &RunSummary) -> anyhow::Result<()> {
        self.close()?.write(scenario, summary)
    }

    /// Closes `series.csv` and `driver.csv` (they get their final names) and hands back
    /// what the plots are drawn from.
    pub fn close(self) -> std::io::Result<StreamedPlots> {
        if let Some(s) = self.series {
            s.finish()?;
        }
        if let Some(d) = self.driver {
            crate::series_csv::finish_partial(d, &self.dir.join("driver.csv"))?;
        }
        Ok(StreamedPlots {
            dir: self.dir,
            envelope: self.envelope,
            scalograms: self.scalograms,
        })
    }
}

/// A streamed run's plots, still to be drawn.
pub struct StreamedPlots {
    dir: PathBuf,
    envelope: PlotEnvelope,
    scalograms: Vec<StreamingScalogram>,
}

impl StreamedPlots {
    /// The time plots and (when streamed) the scalograms of the run `summary` sums up.
    pub fn write(self, scenario: &Scenario, summary: &RunSummary) -> anyhow::Result<()> {
        let data = PlotData::from_envelope(self.envelope);
        plots::time_plots_of(&self.dir, scenario, summary, &data)?;
        for (i, sc) in self.scalograms.into_iter().enumerate() {
            plots::scalogram_plot(&self.dir, scenario, summary, i, &sc.finish()?, &data)?;
        }
        Ok(())
    }
}

impl TickSink for StreamingRecorder {
    fn tick(&mut self, o: &dct_model::DriveLineOutputs, tcu: &TcuOutputs) -> std::io::Result<()> {
        let row = SeriesRow::of(o, tcu);
        if let Some(s) = &mut self.series {
            s.offer(&row)?;
        }
        self.envelope.push(row.t_s, &plots::plotted(&row));
        for (sc, g) in self.scalograms.iter_mut().zip(SCALOGRAM_GEARS) {
            sc.push(row.mesh_x_m[g - 1] * 1e6);
        }
        Ok(())
    }

    fn driver_row(&mut self, row: &DriverRow) -> std::io::Result<()> {
        let w = match &mut self.driver {
            Some(w) => w,
            None => {
                self.driver
                    .insert(driver_trace::create_csv(&crate::series_csv::partial_path(
                        &self.dir.join("driver.csv"),
                    ))?)
            }
        };
        driver_trace::write_row(w, row)
    }
}
