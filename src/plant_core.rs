//! [`PlantCore`]: the one deterministic step the real-time sim thread and replay share.
//!
//! The sim thread drives it tick by tick with the frames it drains from the bus, replay with
//! the frames of the journal. What it computes depends only on the config and the
//! tick-stamped frames: the bench side is given simulated time (never the wall clock), the
//! driver is sampled at the tick's simulated time, the safe state enters at a journaled tick
//! (docs/design.md, "Determinism contract").

use crate::bench_side::BenchSide;
use crate::frames::{BenchCommands, BenchStatus};
use crate::tick_record::TickRecord;
use dct_model::driveline::MESH_COUNT;
use dct_model::{DriveLine, DriveLineInputs, DriveLineOutputs};
use dct_scenario::{Driver, DriverSample, PlantSpec, Scenario};
use dct_signals::Frame;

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
    /// Closed loop with a speed trace: it sees the vehicle speed before each step, in the
    /// real-time run and in its replay alike.
    driver: Driver,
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
            driver: Driver::new(&scenario.driver),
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
    pub fn mesh_equivalent_masses_kg(&self) -> [f64; MESH_COUNT] {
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
        let seen_m_s = self.plant.outputs().vehicle_speed_m_s;
        let driver = self.driver.sample(tick as f64 * self.dt_s, seen_m_s);
        let commands = self.bench.commands(now);
        let inputs = commands.plant_inputs(&driver);
        self.plant.step(&inputs, self.dt_s);
        CoreTick {
            driver,
            commands,
            inputs,
        }
    }

    /// The record of `tick` after its step: what the journal digests and replay checks.
    pub fn record(&self, tick: u64, step: &CoreTick) -> TickRecord {
        TickRecord {
            tick,
            outputs: *self.plant.outputs(),
            tcu: step.commands.tcu_outputs(),
            inputs: step.inputs,
        }
    }

    /// The simulated time the next bench frame is due at the earliest, µs.
    pub fn next_frames_due_us(&self) -> Option<u64> {
        self.bench.next_frames_due_us()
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
