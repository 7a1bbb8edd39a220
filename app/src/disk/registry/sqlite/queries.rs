//! The [`Registry`] questions and writes, as SQL over the index.

use super::SqliteRegistry;
use crate::disk::registry::{AffectedSide, Patient, PlanEntry, Registry, SessionEntry};
use anyhow::Result;
use rusqlite::OptionalExtension;

fn patient_of(r: &rusqlite::Row<'_>) -> rusqlite::Result<Patient> {
    let side: Option<String> = r.get(1)?;
    let created: i64 = r.get(3)?;
    Ok(Patient {
        pseudonym: r.get(0)?,
        affected_side: side.as_deref().and_then(AffectedSide::parse),
        notes: r.get(2)?,
        created_unix_secs: u64::try_from(created).unwrap_or(0),
    })
}

impl Registry for SqliteRegistry {
    fn damage(&self) -> Result<Option<String>> {
        let answer: String = self.conn.query_row("PRAGMA quick_check", [], |r| r.get(0))?;
        Ok((answer != "ok").then(|| format!("PRAGMA quick_check: {answer}")))
    }

    fn put_patient(&mut self, p: &Patient) -> Result<()> {
        self.write(|tx| Self::put_patient_in(tx, p))
    }

    fn patients(&self) -> Result<Vec<Patient>> {
        let mut st = self.conn.prepare_cached(
            "SELECT pseudonym, affected_side, notes, created_unix_secs FROM patients ORDER BY pseudonym",
        )?;
        let rows = st.query_map([], patient_of)?;
        Ok(rows.collect::<rusqlite::Result<Vec<_>>>()?)
    }

    fn patient(&self, pseudonym: &str) -> Result<Option<Patient>> {
        let mut st = self.conn.prepare_cached(
            "SELECT pseudonym, affected_side, notes, created_unix_secs FROM patients WHERE pseudonym = ?1",
        )?;
        Ok(st.query_row([pseudonym], patient_of).optional()?)
    }

    fn put_session(&mut self, s: &SessionEntry) -> Result<()> {
        self.write(|tx| Self::put_session_in(tx, s))
    }

    fn session_with_hash(&self, content_hash: &str) -> Result<Option<String>> {
        let mut st =
            self.conn.prepare_cached("SELECT file FROM sessions WHERE content_hash = ?1 ORDER BY file LIMIT 1")?;
        Ok(st.query_row([content_hash], |r| r.get(0)).optional()?)
    }

    fn sessions_of(&self, pseudonym: &str) -> Result<Vec<SessionEntry>> {
        // One read transaction: the sessions and their assessments as of one moment.
        let tx = self.conn.unchecked_transaction()?;
        let mut st = tx.prepare_cached(
            "SELECT file, content_hash, pseudonym, started_unix_secs, duration_secs, stages_json FROM sessions
             WHERE pseudonym = ?1 ORDER BY started_unix_secs, file",
        )?;
        let rows = st.query_map([pseudonym], |r| {
            let started: i64 = r.get(3)?;
            Ok((
                r.get::<_, String>(0)?,
                r.get::<_, String>(1)?,
                r.get::<_, String>(2)?,
                started,
                r.get::<_, f64>(4)?,
                r.get::<_, String>(5)?,
            ))
        })?;
        let mut out = Vec::new();
        for row in rows {
            let (file, content_hash, pseudonym, started, duration_secs, stages) = row?;
            // Metrics that cannot be read (an older Tonus kept NaN as null) leave that session
            // without metrics, not the patient's whole progress unreadable.
            let stages = serde_json::from_str(&stages).unwrap_or_else(|e| {
                crate::errln!(
                    "tonus: warning: the index's metrics of {file} cannot be read ({e}); shown without them (`tonus registry rebuild` reads them again)"
                );
                Vec::new()
            });
            out.push(SessionEntry {
                file,
                content_hash,
                pseudonym,
                started_unix_secs: u64::try_from(started).unwrap_or(0),
                duration_secs,
                stages,
                assessments: Vec::new(),
            });
        }
        drop(st);
        let mut st = tx.prepare_cached(
            "SELECT a.file, a.assessment_json FROM assessments a JOIN sessions s ON s.file = a.file
             WHERE s.pseudonym = ?1 ORDER BY a.file, a.t_secs",
        )?;
        let rows = st.query_map([pseudonym], |r| Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?)))?;
        for row in rows {
            let (file, json) = row?;
            if let Some(s) = out.iter_mut().find(|s| s.file == file) {
                match serde_json::from_str(&json) {
                    Ok(a) => s.assessments.push(a),
                    Err(e) => {
                        crate::errln!(
                            "tonus: warning: an assessment of {file} in the index cannot be read ({e}); left out"
                        );
                    }
                }
            }
        }
        Ok(out)
    }

    fn put_plan(&mut self, p: &PlanEntry) -> Result<()> {
        self.write(|tx| Self::put_plan_in(tx, p))
    }

    fn plans(&self, pseudonym: Option<&str>) -> Result<Vec<PlanEntry>> {
        let mut st = self.conn.prepare_cached(
            "SELECT file, name, pseudonym, blocks, duration_secs FROM plans
             WHERE pseudonym IS NULL OR pseudonym = ?1 ORDER BY pseudonym IS NOT NULL, file",
        )?;
        let rows = st.query_map([pseudonym], |r| {
            let blocks: i64 = r.get(3)?;
            Ok(PlanEntry {
                file: r.get(0)?,
                name: r.get(1)?,
                pseudonym: r.get(2)?,
                blocks: usize::try_from(blocks).unwrap_or(0),
                duration_secs: r.get(4)?,
            })
        })?;
        Ok(rows.collect::<rusqlite::Result<Vec<_>>>()?)
    }

    fn replace_all(&mut self, patients: &[Patient], sessions: &[SessionEntry], plans: &[PlanEntry]) -> Result<()> {
        self.write(|tx| {
            tx.execute_batch(
                "DELETE FROM plans; DELETE FROM assessments; DELETE FROM sessions; DELETE FROM patients;
                 INSERT INTO meta (key, value) VALUES ('complete', '1') ON CONFLICT (key) DO UPDATE SET value = '1';",
            )?;
            for p in patients {
                Self::put_patient_in(tx, p)?;
            }
            for s in sessions {
                Self::put_session_in(tx, s)?;
            }
            for p in plans {
                Self::put_plan_in(tx, p)?;
            }
            Ok(())
        })
    }
}
