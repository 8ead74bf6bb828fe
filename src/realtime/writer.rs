//! The writer thread: drains the sim thread's record queue into the journal, the phase
//! tracker, the whole-run mesh statistics, and `series.csv` with the time plots' envelope,
//! streamed (memory that does not grow with the run's length).

use super::fifo_for_this_thread;
use super::sim_task::Record;
use crate::journal::{JournalWriter, JOURNAL_FILE};
use crate::phase_tracker::PhaseTracker;
use crate::recording::TickSink;
use crate::streaming::StreamingRecorder;
use crate::summary::WholeRunMeshes;
use crate::tick_record::TickRecord;
use anyhow::Context;
use crossbeam_channel::{Receiver, TryRecvError};
use dct_model::driveline::MESH_COUNT;
use dct_model::rattle::RattleThresholds;
use dct_model::DriveLineOutputs;
use dct_scenario::Scenario;
use dct_tcu::TcuOutputs;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::thread::JoinHandle;
use std::time::Duration;

/// Nap of the writer thread between polls of the record queue, simulated time (stretched by
/// the run's time scale: [`writer_poll`]).
const WRITER_POLL: Duration = Duration::from_millis(1);

/// The writer's wall nap at time scale `time_scale`: 1 ms of simulated time, at most 1 s
/// (the record queue holds seconds of simulated time, so it never fills meanwhile).
pub fn writer_poll(time_scale: f64) -> Duration {
    let scale = if time_scale.is_finite() && time_scale > 0.0 {
        time_scale
    } else {
        1.0
    };
    WRITER_POLL.mul_f64(scale).min(Duration::from_secs(1))
}

/// What the writer thread gathered.
pub struct WriterOutput {
    pub series: StreamedSeries,
    pub ticks: u64,
    pub frames: u64,
    pub safe_state_tick: Option<u64>,
    pub phases: Vec<crate::summary::PhaseRecord>,
    pub shifts: Vec<crate::summary::ShiftRecord>,
    pub launches: Vec<crate::summary::LaunchRecord>,
    pub meshes: BTreeMap<String, dct_model::rattle::MeshSummary>,
    pub last_outputs: Option<DriveLineOutputs>,
    pub last_tcu: TcuOutputs,
    /// Times the TCU's status went from no fault flag to some (verdict facts).
    pub tcu_fault_reports: u64,
    /// The first error writing the journal (the run went on).
    pub journal_error: Option<String>,
    journal: Option<JournalWriter<BufWriter<File>>>,
}

/// The writer's series.csv, still `.partial`, with the plots' envelope
/// ([`StreamingRecorder::close`]), and the first error writing it (the rows stopped there;
/// the run went on).
pub struct StreamedSeries {
    pub recorder: StreamingRecorder,
    pub error: Option<String>,
}

impl StreamedSeries {
    fn tick(&mut self, o: &DriveLineOutputs, tcu: &TcuOutputs) {
        if self.error.is_none() {
            if let Err(e) = self.recorder.tick(o, tcu) {
                self.error = Some(e.to_string());
            }
        }
    }
}

impl WriterOutput {
    /// Writes the journal's end line.
    pub fn finish_journal(&mut self, dropped: u64) -> Option<String> {
        if let Some(j) = self.journal.take() {
            if let Err(e) = j.finish(self.ticks, dropped) {
                self.journal_error.get_or_insert(e.to_string());
            }
        }
        self.journal_error.clone()
    }
}

/// The writer thread's state.
struct Writer {
    journal: Option<JournalWriter<BufWriter<File>>>,
    journal_error: Option<String>,
    series: StreamedSeries,
    tracker: PhaseTracker,
    whole: WholeRunMeshes,
    dt_s: f64,
    ticks: u64,
    frames: u64,
    safe_state_tick: Option<u64>,
    last_outputs: Option<DriveLineOutputs>,
    last_tcu: TcuOutputs,
    tcu_fault_reports: u64,
}

impl Writer {
    fn journal_io(&mut self, r: std::io::Result<()>) {
        if let Err(e) = r {
            self.journal_error.get_or_insert(e.to_string());
        }
    }

    fn handle(&mut self, r: Record) {
        match r {
            Record::Frame { tick, frame } => {
                self.frames += 1;
                if let Some(j) = self.journal.as_mut() {
                    let res = j.frame(tick, &frame);
                    self.journal_io(res);
                }
            }
            Record::SafeState { tick } => {
                self.safe_state_tick = Some(tick);
                if let Some(j) = self.journal.as_mut() {
                    let res = j.safe_state(tick);
                    self.journal_io(res);
                }
            }
            Record::Tick(t) => {
                if let Some(j) = self.journal.as_mut() {
                    // A dropped record leaves a hole: the journal says so in its end line.
                    if j.next_tick() == t.tick {
                        let d = t.digest();
                        if let Err(e) = j.digest(t.tick, d.whole, d.fingerprints()) {
                            self.journal_error.get_or_insert(e.to_string());
                        }
                    } else if self.journal_error.is_none() {
                        self.journal_error = Some(format!(
                            "tick records missing from tick {} (queue full); digests stop there",
                            j.next_tick()
                        ));
                    }
                }
                let time = t.tick as f64 * self.dt_s;
                self.tracker.tick(time, self.dt_s, &t.tcu, &t.outputs);
                self.whole.add(&t.outputs);
                self.series.tick(&t.outputs, &t.tcu);
                self.ticks = t.tick + 1;
                if t.tcu.faults != 0 && self.last_tcu.faults == 0 {
                    self.tcu_fault_reports += 1;
                }
                self.last_outputs = Some(t.outputs);
                self.last_tcu = t.tcu;
            }
        }
    }

    fn run(mut self, queue: Receiver<Record>, nap: Duration) -> WriterOutput {
        // Poll, never park in recv: a parked receiver turns the sim thread's next try_send into
        // a futex wake-up (10-15 us in a VM) on nearly every tick. The queue holds far more
        // than a nap of records, so a nap never fills it.
        loop {
            match queue.try_recv() {
                Ok(r) => self.handle(r),
                Err(TryRecvError::Empty) => std::thread::sleep(nap),
                Err(TryRecvError::Disconnected) => break,
            }
        }
        let end = self.ticks as f64 * self.dt_s;
        let crate::phase_tracker::Tracked {
            phases,
            shifts,
            launches,
        } = self.tracker.finish(end);
        let meshes = self.whole.summary(end);
        WriterOutput {
            series: self.series,
            ticks: self.ticks,
            frames: self.frames,
            safe_state_tick: self.safe_state_tick,
            phases,
            shifts,
            launches,
            meshes,
            last_outputs: self.last_outputs,
            last_tcu: self.last_tcu,
            tcu_fault_reports: self.tcu_fault_reports,
            journal_error: self.journal_error,
            journal: self.journal,
        }
    }
}

/// Starts the writer thread, napping 1 ms between looks at an empty queue.
pub(crate) fn start_writer(
    dir: &Path,
    scenario: &Scenario,
    _initial: &DriveLineOutputs,
    series_every: usize,
    queue: Receiver<Record>,
    priority: u8,
    equivalent_mass_kg: [f64; MESH_COUNT],
) -> anyhow::Result<JoinHandle<WriterOutput>> {
    start_writer_napping(
        dir,
        scenario,
        series_every,
        queue,
        priority,
        equivalent_mass_kg,
        WRITER_POLL,
    )
}

/// Starts the writer thread, napping `nap` (wall) between looks at an empty queue.
pub(crate) fn start_writer_napping(
    dir: &Path,
    scenario: &Scenario,
    series_every: usize,
    queue: Receiver<Record>,
    priority: u8,
    equivalent_mass_kg: [f64; MESH_COUNT],
    nap: Duration,
) -> anyhow::Result<JoinHandle<WriterOutput>> {
    let path = dir.join(JOURNAL_FILE);
    let file = File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
    let journal = JournalWriter::new(
        BufWriter::with_capacity(1 << 20, file),
        TickRecord::field_names(),
    )
    .with_context(|| format!("cannot write {}", path.display()))?;
    let thresholds: RattleThresholds = scenario.rattle;
    let recorder = StreamingRecorder::without_scalograms(dir, scenario, Some(series_every))
        .context("cannot create series.csv")?;
    let writer = Writer {
        journal: Some(journal),
        journal_error: None,
        series: StreamedSeries {
            recorder,
            error: None,
        },
        tracker: PhaseTracker::new(
            thresholds,
            scenario.quality,
            scenario.tick_s(),
            equivalent_mass_kg,
        ),
        whole: WholeRunMeshes::default(),
        dt_s: scenario.tick_s(),
        ticks: 0,
        frames: 0,
        safe_state_tick: None,
        last_outputs: None,
        last_tcu: TcuOutputs::default(),
        tcu_fault_reports: 0,
    };
    std::thread::Builder::new()
        .name("dct-writer".into())
        .spawn(move || {
            // Below the bus threads, above ordinary load: a compiler on the other core
            // must not starve the journal (it naps whenever the queue is empty).
            fifo_for_this_thread(priority);
            writer.run(queue, nap)
        })
        .context("cannot start the writer thread")
}

#[cfg(test)]
mod tests {
    use super::writer_poll;
    use std::time::Duration;

    #[test]
    fn the_writer_naps_one_simulated_millisecond_stretched_by_the_scale() {
        assert_eq!(writer_poll(1.0), Duration::from_millis(1));
        assert_eq!(writer_poll(50.0), Duration::from_millis(50));
        assert_eq!(writer_poll(1e5), Duration::from_secs(1), "capped");
        assert_eq!(writer_poll(f64::NAN), Duration::from_millis(1));
    }
}
