//! The session reader against hostile files (issue 23): random MCAP records (chunk headers,
//! lengths, compressions, opcodes, claims of huge sizes, CRCs right or wrong, truncations) and
//! mutated bytes of a real session, each read with a counting global allocator watching. Every
//! input must read or be refused without a panic, with the memory it holds at once within
//! [`peak_allowed`] and the bytes it allocates in all within [`total_allowed`] of its size.
//!
//! A test binary of its own: the allocator is global, and this file holds one test, so nothing
//! else allocates while it counts. `TONUS_FUZZ_CASES` sets the number of cases (default 300);
//! with it set, the run prints what it measured: cases, bytes, the worst peak and total per
//! input byte, and the slowest case per byte (the time is reported, never asserted).
//!
//! `unsafe` is allowed in this file only: implementing `GlobalAlloc` requires it. The
//! implementation forwards to the system allocator and adds counters.
#![allow(unsafe_code)]

use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static TOTAL: AtomicUsize = AtomicUsize::new(0);

fn grew(by: usize) {
    let live = LIVE.fetch_add(by, Ordering::Relaxed) + by;
    PEAK.fetch_max(live, Ordering::Relaxed);
    TOTAL.fetch_add(by, Ordering::Relaxed);
}

// SAFETY: forwards every call unchanged to `System`, which upholds the `GlobalAlloc` contract.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        grew(layout.size());
        // SAFETY: same layout the caller gave us.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        grew(layout.size());
        // SAFETY: same layout the caller gave us.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > layout.size() {
            grew(new_size - layout.size());
        } else {
            LIVE.fetch_sub(layout.size() - new_size, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The memory a read of `n` bytes may hold at once: the samples (some 2 bytes of `Sample` per
/// byte of file, reserved up front), a chunk decompressed (at most 256 bytes per compressed
/// byte, see `recording/chunk.rs`) and the mcap reader's copy of it, and a constant for the
/// buffers whose size does not depend on the input (an LZ4 frame's block buffers, up to 2 ×
/// 4 MiB; the manifest's configs).
fn peak_allowed(n: usize) -> usize {
    // The floor: a zstd context, and the LZ4 frame decoder's buffers, which a frame header may
    // size at up to four 4 MiB blocks whatever the input's length (a constant, not per byte).
    3 * 256 * n + (24 << 20)
}

/// The bytes a read of `n` bytes may allocate in all (work: each byte decompressed or copied
/// lands in a buffer at most a few times).
fn total_allowed(n: usize) -> usize {
    4 * 256 * n + (64 << 20)
}

/// The real session the mutations start from: the first format-3 file, cut after `CUT` bytes
/// (a few chunks: the manifest, its copy, the schemas and some ticks) or whole.
const SESSION: &[u8] = include_bytes!("../../tests/fixtures/format3-P-014.session");
const CUT: usize = 40_000;

/// A record: opcode, length, body.
fn record(op: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![op];
    r.extend_from_slice(&(body.len() as u64).to_le_bytes());
    r.extend_from_slice(body);
    r
}

/// A chunk record around `data`, claiming `size` bytes with `crc`.
fn chunk(compression: &[u8], size: u64, crc: u32, data: &[u8]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(&[0; 16]);
    b.extend_from_slice(&size.to_le_bytes());
    b.extend_from_slice(&crc.to_le_bytes());
    b.extend_from_slice(&(compression.len() as u32).to_le_bytes());
    b.extend_from_slice(compression);
    b.extend_from_slice(&(data.len() as u64).to_le_bytes());
    b.extend_from_slice(data);
    record(mcap::records::op::CHUNK, &b)
}

fn lz4(data: &[u8]) -> Vec<u8> {
    let mut e = lz4_flex::frame::FrameEncoder::new(Vec::new());
    std::io::Write::write_all(&mut e, data).expect("lz4");
    e.finish().expect("lz4")
}

/// A size claim: small, exact, near the limits, or absurd.
fn claim() -> impl Strategy<Value = Option<u64>> {
    prop_oneof![
        3 => Just(None),
        1 => Just(Some(0)),
        1 => (0_u64..1 << 20).prop_map(Some),
        1 => Just(Some(64 << 20)),
        1 => Just(Some((64 << 20) + 1)),
        1 => Just(Some(u64::MAX)),
        1 => any::<u64>().prop_map(Some),
    ]
}

/// One record of a crafted file.
fn crafted_record() -> impl Strategy<Value = Vec<u8>> {
    let inner = proptest::collection::vec(
        (
            prop_oneof![Just(mcap::records::op::MESSAGE), Just(mcap::records::op::CHANNEL), any::<u8>()],
            proptest::collection::vec(any::<u8>(), 0..64),
            claim(),
        ),
        0..8,
    );
    let compression = prop_oneof![
        Just(b"zstd".to_vec()),
        Just(b"lz4".to_vec()),
        Just(Vec::new()),
        Just(b"bz2".to_vec()),
        proptest::collection::vec(any::<u8>(), 0..6),
    ];
    prop_oneof![
        // A chunk: real compressed records (or random bytes), its claims right or made up.
        4 => (compression, inner, claim(), any::<bool>(), any::<bool>(), proptest::collection::vec(any::<u8>(), 0..200))
            .prop_map(|(name, records, size, crc_right, random_data, junk)| {
                let mut plain = Vec::new();
                for (op, body, len) in records {
                    plain.push(op);
                    plain.extend_from_slice(&len.unwrap_or(body.len() as u64).to_le_bytes());
                    plain.extend_from_slice(&body);
                }
                let data = if random_data {
                    junk
                } else {
                    match name.as_slice() {
                        b"zstd" => zstd::bulk::compress(&plain, 1).expect("zstd"),
                        b"lz4" => lz4(&plain),
                        _ => plain.clone(),
                    }
                };
                let crc = if crc_right { crc32fast::hash(&plain) } else { 0x1234_5678 };
                chunk(&name, size.unwrap_or(plain.len() as u64), crc, &data)
            }),
        // A record of any opcode, its length right or a claim.
        2 => (any::<u8>(), proptest::collection::vec(any::<u8>(), 0..80), claim()).prop_map(|(op, body, len)| {
            let mut r = vec![op];
            r.extend_from_slice(&len.unwrap_or(body.len() as u64).to_le_bytes());
            r.extend_from_slice(&body);
            r
        }),
        // Counts and lengths inside bodies that claim a lot: a metadata map, message index
        // entries, statistics, a footer pointing anywhere.
        1 => (any::<u32>(), any::<u64>()).prop_map(|(n, x)| {
            let mut b = Vec::new();
            b.extend_from_slice(&4_u32.to_le_bytes());
            b.extend_from_slice(b"name");
            b.extend_from_slice(&n.to_le_bytes());
            b.extend_from_slice(&x.to_le_bytes());
            record(mcap::records::op::METADATA, &b)
        }),
        1 => (any::<u16>(), any::<u32>()).prop_map(|(c, n)| {
            let mut b = c.to_le_bytes().to_vec();
            b.extend_from_slice(&n.to_le_bytes());
            b.extend_from_slice(&[7; 16]);
            record(mcap::records::op::MESSAGE_INDEX, &b)
        }),
        1 => proptest::collection::vec(any::<u8>(), 20..=20).prop_map(|b| record(mcap::records::op::FOOTER, &b)),
        1 => proptest::collection::vec(any::<u8>(), 46..120).prop_map(|b| record(mcap::records::op::STATISTICS, &b)),
    ]
}

/// A crafted file: the real session's start (its manifest), then random records, then maybe a
/// data end with the right CRC, a footer and the closing magic.
fn crafted() -> impl Strategy<Value = Vec<u8>> {
    (0..CUT, proptest::collection::vec(crafted_record(), 0..12), any::<bool>()).prop_map(|(keep, records, close)| {
        let mut b = SESSION[..keep.max(8)].to_vec();
        for r in records {
            b.extend(r);
        }
        if close {
            let crc = crc32fast::hash(&b);
            b.extend(record(mcap::records::op::DATA_END, &crc.to_le_bytes()));
            let mut footer = Vec::new();
            footer.extend_from_slice(&(b.len() as u64).to_le_bytes());
            footer.extend_from_slice(&[0; 12]);
            b.extend(record(mcap::records::op::FOOTER, &footer));
            b.extend_from_slice(mcap::MAGIC);
        }
        b
    })
}

/// A mutation of the real session (whole, or cut after `CUT` bytes).
fn mutated() -> impl Strategy<Value = Vec<u8>> {
    let edit = prop_oneof![
        // A byte set.
        3 => (any::<usize>(), any::<u8>()).prop_map(|(at, v)| (0_u8, at, u64::from(v))),
        // A little-endian u64 written over: a length or size claimed.
        2 => (any::<usize>(), prop_oneof![Just(u64::MAX), Just(64 << 20), any::<u64>()]).prop_map(|(at, v)| (1, at, v)),
        // A range cut out.
        1 => (any::<usize>(), 0_u64..5000).prop_map(|(at, n)| (2, at, n)),
        // A range repeated.
        1 => (any::<usize>(), 0_u64..5000).prop_map(|(at, n)| (3, at, n)),
    ];
    (any::<bool>(), proptest::collection::vec(edit, 1..6), any::<usize>(), any::<bool>()).prop_map(
        |(whole, edits, cut, truncate)| {
            let mut b = if whole { SESSION.to_vec() } else { SESSION[..CUT].to_vec() };
            for (kind, at, v) in edits {
                let at = at % b.len().max(1);
                match kind {
                    0 => b[at] = v as u8,
                    1 => {
                        let end = (at + 8).min(b.len());
                        let bytes = v.to_le_bytes();
                        b[at..end].copy_from_slice(&bytes[..end - at]);
                    }
                    2 => {
                        let end = (at + v as usize).min(b.len());
                        b.drain(at..end);
                    }
                    _ => {
                        let end = (at + v as usize).min(b.len());
                        let copy = b[at..end].to_vec();
                        b.splice(at..at, copy);
                    }
                }
            }
            if truncate && !b.is_empty() {
                b.truncate(cut % b.len());
            }
            b
        },
    )
}

/// What the run measured.
#[derive(Default)]
struct Measured {
    cases: usize,
    bytes: usize,
    read: usize,
    worst_peak_per_byte: f64,
    worst_total_per_byte: f64,
    slowest: Duration,
    slowest_len: usize,
    worst_ns_per_byte: f64,
}

/// Reads `input` under the counters; a failed bound is the case's failure.
fn check(input: &[u8], m: &mut Measured) -> Result<(), TestCaseError> {
    let base = LIVE.load(Ordering::Relaxed);
    PEAK.store(base, Ordering::Relaxed);
    let total_before = TOTAL.load(Ordering::Relaxed);
    let started = Instant::now();
    let result = tonus_app::disk::recording::read(input);
    let took = started.elapsed();
    let read_ok = result.is_ok();
    // The result's own memory counts too (it is what the reading built).
    let peak = PEAK.load(Ordering::Relaxed) - base;
    let total = TOTAL.load(Ordering::Relaxed) - total_before;
    drop(result);
    let n = input.len().max(1);
    prop_assert!(peak <= peak_allowed(n), "{n} bytes held {peak} bytes at once");
    prop_assert!(total <= total_allowed(n), "{n} bytes allocated {total} bytes in all");
    m.cases += 1;
    m.bytes += input.len();
    m.read += usize::from(read_ok);
    m.worst_peak_per_byte = m.worst_peak_per_byte.max(peak as f64 / n as f64);
    m.worst_total_per_byte = m.worst_total_per_byte.max(total as f64 / n as f64);
    m.worst_ns_per_byte = m.worst_ns_per_byte.max(took.as_nanos() as f64 / n as f64);
    if took > m.slowest {
        (m.slowest, m.slowest_len) = (took, input.len());
    }
    Ok(())
}

/// Inputs the fuzzing found, kept: each failed a bound once.
fn found() -> Vec<(&'static str, Vec<u8>)> {
    // The magic, then a header record of 24 bytes: profile "tonus", then a library name whose
    // length prefix claims 0x3506000b bytes. The `mcap` crate's string parser reserved the
    // claim before reading: 90 bytes held 889 MB.
    let mut header = Vec::new();
    header.extend_from_slice(&5_u32.to_le_bytes());
    header.extend_from_slice(b"tonus");
    header.extend_from_slice(&0x3506_000b_u32.to_le_bytes());
    header.extend_from_slice(&[0; 11]);
    let mut claimed_string = mcap::MAGIC.to_vec();
    claimed_string.extend(record(mcap::records::op::HEADER, &header));
    claimed_string.extend(chunk(b"zstd", 9, 0x1234_5678, &[0x28, 0xb5, 0x2f, 0xfd, 0x20, 0, 1, 0, 0]));
    vec![("a header whose string claims 889 MB", claimed_string)]
}

#[test]
fn hostile_session_files_read_or_are_refused_within_bounds_of_their_size() {
    let cases: u32 = std::env::var("TONUS_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(300);
    let report = std::env::var_os("TONUS_FUZZ_CASES").is_some();
    let started = Instant::now();
    let mut m = Measured::default();
    for (name, input) in found() {
        if let Err(e) = check(&input, &mut m) {
            panic!("{name}: {e}");
        }
    }
    for (name, strategy) in [("crafted records", crafted().boxed()), ("a real session mutated", mutated().boxed())] {
        let mut runner = TestRunner::new(Config { cases, failure_persistence: None, ..Config::default() });
        let measured = std::cell::RefCell::new(Measured::default());
        let run = runner.run(&strategy, |input| check(&input, &mut measured.borrow_mut()));
        let got = measured.into_inner();
        if report {
            println!(
                "{name}: {} cases, {} bytes ({} read, the rest refused); worst per input byte: {:.1} bytes held, \
                 {:.1} allocated, {:.0} ns; slowest case {:.1} ms ({} bytes)",
                got.cases,
                got.bytes,
                got.read,
                got.worst_peak_per_byte,
                got.worst_total_per_byte,
                got.worst_ns_per_byte,
                got.slowest.as_secs_f64() * 1e3,
                got.slowest_len
            );
        }
        if let Err(e) = run {
            panic!("{name}: {e}");
        }
        m.cases += got.cases;
        m.bytes += got.bytes;
    }
    if report {
        println!("in all: {} cases, {} bytes, {:.1} s", m.cases, m.bytes, started.elapsed().as_secs_f64());
    }
}
