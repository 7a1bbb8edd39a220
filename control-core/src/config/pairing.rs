//! The pairing key a console and its device share: 32 bytes, written as 64 hexadecimal
//! digits (in the robot config's `pairing_key`, or given to `tonus emulate`). The device link
//! tags every datagram with it ([`crate::device::link::LinkKey`]).

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Bytes of a pairing key.
pub const PAIRING_KEY_BYTES: usize = 32;

/// A pairing key. Its `Debug` never shows the key.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct PairingKey([u8; PAIRING_KEY_BYTES]);

impl std::fmt::Debug for PairingKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("PairingKey(…)")
    }
}

/// A pairing key that is not 64 hexadecimal digits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("a pairing key is 64 hexadecimal digits (32 bytes); this one has {characters} characters{detail}")]
pub struct KeyError {
    characters: usize,
    detail: &'static str,
}

impl PairingKey {
    /// A key written as 64 hexadecimal digits (surrounding white space ignored).
    ///
    /// # Errors
    /// [`KeyError`] for anything else.
    pub fn from_hex(text: &str) -> Result<Self, KeyError> {
        let t = text.trim();
        let characters = t.chars().count();
        if characters != 2 * PAIRING_KEY_BYTES {
            return Err(KeyError { characters, detail: "" });
        }
        if !t.bytes().all(|c| c.is_ascii_hexdigit()) {
            return Err(KeyError { characters, detail: ", not all hexadecimal digits" });
        }
        let mut bytes = [0_u8; PAIRING_KEY_BYTES];
        for (i, b) in bytes.iter_mut().enumerate() {
            *b = u8::from_str_radix(&t[2 * i..2 * i + 2], 16).unwrap_or_default();
        }
        Ok(Self(bytes))
    }

    /// The key's bytes.
    #[must_use]
    pub const fn bytes(&self) -> &[u8; PAIRING_KEY_BYTES] {
        &self.0
    }

    /// The key as 64 lowercase hexadecimal digits.
    #[must_use]
    pub fn to_hex(&self) -> String {
        use std::fmt::Write;
        self.0.iter().fold(String::with_capacity(64), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        })
    }
}

impl Serialize for PairingKey {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_hex())
    }
}

impl<'de> Deserialize<'de> for PairingKey {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        Self::from_hex(&text).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_is_64_hex_digits_and_round_trips() {
        let hex = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";
        let k = PairingKey::from_hex(&format!("  {}\n", hex.to_uppercase())).expect("key");
        assert_eq!(k.bytes()[..3], [0, 1, 2]);
        assert_eq!(k.bytes()[31], 0x1f);
        assert_eq!(k.to_hex(), hex);
        assert_eq!(format!("{k:?}"), "PairingKey(…)");
        let e = PairingKey::from_hex("12ab").expect_err("short");
        assert_eq!(e.to_string(), "a pairing key is 64 hexadecimal digits (32 bytes); this one has 4 characters");
        let e = PairingKey::from_hex(&"zz".repeat(32)).expect_err("not hex");
        assert!(e.to_string().ends_with("not all hexadecimal digits"), "{e}");
        // 64 characters, some of them not one byte long: refused, not sliced apart.
        assert!(PairingKey::from_hex(&format!("é{}", &hex[1..])).is_err());
    }
}
