//! Pseudonyms that look alike are one patient (issue 23, kind 5).
//!
//! - A pseudonym is kept in NFC ([`normalized`]): `é` typed as `e` + U+0301 and as U+00E9 is
//!   one text.
//! - Two pseudonyms are the same patient when their [`key`]s are equal: NFKC; the look-alike
//!   dashes, spaces, dots and low lines as their plain forms; every character outside ASCII as
//!   its confusable prototype (the skeleton of Unicode Technical Standard #39: Cyrillic `Р`,
//!   Greek `Ρ`, Cherokee `Ꮲ`, Lisu `ꓑ` are all `P`), before and after lower case; invisible
//!   characters (default-ignorable: the Hangul fillers) dropped; spaces trimmed and runs of
//!   them as one. So `P-014`, `p-014`, the fullwidth `Ｐ-014`, `P‐014` with U+2010 and `Р-014`
//!   with Cyrillic `Р` share one key. ASCII is left as typed (`O` and `0`, `l` and `1` stay
//!   apart: a therapist types those on purpose).
//! - A new pseudonym ([`refusal`]) holds letters, digits, spaces and `-`, `_`, `.` only, at
//!   least one letter or digit, no space at either end nor two in a row; no compatibility form
//!   (fullwidth letters, superscripts, mathematical letters: each has a plain letter it looks
//!   like); no invisible character; no character UTS #39 restricts from identifiers (scripts of
//!   limited use such as Cherokee, Coptic and Lisu, whose letters copy Latin ones); and its
//!   letters come from at most one of the Latin, Greek and Cyrillic scripts. So `P‐014` with
//!   U+2010 HYPHEN is refused, naming the character and the `-` to type instead. Other
//!   recommended scripts (Han, kana, Hangul, Arabic…) are allowed, alone or beside Latin.
//!
//! Pseudonyms already on disk are read as they are: a folder that holds two look-alikes from an
//! older Tonus keeps both (`tonus registry check` reports them).

use unicode_normalization::UnicodeNormalization;

/// `s` in NFC, the form a pseudonym is kept in.
#[must_use]
pub fn normalized(s: &str) -> String {
    s.nfc().collect()
}

/// The key under which pseudonyms are unique (see the [module](self) doc): NFKC, look-alike
/// punctuation as its plain form, characters outside ASCII as their confusable prototypes,
/// lower case, prototypes again, spaces trimmed and single.
#[must_use]
pub fn key(s: &str) -> String {
    // Lower case first: UTS #39 gives a capital and its small letter prototypes of their own
    // (Cyrillic `Н` is `H`, `н` stays), so the case must be gone before the prototypes are
    // taken, or `НАТАЛЬЯ` and `Наталья` would be two patients.
    let lower: String = s.nfkc().collect::<String>().to_lowercase();
    folded(&lower)
}

/// The key of `s` as it looks on screen: the prototypes of every character, ASCII too, taken
/// before lower case, so `Н-014` (Cyrillic `Н`) meets `H-014`, whose small letters do not look
/// alike, and digits meet the letters and digits they look like (`P-O14` with the letter O,
/// `P-০14` with a Bengali zero, `ABC-١` with an Arabic-Indic one: each is `P-014` or `ABC-1`).
/// [`key`] keeps ASCII as typed, so such a pair gets files of its own; [`alike`] makes it one
/// patient all the same.
#[must_use]
pub fn capital_key(s: &str) -> String {
    let plain: String = s.nfkc().map(|c| plain_for(c).unwrap_or(c)).collect();
    let seen: String = unicode_security::skeleton(&plain).collect();
    let lower = seen.to_lowercase();
    let key: String = unicode_security::skeleton(&lower).collect::<String>().to_lowercase();
    key.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// `s` (lower case, NFKC) with look-alike punctuation plain, prototypes outside ASCII, NFKC and
/// lower case again (a prototype may be a capital), spaces trimmed and single.
fn folded(s: &str) -> String {
    // Turkish `İ` lower-cases to `i` and a combining dot above, which `i` has already.
    let s = s.replace("i\u{307}", "i");
    let plain: String = s.chars().map(|c| plain_for(c).unwrap_or(c)).collect();
    let key: String = prototypes(&plain).nfkc().collect::<String>().to_lowercase();
    key.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Whether two pseudonyms are the same patient: their [`key`]s or their [`capital_key`]s
/// are equal.
#[must_use]
pub fn alike(a: &str, b: &str) -> bool {
    key(a) == key(b) || capital_key(a) == capital_key(b)
}

/// `s` with each character outside ASCII as its UTS #39 prototype (invisible ones dropped).
fn prototypes(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        if c.is_ascii() {
            out.push(c);
        } else {
            let mut one = [0_u8; 4];
            out.extend(unicode_security::skeleton(c.encode_utf8(&mut one)));
        }
    }
    out
}

/// Whether `c` is invisible: a default-ignorable code point (UTS #39 drops it from a
/// skeleton), such as the Hangul fillers U+115F, U+1160, U+3164 and U+FFA0.
fn invisible(c: char) -> bool {
    let mut one = [0_u8; 4];
    unicode_security::skeleton(c.encode_utf8(&mut one)).next().is_none()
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
    if let Some(why) = shape_refusal(&s) {
        return Some(why);
    }
    let mut scripts: Vec<(Script, char)> = Vec::new();
    for c in s.chars() {
        if let Some(why) = character_refusal(c) {
            return Some(why);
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

/// Why the pseudonym `s` (in NFC) cannot be one for its shape: a space at an end or two in a
/// row, a combining mark first, no letter or digit at all, or marks placed wrong.
fn shape_refusal(s: &str) -> Option<String> {
    if s.starts_with(char::is_whitespace) || s.ends_with(char::is_whitespace) {
        return Some("must not begin or end with a space".into());
    }
    if s.contains("  ") {
        return Some("must not hold two spaces in a row".into());
    }
    if s.chars().next().is_some_and(unicode_normalization::char::is_combining_mark) {
        return Some("must not begin with a combining mark (an accent with no letter under it)".into());
    }
    if !s.chars().any(char::is_alphanumeric) {
        return Some("must hold a letter or a digit".into());
    }
    mark_refusal(s)
}

/// Why the character `c` cannot be in a pseudonym, if it cannot: a look-alike of a plain one,
/// invisible, a compatibility form, outside the allowed set, or restricted from identifiers.
fn character_refusal(c: char) -> Option<String> {
    let code = format!("U+{:04X}", u32::from(c));
    if let Some(plain) = plain_for(c) {
        return Some(format!("must not hold '{c}' ({code}), a look-alike of '{plain}': type '{plain}'"));
    }
    if invisible(c) {
        return Some(format!("must not hold {code}, an invisible character"));
    }
    let compat: String = std::iter::once(c).nfkc().collect();
    // A compatibility form of what is typed in ASCII (fullwidth, superscript, mathematical,
    // enclosed letters and digits, ligatures); another (Thai ำ, whose form is ํ + า) is the
    // script's own letter.
    let allowed = |k: char| unicode_security::GeneralSecurityProfile::identifier_allowed(k);
    if compat != c.to_string() && (compat.chars().any(|k| k.is_ascii()) || !compat.chars().all(allowed)) {
        return Some(format!(
            "must not hold '{c}' ({code}), a compatibility form of \"{}\": type \"{}\"",
            crate::text::printable(&compat),
            crate::text::printable(&compat)
        ));
    }
    // A combining mark after a letter (a virama, a vowel sign, a tone mark: कृष्ण, น้ำ) is
    // part of the letter, where Unicode allows it in identifiers.
    let mark = unicode_normalization::char::is_combining_mark(c) && allowed(c);
    if !(c.is_alphanumeric() || mark || matches!(c, ' ' | '-' | '_' | '.')) {
        return Some(format!(
            "must not hold '{}' ({code}): a pseudonym holds letters, digits, spaces and - _ . only",
            crate::text::printable(&c.to_string())
        ));
    }
    if !(c.is_ascii() || c == ' ' || compat.chars().all(allowed)) {
        return Some(format!(
            "must not hold '{c}' ({code}), a character Unicode restricts from identifiers (a script of \
             limited use, or one whose letters copy others)"
        ));
    }
    None
}

/// Why a combining mark of `s` (NFC) makes a look-alike, if one does (UTS #39 §5.4): a mark
/// left on a Latin, Greek or Cyrillic letter after NFC (those scripts write their accented
/// letters whole; what is left stacks into another letter: `ı` + U+0307 shows as `i`), a mark
/// of another script than its letter's, or one mark twice in a row.
fn mark_refusal(s: &str) -> Option<String> {
    use unicode_script::{Script as S, UnicodeScript};
    // UTS #39 §5.4: no mark twice on one letter, no more than four marks on one letter.
    const MAX_MARKS: usize = 4;
    let mut base: Option<char> = None;
    let mut marks: Vec<char> = Vec::new();
    for c in s.chars() {
        if !unicode_normalization::char::is_combining_mark(c) {
            base = Some(c);
            marks.clear();
            continue;
        }
        let code = format!("U+{:04X}", u32::from(c));
        if marks.contains(&c) {
            return Some(format!("must not hold the mark {code} twice on one letter"));
        }
        marks.push(c);
        if marks.len() > MAX_MARKS {
            return Some(format!("must not hold more than {MAX_MARKS} marks on one letter"));
        }
        let Some(b) = base else { continue };
        if !b.is_alphabetic() {
            return Some(format!("must not hold the mark {code} on '{b}', which is no letter"));
        }
        if Script::of(b).is_some() {
            return Some(format!(
                "must not hold the mark {code} on '{b}': type the accented letter itself (a mark left on a Latin, \
                 Greek or Cyrillic letter makes another letter's look-alike)"
            ));
        }
        let (mark_script, base_script) = (c.script(), b.script());
        if !matches!(mark_script, S::Inherited | S::Common) && mark_script != base_script {
            return Some(format!("must not hold the mark {code} of another script than its letter '{b}'"));
        }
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
        // German ß lower-cases to itself: a key of its own, not "ss".
        assert_ne!(key("Stra\u{df}e"), key("Strasse"));
        assert_ne!(key("P-014"), key("P-015"));
        // Letters of other scripts that copy Latin ones: Cyrillic Р (U+0420), Greek Ρ (U+03A1),
        // Cherokee Ꮲ (U+13E2), Coptic Ⲣ (U+2CA2), Lisu ꓑ (U+A4D1).
        for twin in ["\u{420}-014", "\u{3a1}-014", "\u{13e2}-014", "\u{2ca2}-014", "\u{a4d1}-014"] {
            assert!(alike(twin, "P-014"), "{twin}");
        }
        // Invisible fillers and spaces at the ends or doubled.
        assert_eq!(key("P-014\u{115f}"), "p-014");
        assert_eq!(key("P-014\u{1160}"), "p-014");
        assert_eq!(key(" P-014 "), "p-014");
        assert_eq!(key("P  014"), key("P 014"));
        // ASCII stays as typed.
        assert_ne!(key("P-O14"), key("P-014"));
        // One name in capitals, capitalised and in small letters, in each bicameral script.
        for [a, b, c] in [
            [
                "\u{41d}\u{410}\u{422}\u{410}\u{41b}\u{42c}\u{42f}",
                "\u{41d}\u{430}\u{442}\u{430}\u{43b}\u{44c}\u{44f}",
                "\u{43d}\u{430}\u{442}\u{430}\u{43b}\u{44c}\u{44f}",
            ],
            [
                "\u{3a3}\u{39f}\u{3a6}\u{38a}\u{391}",
                "\u{3a3}\u{3bf}\u{3c6}\u{3af}\u{3b1}",
                "\u{3c3}\u{3bf}\u{3c6}\u{3af}\u{3b1}",
            ],
            ["\u{531}\u{550}\u{531}\u{544}", "\u{531}\u{580}\u{561}\u{574}", "\u{561}\u{580}\u{561}\u{574}"],
            ["ZO\u{cb}", "Zo\u{eb}", "zo\u{eb}"],
        ] {
            assert!(alike(a, b) && alike(b, c) && alike(a, c), "{a} {b} {c}");
        }
        // Digits and the letters or digits of other numbering systems that look like them.
        assert!(alike("P-O14", "P-014"));
        assert!(alike("P-\u{9e6}14", "P-014"), "a Bengali zero");
        assert!(alike("ABC-\u{661}", "ABC-1"), "an Arabic-Indic one");
        assert!(alike("\u{420}-\u{41e}14", "P-014"), "Cyrillic Р and О");
        assert!(!alike("P-014", "P-041") && !alike("Anna", "Hanna"));
        // Turkish dotted capital I: İsmail, İSMAİL and ismail are one.
        assert!(alike("\u{130}smail", "\u{130}SMA\u{130}L") && alike("ismail", "\u{130}SMA\u{130}L"));
        // Capitals that look like Latin ones whose small letters do not: Cyrillic Н and H.
        assert!(alike("\u{41d}-014", "H-014"));
        assert!(!alike("P-014", "P-015"));
    }

    #[test]
    fn confusable_characters_are_refused_by_name() {
        // Names with a virama (Devanagari, Gurmukhi, Tamil) or Thai vowel and tone marks.
        for ok in [
            "\u{915}\u{943}\u{937}\u{94d}\u{923}",
            "\u{a39}\u{a30}\u{a2a}\u{a4d}\u{a30}\u{a40}\u{a24}",
            "\u{bae}\u{bc1}\u{bb0}\u{bc1}\u{b95}\u{ba9}\u{bcd}",
            "\u{e19}\u{e49}\u{e33}",
        ] {
            assert_eq!(refusal(ok), None, "{ok}");
        }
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
        assert!(refusal("P-014\u{115f}").expect("filler").contains("U+115F, an invisible character"));
        assert!(refusal("\u{13e2}-014").expect("Cherokee").contains("U+13E2"));
        assert!(refusal("\u{a4d1}-014").expect("Lisu").contains("U+A4D1"));
        // The small capital ᴘ (U+1D18) has no prototype but is restricted.
        assert!(refusal("\u{1d18}-014").expect("small capital").contains("U+1D18"));
        // Marks that stack into look-alikes: ı + U+0307 (shows as i), doubled marks, a mark of
        // another script on a letter.
        assert!(refusal("Al\u{131}\u{307}").expect("dotless i and a dot").contains("U+0307 on"));
        assert!(refusal("\u{e19}\u{e49}\u{e49}").expect("doubled").contains("twice on one letter"));
        assert!(refusal("\u{915}\u{943}\u{902}\u{943}").expect("repeated apart").contains("twice on one letter"));
        assert!(refusal("P-014\u{300}").expect("on a digit").contains("which is no letter"));
        assert!(refusal("P-\u{301}014").expect("on a hyphen").contains("which is no letter"));
        let five = "\u{628}\u{64e}\u{64f}\u{650}\u{651}\u{652}";
        assert!(refusal(five).expect("five marks").contains("more than 4 marks"));
        assert!(refusal("Ana\u{93c}").expect("nukta on Latin").contains("U+093C"));
        assert!(refusal("\u{915}\u{e49}").expect("Thai mark on Devanagari").contains("another script"));
        assert!(refusal(" P-014").expect("leading").contains("begin or end with a space"));
        assert!(refusal("P-014 ").expect("trailing").contains("begin or end with a space"));
        assert!(refusal("P  014").expect("double").contains("two spaces"));
        for dots in [".", "..", "-", "_._"] {
            assert!(refusal(dots).expect("no letter").contains("a letter or a digit"), "{dots}");
        }
    }
}
