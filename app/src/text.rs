//! Text from users and files, made safe to print: a control character (a newline, an escape)
//! in a pseudonym or a note would forge lines or colours wherever it is printed, so entry
//! refuses it ([`control_char`]) and text output escapes what older or foreign files hold
//! ([`printable`]).

use std::borrow::Cow;

/// `eprintln!` that never panics: with standard error a closed pipe the message is lost, not
/// the process (std's `eprintln!` panics there, so an error path ended in exit 101).
#[macro_export]
macro_rules! errln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        // Whatever a message holds (a file name with an escape sequence), the terminal shows it.
        let line = format!($($t)*);
        let _ = writeln!(std::io::stderr(), "{}", $crate::text::terminal_safe(&line));
    }};
}

/// `println!` for what the commands print: the line with its control characters escaped (a
/// file or folder name holding an escape sequence is shown, never obeyed by the terminal),
/// line breaks kept. A closed or full standard output panics as `println!` does (the command's
/// edge says so as an error).
#[macro_export]
macro_rules! outln {
    () => {
        println!()
    };
    ($($t:tt)*) => {{
        let line = format!($($t)*);
        println!("{}", $crate::text::terminal_safe(&line));
    }};
}

/// Longest pseudonym, characters (it goes into file names and table columns).
pub const MAX_PSEUDONYM_CHARS: usize = 64;
/// Longest therapist note, characters.
pub const MAX_NOTE_CHARS: usize = 2000;

/// Why a text given by a user as a pseudonym or note (`what`, at most `max` characters) is
/// refused, if it is: empty, too long, or holding a control character.
#[must_use]
pub fn refusal(text: &str, max: usize) -> Option<String> {
    let n = text.chars().count();
    if text.trim().is_empty() {
        Some("must not be empty".into())
    } else if n > max {
        Some(format!("must be at most {max} characters, got {n}"))
    } else {
        control_char(text).map(|c| format!("must not hold control characters, got {c:?}"))
    }
}

/// The first control character of `s`, if any — or a character that changes how the text
/// around it is shown without being seen: the bidirectional overrides and isolates (U+202A …
/// U+202E, U+2066 … U+2069), the direction marks and zero-width characters (U+200B … U+200F,
/// U+2060 … U+2064) and the byte-order mark.
#[must_use]
pub fn control_char(s: &str) -> Option<char> {
    s.chars().find(|&c| is_hidden(c))
}

/// Whether `c` is one of the characters [`control_char`] finds.
#[must_use]
pub fn is_hidden(c: char) -> bool {
    c.is_control()
        || matches!(c, '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}' | '\u{2060}'..='\u{2069}' | '\u{FEFF}')
}

/// `s` with each character [`control_char`] finds written as its escape (`\u{a}`, `\u{1b}`).
#[must_use]
pub fn printable(s: &str) -> Cow<'_, str> {
    escaped(s, is_hidden)
}

/// `s` with each character `escape` picks written as its escape (`\u{1b}`).
fn escaped(s: &str, escape: impl Fn(char) -> bool) -> Cow<'_, str> {
    if !s.chars().any(&escape) {
        return Cow::Borrowed(s);
    }
    Cow::Owned(s.chars().map(|c| if escape(c) { c.escape_unicode().to_string() } else { c.to_string() }).collect())
}

/// `s` as it may go to a terminal: each character [`control_char`] finds, but for line breaks
/// and tabs, written as its escape — a file name holding an escape sequence (`ESC ] 0 ;`, a
/// terminal's title or clipboard) is shown, never obeyed.
#[must_use]
pub fn terminal_safe(s: &str) -> Cow<'_, str> {
    escaped(s, |c| is_hidden(c) && c != '\n' && c != '\t')
}

/// A path as it is shown (see [`printable`]).
#[must_use]
pub fn shown(p: &std::path::Path) -> String {
    printable(&p.display().to_string()).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_are_found_and_escaped() {
        assert_eq!(control_char("P-014"), None);
        assert_eq!(control_char("a\u{1b}[31mred"), Some('\u{1b}'));
        assert_eq!(control_char("P\u{202e}1"), Some('\u{202e}'), "a right-to-left override");
        assert_eq!(control_char("ü é ß 中"), None);
        assert_eq!(printable("P-014"), "P-014");
        assert_eq!(printable("a\nb\u{1b}"), "a\\u{a}b\\u{1b}");
        assert_eq!(refusal("P-014", 64), None);
        assert_eq!(refusal(" ", 64), Some("must not be empty".into()));
        assert_eq!(refusal(&"x".repeat(65), 64), Some("must be at most 64 characters, got 65".into()));
        assert_eq!(refusal("a\tb", 64), Some("must not hold control characters, got '\\t'".into()));
        // A file name with an escape sequence: shown, not obeyed; line breaks kept.
        assert_eq!(terminal_safe("x\u{1b}]0;PWN\u{7}\nnext"), "x\\u{1b}]0;PWN\\u{7}\nnext");
        assert_eq!(shown(std::path::Path::new("a\u{1b}[2Jz.mcap")), "a\\u{1b}[2Jz.mcap");
    }
}
