//! Authentication of the buoys' radio traffic, as the swarm needs it on the water, where no router
//! stands between the radios and anyone in range can transmit (`docs/security.md`).
//!
//! - A **mission** is signed by the ground station with Ed25519. Every buoy holds only the public
//!   key, so a buoy that is lost and found by someone else cannot command the swarm. Its
//!   `issued_ns` is signed with it: a captured mission cannot be given a new `seq` (the signature
//!   breaks) and goes stale after the buoy's freshness limit.
//! - A **beacon** carries an 8-byte HMAC-SHA256 tag under the swarm key that every buoy and the
//!   ground station share: 64 bits, the size of IEEE 802.15.4's longest MIC, so that a beacon still
//!   fits one 802.15.4 frame. It tells a swarm member from an outsider, not one member from another.
//!
//! On the air a sealed message is the wire frame followed by its authenticator. [`open`] checks
//! the size and the authenticator before it decodes anything, so an outsider's bytes never reach a
//! decoder; replay and freshness are the receiver's to judge (it knows what it has seen).

use ed25519_dalek::{Signer, SigningKey, VerifyingKey};
use hmac::{KeyInit, Mac};

use crate::rejection::Rejection;
use crate::wire::{self, Beacon, Message, Mission, WireError};

/// Length of a beacon's tag.
pub const MIC_BYTES: usize = 8;
/// Length of a mission's signature.
pub const SIGNATURE_BYTES: usize = 64;
/// Nothing larger is a buoy's radio message: more than any mission's area needs, and far less than
/// what a flood would need to tie up a buoy's decoder.
pub const MAX_MESSAGE_BYTES: usize = 16 * 1024;

type HmacSha256 = hmac::Hmac<sha2::Sha256>;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KeyError {
    #[error("expected {expected} hex digits, got {got}")]
    Length { expected: usize, got: usize },
    #[error("not a hex digit: {0:?}")]
    Digit(char),
    #[error("not a valid Ed25519 public key")]
    PublicKey,
}

fn from_hex<const N: usize>(text: &str) -> Result<[u8; N], KeyError> {
    let text = text.trim();
    if text.len() != 2 * N {
        return Err(KeyError::Length { expected: 2 * N, got: text.len() });
    }
    let mut out = [0u8; N];
    for (i, pair) in text.as_bytes().chunks(2).enumerate() {
        let digit = |c: u8| (c as char).to_digit(16).ok_or(KeyError::Digit(c as char));
        out[i] = (digit(pair[0])? << 4 | digit(pair[1])?) as u8;
    }
    Ok(out)
}

pub fn to_hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The swarm's shared beacon key (HMAC-SHA256).
#[derive(Clone, PartialEq, Eq)]
pub struct SwarmKey([u8; 32]);

impl std::fmt::Debug for SwarmKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SwarmKey(..)")
    }
}

impl SwarmKey {
    pub fn from_bytes(bytes: [u8; 32]) -> Self {
        Self(bytes)
    }

    pub fn from_hex(text: &str) -> Result<Self, KeyError> {
        from_hex(text).map(Self)
    }

    pub fn to_hex(&self) -> String {
        to_hex(&self.0)
    }

    fn mac(&self, bytes: &[u8]) -> HmacSha256 {
        let mut mac = <HmacSha256 as KeyInit>::new_from_slice(&self.0).expect("HMAC takes a key of any length");
        mac.update(bytes);
        mac
    }
}

/// The ground station's mission key (Ed25519), from a 32-byte seed.
pub struct MissionSigner(SigningKey);

impl MissionSigner {
    pub fn from_seed(seed: [u8; 32]) -> Self {
        Self(SigningKey::from_bytes(&seed))
    }

    pub fn from_hex(text: &str) -> Result<Self, KeyError> {
        from_hex(text).map(Self::from_seed)
    }

    pub fn to_hex(&self) -> String {
        to_hex(&self.0.to_bytes())
    }

    pub fn verifier(&self) -> MissionVerifier {
        MissionVerifier(self.0.verifying_key())
    }
}

/// What every buoy holds to check missions: the ground station's public key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MissionVerifier(VerifyingKey);

impl MissionVerifier {
    pub fn from_hex(text: &str) -> Result<Self, KeyError> {
        VerifyingKey::from_bytes(&from_hex(text)?).map(Self).map_err(|_| KeyError::PublicKey)
    }

    pub fn to_hex(&self) -> String {
        to_hex(self.0.as_bytes())
    }
}

/// What a buoy needs to open the swarm's messages.
#[derive(Debug, Clone)]
pub struct Keys {
    pub swarm: SwarmKey,
    pub missions: MissionVerifier,
}

/// A beacon as it goes on the air: its frame and its tag.
pub fn seal_beacon(beacon: &Beacon, key: &SwarmKey) -> Vec<u8> {
    let mut bytes = wire::encode(beacon);
    let tag = key.mac(&bytes).finalize().into_bytes();
    bytes.extend_from_slice(&tag[..MIC_BYTES]);
    bytes
}

/// A mission as it goes on the air: its frame and the ground station's signature of it.
pub fn seal_mission(mission: &Mission, signer: &MissionSigner) -> Vec<u8> {
    let mut bytes = wire::encode(mission);
    let signature = signer.0.sign(&bytes);
    bytes.extend_from_slice(&signature.to_bytes());
    bytes
}

/// A radio message that passed its authenticator and decoded to valid values.
#[derive(Debug, Clone, PartialEq)]
pub enum Opened {
    Beacon(Beacon),
    Mission(Mission),
}

fn decoded<M: Message>(body: &[u8]) -> Result<M, Rejection> {
    wire::decode(body).map_err(|_: WireError| Rejection::Malformed)
}

/// Checks a received message's size and authenticator, then decodes it. A frame that would decode
/// as it is, with nothing after it, is `Unsigned`; one whose authenticator fails, `BadSignature`.
/// The buoy a beacon says it is from, read without checking its authenticator (which only
/// holders of the swarm key can): for the radio emulator, to hold each node to its own name.
/// `None` if `bytes` is not a beacon.
pub fn claimed_beacon_sender(bytes: &[u8]) -> Option<u32> {
    claimed_beacon(bytes).map(|(id, _)| id)
}

/// The sender and sequence number a sealed beacon says it has (not authenticated: for a log).
pub fn claimed_beacon(bytes: &[u8]) -> Option<(u32, u64)> {
    if wire::kind_of(bytes)? != Beacon::KIND || bytes.len() < 4 + MIC_BYTES {
        return None;
    }
    wire::decode::<Beacon>(&bytes[..bytes.len() - MIC_BYTES]).ok().map(|b| (b.id, b.seq))
}

pub fn open(bytes: &[u8], keys: &Keys) -> Result<Opened, Rejection> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(Rejection::TooLarge);
    }
    let kind = wire::kind_of(bytes).ok_or(Rejection::Malformed)?;
    let authenticator = match kind {
        Beacon::KIND => MIC_BYTES,
        Mission::KIND => SIGNATURE_BYTES,
        _ => return Err(Rejection::Malformed),
    };
    let unsigned = |bytes: &[u8]| match kind {
        Beacon::KIND => wire::decode::<Beacon>(bytes).is_ok(),
        _ => wire::decode::<Mission>(bytes).is_ok(),
    };
    if bytes.len() < 4 + authenticator {
        return Err(if unsigned(bytes) { Rejection::Unsigned } else { Rejection::Malformed });
    }
    let (body, tag) = bytes.split_at(bytes.len() - authenticator);
    let verified = match kind {
        Beacon::KIND => keys.swarm.mac(body).verify_truncated_left(tag).is_ok(),
        _ => {
            let signature = ed25519_dalek::Signature::from_bytes(tag.try_into().expect("split at the signature's length"));
            keys.missions.0.verify_strict(body, &signature).is_ok()
        }
    };
    if !verified {
        return Err(if unsigned(bytes) { Rejection::Unsigned } else { Rejection::BadSignature });
    }
    match kind {
        Beacon::KIND => decoded(body).map(Opened::Beacon),
        _ => decoded(body).map(Opened::Mission),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::area::{Disk, SpeedRule, TargetSpec};
    use crate::geodesy::LatLon;
    use crate::wire::BuoyClass;

    fn keys() -> (Keys, MissionSigner) {
        let signer = MissionSigner::from_seed([7; 32]);
        (Keys { swarm: SwarmKey::from_bytes([3; 32]), missions: signer.verifier() }, signer)
    }

    fn beacon() -> Beacon {
        Beacon { id: 4, class: BuoyClass::V2, seq: 17, t_ns: 12_300_000_000, position: LatLon { lat_deg: 1.3404, lon_deg: 103.9306 }, velocity_mps: [0.4, -0.2] }
    }

    fn mission() -> Mission {
        Mission {
            seq: 2,
            origin: LatLon { lat_deg: 1.3404, lon_deg: 103.9306 },
            target: TargetSpec::Disk(Disk::new(25.0, [0.0, 0.0]).unwrap()),
            swarm_size: 22,
            speed_rule: SpeedRule::Capped,
            start_ns: 0,
            mode: crate::wire::MissionMode::Cover,
            issued_ns: 5_000_000_000,
        }
    }

    #[test]
    fn sealed_messages_open_with_the_right_keys_only() {
        let (keys, signer) = keys();
        assert_eq!(open(&seal_beacon(&beacon(), &keys.swarm), &keys), Ok(Opened::Beacon(beacon())));
        assert_eq!(open(&seal_mission(&mission(), &signer), &keys), Ok(Opened::Mission(mission())));
        let outsider = SwarmKey::from_bytes([4; 32]);
        assert_eq!(open(&seal_beacon(&beacon(), &outsider), &keys), Err(Rejection::BadSignature));
        let forger = MissionSigner::from_seed([8; 32]);
        assert_eq!(open(&seal_mission(&mission(), &forger), &keys), Err(Rejection::BadSignature));
    }

    #[test]
    fn a_captured_mission_cannot_be_given_a_new_seq_or_a_new_time() {
        let (keys, signer) = keys();
        let sealed = seal_mission(&mission(), &signer);
        // The seq is the frame's first body byte (postcard varint 2), the issue time its last.
        for at in [4, sealed.len() - SIGNATURE_BYTES - 1] {
            let mut forged = sealed.clone();
            forged[at] ^= 1;
            assert_eq!(open(&forged, &keys), Err(Rejection::BadSignature), "flipped byte {at}");
        }
    }

    #[test]
    fn unsigned_empty_garbage_and_oversized_are_told_apart() {
        let (keys, _) = keys();
        assert_eq!(open(&wire::encode(&beacon()), &keys), Err(Rejection::Unsigned));
        assert_eq!(open(&wire::encode(&mission()), &keys), Err(Rejection::Unsigned));
        assert_eq!(open(b"", &keys), Err(Rejection::Malformed));
        assert_eq!(open(b"BS\x01\x01", &keys), Err(Rejection::Malformed));
        assert_eq!(open(&[0xAB; 200], &keys), Err(Rejection::Malformed));
        assert_eq!(open(&vec![0; MAX_MESSAGE_BYTES + 1], &keys), Err(Rejection::TooLarge));
    }

    #[test]
    fn a_sealed_beacon_fits_one_802_15_4_frame() {
        // 127 bytes of PHY payload, less a MAC header and FCS of 25 at most with short addresses.
        let (keys, _) = keys();
        let bytes = seal_beacon(&beacon(), &keys.swarm);
        assert!(bytes.len() <= 102, "{} bytes", bytes.len());
    }

    #[test]
    fn keys_round_trip_through_hex_and_bad_hex_is_an_error() {
        let (keys, signer) = keys();
        assert_eq!(SwarmKey::from_hex(&keys.swarm.to_hex()).unwrap(), keys.swarm);
        assert_eq!(MissionVerifier::from_hex(&keys.missions.to_hex()).unwrap(), keys.missions);
        assert_eq!(MissionSigner::from_hex(&signer.to_hex()).unwrap().verifier(), keys.missions);
        assert_eq!(SwarmKey::from_hex("abc"), Err(KeyError::Length { expected: 64, got: 3 }));
        assert!(matches!(SwarmKey::from_hex(&"zz".repeat(32)), Err(KeyError::Digit('z'))));
    }

    #[test]
    fn the_size_limit_and_the_shortest_authenticated_frame() {
        let (keys, _) = keys();
        let header = wire::encode(&beacon())[..4].to_vec();
        // 16 KiB is within the limit (and refused for its tag), a byte more is too large.
        assert_eq!(MAX_MESSAGE_BYTES, 16 * 1024);
        let mut at_limit = header.clone();
        at_limit.resize(MAX_MESSAGE_BYTES, 0);
        assert_eq!(open(&at_limit, &keys), Err(Rejection::BadSignature));
        // A header and a tag, nothing between: long enough to check the tag, which fails.
        let mut shortest = header.clone();
        shortest.resize(4 + MIC_BYTES, 0);
        assert_eq!(open(&shortest, &keys), Err(Rejection::BadSignature));
        shortest.pop();
        assert_eq!(open(&shortest, &keys), Err(Rejection::Malformed));
    }

    #[test]
    fn the_claimed_sender_is_read_without_the_key() {
        let (keys, signer) = keys();
        assert_eq!(claimed_beacon_sender(&seal_beacon(&beacon(), &keys.swarm)), Some(4));
        assert_eq!(claimed_beacon(&seal_beacon(&Beacon { seq: 77, ..beacon() }, &keys.swarm)), Some((4, 77)));
        // Whoever sealed it: the emulator checks names, not tags.
        assert_eq!(claimed_beacon_sender(&seal_beacon(&Beacon { id: 9, ..beacon() }, &SwarmKey::from_bytes([4; 32]))), Some(9));
        assert_eq!(claimed_beacon_sender(&seal_mission(&mission(), &signer)), None);
        assert_eq!(claimed_beacon_sender(&wire::encode(&beacon())[..4]), None);
        assert_eq!(claimed_beacon_sender(&[0xAB; 100]), None);
        assert_eq!(claimed_beacon_sender(b""), None);
    }

    /// Each frame with every byte of its authenticator changed in turn (each bit, and all eight),
    /// cut short by one byte or more, and lengthened by a byte: refused, every one. A receiver
    /// that compared only part of the tag (the first half of a beacon's MIC, say) would take some.
    #[test]
    fn any_byte_of_an_authenticator_changed_and_any_frame_cut_or_lengthened_is_refused() {
        let (keys, signer) = keys();
        for (what, sealed, tag) in [("beacon", seal_beacon(&beacon(), &keys.swarm), MIC_BYTES), ("mission", seal_mission(&mission(), &signer), SIGNATURE_BYTES)] {
            assert!(open(&sealed, &keys).is_ok(), "{what}");
            for at in sealed.len() - tag..sealed.len() {
                for flip in [0x01u8, 0x02, 0x04, 0x08, 0x10, 0x20, 0x40, 0x80, 0xff] {
                    let mut forged = sealed.clone();
                    forged[at] ^= flip;
                    assert_eq!(open(&forged, &keys), Err(Rejection::BadSignature), "{what}: byte {at} of {} ^ {flip:#04x}", sealed.len());
                }
            }
            for cut in 1..=tag + 4 {
                assert!(open(&sealed[..sealed.len() - cut], &keys).is_err(), "{what} cut by {cut}");
            }
            for extra in [0x00u8, 0xff] {
                let mut longer = sealed.clone();
                longer.push(extra);
                assert!(open(&longer, &keys).is_err(), "{what} with a byte {extra:#04x} more");
                let mut inserted = sealed.clone();
                inserted.insert(sealed.len() - tag, extra);
                assert!(open(&inserted, &keys).is_err(), "{what} with a byte {extra:#04x} before its tag");
            }
        }
    }

    #[test]
    fn a_key_is_never_printed() {
        assert_eq!(format!("{:?}", SwarmKey::from_bytes([3; 32])), "SwarmKey(..)");
    }
}
