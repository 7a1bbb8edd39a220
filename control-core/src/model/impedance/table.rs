//! Seed 002's Table I, the measured human limb impedance (`assets/impedance/seed002_table1.ron`),
//! looked up with bilinear interpolation in (distance, force); and its Table II, the natural
//! frequencies, checked against it.

use serde::Deserialize;

/// The shipped table (seed 002, Table I and II).
pub const SEED002_TABLE_RON: &str = include_str!("../../../../assets/impedance/seed002_table1.ron");

/// Heel on the ground (I) or off it (II).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
pub enum Condition {
    /// Heel on the ground.
    I,
    /// Heel off the ground.
    II,
}

impl Condition {
    /// `I` or `II`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::I => "I",
            Self::II => "II",
        }
    }

    /// From `I` or `II`.
    #[must_use]
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "I" => Some(Self::I),
            "II" => Some(Self::II),
            _ => None,
        }
    }
}

/// Mean and standard deviation per (force row, distance column).
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct Grid {
    /// Means, a row per force, a column per distance.
    pub mean: Vec<Vec<f64>>,
    /// Standard deviations, the same shape.
    pub sd: Vec<Vec<f64>>,
}

/// One subject in one condition.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct Entry {
    /// `A`, `B` or `C`.
    pub subject: String,
    /// Heel condition.
    pub condition: Condition,
    /// `K_e`, N/m.
    pub stiffness_n_per_m: Grid,
    /// `B_e`, N·s/m.
    pub viscosity_ns_per_m: Grid,
    /// `M_e`, kg.
    pub inertia_kg: Grid,
}

/// A row of Table II.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct NaturalFrequency {
    /// Subject.
    pub subject: String,
    /// Condition.
    pub condition: Condition,
    /// Mean, rad/s.
    pub mean: f64,
    /// Standard deviation, rad/s.
    pub sd: f64,
}

/// The whole table.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct HumanImpedanceTable {
    /// Distances of the columns, cm (increasing).
    pub distances_cm: Vec<f64>,
    /// Forces of the rows, N (increasing).
    pub forces_n: Vec<f64>,
    /// Subjects × conditions.
    pub entries: Vec<Entry>,
    /// Table II.
    pub natural_frequencies_rad_per_s: Vec<NaturalFrequency>,
}

/// The impedance a lookup gives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LimbImpedance {
    /// `M_e`, kg.
    pub mass_kg: f64,
    /// `B_e`, N·s/m.
    pub damping_ns_per_m: f64,
    /// `K_e`, N/m.
    pub stiffness_n_per_m: f64,
}

/// Why a lookup is refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TableError {
    /// The table file is malformed.
    #[error("the impedance table: {0}")]
    Malformed(String),
    /// No such subject.
    #[error("no subject {0:?} in the table (it has A, B and C)")]
    NoSubject(String),
    /// The subject was not measured in that condition.
    #[error("subject {subject} was not measured in condition {condition} (not in seed 002's Table I)")]
    NotMeasured {
        /// Subject.
        subject: String,
        /// Condition.
        condition: &'static str,
    },
    /// Outside the grid.
    #[error("{what} {value} is outside the table ({min}–{max}); the table is not extrapolated")]
    Outside {
        /// `distance (cm)` or `force (N)`.
        what: &'static str,
        /// The query.
        value: f64,
        /// Grid's first value.
        min: f64,
        /// Grid's last value.
        max: f64,
    },
}

/// Where `v` falls in `axis`: the cell's first index and the fraction across it.
fn locate(axis: &[f64], v: f64, what: &'static str) -> Result<(usize, f64), TableError> {
    let (min, max) = (axis[0], axis[axis.len() - 1]);
    if v.is_nan() || v < min || v > max {
        return Err(TableError::Outside { what, value: v, min, max });
    }
    let i = axis.windows(2).position(|w| v <= w[1]).unwrap_or(axis.len() - 2);
    Ok((i, (v - axis[i]) / (axis[i + 1] - axis[i])))
}

impl HumanImpedanceTable {
    /// The shipped table.
    ///
    /// # Errors
    /// When the shipped RON does not parse or check (a test keeps it from happening).
    pub fn seed002() -> Result<Self, TableError> {
        Self::from_ron(SEED002_TABLE_RON)
    }

    /// Parses and checks a table.
    ///
    /// # Errors
    /// Malformed RON, an axis that is not increasing (at least two values), or a grid of the
    /// wrong shape.
    pub fn from_ron(text: &str) -> Result<Self, TableError> {
        let t: Self = ron::from_str(text).map_err(|e| TableError::Malformed(e.to_string()))?;
        for (name, axis) in [("distances_cm", &t.distances_cm), ("forces_n", &t.forces_n)] {
            if axis.len() < 2 || axis.windows(2).any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater)) {
                return Err(TableError::Malformed(format!("{name} must increase, with at least two values")));
            }
        }
        for e in &t.entries {
            for (name, g) in
                [("stiffness", &e.stiffness_n_per_m), ("viscosity", &e.viscosity_ns_per_m), ("inertia", &e.inertia_kg)]
            {
                let shape_ok = |m: &Vec<Vec<f64>>| {
                    m.len() == t.forces_n.len()
                        && m.iter()
                            .all(|r| r.len() == t.distances_cm.len() && r.iter().all(|v| v.is_finite() && *v > 0.0))
                };
                if !shape_ok(&g.mean) || !shape_ok(&g.sd) {
                    return Err(TableError::Malformed(format!(
                        "subject {} condition {}: {name} needs {} rows of {} positive numbers",
                        e.subject,
                        e.condition.name(),
                        t.forces_n.len(),
                        t.distances_cm.len()
                    )));
                }
            }
        }
        Ok(t)
    }

    /// The entry of `subject` in `condition`.
    ///
    /// # Errors
    /// An unknown subject, or one not measured in that condition.
    pub fn entry(&self, subject: &str, condition: Condition) -> Result<&Entry, TableError> {
        if !self.entries.iter().any(|e| e.subject == subject) {
            return Err(TableError::NoSubject(subject.to_owned()));
        }
        self.entries
            .iter()
            .find(|e| e.subject == subject && e.condition == condition)
            .ok_or_else(|| TableError::NotMeasured { subject: subject.to_owned(), condition: condition.name() })
    }

    /// `M_e`, `B_e`, `K_e` of `subject` in `condition` at distance `distance_cm` and force
    /// `force_n`, interpolated bilinearly between the four grid points around it (exact on a
    /// grid point).
    ///
    /// # Errors
    /// See [`Self::entry`]; a query outside the grid.
    pub fn lookup(
        &self,
        subject: &str,
        condition: Condition,
        distance_cm: f64,
        force_n: f64,
    ) -> Result<LimbImpedance, TableError> {
        let e = self.entry(subject, condition)?;
        let (i, u) = locate(&self.distances_cm, distance_cm, "distance (cm)")?;
        let (j, w) = locate(&self.forces_n, force_n, "force (N)")?;
        let at = |g: &Grid| {
            let m = &g.mean;
            (1.0 - w) * ((1.0 - u) * m[j][i] + u * m[j][i + 1]) + w * ((1.0 - u) * m[j + 1][i] + u * m[j + 1][i + 1])
        };
        Ok(LimbImpedance {
            mass_kg: at(&e.inertia_kg),
            damping_ns_per_m: at(&e.viscosity_ns_per_m),
            stiffness_n_per_m: at(&e.stiffness_n_per_m),
        })
    }

    /// The natural frequency `√(K_e/M_e)` of every cell of an entry, rad/s: their mean and
    /// sample standard deviation (what Table II says it gives).
    #[must_use]
    pub fn natural_frequency(entry: &Entry) -> (f64, f64) {
        let w: Vec<f64> = entry
            .stiffness_n_per_m
            .mean
            .iter()
            .flatten()
            .zip(entry.inertia_kg.mean.iter().flatten())
            .map(|(k, m)| (k / m).sqrt())
            .collect();
        let n = w.len() as f64;
        let mean = w.iter().sum::<f64>() / n;
        let sd = (w.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        (mean, sd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// A bilinear value lies between the smallest and the largest of its cell's corners.
        #[test]
        fn interpolation_stays_within_its_cell(l in 80.0f64..=95.0, f in 0.0f64..=40.0, which in 0usize..5) {
            let t = table();
            let e = &t.entries[which];
            let got = t.lookup(&e.subject, e.condition, l, f).expect("inside").stiffness_n_per_m;
            let (i, _) = locate(&t.distances_cm, l, "d").expect("d");
            let (j, _) = locate(&t.forces_n, f, "f").expect("f");
            let m = &e.stiffness_n_per_m.mean;
            let corners = [m[j][i], m[j][i + 1], m[j + 1][i], m[j + 1][i + 1]];
            let lo = corners.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = corners.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            prop_assert!(got >= lo - 1e-9 && got <= hi + 1e-9, "{got} not in [{lo}, {hi}]");
        }
    }

    fn table() -> HumanImpedanceTable {
        HumanImpedanceTable::seed002().expect("the shipped table")
    }

    #[test]
    fn grid_points_are_the_seeds_numbers() {
        let t = table();
        // Subject A, condition I, 85 cm, 20 N: 1799.9 N/m, 87.07 N·s/m, 4.47 kg.
        let a = t.lookup("A", Condition::I, 85.0, 20.0).expect("A I");
        assert_eq!((a.stiffness_n_per_m, a.damping_ns_per_m, a.mass_kg), (1799.9, 87.07, 4.47));
        // Corners: B II 80 cm 0 N and 95 cm 40 N.
        let b = t.lookup("B", Condition::II, 80.0, 0.0).expect("B II");
        assert_eq!((b.stiffness_n_per_m, b.damping_ns_per_m, b.mass_kg), (13489.4, 177.48, 2.12));
        let b = t.lookup("B", Condition::II, 95.0, 40.0).expect("B II");
        assert_eq!((b.stiffness_n_per_m, b.damping_ns_per_m, b.mass_kg), (9464.4, 153.71, 1.38));
        let c = t.lookup("C", Condition::I, 90.0, 40.0).expect("C I");
        assert_eq!((c.stiffness_n_per_m, c.damping_ns_per_m, c.mass_kg), (3968.1, 149.65, 4.19));
    }

    #[test]
    fn interpolation_between_the_grid_points() {
        let t = table();
        // Along distance only: A I at 82.5 cm, 0 N: halfway between 1365.2 and 1524.6 = 1444.9.
        let k = t.lookup("A", Condition::I, 82.5, 0.0).expect("A").stiffness_n_per_m;
        assert!((k - 1444.9).abs() < 1e-9, "{k}");
        // Along force only: A I at 80 cm, 10 N: between 1365.2 and 1597.0 = 1481.1.
        let k = t.lookup("A", Condition::I, 80.0, 10.0).expect("A").stiffness_n_per_m;
        assert!((k - 1481.1).abs() < 1e-9, "{k}");
        // Both, a quarter and three quarters in: A I at 86.25 cm, 35 N, stiffness
        // u = 0.25 between 85 and 90, w = 0.75 between 20 and 40 N:
        // row 20 N: 1799.9 + 0.25 (1853.8 − 1799.9) = 1813.375
        // row 40 N: 1697.3 + 0.25 (1962.5 − 1697.3) = 1763.6
        // 0.25 · 1813.375 + 0.75 · 1763.6 = 1776.04375
        let k = t.lookup("A", Condition::I, 86.25, 35.0).expect("A").stiffness_n_per_m;
        assert!((k - 1_776.043_75).abs() < 1e-9, "{k}");
    }

    #[test]
    fn refusals_name_what_is_wrong() {
        let t = table();
        assert_eq!(
            t.lookup("C", Condition::II, 85.0, 20.0),
            Err(TableError::NotMeasured { subject: "C".into(), condition: "II" })
        );
        assert_eq!(t.lookup("D", Condition::I, 85.0, 20.0), Err(TableError::NoSubject("D".into())));
        assert!(matches!(
            t.lookup("A", Condition::I, 79.9, 20.0),
            Err(TableError::Outside { what: "distance (cm)", .. })
        ));
        assert!(matches!(t.lookup("A", Condition::I, 85.0, 40.5), Err(TableError::Outside { what: "force (N)", .. })));
        assert!(matches!(t.lookup("A", Condition::I, f64::NAN, 20.0), Err(TableError::Outside { .. })));
        let bad = SEED002_TABLE_RON.replacen("[1365.2, 1524.6, 1584.0, 2165.8]", "[1365.2, 1524.6, 1584.0]", 1);
        assert!(
            matches!(HumanImpedanceTable::from_ron(&bad), Err(TableError::Malformed(m)) if m.contains("stiffness"))
        );
    }

    /// Table II against Table I (the guide's impedance chapter): recomputed from Table I's means
    /// as the seed says (√(K/M) per cell, mean and sample s.d. over the twelve cells), only
    /// subject A in condition I agrees; every other row of Table II is 4–11% higher, with a
    /// larger spread, than Table I's means give.
    #[test]
    fn table_two_against_table_one() {
        let t = table();
        let mut found = Vec::new();
        for row in &t.natural_frequencies_rad_per_s {
            let Ok(e) = t.entry(&row.subject, row.condition) else {
                // C, condition II: Table II has a value for data Table I does not have.
                assert_eq!((row.subject.as_str(), row.condition), ("C", Condition::II));
                continue;
            };
            let (mean, sd) = HumanImpedanceTable::natural_frequency(e);
            found.push((row.subject.clone(), row.condition, mean, sd, row.mean, row.sd));
        }
        assert_eq!(found.len(), 5);
        for (s, c, mean, sd, seed_mean, seed_sd) in &found {
            if (s.as_str(), *c) == ("A", Condition::I) {
                // 20.60 ± 2.57 against the seed's 20.67 ± 2.60.
                assert!((mean - seed_mean).abs() < 0.1 && (sd - seed_sd).abs() < 0.05, "{mean} ± {sd}");
            } else {
                // B I 28.85 (seed 31.84), C I 27.25 (30.11), A II 63.30 (65.62), B II 74.63
                // (83.47): 4–11% below, with a smaller spread (4.03 against 5.15, …).
                let below = 1.0 - mean / seed_mean;
                assert!((0.03..0.12).contains(&below), "{s} {}: {mean} vs {seed_mean}", c.name());
                assert!(sd < seed_sd, "{s} {}: {sd} vs {seed_sd}", c.name());
            }
        }
    }
}
