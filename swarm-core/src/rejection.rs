//! Why a received radio message was dropped, and a node's counts of them: judged by the buoys'
//! checks (`auth`) or the radio emulator's, and reported on the wire.

use serde::{Deserialize, Serialize};

/// Why a received message was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rejection {
    /// Not a message of this protocol, of another version, cut short, or with values out of range.
    Malformed,
    /// A well-formed message without an authenticator.
    Unsigned,
    /// An authenticator that does not verify.
    BadSignature,
    /// A message already seen, or older than one already accepted.
    Replayed,
    /// Older than the receiver's freshness limit.
    Stale,
    TooLarge,
    /// Arrived where it should not (emulator): under another node's name, a key the sender may not
    /// use, or a message the node's own software never declared sending.
    NotAuthorised,
}

impl Rejection {
    pub const ALL: [Rejection; 7] = [Rejection::Malformed, Rejection::Unsigned, Rejection::BadSignature, Rejection::Replayed, Rejection::Stale, Rejection::TooLarge, Rejection::NotAuthorised];

    pub fn name(self) -> &'static str {
        match self {
            Rejection::Malformed => "malformed",
            Rejection::Unsigned => "unsigned",
            Rejection::BadSignature => "bad_signature",
            Rejection::Replayed => "replayed",
            Rejection::Stale => "stale",
            Rejection::TooLarge => "too_large",
            Rejection::NotAuthorised => "not_authorised",
        }
    }
}

/// Messages a node dropped, by reason (`Rejection`'s order), since it started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rejections(pub [u64; 7]);

impl Rejections {
    pub fn count(&mut self, why: Rejection) {
        self.0[why as usize] += 1;
    }

    pub fn get(&self, why: Rejection) -> u64 {
        self.0[why as usize]
    }

    pub fn total(&self) -> u64 {
        self.0.iter().sum()
    }

    /// `(reason, count)` for every reason.
    pub fn by_reason(&self) -> impl Iterator<Item = (Rejection, u64)> + '_ {
        Rejection::ALL.into_iter().map(|r| (r, self.get(r)))
    }
}
