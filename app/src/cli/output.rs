//! What `--json` prints: the output types shared by several commands (a safety trip), the ones
//! of commands whose code is shared with others (`run`, the emulator's event lines), and the
//! printer every command uses. The guide's JSON keys chapter
//! (`docs/guide/src/reference/json-keys.md`) is the contract; each command's own output type
//! sits beside it.
//!
//! Key order: `serde_json`'s map (without its `preserve_order` feature) keeps keys sorted, and
//! every output goes through it ([`print_json`]), so at every level the keys come out in
//! alphabetical order — as they always have. A type names its fields in the guide's order.

use anyhow::{Context, Result};
use control_core::runtime::LoopReport;
use control_core::runtime::safety::Trip;
use serde::{Serialize, Serializer};

/// Prints `v` as one line of JSON on stdout (keys sorted at every level: see the module doc).
pub fn print_json(v: &impl Serialize) {
    match to_json(v) {
        // JSON escapes the characters below U+0020 itself; the others a terminal would obey or
        // hide (DEL, C1, the bidirectional and zero-width ones) are escaped here as `\uXXXX`,
        // which keeps the JSON valid and its strings the same.
        Ok(v) => println!("{}", json_safe(&v.to_string())),
        // Only a map with non-string keys (or a failing custom impl) cannot be written; no
        // output type has one, so this is a bug to report, not an input to handle.
        Err(e) => crate::errln!("tonus: error: {e:#}"),
    }
}

/// `json` (serialized) with each character [`crate::text::control_char`] finds written as a
/// JSON escape: they only ever stand inside strings (JSON's own syntax is ASCII), where
/// `\uXXXX` means the same character.
fn json_safe(json: &str) -> std::borrow::Cow<'_, str> {
    if crate::text::control_char(json).is_none() {
        return std::borrow::Cow::Borrowed(json);
    }
    let mut out = String::with_capacity(json.len() + 16);
    for c in json.chars() {
        if crate::text::is_hidden(c) {
            let mut units = [0_u16; 2];
            for u in c.encode_utf16(&mut units) {
                let _ = std::fmt::Write::write_fmt(&mut out, format_args!("\\u{u:04x}"));
            }
        } else {
            out.push(c);
        }
    }
    std::borrow::Cow::Owned(out)
}

/// `v` as a JSON value, the form every output is printed from.
pub fn to_json(v: &impl Serialize) -> Result<serde_json::Value> {
    serde_json::to_value(v).context("cannot write the JSON output")
}

/// A safety trip: `{cause, at_secs, detail}` (`simulate`, `run`, `rerun`, `report`).
#[derive(Debug, Clone, Serialize)]
pub struct TripJson {
    /// The cause's name, e.g. `force_limit`.
    pub cause: String,
    /// Session time of the trip, s.
    pub at_secs: f64,
    /// The sentence that says what happened, with its numbers.
    pub detail: String,
}

impl TripJson {
    /// The output form of a trip of the safety supervisor.
    #[must_use]
    pub fn of(t: &Trip) -> Self {
        Self { cause: t.cause().name().to_owned(), at_secs: t.at_secs, detail: t.detail() }
    }

    /// The trips of a run (none or the one that ended it).
    #[must_use]
    pub fn list(trip: Option<&Trip>) -> Vec<Self> {
        trip.into_iter().map(Self::of).collect()
    }
}

/// A control rate, Hz: an integral rate is an integer in the JSON (`1000`, as the contract
/// shows it), any other a float.
#[derive(Debug, Clone, Copy)]
pub struct RateHz(pub f64);

impl Serialize for RateHz {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if self.0.fract() == 0.0 && self.0 < 1e9 { s.serialize_u64(self.0 as u64) } else { s.serialize_f64(self.0) }
    }
}

/// `run --json`.
#[derive(Debug, Serialize)]
pub struct RunJson {
    /// The loop's timing.
    #[serde(rename = "loop")]
    pub loop_: LoopJson,
    /// The device link's accounting.
    pub link: LinkJson,
    /// The trip that ended the session, if any.
    pub trips: Vec<TripJson>,
    /// The session file.
    pub out: String,
    /// Why the recording failed (the session was stopped at once), or null.
    pub recording_error: Option<String>,
    /// Ended early by SIGINT, SIGTERM or SIGHUP (what ran is saved).
    pub interrupted: bool,
    /// The index's name of the session in the data folder (null with `--out`, or when it
    /// could not be registered: the command then fails saying why).
    pub registered: Option<String>,
}

/// `run --json`: `loop`.
#[derive(Debug, Serialize)]
pub struct LoopJson {
    /// Control rate.
    pub rate_hz: RateHz,
    /// Ticks run.
    pub ticks: u64,
    /// Period error, median, µs.
    pub period_error_p50_us: f64,
    /// 99th percentile, µs.
    pub period_error_p99_us: f64,
    /// 99.99th percentile, µs.
    pub period_error_p9999_us: f64,
    /// Maximum, µs.
    pub period_error_max_us: f64,
    /// Ticks that started later than the overrun threshold.
    pub overruns: u64,
    /// Periods skipped after stalls.
    pub missed_periods: u64,
    /// Samples the recorder was too slow to take.
    pub dropped_samples: u64,
    /// The control thread's scheduling, e.g. `SCHED_FIFO`.
    pub priority: String,
}

/// `run --json`: `link`.
#[derive(Debug, Serialize)]
pub struct LinkJson {
    /// Malformed datagrams dropped.
    pub bad_packets: u64,
    /// Frames missing from the sequence.
    pub lost_frames: u64,
    /// Datagrams dropped for a missing or wrong pairing tag.
    pub unauthenticated: u64,
    /// Frames dropped for a sequence number not newer than the last.
    pub replayed: u64,
}

impl RunJson {
    /// The summary of a run of the loop that recorded into `out`, its thread at `priority`.
    #[must_use]
    pub fn of(report: &LoopReport, priority: String, out: String) -> Self {
        Self {
            loop_: LoopJson {
                rate_hz: RateHz(report.rate_hz),
                ticks: report.ticks,
                period_error_p50_us: report.period_error_p50_us,
                period_error_p99_us: report.period_error_p99_us,
                period_error_p9999_us: report.period_error_p9999_us,
                period_error_max_us: report.period_error_max_us,
                overruns: report.overruns,
                missed_periods: report.missed_periods,
                dropped_samples: report.dropped_samples,
                priority,
            },
            link: LinkJson {
                bad_packets: report.link.bad_packets,
                lost_frames: report.link.lost_frames,
                unauthenticated: report.link.unauthenticated,
                replayed: report.link.replayed,
            },
            trips: TripJson::list(report.trip.as_ref()),
            out,
            recording_error: None,
            interrupted: false,
            registered: None,
        }
    }
}

/// One line of `tonus emulate`'s output: `{"event": NAME, …}`.
#[derive(Debug, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum EmulateEvent {
    /// The socket is bound.
    Listening {
        /// The address bound (the port picked when 0 was asked for).
        addr: String,
        /// The device-link protocol version spoken.
        protocol_version: u8,
        /// Datagrams must carry the pairing key's tag.
        paired: bool,
        /// With `--hold`: the virtual patient's true endpoint stiffness there, N/m (by rows).
        #[serde(skip_serializing_if = "Option::is_none")]
        hold_stiffness_n_per_m: Option<[[f64; 2]; 2]>,
    },
    /// A new peer said hello.
    Peer {
        /// Its address.
        addr: String,
        /// Emulator time, s.
        at_secs: f64,
    },
    /// A hello refused: another console holds the device, or the hello had no tag and the
    /// device has a pairing key.
    HelloRefused {
        /// Who said hello.
        addr: String,
        /// `busy` or `key_required`.
        reason: &'static str,
        /// Emulator time, s.
        at_secs: f64,
    },
    /// The peer said bye: the device is in its safe state and free.
    PeerLeft {
        /// Its address.
        addr: String,
        /// Emulator time, s.
        at_secs: f64,
    },
    /// The first valid active command after the safe state.
    Active {
        /// Emulator time, s.
        at_secs: f64,
    },
    /// The watchdog sent the device to its safe state.
    WatchdogSafeState {
        /// Emulator time, s.
        at_secs: f64,
        /// How long commands had been missing, ms (none: no command ever came).
        silent_ms: Option<f64>,
    },
    /// The last line, at SIGTERM or SIGINT.
    Stats {
        /// Malformed datagrams dropped.
        bad_packets: u64,
        /// Datagrams dropped for a missing or wrong pairing tag.
        unauthenticated: u64,
        /// Datagrams from the peer dropped for an old sequence number.
        replayed: u64,
        /// Hellos refused.
        refused_hellos: u64,
        /// Commands received from the peer.
        commands: u64,
        /// Frames sent.
        frames_sent: u64,
        /// Times the watchdog sent the device to its safe state.
        watchdog_trips: u64,
        /// Emulator time, s.
        at_secs: f64,
    },
}

/// Refuses an output (given by `option`, e.g. `--csv`) that is not a regular file (a folder, a
/// device, a fifo, a link), a file of a data folder, or an existing file without `--overwrite`
/// (see [`crate::disk::output::check_output`]).
///
/// # Errors
/// Naming the path and what to do.
pub(super) fn check_out(option: &str, out: &std::path::Path, overwrite: bool) -> anyhow::Result<()> {
    crate::disk::output::check_output(option, out, overwrite)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(v: &impl Serialize) -> String {
        to_json(v).expect("json").to_string()
    }

    #[test]
    fn an_integral_rate_is_an_integer_and_keys_come_out_sorted() {
        assert_eq!(line(&RateHz(1000.0)), "1000");
        assert_eq!(line(&RateHz(512.5)), "512.5");
        let e = EmulateEvent::WatchdogSafeState { at_secs: 1.5, silent_ms: None };
        assert_eq!(line(&e), r#"{"at_secs":1.5,"event":"watchdog_safe_state","silent_ms":null}"#);
        let t = TripJson { cause: "force_limit".into(), at_secs: 2.0, detail: "d".into() };
        assert_eq!(line(&t), r#"{"at_secs":2.0,"cause":"force_limit","detail":"d"}"#);
    }

    #[test]
    fn json_stays_valid_with_characters_a_terminal_would_obey() {
        let v = serde_json::json!({ "file": "a\u{202e}b\u{7f}c\u{feff}", "n": 1 });
        let safe = json_safe(&v.to_string()).into_owned();
        assert!(crate::text::control_char(&safe).is_none(), "{safe}");
        assert_eq!(serde_json::from_str::<serde_json::Value>(&safe).expect("valid JSON"), v);
    }
}
