//! The figures a run's summary and expectations are made of, kept as running sums while the
//! recording goes (a day-long soak keeps no series in memory).

use std::collections::BTreeMap;

/// Per-buoy figures for the summary.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct BuoyStats {
    pub id: u32,
    pub node: String,
    pub class: String,
    pub failed: bool,
    pub failure: Option<String>,
    /// From the buoy's telemetry: null where it reported none (the field build has no channel
    /// for it, and a buoy that never answered said nothing).
    pub beacons_received: Option<u64>,
    pub neighbours_heard: Option<u32>,
    pub mission_seq: Option<u64>,
    pub final_position_m: [f64; 2],
    pub inside_area_at_end: bool,
    /// Distinct buoys the radio delivered a beacon from.
    pub beacon_senders_delivered: usize,
    pub battery_fraction_end: f64,
    pub battery_empty: bool,
    /// When it ran aground on the site's shore, simulated seconds (null: it did not).
    pub grounded_s: Option<f64>,
    /// Times the operator restarted it (`orchestrator ctl RUN restart bN`).
    pub restarts: u32,
    /// Radio messages the buoy dropped, by reason (`docs/security.md`).
    pub messages_rejected: BTreeMap<String, u64>,
}

/// The radio's figures over the whole run. Counts are per reception (one transmission, one
/// receiver), except `messages_sent` and `relays_sent`.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RadioStats {
    /// Messages the nodes sent (not counting mesh relays).
    pub messages_sent: u64,
    pub relays_sent: u64,
    pub messages_delivered: u64,
    pub messages_dropped: u64,
    pub dropped_out_of_range: u64,
    pub dropped_lost: u64,
    pub dropped_receiver_down: u64,
    pub dropped_by_reason: BTreeMap<String, u64>,
    /// Receptions of a message a node already had (through a relay), suppressed.
    pub duplicates: u64,
    #[serde(skip)]
    pub latency_sum_s: f64,
    pub latency_max_s: f64,
}

/// Radio messages dropped, wherever they were stopped: by the buoys' own checks, or by the radio
/// emulator before anyone heard them.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct MessagesRejected {
    pub total: u64,
    pub by_reason: BTreeMap<String, u64>,
    /// Dropped by a buoy (or the ground station, `gs`), per node and reason.
    pub by_buoy: BTreeMap<String, BTreeMap<String, u64>>,
    /// Refused by the radio emulator, per node whose namespace it came in (`unknown` for none of
    /// the run's) and reason.
    pub at_emulator: BTreeMap<String, BTreeMap<String, u64>>,
}

impl MessagesRejected {
    /// `n` messages refused for `why`, counted for `who` in the table `place` picks.
    pub fn add(&mut self, place: fn(&mut Self) -> &mut BTreeMap<String, BTreeMap<String, u64>>, who: &str, why: &str, n: u64) {
        self.total += n;
        *self.by_reason.entry(why.to_owned()).or_default() += n;
        *place(self).entry(who.to_owned()).or_default().entry(why.to_owned()).or_default() += n;
    }
}

#[derive(Debug, Clone, Copy, Default)]
pub(super) struct RadioSecond {
    pub(super) delivered: u64,
    pub(super) considered: u64,
    pub(super) beacon_delivered: u64,
    pub(super) beacon_considered: u64,
    pub(super) latency_sum_s: f64,
}

/// Sums over `[from_s, until_s)` of simulated time: of the metric samples, and of the receptions
/// (by the simulated second of their tick).
#[derive(Debug, Clone, Copy)]
pub(super) struct Window {
    pub(super) from_s: f64,
    pub(super) until_s: f64,
    pub(super) p_t_sum: f64,
    pub(super) p_c_sum: f64,
    pub(super) samples: u64,
    pub(super) radio: RadioSecond,
}

impl Window {
    pub(super) fn covers(&self, t_s: f64) -> bool {
        t_s >= self.from_s && t_s < self.until_s
    }
}

/// A process's CPU time (ns) at the first and the latest tick it reported.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct CpuSpan {
    pub(super) first: Option<(u64, u64)>,
    pub(super) last: (u64, u64),
}

impl CpuSpan {
    /// At `tick`, the process had used `cpu_ns` (0: it did not say; the field build's agents
    /// have no channel to).
    pub(super) fn see(&mut self, tick: u64, cpu_ns: u64) {
        if cpu_ns == 0 {
            return;
        }
        self.first.get_or_insert((tick, cpu_ns));
        self.last = (tick, cpu_ns);
    }

    /// Mean CPU per tick between the first and the latest report, ms.
    pub(super) fn ms_per_tick(&self) -> Option<f64> {
        let (t0, c0) = self.first?;
        let (t1, c1) = self.last;
        (t1 > t0).then(|| c1.saturating_sub(c0) as f64 * 1e-6 / (t1 - t0) as f64)
    }
}

/// Where a tick's CPU time went, ms per tick, between the first and the last tick recorded.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct CpuPerTick {
    /// Every agent process together, and the mean of one.
    pub agents: f64,
    pub agent_mean: f64,
    pub world: f64,
    /// The radio emulator, its zenoh router's threads included.
    pub radio_emulator: f64,
    /// The orchestrator: recorder, ground station, supervision.
    pub orchestrator: f64,
    pub total: f64,
}

#[derive(Debug, Clone, Copy, Default)]
pub(super) struct LinkWindow {
    pub(super) delivered: u64,
    pub(super) dropped: u64,
    pub(super) latency_sum_s: f64,
}
