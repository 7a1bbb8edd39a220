//! The index in an embedded `SQLite` database (compiled in: `rusqlite`'s bundled library).
//!
//! - WAL journal (readers never wait for a writer), `synchronous = NORMAL` (safe with WAL: a
//!   power cut loses at most the last commits, never the database's integrity), foreign keys
//!   on, a 30 s busy timeout so that two consoles writing at once wait for each other instead
//!   of failing.
//! - Every write is one `BEGIN IMMEDIATE` transaction: the writer takes the write lock before it
//!   reads, so two processes never interleave a read-modify-write.
//! - Versioned migrations: `PRAGMA user_version` is the number of [`MIGRATIONS`] applied; an
//!   index made by a newer Tonus (a larger version) is refused, not altered.
//! - The metrics and assessments of a session are kept as JSON text beside the columns that are
//!   queried (patient, start), so a new metric needs no migration.

mod index_file;
mod queries;

use super::{AffectedSide, Patient, PlanEntry, SessionEntry};
use anyhow::{Context, Result, bail};
use rusqlite::{Connection, OptionalExtension, TransactionBehavior, params};
use std::path::{Path, PathBuf};
use std::time::Duration;

pub use index_file::move_aside;
use index_file::{busy, real_folder};

/// The schema, one migration per version (version N = the first N applied).
pub const MIGRATIONS: &[&str] = &[
    // 1: patients, sessions, assessments.
    "CREATE TABLE patients (
        pseudonym TEXT PRIMARY KEY NOT NULL,
        affected_side TEXT CHECK (affected_side IN ('left', 'right')),
        notes TEXT NOT NULL DEFAULT '',
        created_unix_secs INTEGER NOT NULL DEFAULT 0
    );
    CREATE TABLE sessions (
        file TEXT PRIMARY KEY NOT NULL,
        content_hash TEXT NOT NULL,
        pseudonym TEXT NOT NULL REFERENCES patients (pseudonym),
        started_unix_secs INTEGER NOT NULL,
        duration_secs REAL NOT NULL,
        stages_json TEXT NOT NULL
    );
    CREATE INDEX sessions_by_patient ON sessions (pseudonym, started_unix_secs, file);
    CREATE INDEX sessions_by_hash ON sessions (content_hash);
    CREATE TABLE assessments (
        file TEXT NOT NULL REFERENCES sessions (file) ON DELETE CASCADE,
        t_secs REAL NOT NULL,
        posture_x_m REAL NOT NULL,
        posture_y_m REAL NOT NULL,
        assessment_json TEXT NOT NULL
    );
    CREATE INDEX assessments_by_file ON assessments (file, t_secs);",
    // 2: therapy plans, for every patient (no pseudonym) or for one.
    "CREATE TABLE plans (
        file TEXT PRIMARY KEY NOT NULL,
        name TEXT NOT NULL,
        pseudonym TEXT REFERENCES patients (pseudonym),
        blocks INTEGER NOT NULL,
        duration_secs REAL NOT NULL
    );
    CREATE INDEX plans_by_patient ON plans (pseudonym, file);",
    // 3: whether the index holds everything the files do. An index made by an older Tonus
    // did; a new one does not until it has been made from the files (see `DataFolder::open`).
    "CREATE TABLE meta (key TEXT PRIMARY KEY NOT NULL, value TEXT NOT NULL);
    INSERT INTO meta (key, value) VALUES ('complete', '1');",
];

/// The `SQLite` index.
pub struct SqliteRegistry {
    conn: Connection,
    path: PathBuf,
}

impl SqliteRegistry {
    /// Opens (creating, migrating) the index at `path`.
    ///
    /// # Errors
    /// A file that is not a (sound) database, one made by a newer Tonus, or one that cannot be
    /// opened; the message says how to rebuild it.
    pub fn open(path: &Path) -> Result<Self> {
        // Another process's checkpoint or recovery can answer "busy" at once, past the busy
        // timeout: the open is tried again for as long as the timeout would have waited.
        let until = std::time::Instant::now() + Duration::from_secs(30);
        loop {
            match Self::open_once(path) {
                Err(e) if busy(&e) && std::time::Instant::now() < until => {
                    std::thread::sleep(Duration::from_millis(20));
                }
                done => return done,
            }
        }
    }

    fn open_once(path: &Path) -> Result<Self> {
        let path = &real_folder(path);
        let rebuild =
            || format!("the registry index {} (`tonus registry rebuild` makes it anew from the files)", path.display());
        // A symbolic link planted at the index's name is refused, never written through.
        let flags = rusqlite::OpenFlags::SQLITE_OPEN_READ_WRITE
            | rusqlite::OpenFlags::SQLITE_OPEN_CREATE
            | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX
            | rusqlite::OpenFlags::SQLITE_OPEN_NOFOLLOW;
        let conn = Connection::open_with_flags(path, flags).with_context(rebuild)?;
        conn.busy_timeout(Duration::from_secs(30)).with_context(rebuild)?;
        // Set only when it is not WAL already (setting it takes a lock another process may hold).
        let mode: String = conn.query_row("PRAGMA journal_mode", [], |r| r.get(0)).with_context(rebuild)?;
        let mode = if mode.eq_ignore_ascii_case("wal") {
            mode
        } else {
            conn.query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0)).with_context(rebuild)?
        };
        if !mode.eq_ignore_ascii_case("wal") {
            bail!("{}: cannot use a WAL journal (got {mode})", rebuild());
        }
        conn.execute_batch("PRAGMA synchronous = NORMAL; PRAGMA foreign_keys = ON;").with_context(rebuild)?;
        let mut me = Self { conn, path: path.to_owned() };
        me.migrate().with_context(rebuild)?;
        Ok(me)
    }

    /// Opens the index at `path` for reading only, in a data folder that cannot be written
    /// (`immutable`: no journal or shared-memory file is made beside it).
    ///
    /// # Errors
    /// A file that is not a (sound) database, one made by a newer Tonus, or one that cannot be
    /// opened.
    pub fn open_read_only(path: &Path) -> Result<Self> {
        let path = &real_folder(path);
        let what = || format!("the registry index {} (read only)", path.display());
        let mut uri = String::from("file:");
        for c in path.to_string_lossy().chars() {
            match c {
                '%' => uri.push_str("%25"),
                '?' => uri.push_str("%3F"),
                '#' => uri.push_str("%23"),
                _ => uri.push(c),
            }
        }
        uri.push_str("?immutable=1");
        let flags = rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY
            | rusqlite::OpenFlags::SQLITE_OPEN_URI
            | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX
            | rusqlite::OpenFlags::SQLITE_OPEN_NOFOLLOW;
        // A path that is not UTF-8 cannot be written as a URI losslessly: opened plainly.
        let conn = if path.to_str().is_some() {
            Connection::open_with_flags(&uri, flags)
        } else {
            Connection::open_with_flags(path, flags - rusqlite::OpenFlags::SQLITE_OPEN_URI)
        }
        .with_context(what)?;
        let me = Self { conn, path: path.to_owned() };
        let version = me.version().with_context(what)?;
        let known = i64::try_from(MIGRATIONS.len()).unwrap_or(i64::MAX);
        if version != known {
            bail!("{}: schema version {version}, this Tonus reads {known} only when it can write the folder", what());
        }
        Ok(me)
    }

    /// A new index in memory (a read-only data folder without a usable index is read into
    /// one from its files).
    ///
    /// # Errors
    /// When `SQLite` cannot make one.
    pub fn in_memory() -> Result<Self> {
        let conn = Connection::open_in_memory().context("cannot make an index in memory")?;
        conn.execute_batch("PRAGMA foreign_keys = ON;")?;
        let mut me = Self { conn, path: PathBuf::from(":memory:") };
        me.migrate()?;
        Ok(me)
    }

    /// Migrates the schema. A new index (version 0) is marked incomplete: it holds nothing of
    /// the files until it has been made from them ([`Self::set_complete`]).
    fn migrate(&mut self) -> Result<()> {
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
        let version: i64 = tx.query_row("PRAGMA user_version", [], |r| r.get(0))?;
        let known = i64::try_from(MIGRATIONS.len()).unwrap_or(i64::MAX);
        if version > known {
            bail!("made by a newer Tonus (schema version {version}; this one knows up to {known})");
        }
        for (i, m) in MIGRATIONS.iter().enumerate().skip(usize::try_from(version).unwrap_or(0)) {
            tx.execute_batch(m).with_context(|| format!("migration {}", i + 1))?;
        }
        if version == 0 {
            tx.execute("UPDATE meta SET value = '0' WHERE key = 'complete'", [])?;
        }
        tx.pragma_update(None, "user_version", known)?;
        tx.commit()?;
        Ok(())
    }

    /// Whether the index has been made from the folder's files (an index just created has
    /// not: it must not be read as "no patients").
    ///
    /// # Errors
    /// When it cannot be read.
    pub fn complete(&self) -> Result<bool> {
        let v: Option<String> =
            self.conn.query_row("SELECT value FROM meta WHERE key = 'complete'", [], |r| r.get(0)).optional()?;
        Ok(v.as_deref() == Some("1"))
    }

    /// Marks the index as made from the folder's files.
    ///
    /// # Errors
    /// When it cannot be written.
    pub fn set_complete(&mut self) -> Result<()> {
        self.write(|tx| {
            tx.execute(
                "INSERT INTO meta (key, value) VALUES ('complete', '1') ON CONFLICT (key) DO UPDATE SET value = '1'",
                [],
            )?;
            Ok(())
        })
    }

    /// Every registered session's file and content hash, by file.
    ///
    /// # Errors
    /// When the index cannot be read.
    pub fn session_files(&self) -> Result<Vec<(String, String, String)>> {
        let mut st = self.conn.prepare_cached("SELECT file, content_hash, pseudonym FROM sessions ORDER BY file")?;
        let rows = st.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?;
        Ok(rows.collect::<rusqlite::Result<Vec<_>>>()?)
    }

    /// Every registered plan, by file.
    ///
    /// # Errors
    /// When the index cannot be read.
    pub fn all_plans(&self) -> Result<Vec<String>> {
        let mut st = self.conn.prepare_cached("SELECT file FROM plans ORDER BY file")?;
        let rows = st.query_map([], |r| r.get(0))?;
        Ok(rows.collect::<rusqlite::Result<Vec<_>>>()?)
    }

    /// The schema version of the open index.
    ///
    /// # Errors
    /// When it cannot be read.
    pub fn version(&self) -> Result<i64> {
        Ok(self.conn.query_row("PRAGMA user_version", [], |r| r.get(0))?)
    }

    /// `PRAGMA integrity_check`'s answer (`ok` when sound).
    ///
    /// # Errors
    /// When it cannot be run.
    pub fn integrity(&self) -> Result<String> {
        Ok(self.conn.query_row("PRAGMA integrity_check", [], |r| r.get(0))?)
    }

    fn put_session_in(tx: &rusqlite::Transaction<'_>, s: &SessionEntry) -> Result<()> {
        let known: Option<String> = tx
            .query_row("SELECT pseudonym FROM patients WHERE pseudonym = ?1", [&s.pseudonym], |r| r.get(0))
            .optional()?;
        if known.is_none() {
            bail!("the session {} is of the unknown patient \"{}\"", s.file, crate::text::printable(&s.pseudonym));
        }
        tx.execute("DELETE FROM sessions WHERE file = ?1", [&s.file])?;
        tx.execute(
            "INSERT INTO sessions (file, content_hash, pseudonym, started_unix_secs, duration_secs, stages_json)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
            params![
                s.file,
                s.content_hash,
                s.pseudonym,
                i64::try_from(s.started_unix_secs).unwrap_or(i64::MAX),
                s.duration_secs,
                serde_json::to_string(&s.stages)?,
            ],
        )?;
        for a in &s.assessments {
            tx.execute(
                "INSERT INTO assessments (file, t_secs, posture_x_m, posture_y_m, assessment_json) VALUES (?1, ?2, ?3, ?4, ?5)",
                params![s.file, a.t_secs, a.posture_m[0], a.posture_m[1], serde_json::to_string(a)?],
            )?;
        }
        Ok(())
    }

    fn put_plan_in(tx: &rusqlite::Transaction<'_>, p: &PlanEntry) -> Result<()> {
        tx.execute(
            "INSERT INTO plans (file, name, pseudonym, blocks, duration_secs) VALUES (?1, ?2, ?3, ?4, ?5)
             ON CONFLICT (file) DO UPDATE SET name = excluded.name, pseudonym = excluded.pseudonym,
                 blocks = excluded.blocks, duration_secs = excluded.duration_secs",
            params![p.file, p.name, p.pseudonym, i64::try_from(p.blocks).unwrap_or(i64::MAX), p.duration_secs],
        )?;
        Ok(())
    }

    fn put_patient_in(tx: &rusqlite::Transaction<'_>, p: &Patient) -> Result<()> {
        tx.execute(
            "INSERT INTO patients (pseudonym, affected_side, notes, created_unix_secs) VALUES (?1, ?2, ?3, ?4)
             ON CONFLICT (pseudonym) DO UPDATE SET affected_side = excluded.affected_side, notes = excluded.notes,
                 created_unix_secs = excluded.created_unix_secs",
            params![
                p.pseudonym,
                p.affected_side.map(AffectedSide::name),
                p.notes,
                i64::try_from(p.created_unix_secs).unwrap_or(i64::MAX)
            ],
        )?;
        Ok(())
    }

    fn write<T>(&mut self, f: impl FnOnce(&rusqlite::Transaction<'_>) -> Result<T>) -> Result<T> {
        let what = || format!("cannot write the registry index {}", self.path.display());
        let tx = self.conn.transaction_with_behavior(TransactionBehavior::Immediate).with_context(what)?;
        let out = f(&tx)?;
        tx.commit().with_context(what)?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::disk::registry::Registry;

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tonus-sqlite-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("dir");
        d
    }

    #[test]
    fn the_schema_is_migrated_once_and_a_newer_one_is_refused() {
        let d = temp("migrate");
        let path = d.join("registry.sqlite");
        let r = SqliteRegistry::open(&path).expect("new");
        assert_eq!(r.version().expect("version"), i64::try_from(MIGRATIONS.len()).expect("few"));
        drop(r);
        // Opened again: nothing re-applied (a second CREATE TABLE would fail).
        let r = SqliteRegistry::open(&path).expect("again");
        assert_eq!(r.integrity().expect("check"), "ok");
        r.conn.pragma_update(None, "user_version", 99).expect("set");
        drop(r);
        let e = SqliteRegistry::open(&path).err().expect("newer refused");
        assert!(format!("{e:#}").contains("newer Tonus (schema version 99"), "{e:#}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_file_that_is_not_a_database_is_refused_with_the_way_out() {
        let d = temp("garbage");
        let path = d.join("registry.sqlite");
        std::fs::write(&path, vec![0x5a_u8; 8192]).expect("garbage");
        let e = SqliteRegistry::open(&path).err().expect("refused");
        assert!(format!("{e:#}").contains("tonus registry rebuild"), "{e:#}");
        let aside = move_aside(&path).expect("aside");
        assert!(aside.exists() && !path.exists());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn sessions_of_a_patient_in_time_order_with_their_assessments() {
        let d = temp("order");
        let mut r = SqliteRegistry::open(&d.join("registry.sqlite")).expect("open");
        let p = Patient {
            pseudonym: "P-1".into(),
            affected_side: Some(AffectedSide::Right),
            notes: String::new(),
            created_unix_secs: 1,
        };
        r.put_patient(&p).expect("patient");
        let s = |file: &str, t: u64| SessionEntry {
            file: file.into(),
            content_hash: format!("h{file}"),
            pseudonym: "P-1".into(),
            started_unix_secs: t,
            duration_secs: 10.0,
            stages: Vec::new(),
            assessments: Vec::new(),
        };
        r.put_session(&s("sessions/b", 200)).expect("b");
        let mut a = s("sessions/a", 300);
        a.assessments.push(super::super::index::AssessmentEntry {
            t_secs: 4.0,
            posture_m: [0.35, 0.175],
            mass_kg: [[1.5, 0.0], [0.0, 1.5]],
            damping_ns_per_m: [[20.0, 0.0], [0.0, 20.0]],
            stiffness_n_per_m: [[300.0, 0.0], [0.0, 200.0]],
            r_squared: 0.99,
        });
        r.put_session(&a).expect("a");
        // Registered again: replaced, not doubled.
        r.put_session(&a).expect("a again");
        let got = r.sessions_of("P-1").expect("sessions");
        assert_eq!(got, vec![s("sessions/b", 200), a.clone()]);
        assert_eq!(r.session_with_hash("hsessions/a").expect("hash").as_deref(), Some("sessions/a"));
        let e = r.put_session(&SessionEntry { pseudonym: "P-2".into(), ..s("sessions/c", 1) }).expect_err("unknown");
        assert!(format!("{e:#}").contains("unknown patient \"P-2\""), "{e:#}");
        assert_eq!(r.patients().expect("patients"), vec![p]);
        let _ = std::fs::remove_dir_all(&d);
    }
}
