//! What the summary and the expectations ask of the recorder's running sums.

use crate::Recorder;
use crate::stats::{CpuPerTick, CpuSpan, Window};

impl Recorder {
    /// The window `[from_s, until_s)`, which must have been named when the recorder was created.
    fn window(&self, from_s: f64, until_s: f64) -> Option<&Window> {
        self.windows.iter().find(|w| w.from_s == from_s && w.until_s == until_s)
    }

    /// Mean `(P_T, P_C)` over `[from_s, until_s)`, if it has a sample.
    pub fn mean_metrics(&self, from_s: f64, until_s: f64) -> Option<(f64, f64)> {
        let w = self.window(from_s, until_s)?;
        (w.samples > 0).then(|| (w.p_t_sum / w.samples as f64, w.p_c_sum / w.samples as f64))
    }

    /// Delivery ratio over `[from_s, until_s)`: of every reception (not to a failed node), or of
    /// beacons only.
    pub fn delivery_ratio(&self, from_s: f64, until_s: f64, beacons_only: bool) -> f64 {
        let Some(w) = self.window(from_s, until_s) else { return f64::NAN };
        let (ok, all) = if beacons_only { (w.radio.beacon_delivered, w.radio.beacon_considered) } else { (w.radio.delivered, w.radio.considered) };
        if all == 0 { f64::NAN } else { ok as f64 / all as f64 }
    }

    /// Mean delivery latency over `[from_s, until_s)`, s.
    pub fn mean_latency_s(&self, from_s: f64, until_s: f64) -> f64 {
        match self.window(from_s, until_s) {
            Some(w) if w.radio.delivered > 0 => w.radio.latency_sum_s / w.radio.delivered as f64,
            _ => f64::NAN,
        }
    }

    /// Seconds from the end of the last partition until every live buoy again knew every other.
    pub fn reconnect_s(&self) -> Option<f64> {
        Some(self.reconnected_s? - self.heal_s?)
    }

    /// Where the tick loop's CPU time went.
    pub fn cpu_per_tick(&self) -> CpuPerTick {
        let agents: Vec<f64> = self.cpu_agents.iter().filter_map(CpuSpan::ms_per_tick).collect();
        let sum: f64 = agents.iter().sum();
        let (world, radio, orch) = (self.cpu_world.ms_per_tick(), self.cpu_radio.ms_per_tick(), self.cpu_orchestrator.ms_per_tick());
        let [world, radio_emulator, orchestrator] = [world, radio, orch].map(|v| v.unwrap_or(f64::NAN));
        // The field build's agents do not report their CPU: unknown, not zero.
        let sum = if agents.is_empty() && !self.cpu_agents.is_empty() { f64::NAN } else { sum };
        CpuPerTick {
            agents: sum,
            agent_mean: if agents.is_empty() { f64::NAN } else { sum / agents.len() as f64 },
            world,
            radio_emulator,
            orchestrator,
            total: sum + world + radio_emulator + orchestrator,
        }
    }
}
