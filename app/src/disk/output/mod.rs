//! Outputs that never collide and never half-exist.
//!
//! - [`check_paths`] refuses an output that is one of the command's inputs (`export S --csv S`)
//!   or that another output names too (`--csv X --c3d X`), however the two are spelled.
//! - [`check_output`] refuses an output that is a folder, a device, a fifo, a socket or a
//!   symbolic link (an output is only ever written to a regular file: `--overwrite` onto
//!   `/dev/full` must not replace the device), an existing file without `--overwrite`, and a
//!   file of a data folder (a session, a patient file, a plan, the index): those are Tonus's own
//!   record, written by it alone, and never an output.
//! - [`WholeFile`] writes a whole-file output (CSV, C3D, RON, HTML) beside its path, as
//!   `.NAME.RANDOM.partial` in the same folder — created exclusively (`O_EXCL`, so a link or a
//!   file planted at the name is never written through) under an unpredictable name — locked
//!   while it is written, and renames it over the path only when all of it is on disk: a reader
//!   sees the old file or the new one, never half of one, and a failed or interrupted write
//!   leaves nothing behind. A second writer of the same path finds the first one's partial file
//!   locked and is refused while the first runs.
//! - [`lock_session_file`] does the same for a session file, which grows in place (so a cut
//!   keeps what was recorded): the file itself is opened without following a link, must be a
//!   regular file, and is locked for as long as it is written.
//!
//! The locks are the OS's advisory file locks (`flock`), released when the file is closed, also
//! when the process dies.
//!
//! Every byte Tonus writes to a file goes through [`DiskFile`]. For tests of a full disk, the
//! environment variable `TONUS_FAULT_DISK_FULL_AFTER_BYTES=N` makes the process's writes fail
//! with the OS's own "No space left on device" once `N` bytes were written in all (as
//! `--fault` does for the simulator); unset, nothing changes.

mod check;
mod disk_file;
mod partial;
mod session;
mod whole;

pub use check::{check_output, check_paths, data_folder_of, exists, is_data_folder};
pub use disk_file::{DISK_FULL_AFTER_ENV, DiskFile};
pub use partial::as_created;
pub use session::{Place, discard_partial, lock_session_file, partial_beside, put_in_place};
pub use whole::{WholeFile, write_whole};

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::path::{Path, PathBuf};

    /// A new empty folder for test `name`.
    pub(super) fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tonus-output-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("dir");
        d
    }

    #[test]
    fn a_whole_file_appears_at_finish_and_a_dropped_one_leaves_nothing() {
        let d = dir("whole");
        let p = d.join("out.csv");
        std::fs::write(&p, b"old").expect("old");
        let mut w = WholeFile::create(&p, true).expect("create");
        w.writer().write_all(b"new, half").expect("write");
        assert_eq!(std::fs::read(&p).expect("read"), b"old", "the old file stays until finish");
        drop(w);
        assert_eq!(std::fs::read(&p).expect("read"), b"old", "a dropped write changes nothing");
        assert_eq!(std::fs::read_dir(&d).expect("ls").count(), 1, "and leaves no partial file");
        write_whole(&p, true, "new").expect("whole");
        assert_eq!(std::fs::read(&p).expect("read"), b"new");
        let e = write_whole(&p, false, "newer").expect_err("exists");
        assert!(e.to_string().contains("exists; pass --overwrite"), "{e}");
        assert_eq!(std::fs::read_dir(&d).expect("ls").count(), 1);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_second_writer_of_one_path_is_refused_while_the_first_runs() {
        let d = dir("two");
        let p = d.join("robot.ron");
        let first = WholeFile::create(&p, true).expect("first");
        let e = WholeFile::create(&p, true).expect_err("second");
        assert!(e.to_string().contains("is being written by another process"), "{e}");
        first.finish().expect("finish");
        WholeFile::create(&p, true).expect("free again").finish().expect("finish");
        let s = d.join("s.session");
        let held = lock_session_file(&s).expect("session");
        let e = lock_session_file(&s).expect_err("second session writer");
        assert!(e.to_string().contains("is being written by another process"), "{e}");
        drop(held);
        lock_session_file(&s).expect("free again");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn only_a_regular_file_or_nothing_is_an_output() {
        let d = dir("special");
        let file = d.join("f.csv");
        std::fs::write(&file, b"x").expect("file");
        let link = d.join("l.csv");
        std::os::unix::fs::symlink(&file, &link).expect("link");
        let dangling = d.join("dangling.csv");
        std::os::unix::fs::symlink(d.join("nowhere"), &dangling).expect("link");
        check_output("--csv", &d.join("new.csv"), false).expect("a new file");
        check_output("--csv", &file, true).expect("a regular file with --overwrite");
        let e = check_output("--csv", &file, false).expect_err("exists");
        assert!(e.to_string().contains("exists; pass --overwrite"), "{e}");
        for (p, kind) in [(&link, "a symbolic link"), (&dangling, "a symbolic link"), (&d, "a folder")] {
            let e = check_output("--csv", p, true).expect_err("refused");
            assert!(e.to_string().contains(&format!("is {kind}")), "{e}");
        }
        let e = check_output("--html", Path::new("/dev/null"), true).expect_err("a device");
        assert!(
            e.to_string()
                == "--html /dev/null is a device: Tonus writes an output only to a regular file, never over anything else (not even with --overwrite)",
            "{e}"
        );
        // The writers check again where they write: a link put at the path meanwhile is not
        // replaced, and a session file is not opened through one.
        let e = WholeFile::create(&link, true).expect_err("a link");
        assert!(e.to_string().contains("is a symbolic link"), "{e}");
        let e = lock_session_file(&link).expect_err("a link");
        assert!(e.to_string().contains("is a symbolic link"), "{e}");
        assert_eq!(std::fs::read(&file).expect("read"), b"x");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn partial_files_have_unpredictable_names_and_are_never_opened_through_a_link() {
        let d = dir("partials");
        let victim = d.join("victim");
        std::fs::write(&victim, b"keep").expect("victim");
        std::os::unix::fs::symlink(&victim, d.join(".out.csv.partial")).expect("plant");
        let out = d.join("out.csv");
        let mut a = WholeFile::create(&out, false).expect("create");
        let mut b_out = WholeFile::create(&d.join("b.csv"), false).expect("another output");
        assert_ne!(a.partial, d.join(".out.csv.partial"));
        let name = a.partial.file_name().expect("name").to_string_lossy().into_owned();
        assert!(
            name.starts_with(".out.csv.") && name.ends_with(".partial") && name.len() == ".out.csv.".len() + 12 + 8
        );
        a.writer().write_all(b"new").expect("write");
        b_out.writer().write_all(b"b").expect("write");
        a.finish().expect("finish");
        b_out.finish().expect("finish");
        assert_eq!(std::fs::read(&out).expect("out"), b"new");
        assert_eq!(std::fs::read(&victim).expect("victim"), b"keep");
        let p = partial_beside(&d.join("s.session"), Place::Output).expect("partial");
        assert!(p.file_name().expect("n").to_string_lossy().starts_with(".s.session."));
        let held = lock_session_file(&p).expect("record into it");
        let e = WholeFile::create(&d.join("s.session"), true).expect_err("being written");
        assert!(e.to_string().contains("is being written by another process"), "{e}");
        drop(held);
        put_in_place(&p, &d.join("s.session")).expect("in place");
        assert!(d.join("s.session").is_file() && !p.exists());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_folder_swapped_for_a_link_after_the_check_changes_nothing() {
        // The second adversarial pass: a link `r` flipped between a folder of the user's and a
        // data folder's `sessions/` while an output was written won the race within 20 runs.
        // The output's folder is opened once; the swap comes after that here, deterministically.
        let d = dir("swap");
        let real = d.join("real");
        let data = d.join("data");
        std::fs::create_dir_all(&real).expect("real");
        std::fs::create_dir_all(data.join("sessions")).expect("sessions");
        std::fs::create_dir_all(data.join("patients")).expect("patients");
        let registered = data.join("sessions/s.session");
        std::fs::write(&registered, b"registered").expect("session");
        let r = d.join("r");
        std::os::unix::fs::symlink(&real, &r).expect("link");
        let out = r.join("s.session");
        let mut w = WholeFile::create(&out, true).expect("create");
        w.writer().write_all(b"an export").expect("write");
        std::fs::remove_file(&r).expect("unlink");
        std::os::unix::fs::symlink(data.join("sessions"), &r).expect("swap");
        w.finish().expect("finish");
        assert_eq!(std::fs::read(&registered).expect("session"), b"registered", "the data folder is untouched");
        assert_eq!(std::fs::read(real.join("s.session")).expect("export"), b"an export");
        // A session file opened through the link while it points into the data folder: the
        // recording there is never written over.
        let e = lock_session_file(&out).expect_err("in the data folder");
        assert!(e.to_string().contains("holds a recording of the data folder"), "{e}");
        assert_eq!(std::fs::read(&registered).expect("session"), b"registered");
        let _ = std::fs::remove_dir_all(&d);
    }
}
