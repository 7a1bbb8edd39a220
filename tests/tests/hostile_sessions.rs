//! `tonus report` against hostile and foreign session files (issue 23, kinds 4 and 6): chunks
//! that claim far more than their bytes (zstd bombs), a sparse file of gigabytes of nothing, a
//! device and a fifo, LZ4 chunks written by the Python `mcap` writer, and a compression Tonus
//! does not read. The crafted files are made with the tests' own Python (`zstandard`, `lz4`,
//! `mcap`: `tests/python-requirements.txt`), independently of Tonus's code.

use std::path::Path;
use std::process::{Command, Stdio};
use tonus_tests::{json, run_python, simulate_healthy, stderr, temp_dir, tonus, tonus_bin};

fn simulate(out: &Path, secs: &str) {
    let o = simulate_healthy(&[
        "--stage",
        "active-assistive",
        "--duration",
        secs,
        "--seed",
        "5",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

fn path(p: &Path) -> &str {
    p.to_str().expect("utf-8")
}

/// `tonus args…` with its address space limited to `kib` KiB (`ulimit -v`): what it allocates
/// beyond that fails, and Rust aborts the process.
fn tonus_limited(kib: u64, args: &[&str]) -> std::process::Output {
    Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {kib} && exec \"$0\" \"$@\""))
        .arg(tonus_bin())
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("run tonus under ulimit")
}

/// The CSV export of `session`, as text.
fn csv(session: &Path, out: &Path) -> String {
    let o = tonus(&["export", path(session), "--csv", path(out), "--overwrite"]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::read_to_string(out).expect("csv")
}

#[test]
#[expect(clippy::too_many_lines, reason = "a scenario reads top to bottom, step by step")]
fn lz4_chunks_of_the_python_mcap_writer_read_as_the_original_and_unknown_ones_are_an_error() {
    let dir = temp_dir("lz4-chunks");
    let ours = dir.join("ours.session");
    simulate(&ours, "2");
    // The official Python writer copies every record of our file into a file with LZ4 chunks
    // (its chunks of 1 MiB, its own indexes and statistics).
    let lz4 = dir.join("lz4.session");
    let script = r#"
import sys
from mcap.reader import make_reader
from mcap.writer import Writer, CompressionType
with open(sys.argv[1], 'rb') as f, open(sys.argv[2], 'wb') as out:
    r = make_reader(f)
    meta = list(r.iter_metadata())
    w = Writer(out, compression=CompressionType.LZ4)
    w.start(profile=r.get_header().profile, library="python mcap")
    for m in meta:
        if m.name != 'tonus.summary':
            w.add_metadata(m.name, m.metadata)
    schemas, channels, n = {}, {}, 0
    for schema, channel, message in r.iter_messages(log_time_order=False):
        if schema.id not in schemas:
            schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
        if channel.id not in channels:
            channels[channel.id] = w.register_channel(channel.topic, channel.message_encoding, schemas[schema.id], channel.metadata)
        w.add_message(channels[channel.id], message.log_time, message.data, message.publish_time, message.sequence)
        n += 1
    for m in meta:
        if m.name == 'tonus.summary':
            w.add_metadata(m.name, m.metadata)
    w.finish()
print(n)
"#;
    let copied: u64 = run_python(script, &[&ours, &lz4]).trim().parse().expect("a count");
    assert!(copied > 2000, "{copied} messages");
    let bytes = std::fs::read(&lz4).expect("the lz4 file");
    assert!(bytes.windows(3).any(|w| w == b"lz4"), "the chunks are LZ4");
    // Before: "0 samples, damaged", exit 0.
    let o = tonus(&["report", path(&lz4), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&o)["samples"], 2000, "{}", stderr(&o));
    assert_eq!(csv(&lz4, &dir.join("lz4.csv")), csv(&ours, &dir.join("ours.csv")), "every sample as recorded");

    // The same file with its chunks' compression renamed to one no reader knows: an error that
    // names it, never an empty session with exit 0.
    let unknown = dir.join("unknown.session");
    let rename = r"
import sys, struct
b = bytearray(open(sys.argv[1], 'rb').read())
at, n = 8, 0
while at + 9 <= len(b):
    op, length = b[at], struct.unpack_from('<Q', b, at + 1)[0]
    if op == 0x06:
        name_len = struct.unpack_from('<I', b, at + 9 + 28)[0]
        assert bytes(b[at + 9 + 32:at + 9 + 32 + name_len]) == b'lz4'
        b[at + 9 + 32:at + 9 + 32 + name_len] = b'xyz'
        n += 1
    if b[at:at + 8] == b'\x89MCAP0\r\n':
        break
    at += 9 + length
open(sys.argv[2], 'wb').write(b)
print(n)
";
    let renamed: u32 = run_python(rename, &[&lz4, &unknown]).trim().parse().expect("a count");
    assert!(renamed >= 1);
    let o = tonus(&["report", path(&unknown)]);
    assert!(!o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains(path(&unknown)) && e.contains("compressed with \"xyz\", which this Tonus does not read"), "{e}");
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn zstd_chunks_claiming_far_more_than_their_bytes_are_refused_unread() {
    // Issue 23: 0.5 MB of zstd chunks that each decompress to 64 MiB kept `report` busy for
    // 50 s. 200 such chunks (their CRCs right), put before the session's own.
    let dir = temp_dir("zstd-bombs");
    let ours = dir.join("ours.session");
    simulate(&ours, "1");
    let bombs = dir.join("bombs.session");
    let script = r"
import sys, struct, zlib, zstandard
b = open(sys.argv[1], 'rb').read()
zeros = bytes(64 << 20)
crc = zlib.crc32(zeros)
data = zstandard.ZstdCompressor(level=19).compress(zeros)
name = b'zstd'
body = struct.pack('<QQQII', 0, 0, len(zeros), crc, len(name)) + name + struct.pack('<Q', len(data)) + data
bomb = bytes([0x06]) + struct.pack('<Q', len(body)) + body
at = 8
while b[at] != 0x06:
    at += 9 + struct.unpack_from('<Q', b, at + 1)[0]
out = b[:at] + bomb * 200 + b[at:]
open(sys.argv[2], 'wb').write(out)
print(len(bomb) * 200)
";
    let added: u64 = run_python(script, &[&ours, &bombs]).trim().parse().expect("bytes");
    assert!(added < 1 << 20, "{added} bytes of bombs");
    let o = tonus(&["report", path(&bombs), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&o)["samples"], 1000, "every sample kept: {}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("200 chunk(s) not read") && e.contains("more than 256 times as many"), "{e}");
}

#[test]
fn a_sparse_file_of_gigabytes_of_nothing_is_refused_in_bounded_memory() {
    // Issue 23: a sparse 3 GB file of the MCAP magic and nothing else cost 3.2 GB of memory
    // (the file was read whole). With the address space limited to 1 GiB, that allocation
    // fails and aborts the process; the structure is checked first now, and reads 65 MiB.
    let dir = temp_dir("sparse");
    let sparse = dir.join("sparse.session");
    let f = std::fs::File::create(&sparse).expect("create");
    std::io::Write::write_all(&mut &f, b"\x89MCAP0\r\n").expect("magic");
    f.set_len(3 << 30).expect("3 GB of holes");
    drop(f);
    let o = tonus_limited(1 << 20, &["report", path(&sparse)]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "a clean refusal, not an abort: {e}");
    assert!(e.contains(path(&sparse)) && e.contains("3221225472 bytes") && e.contains("not read"), "{e}");
    assert!(!e.contains("memory allocation"), "{e}");
}

#[test]
fn a_device_or_a_fifo_is_refused_by_name_before_it_is_read() {
    // `/dev/zero` was read until memory ran out; a fifo blocked `report` forever.
    let o = tonus_limited(1 << 20, &["report", "/dev/zero"]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("/dev/zero") && e.contains("not a regular file"), "{e}");
    let dir = temp_dir("fifo");
    let fifo = dir.join("fifo.session");
    let made = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
    assert!(made.success());
    let mut child = Command::new(tonus_bin())
        .args(["report", path(&fifo)])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    // Only a guard against hanging the suite on the old code: a refusal is immediate.
    let until = std::time::Instant::now() + std::time::Duration::from_mins(1);
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break Some(s);
        }
        if std::time::Instant::now() > until {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let mut e = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().expect("stderr"), &mut e).expect("stderr");
    assert_eq!(status.and_then(|s| s.code()), Some(2), "the fifo blocked `report`: {e}");
    assert!(e.contains("not a regular file"), "{e}");
}
