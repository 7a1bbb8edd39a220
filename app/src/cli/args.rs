//! The parsers of the command line's values, shared by the subcommands: numbers, counts and
//! lists in their documented ranges (`control_core::config::ranges`), pseudonyms, `--device`.

use control_core::config::ranges::{self, Range, Source};

/// Parses `--device`: `sim` (`None`) or `udp://HOST:PORT`.
///
/// # Errors
/// Naming the value and the two forms it may take.
pub(super) fn parse_device(device: &str) -> anyhow::Result<Option<std::net::SocketAddr>> {
    match device {
        "sim" => Ok(None),
        d => match d.strip_prefix("udp://") {
            Some(host_port) => resolve(host_port).map(Some).map_err(|e| anyhow::anyhow!("--device {d}: {e}")),
            None => anyhow::bail!("--device {d}: expected `sim` or `udp://HOST:PORT`"),
        },
    }
}

/// `HOST:PORT` as one address: an IP address, or a name (`localhost`) looked up, its first
/// address taken (IPv4 before IPv6, as the emulator's usual `127.0.0.1` listens there).
pub(super) fn resolve(host_port: &str) -> Result<std::net::SocketAddr, String> {
    use std::net::ToSocketAddrs;
    if let Ok(addr) = host_port.parse::<std::net::SocketAddr>() {
        return if addr.port() == 0 { Err("port 0 is no device's port".into()) } else { Ok(addr) };
    }
    if host_port.ends_with(":0") {
        return Err("port 0 is no device's port".into());
    }
    let addrs: Vec<std::net::SocketAddr> =
        host_port.to_socket_addrs().map_err(|e| format!("not a HOST:PORT address ({e})"))?.collect();
    addrs
        .iter()
        .find(|a| a.is_ipv4())
        .or_else(|| addrs.first())
        .copied()
        .ok_or_else(|| format!("{host_port} names no address"))
}

/// The documented range of the command-line option `option` (see
/// `control_core::config::ranges`).
pub(super) fn option_range(option: &'static str) -> &'static Range {
    ranges::range(Source::CommandLine, option).unwrap_or(&UNDOCUMENTED)
}

/// What an option without a documented range gets: nothing passes (a test keeps it unused).
const UNDOCUMENTED: Range = Range {
    source: Source::CommandLine,
    field: "(undocumented)",
    min: 0.0,
    min_excluded: true,
    max: 0.0,
    unit: "",
    whole: false,
};

/// The parser of a number option: refused outside its documented range, with the same words
/// in every command.
pub(super) fn bounded(option: &'static str) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |s| option_range(option).parse(s).map_err(|e| e.to_string())
}

/// The parser of a count option (a whole number in its documented range).
pub(super) fn bounded_count<T: TryFrom<u64>>(
    option: &'static str,
) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static {
    move |s| {
        let v = option_range(option).parse(s).map_err(|e| e.to_string())?;
        T::try_from(v as u64).map_err(|_| option_range(option).refusal(v))
    }
}

/// The parser of a list of exactly `N` numbers (`6,1.3,6`), each in the option's range.
pub(super) fn bounded_list<const N: usize>(
    option: &'static str,
) -> impl Fn(&str) -> Result<[f64; N], String> + Clone + Send + Sync + 'static {
    move |s| {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        if parts.len() != N {
            return Err(format!("expected {N} comma-separated numbers, got {} in '{s}'", parts.len()));
        }
        let mut out = [0.0; N];
        for (o, p) in out.iter_mut().zip(&parts) {
            *o = option_range(option).parse(p).map_err(|e| e.to_string())?;
        }
        Ok(out)
    }
}

/// A pseudonym as given, refused when it holds a control character (a newline or an escape
/// would forge lines or colours wherever it is printed) or is empty.
pub(super) fn pseudonym(s: &str) -> Result<String, String> {
    // One check for every way a pseudonym comes in (`patient add`, `--pseudonym`, import).
    match crate::disk::registry::pseudonym::refusal(s) {
        Some(why) => Err(format!("{why} (in \"{}\")", crate::text::printable(s))),
        None => Ok(crate::disk::registry::pseudonym::normalized(s)),
    }
}

/// `--pseudonym` checked after parsing, so that a refused one is never echoed raw (the parser's
/// own message would print it as typed, escapes and all).
///
/// # Errors
/// Naming the option and the pseudonym, escaped.
pub(super) fn check_pseudonym(s: &str) -> anyhow::Result<()> {
    pseudonym(s).map(drop).map_err(|why| anyhow::anyhow!("--pseudonym {why}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounded_parsing_of_numbers_lists_and_counts() {
        let endpoint = bounded_list::<3>("--endpoint");
        assert_eq!(endpoint("1, 2.5,-3"), Ok([1.0, 2.5, -3.0]));
        assert!(endpoint("1,2").is_err());
        assert!(bounded_list::<2>("--endpoint")("1,x").is_err());
        assert!(bounded_list::<1>("--endpoint")("inf").is_err());
        assert_eq!(
            bounded_list::<3>("--muscle")("1,-2,3"),
            Err("must be from 0 to 10000 N·m/rad, got -2 N·m/rad".into())
        );
        let duration = bounded("--duration");
        assert!(duration("0").is_err() && duration("-1").is_err() && duration("2").is_ok());
        assert_eq!(
            bounded_count::<u32>("--frames")("0"),
            Err("must be from 1 to 1000000, a whole number, got 0".into())
        );
        assert_eq!(bounded_count::<u32>("--frames")("12"), Ok(12));
        // An option left out of the table refuses everything, so a test notices at once.
        assert!(option_range("--not-in-the-table").parse("1").is_err());
    }

    #[test]
    fn pseudonyms_hold_no_control_characters() {
        assert_eq!(pseudonym("P-014 ü"), Ok("P-014 ü".to_owned()));
        for bad in ["P-1\nforged line", "P\u{1b}[31m", "", "  "] {
            assert!(pseudonym(bad).is_err(), "{bad:?}");
        }
        assert!(pseudonym("a\tb").expect_err("tab").contains("control characters"));
    }

    #[test]
    fn a_device_address_may_be_a_name() {
        let local = std::net::SocketAddr::from(([127, 0, 0, 1], 9870));
        assert_eq!(parse_device("udp://127.0.0.1:9870").expect("ip"), Some(local));
        assert_eq!(parse_device("udp://localhost:9870").expect("localhost"), Some(local));
        assert_eq!(parse_device("sim").expect("sim"), None);
        let e = parse_device("udp://localhost").expect_err("no port").to_string();
        assert!(e.starts_with("--device udp://localhost: not a HOST:PORT address"), "{e}");
        assert!(parse_device("tcp://localhost:1").expect_err("scheme").to_string().contains("expected `sim`"));
    }
}
