//! Replay: re-simulate a recorded real-time run from its config and input journal, as fast as
//! the machine allows, and check every tick's digest (docs/design.md, "Determinism contract").
//!
//! [`PlantCore`] is the one deterministic step both sides share: the real-time sim thread
//! drives it tick by tick with the frames it drains from the bus, replay with the frames of
//! the journal. What it computes depends only on the config and the tick-stamped frames: the
//! bench side is given simulated time (never the wall clock), the driver is sampled at the
//! tick's simulated time, the safe state enters at a journaled tick.

use crate::frames::{BenchCommands, BenchFrames, BenchStatus};
use crate::journal::{digest_outputs, Journal, JOURNAL_FILE};
use dct_can::{FaultConfig, PeerHealth, SupervisionConfig};
use dct_model::{DriveLine, DriveLineInputs, DriveLineOutputs};
use dct_rt::RtConfig;
use dct_scenario::{DriverProfile, DriverSample, PlantSpec, Scenario, TcuKind};
use dct_signals::{Codec, Frame};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// File name of the resolved config in a run directory.
pub const CONFIG_FILE: &str = "config.json";

/// The bench side of the bus as the sim thread sees it: TCU frames in, actuator commands
/// out, bench frames due. All times are simulated (µs since tick 0), so that the same frames
/// at the same ticks give the same commands (replay). Implementations must not allocate,
/// lock or block in these calls: they run on the sim thread. [`BenchFrames`] is the bench's.
pub trait BenchSide: Send {
    /// A frame from the TCU, applied at simulated time `now_us`.
    fn on_rx(&mut self, now_us: u64, frame: &Frame);
    /// The commands in force at `now_us` (supervision timeouts and fallback included).
    fn commands(&mut self, now_us: u64) -> BenchCommands;
    /// The bench frames due at `now_us`, given to `emit`.
    fn transmit(
        &mut self,
        now_us: u64,
        outputs: &DriveLineOutputs,
        driver: &DriverSample,
        status: &BenchStatus,
        emit: &mut dyn FnMut(Frame),
    );
    /// The watchdog's safe state, from now on: clutches open, forks to neutral, torque
    /// request released, whatever the TCU sends.
    fn enter_safe_state(&mut self);
    /// Receive supervision of the TCU, readable from any thread.
    fn health(&self) -> Arc<PeerHealth>;
    /// Counters for the run summary's `bus` section (may allocate: called at the end).
    fn bus_report(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
}

impl BenchSide for BenchFrames {
    fn on_rx(&mut self, now_us: u64, frame: &Frame) {
        BenchFrames::on_rx(self, now_us, frame);
    }
    fn commands(&mut self, now_us: u64) -> BenchCommands {
        BenchFrames::commands(self, now_us)
    }
    fn transmit(
        &mut self,
        now_us: u64,
        outputs: &DriveLineOutputs,
        driver: &DriverSample,
        status: &BenchStatus,
        emit: &mut dyn FnMut(Frame),
    ) {
        BenchFrames::transmit(self, now_us, outputs, driver, status, emit);
    }
    fn enter_safe_state(&mut self) {
        self.set_forced_safe(true);
    }
    fn health(&self) -> Arc<PeerHealth> {
        BenchFrames::health(self)
    }
    fn bus_report(&self) -> serde_json::Value {
        serde_json::to_value(self.summary()).unwrap_or(serde_json::Value::Null)
    }
}

/// The bench side every real-time run and its replay use: the embedded DBC, no fault
/// injection, default supervision and fallback.
pub fn bench_frames_for(_scenario: &Scenario) -> Result<BenchFrames, String> {
    let codec = Codec::embedded().map_err(|e| format!("the embedded DBC: {e}"))?;
    BenchFrames::new(
        Arc::new(codec),
        FaultConfig::default(),
        SupervisionConfig::default(),
    )
    .map_err(|e| e.to_string())
}

/// One tick's result.
#[derive(Debug, Clone, Copy)]
pub struct CoreTick {
    pub driver: DriverSample,
    pub commands: BenchCommands,
    pub inputs: DriveLineInputs,
}

/// The plant and the bench side, stepped by tick index.
pub struct PlantCore<B: BenchSide> {
    plant: DriveLine,
    bench: B,
    driver: DriverProfile,
    dt_s: f64,
    period_ns: u64,
    safe_state: bool,
}

impl<B: BenchSide> PlantCore<B> {
    /// The plant of a driveline scenario at its initial state.
    pub fn new(scenario: &Scenario, bench: B) -> Result<Self, String> {
        let PlantSpec::DriveLine {
            params, initial, ..
        } = &scenario.plant
        else {
            return Err(format!(
                "{}: real-time runs need a driveline scenario, not a rig",
                scenario.name
            ));
        };
        let rate = scenario.rate_hz;
        if rate.fract() != 0.0 {
            return Err(format!(
                "{}: rate_hz {rate} must be a whole number for the real-time loop",
                scenario.name
            ));
        }
        Ok(PlantCore {
            plant: DriveLine::new(params, initial),
            bench,
            driver: scenario.driver.clone(),
            dt_s: scenario.tick_s(),
            period_ns: (1e9 / rate).round() as u64,
            safe_state: false,
        })
    }

    /// Simulated time of `tick`, µs.
    pub fn now_us(&self, tick: u64) -> u64 {
        tick * self.period_ns / 1000
    }

    /// Each gear pair's equivalent mass, kg (for the rattle index).
    pub fn mesh_equivalent_masses_kg(&self) -> [f64; dct_model::driveline::MESH_COUNT] {
        self.plant.mesh_equivalent_masses_kg()
    }

    pub fn outputs(&self) -> &DriveLineOutputs {
        self.plant.outputs()
    }

    pub fn bench(&self) -> &B {
        &self.bench
    }

    pub fn safe_state(&self) -> bool {
        self.safe_state
    }

    /// A TCU frame applied at `tick`.
    pub fn apply(&mut self, tick: u64, frame: &Frame) {
        let now = self.now_us(tick);
        self.bench.on_rx(now, frame);
    }

    /// From this tick on the plant gets the bench's safe commands.
    pub fn enter_safe_state(&mut self) {
        self.safe_state = true;
        self.bench.enter_safe_state();
    }

    /// Steps the plant over `tick`: commands in force, driver at the tick's time.
    pub fn step(&mut self, tick: u64) -> CoreTick {
        let now = self.now_us(tick);
        let driver = self.driver.sample(tick as f64 * self.dt_s);
        let commands = self.bench.commands(now);
        let inputs = commands.plant_inputs(&driver);
        self.plant.step(&inputs, self.dt_s);
        CoreTick {
            driver,
            commands,
            inputs,
        }
    }

    /// The bench frames due after `tick`'s step.
    pub fn transmit(
        &mut self,
        tick: u64,
        driver: &DriverSample,
        status: &BenchStatus,
        emit: &mut dyn FnMut(Frame),
    ) {
        let now = self.now_us(tick);
        let o = *self.plant.outputs();
        self.bench.transmit(now, &o, driver, status, emit);
    }
}

/// How the run was made, besides the scenario.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSetup {
    /// Ticks the run was to compute.
    pub ticks: u64,
    /// `None`: the in-process virtual bus with the built-in TCU.
    pub iface: Option<String>,
    pub builtin_tcu: bool,
    /// Cycle of the built-in TCU, ms of simulated time.
    pub tcu_cycle_ms: f64,
    /// Every N-th tick went into series.csv.
    pub series_every: usize,
    pub bench_version: String,
}

/// `config.json` of a real-time run: everything replay needs to re-create the plant.
#[derive(Debug, Clone, Serialize)]
pub struct RunConfig<'a> {
    pub scenario: &'a Scenario,
    pub rt: &'a RtConfig,
    pub run: &'a RunSetup,
}

/// `config.json` read back.
#[derive(Debug, Clone)]
pub struct RecordedConfig {
    pub scenario: Scenario,
    pub rt: RtConfig,
    pub run: RunSetup,
}

/// The serialized form of [`Scenario`] (which is `Serialize` only), read back field for field.
#[derive(Deserialize)]
struct ScenarioRecord {
    name: String,
    description: String,
    source: PathBuf,
    duration_s: f64,
    rate_hz: f64,
    plant: PlantRecord,
    driver: DriverProfile,
    rattle: dct_model::rattle::RattleThresholds,
    #[serde(default)]
    rt: Option<RtConfig>,
    #[serde(default)]
    criteria: Vec<dct_scenario::criteria::CriterionSpec>,
}

#[derive(Deserialize)]
enum PlantRecord {
    DriveLine {
        params: Box<dct_model::DriveLineParams>,
        initial: dct_model::InitialState,
        tcu: Box<dct_tcu::TcuConfig>,
        tcu_kind: TcuKind,
        interface: Option<String>,
    },
    Rig {
        params: Box<dct_model::RigParams>,
    },
}

#[derive(Deserialize)]
struct ConfigRecord {
    scenario: ScenarioRecord,
    rt: RtConfig,
    run: RunSetup,
}

impl RecordedConfig {
    pub fn to_json(scenario: &Scenario, rt: &RtConfig, run: &RunSetup) -> Result<String, String> {
        serde_json::to_string_pretty(&RunConfig { scenario, rt, run })
            .map_err(|e| format!("cannot serialize the run config: {e}"))
    }

    /// Parses `config.json` text.
    pub fn from_json(text: &str) -> Result<RecordedConfig, String> {
        let c: ConfigRecord =
            serde_json::from_str(text).map_err(|e| format!("config.json: {e}"))?;
        let s = c.scenario;
        let plant = match s.plant {
            PlantRecord::DriveLine {
                params,
                initial,
                tcu,
                tcu_kind,
                interface,
            } => PlantSpec::DriveLine {
                params,
                initial,
                tcu,
                tcu_kind,
                interface,
            },
            PlantRecord::Rig { params } => PlantSpec::Rig { params },
        };
        Ok(RecordedConfig {
            scenario: Scenario {
                name: s.name,
                description: s.description,
                source: s.source,
                duration_s: s.duration_s,
                rate_hz: s.rate_hz,
                plant,
                driver: s.driver,
                rattle: s.rattle,
                rt: s.rt,
                criteria: s.criteria,
            },
            rt: c.rt,
            run: c.run,
        })
    }

    pub fn read(dir: &Path) -> Result<RecordedConfig, ReplayError> {
        let path = dir.join(CONFIG_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| ReplayError::Input {
            what: path.display().to_string(),
            why: e.to_string(),
        })?;
        RecordedConfig::from_json(&text).map_err(|why| ReplayError::Input {
            what: path.display().to_string(),
            why,
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{what}: {why}")]
    Input { what: String, why: String },
    #[error(transparent)]
    Journal(#[from] crate::journal::JournalError),
    #[error(
        "the journal is incomplete ({dropped} records dropped on a full queue during the run): \
         it cannot be replayed"
    )]
    Incomplete { dropped: u64 },
}

/// The first tick whose digest differs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Mismatch {
    pub tick: u64,
    pub recorded: u64,
    pub replayed: u64,
}

/// What a replay found.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayOutcome {
    pub ticks: u64,
    pub frames: usize,
    pub safe_state_tick: Option<u64>,
    pub first_mismatch: Option<Mismatch>,
    pub wall_s: f64,
    /// The journal has no end line (the run was killed): the ticks it has were checked.
    pub truncated: bool,
}

impl ReplayOutcome {
    pub fn matched(&self) -> bool {
        self.first_mismatch.is_none()
    }
}

/// Re-simulates a run from `config` and `journal` with the bench side `bench`; stops at the
/// first differing tick.
pub fn replay_journal<B: BenchSide>(
    config: &RecordedConfig,
    journal: &Journal,
    bench: B,
) -> Result<ReplayOutcome, ReplayError> {
    if let Some(end) = journal.end {
        if end.dropped > 0 {
            return Err(ReplayError::Incomplete {
                dropped: end.dropped,
            });
        }
        if end.ticks != journal.digests.len() as u64 {
            return Err(ReplayError::Input {
                what: JOURNAL_FILE.into(),
                why: format!(
                    "the end line says {} ticks, the journal has digests of {}",
                    end.ticks,
                    journal.digests.len()
                ),
            });
        }
    }
    let started = std::time::Instant::now();
    let mut core = PlantCore::new(&config.scenario, bench).map_err(|why| ReplayError::Input {
        what: CONFIG_FILE.into(),
        why,
    })?;
    let mut frames = journal.frames.iter().peekable();
    let mut first_mismatch = None;
    let mut ticks = 0;
    for (k, &recorded) in journal.digests.iter().enumerate() {
        let k = k as u64;
        while let Some((_, f)) = frames.next_if(|(t, _)| *t == k) {
            core.apply(k, f);
        }
        if journal.safe_state_tick == Some(k) {
            core.enter_safe_state();
        }
        core.step(k);
        ticks = k + 1;
        let replayed = digest_outputs(core.outputs());
        if replayed != recorded {
            first_mismatch = Some(Mismatch {
                tick: k,
                recorded,
                replayed,
            });
            break;
        }
    }
    if first_mismatch.is_none() {
        if let Some((t, _)) = frames.next() {
            return Err(ReplayError::Input {
                what: JOURNAL_FILE.into(),
                why: format!(
                    "a frame is stamped tick {t}, after the last tick with a digest ({})",
                    journal.digests.len()
                ),
            });
        }
    }
    Ok(ReplayOutcome {
        ticks,
        frames: journal.frames.len(),
        safe_state_tick: journal.safe_state_tick,
        first_mismatch,
        wall_s: started.elapsed().as_secs_f64(),
        truncated: journal.end.is_none(),
    })
}

/// Replays the run in `dir` (config.json + journal.txt) with the bench side `make_bench`
/// builds for its scenario.
pub fn replay_run_dir<B, F>(dir: &Path, make_bench: F) -> Result<ReplayOutcome, ReplayError>
where
    B: BenchSide,
    F: FnOnce(&Scenario) -> Result<B, String>,
{
    let config = RecordedConfig::read(dir)?;
    let journal = Journal::read(&dir.join(JOURNAL_FILE))?;
    let bench = make_bench(&config.scenario).map_err(|why| ReplayError::Input {
        what: "bench side".into(),
        why,
    })?;
    replay_journal(&config, &journal, bench)
}
