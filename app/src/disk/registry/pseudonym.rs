//! Pseudonyms that look alike are one patient (issue 23, kind 5).
//!
//! - A pseudonym is kept in NFC ([`normalized`]): `é` typed as `e` + U+0301 and as U+00E9 is
//!   one text.
//! - Two pseudonyms are the same patient when their [`key`]s are equal: NFKC, then lower case,
//!   then NFKC again, and the look-alike dashes, spaces, dots and low lines as their plain
//!   forms (`P-014`, `p-014`, the fullwidth `Ｐ-014` and `P‐014` with U+2010 share one key).
//! - A new pseudonym ([`refusal`]) holds letters, digits, spaces and `-`, `_`, `.` only; no
//!   compatibility form (fullwidth letters, superscripts, mathematical letters: each has a plain
//!   letter it looks like); and its letters come from at most one of the Latin, Greek and
//!   Cyrillic scripts (whose look-alikes — Latin `P`, Greek `Ρ`, Cyrillic `Р` — are the classic
//!   confusables). So `P‐014` with U+2010 HYPHEN is refused, naming the character and the `-` to
//!   type instead. Other scripts (Han, kana, Hangul, Arabic…) are allowed, alone or beside
//!   Latin.
//!
//! Pseudonyms already on disk are read as they are: a folder that holds two look-alikes from an
//! older Tonus keeps both (`tonus registry check` reports them).

use unicode_normalization::UnicodeNormalization;

/// `s` in NFC, the form a pseudonym is kept in.
#[must_use]
pub fn normalized(s: &str) -> String {
    s.nfc().collect()
}

/// The key under which pseudonyms are unique: NFKC, lower case, NFKC, look-alike punctuation
/// as its plain form.
#[must_use]
pub fn key(s: &str) -> String {
    let folded: String = s.nfkc().collect::<String>().to_lowercase();
    folded.nfkc().map(|c| plain_for(c).unwrap_or(c)).collect()
}

/// The scripts whose letters are confused with each other.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Script {
    Latin,
    Greek,
    Cyrillic,
}

impl Script {
    const fn name(self) -> &'static str {
        match self {
            Self::Latin => "Latin",
            Self::Greek => "Greek",
            Self::Cyrillic => "Cyrillic",
        }
    }

    /// The script of the letter `c`, when it is one of the three.
    fn of(c: char) -> Option<Self> {
        match u32::from(c) {
            0x41..=0x5A | 0x61..=0x7A | 0xC0..=0x24F | 0x1E00..=0x1EFF | 0x2C60..=0x2C7F | 0xA720..=0xA7FF => {
                Some(Self::Latin)
            }
            0x370..=0x3FF | 0x1F00..=0x1FFF => Some(Self::Greek),
            0x400..=0x52F | 0x1C80..=0x1C8F | 0x2DE0..=0x2DFF | 0xA640..=0xA69F => Some(Self::Cyrillic),
            _ => None,
        }
    }
}

/// What a look-alike punctuation character is to be typed as.
fn plain_for(c: char) -> Option<char> {
    match c {
        '\u{2010}'..='\u{2015}' | '\u{2212}' | '\u{FE58}' | '\u{FE63}' | '\u{FF0D}' | '\u{00AD}' | '\u{2043}' => {
            Some('-')
        }
        '\u{00A0}' | '\u{2000}'..='\u{200A}' | '\u{202F}' | '\u{205F}' | '\u{3000}' => Some(' '),
        '\u{2024}' | '\u{FF0E}' | '\u{00B7}' | '\u{2027}' => Some('.'),
        '\u{FF3F}' | '\u{2017}' => Some('_'),
        _ => None,
    }
}

/// Why `s` cannot be a new pseudonym, if it cannot: empty, too long, a control character (see
/// [`crate::text::refusal`]), a character outside the allowed set, a compatibility form, or
/// letters of more than one of the Latin, Greek and Cyrillic scripts. `s` is read in NFC.
#[must_use]
pub fn refusal(s: &str) -> Option<String> {
    if let Some(why) = crate::text::refusal(s, crate::text::MAX_PSEUDONYM_CHARS) {
        return Some(why);
    }
    let s = normalized(s);
    let mut scripts: Vec<(Script, char)> = Vec::new();
    for c in s.chars() {
        let code = format!("U+{:04X}", u32::from(c));
        if let Some(plain) = plain_for(c) {
            return Some(format!("must not hold '{c}' ({code}), a look-alike of '{plain}': type '{plain}'"));
        }
        let compat: String = std::iter::once(c).nfkc().collect();
        if compat != c.to_string() {
            return Some(format!(
                "must not hold '{c}' ({code}), a compatibility form of \"{}\": type \"{}\"",
                crate::text::printable(&compat),
                crate::text::printable(&compat)
            ));
        }
        if !(c.is_alphanumeric() || matches!(c, ' ' | '-' | '_' | '.')) {
            return Some(format!(
                "must not hold '{}' ({code}): a pseudonym holds letters, digits, spaces and - _ . only",
                crate::text::printable(&c.to_string())
            ));
        }
        if let Some(script) = Script::of(c)
            && !scripts.iter().any(|(s, _)| *s == script)
        {
            scripts.push((script, c));
        }
    }
    if let [(a, ca), (b, cb), ..] = scripts.as_slice() {
        return Some(format!(
            "must not mix {} and {} letters ('{ca}' U+{:04X} and '{cb}' U+{:04X}), which look alike",
            a.name(),
            b.name(),
            u32::from(*ca),
            u32::from(*cb)
        ));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_alikes_share_a_key() {
        // NFC (U+00E9) and NFD (e + U+0301) of one name.
        assert_eq!(key("Ren\u{e9}"), key("Rene\u{301}"));
        assert_eq!(normalized("Rene\u{301}"), "Ren\u{e9}");
        // Case, and fullwidth letters (U+FF30 is Ｐ).
        assert_eq!(key("P-014"), key("p-014"));
        assert_eq!(key("\u{FF30}-014"), "p-014");
        assert_eq!(key("P\u{2010}014"), "p-014");
        assert_eq!(key("P\u{2212}014"), "p-014");
        // German ß lower-cases to itself; NFKC keeps it: a key of its own, not "ss".
        assert_eq!(key("Stra\u{df}e"), "stra\u{df}e");
        assert_ne!(key("P-014"), key("P-015"));
    }

    #[test]
    fn confusable_characters_are_refused_by_name() {
        for ok in ["P-014", "P-014 \u{fc}", "Rene\u{301}", "\u{4e2d}-1", "\u{3a1}-014", "anna_b.2"] {
            assert_eq!(refusal(ok), None, "{ok}");
        }
        let hyphen = refusal("P\u{2010}014").expect("U+2010");
        assert!(hyphen.contains("U+2010") && hyphen.contains("type '-'"), "{hyphen}");
        let full = refusal("\u{FF30}-014").expect("fullwidth");
        assert!(full.contains("U+FF30") && full.contains("type \"P\""), "{full}");
        // Latin P with Cyrillic Р (U+0420).
        let mixed = refusal("P\u{420}-1").expect("mixed");
        assert!(mixed.contains("Latin and Cyrillic") && mixed.contains("U+0420"), "{mixed}");
        assert!(refusal("P/1").expect("slash").contains("letters, digits, spaces and - _ . only"));
        assert!(refusal("P\u{200b}1").expect("zero width").contains("control characters"));
        assert!(refusal("").is_some());
    }
}
