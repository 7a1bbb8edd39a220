//! Pressure checks: every muscle within the supply range, and close to what its valve should
//! deliver.

use crate::device::DeviceFrame;
use crate::runtime::safety::{PressureFault, SafetySupervisor, Trip, TripKind};

impl SafetySupervisor {
    /// Pressures within the supply range, and close to the valve model's expectation. The
    /// model is a band: a first-order valve fed with the lowest and one fed with the highest
    /// command the device may have applied since the last frame. A first-order lag keeps its
    /// output between those two (it is monotone in its input), so a pressure outside the band
    /// by more than the tolerance is the valve's fault, not the link's timing.
    pub(super) fn check_pressures(
        &mut self,
        now_secs: f64,
        f: &DeviceFrame,
        commanded_pa: Option<&[f64; 6]>,
        dt_device: f64,
    ) -> Result<(), Trip> {
        let tolerance_pa = self.limits.pressure_tracking_tolerance_pa;
        let max_pressure_pa = self.max_pressure_pa;
        if let Some(muscle) =
            f.pressures_pa.iter().position(|&p| p < -tolerance_pa || p > max_pressure_pa + tolerance_pa)
        {
            let fault = PressureFault::OutsideSupplyRange { max_pressure_pa };
            let pressure_pa = f.pressures_pa[muscle];
            return Err(
                self.trip(Trip::new(now_secs, TripKind::PressureLimit { muscle, pressure_pa, tolerance_pa, fault }))
            );
        }
        let band = f.command_range_pa.or_else(|| commanded_pa.map(|c| [*c, *c]));
        match (self.expected_pa.as_mut(), band) {
            (Some([low, high]), Some([cmd_low, cmd_high])) => {
                let a = self.valve_gain.of(dt_device.max(0.0));
                let (mut worst, mut worst_off) = (0, 0.0);
                for i in 0..6 {
                    low[i] += (cmd_low[i] - low[i]) * a;
                    high[i] += (cmd_high[i] - high[i]) * a;
                    let p = f.pressures_pa[i];
                    let off = (low[i] - p).max(p - high[i]).max(0.0);
                    if off > worst_off {
                        (worst, worst_off) = (i, off);
                    }
                }
                if worst_off > tolerance_pa {
                    let kind = TripKind::PressureLimit {
                        muscle: worst,
                        pressure_pa: f.pressures_pa[worst],
                        tolerance_pa,
                        fault: PressureFault::OffValveModel { off_pa: worst_off },
                    };
                    return Err(self.trip(Trip::new(now_secs, kind)));
                }
            }
            _ => self.expected_pa = Some([f.pressures_pa; 2]),
        }
        Ok(())
    }
}
