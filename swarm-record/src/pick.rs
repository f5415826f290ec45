//! A few fields picked out of a recording's message without decoding it whole: the fields are
//! named once and resolved against the file's own schema (field numbers, types, which are
//! optional), then each message is walked on the wire for those numbers alone. What a reader of
//! a whole trial's logs does millions of times: no JSON, no allocation but for a list.

use foxglove::prost_types::FieldDescriptorProto;
use foxglove::prost_types::field_descriptor_proto::{Label, Type};

use crate::{DecodeError, Decoder, take, varint};

/// A field's value as picked.
#[derive(Debug, Clone, PartialEq)]
pub enum Picked<'a> {
    /// An optional field, or a sub-message, that the message does not have.
    Absent,
    /// A sub-message that it has.
    Present,
    Number(f64),
    Text(&'a str),
    /// A repeated number (packed or not).
    Numbers(Vec<f64>),
}

impl Picked<'_> {
    pub fn number(&self) -> Option<f64> {
        match self {
            Picked::Number(x) => Some(*x),
            _ => None,
        }
    }

    pub fn text(&self) -> Option<&str> {
        match self {
            Picked::Text(s) => Some(s),
            _ => None,
        }
    }
}

/// One dotted path resolved: the field numbers down to it and its own descriptor.
struct Path {
    numbers: Vec<i32>,
    leaf: FieldDescriptorProto,
    /// Absent means absent (proto3 `optional`, or under a sub-message), not the type's default.
    absent_is_none: bool,
}

/// The fields to pick of one message type, resolved.
pub struct Picker {
    name: String,
    /// None: a field the schema does not have, always absent.
    paths: Vec<Option<Path>>,
}

impl Decoder {
    /// A picker for `fields` (dotted paths: `gps.lat_deg`) of message type `message`, as the
    /// schemas this decoder has learnt define them; a name the type does not have is an error,
    /// but for one that ends in `?` (a field that older files' schemas lack): always absent.
    pub fn picker(&self, message: &str, fields: &[&str]) -> Result<Picker, DecodeError> {
        let name = message.trim_start_matches('.');
        let mut paths = Vec::new();
        for f in fields {
            let (f, may_lack) = f.strip_suffix('?').map_or((*f, false), |f| (f, true));
            if may_lack && self.picker(name, &[f]).is_err() {
                paths.push(None);
                continue;
            }
            let (mut scope, mut numbers, mut under_message) = (name.to_owned(), Vec::new(), false);
            let parts: Vec<&str> = f.split('.').collect();
            let mut leaf = None;
            for (i, part) in parts.iter().enumerate() {
                let m = self.messages.get(&scope).ok_or_else(|| DecodeError::Unknown(scope.clone()))?;
                let field = m.field.iter().find(|x| x.name() == *part).ok_or_else(|| DecodeError::Unknown(format!("{scope}.{part}")))?;
                numbers.push(field.number());
                if i + 1 < parts.len() {
                    if field.r#type() != Type::Message || field.label() == Label::Repeated {
                        return Err(DecodeError::Unknown(format!("{scope}.{part} (not a single message, so it has no {})", parts[i + 1])));
                    }
                    scope = self.resolve(&scope, field.type_name(), |n| self.messages.contains_key(n)).ok_or_else(|| DecodeError::Unknown(field.type_name().to_owned()))?;
                    under_message = true;
                } else {
                    leaf = Some(field.clone());
                }
            }
            let leaf = leaf.expect("a path has a last part");
            let absent_is_none = under_message || leaf.proto3_optional() || leaf.r#type() == Type::Message;
            paths.push(Some(Path { numbers, leaf, absent_is_none }));
        }
        Ok(Picker { name: name.to_owned(), paths })
    }
}

/// A field's occurrences in a message, as they lie on the wire.
enum Raw<'a> {
    Varint(u64),
    Fixed64(u64),
    Fixed32(u32),
    Bytes(&'a [u8]),
}

/// Every occurrence of field `number` in `bytes`, the message walked whole (so that a cut or
/// garbled one is an error, as the full decoder's).
fn occurrences<'a>(bytes: &'a [u8], number: i32, cut: &dyn Fn() -> DecodeError) -> Result<Vec<Raw<'a>>, DecodeError> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let tag = varint(bytes, &mut at).ok_or_else(cut)?;
        let raw = match tag & 7 {
            0 => Raw::Varint(varint(bytes, &mut at).ok_or_else(cut)?),
            1 => Raw::Fixed64(u64::from_le_bytes(take(bytes, &mut at, 8).ok_or_else(cut)?.try_into().expect("8 bytes"))),
            2 => {
                let len = varint(bytes, &mut at).ok_or_else(cut)? as usize;
                Raw::Bytes(take(bytes, &mut at, len).ok_or_else(cut)?)
            }
            5 => Raw::Fixed32(u32::from_le_bytes(take(bytes, &mut at, 4).ok_or_else(cut)?.try_into().expect("4 bytes"))),
            _ => return Err(cut()),
        };
        if (tag >> 3) as i32 == number {
            out.push(raw);
        }
    }
    Ok(out)
}

fn number(t: Type, raw: &Raw) -> Option<f64> {
    Some(match (t, raw) {
        (Type::Double, Raw::Fixed64(v)) => f64::from_bits(*v),
        (Type::Float, Raw::Fixed32(v)) => f64::from(f32::from_bits(*v)),
        (Type::Fixed64, Raw::Fixed64(v)) => *v as f64,
        (Type::Sfixed64, Raw::Fixed64(v)) => *v as i64 as f64,
        (Type::Fixed32, Raw::Fixed32(v)) => f64::from(*v),
        (Type::Sfixed32, Raw::Fixed32(v)) => f64::from(*v as i32),
        (Type::Bool | Type::Uint64 | Type::Uint32 | Type::Enum, Raw::Varint(v)) => *v as f64,
        (Type::Int64, Raw::Varint(v)) => *v as i64 as f64,
        (Type::Int32, Raw::Varint(v)) => f64::from(*v as i64 as i32),
        (Type::Sint32 | Type::Sint64, Raw::Varint(v)) => (((v >> 1) as i64) ^ -((v & 1) as i64)) as f64,
        _ => return None,
    })
}

impl Picker {
    /// The picked fields of one message, in the order they were named.
    pub fn pick<'a>(&self, bytes: &'a [u8]) -> Result<Vec<Picked<'a>>, DecodeError> {
        let cut = || DecodeError::Truncated(self.name.clone());
        let mut out = Vec::with_capacity(self.paths.len());
        for p in &self.paths {
            let Some(p) = p else {
                out.push(Picked::Absent);
                continue;
            };
            // Down the sub-messages: the last occurrence of each is the one that stands.
            let mut within = Some(bytes);
            for n in &p.numbers[..p.numbers.len() - 1] {
                within = match (within, occurrences(within.unwrap_or_default(), *n, &cut)?.pop()) {
                    (Some(_), Some(Raw::Bytes(b))) => Some(b),
                    (Some(_), Some(_)) => return Err(cut()),
                    _ => None,
                };
                if within.is_none() {
                    break;
                }
            }
            let Some(within) = within else {
                out.push(Picked::Absent);
                continue;
            };
            let mut found = occurrences(within, p.numbers[p.numbers.len() - 1], &cut)?;
            let t = p.leaf.r#type();
            let picked = if p.leaf.label() == Label::Repeated {
                let mut xs = Vec::new();
                for raw in &found {
                    match raw {
                        Raw::Bytes(b) => {
                            let mut at = 0;
                            while at < b.len() {
                                let one = match t {
                                    Type::Double | Type::Fixed64 | Type::Sfixed64 => Raw::Fixed64(u64::from_le_bytes(take(b, &mut at, 8).ok_or_else(cut)?.try_into().expect("8 bytes"))),
                                    Type::Float | Type::Fixed32 | Type::Sfixed32 => Raw::Fixed32(u32::from_le_bytes(take(b, &mut at, 4).ok_or_else(cut)?.try_into().expect("4 bytes"))),
                                    _ => Raw::Varint(varint(b, &mut at).ok_or_else(cut)?),
                                };
                                xs.push(number(t, &one).ok_or_else(cut)?);
                            }
                        }
                        one => xs.push(number(t, one).ok_or_else(cut)?),
                    }
                }
                Picked::Numbers(xs)
            } else {
                match (found.pop(), t) {
                    (None, _) if p.absent_is_none => Picked::Absent,
                    (None, Type::String) => Picked::Text(""),
                    (None, _) => Picked::Number(0.0),
                    (Some(Raw::Bytes(_)), Type::Message) => Picked::Present,
                    (Some(Raw::Bytes(b)), Type::String) => Picked::Text(std::str::from_utf8(b).map_err(|_| cut())?),
                    (Some(raw), t) => Picked::Number(number(t, &raw).ok_or_else(cut)?),
                }
            };
            out.push(picked);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use crate::{Gps, RadioMessage, Sensors, Thrusters, encode, schema_of};

    use super::*;

    fn decoder<T: crate::Encode>() -> (Decoder, String) {
        let (name, _, data) = schema_of::<T>();
        let mut d = Decoder::default();
        d.add_schema(&name, &data).unwrap();
        (d, name)
    }

    #[test]
    fn picked_fields_are_the_full_decoders_and_absent_is_told_from_zero() {
        let (d, name) = decoder::<Sensors>();
        let p = d.picker(&name, &["gps", "gps.lat_deg", "gps.lon_deg", "heading_rad", "battery"]).unwrap();
        let with = encode(&Sensors { gps: Some(Gps { lat_deg: 1.25, lon_deg: -103.5, quality: "fix_3d".into() }), heading_rad: Some(0.0), battery: 0.75 });
        assert_eq!(p.pick(&with).unwrap(), [Picked::Present, Picked::Number(1.25), Picked::Number(-103.5), Picked::Number(0.0), Picked::Number(0.75)]);
        let json = d.decode(&name, &with).unwrap();
        assert_eq!((json["gps"]["lat_deg"].as_f64(), json["battery"].as_f64()), (Some(1.25), Some(0.75)));
        // No fix, no heading, an empty battery: absent, absent, zero.
        let without = encode(&Sensors { gps: None, heading_rad: None, battery: 0.0 });
        assert_eq!(p.pick(&without).unwrap(), [Picked::Absent, Picked::Absent, Picked::Absent, Picked::Absent, Picked::Number(0.0)]);
        let (d, name) = decoder::<Thrusters>();
        let p = d.picker(&name, &["commands"]).unwrap();
        assert_eq!(p.pick(&encode(&Thrusters { commands: vec![0.5, -0.25, 1.0] })).unwrap(), [Picked::Numbers(vec![0.5, -0.25, 1.0])]);
        let (d, name) = decoder::<RadioMessage>();
        let p = d.picker(&name, &["direction", "sender", "bytes", "rssi_dbm"]).unwrap();
        let m = RadioMessage { direction: "heard".into(), key: "swarm/beacon".into(), bytes: 96, outcome: None, rssi_dbm: None, sender: Some("b3".into()), sequence: Some(12) };
        assert_eq!(p.pick(&encode(&m)).unwrap(), [Picked::Text("heard"), Picked::Text("b3"), Picked::Number(96.0), Picked::Absent]);
        assert!(d.picker(&name, &["nonesuch"]).is_err() && d.picker(&name, &["bytes.x"]).is_err());
        assert_eq!(d.picker(&name, &["nonesuch?", "bytes?"]).unwrap().pick(&encode(&m)).unwrap(), [Picked::Absent, Picked::Number(96.0)], "a field an older schema lacks");
    }

    proptest::proptest! {
        /// Arbitrary bytes as a message: an error or fields, never a panic.
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..200)) {
            let (d, name) = decoder::<Sensors>();
            let _ = d.picker(&name, &["gps", "gps.lat_deg", "heading_rad", "battery"]).unwrap().pick(&bytes);
        }
    }
}
