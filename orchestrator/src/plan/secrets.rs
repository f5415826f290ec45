//! A run's keys and log-ins.

/// A run's keys, made afresh for each run from the operating system's randomness: they decide no
/// behaviour (signatures and tags are of fixed size), so the truth does not depend on them.
pub struct Secrets {
    pub swarm_key: swarm_core::auth::SwarmKey,
    pub mission_signer: swarm_core::auth::MissionSigner,
    /// What the buoys check missions with: the signer's own key unless the scenario says otherwise.
    pub mission_verifier: swarm_core::auth::MissionVerifier,
    /// zenoh password of each radio node, by name.
    pub passwords: Vec<(String, String)>,
}

impl Secrets {
    /// The scenario's keys where it gives them (validated when it was loaded), fresh ones otherwise.
    pub fn generate(given: &swarm_scenario::SecuritySection, nodes: impl Iterator<Item = String>) -> anyhow::Result<Self> {
        use rand::RngCore;
        use swarm_core::auth::{MissionSigner, MissionVerifier, SwarmKey};
        let bytes = || {
            let mut b = [0u8; 32];
            rand::rng().fill_bytes(&mut b);
            b
        };
        let swarm_key = given.swarm_key.as_deref().map_or_else(|| Ok(SwarmKey::from_bytes(bytes())), SwarmKey::from_hex)?;
        let mission_signer = given.mission_signing_key.as_deref().map_or_else(|| Ok(MissionSigner::from_seed(bytes())), MissionSigner::from_hex)?;
        let mission_verifier = given.mission_public_key.as_deref().map_or_else(|| Ok(mission_signer.verifier()), MissionVerifier::from_hex)?;
        Ok(Self { swarm_key, mission_signer, mission_verifier, passwords: nodes.map(|n| (n, swarm_core::auth::to_hex(&bytes()[..16]))).collect() })
    }

    pub fn password(&self, node: &str) -> &str {
        self.passwords.iter().find(|(n, _)| n == node).map_or("", |(_, p)| p.as_str())
    }
}
