//! The link model: what happens to each transmission at each receiver, in simulated time.
//!
//! Two models:
//! - `simple`: a range cutoff, independent loss, a fixed latency. For tests and idealised runs.
//! - `physical`: the radio class such buoys carry (a 2.4 GHz 802.15.4 / DigiMesh module, Digi
//!   XBee 3 by default; numbers and sources in `docs/radio-model.md`): dual-slope log-distance path
//!   loss for antennas low over water (free space to the two-ray breakpoint, then exponent 4),
//!   log-normal shadowing per pair (a Gauss-Markov process in dB), received power against the
//!   noise floor, interference from overlapping transmissions, packet error rate from SINR by the
//!   IEEE 802.15.4 O-QPSK formula, burst losses from a Gilbert-Elliott chain per link, and a shared
//!   channel with unslotted CSMA-CA (so more buoys or more beacons mean more deferrals, channel
//!   access failures and collisions). Latency is backoff plus airtime plus processing plus jitter.
//!
//! Scripted events (`Event`) add loss, latency or attenuation, jam a region or partition the swarm,
//! on top of either model. Every random draw is taken in a fixed order and in fixed number per
//! transmission and reception, so the outcome of a tick depends only on the seed and the inputs.

//!
//! What the model is told is in `config`; the model at work, `links`.

mod config;
mod links;

pub use config::{Event, LinkConfig, ModelKind, PhysicalConfig, SINR_AT_SENSITIVITY_DB};
pub use links::{Links, Node, Offer, Sent, ber, per};

#[cfg(test)]
mod tests;
