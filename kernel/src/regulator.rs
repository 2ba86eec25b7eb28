//! PI regulation of the forest's predicted velocity with gross and fine
//! gain sets (seed 004 §3 and §5.3, Table 1; design §8).
//!
//! Symbols, per Cartesian axis: `v_ref` the velocity the forest predicts,
//! `v` the current velocity command (the previous tick's, after the safety
//! layer), `e = v_ref − v`, `a` the PI output, `u` the new velocity command:
//!
//! ```text
//! a_k = K_p e_k + I_k,     I_{k+1} = I_k + K_i e_k Δt,     u_k = v_k + a_k Δt
//! ```
//!
//! The PI output is the *rate* of the velocity command (an acceleration):
//! the regulator smooths the forest's prediction ("a smoother response …
//! avoid jerky movements caused by sudden changes in input force", seed 004
//! §3) instead of replacing it. Decision (seed 004 only says "a PI controller
//! regulates the predicted velocity"; design §8 records this reading): read as a velocity-output PI on a
//! velocity error against the kernel's own command, `u = K_p e + I` would be
//! a discrete loop with pole `−K_p` (= −41, unstable, a limit cycle at the
//! output limit); as a rate it is a first-order lag with time constant
//! `1/K_p` (24 ms gross, 0.4 s fine — Table 1's "far smaller values" for
//! fine motion are then the slower, gentler response), reaching `v_ref`
//! without offset, `K_i` removing a residual error under the safety layer's
//! limits. `K_p` is in 1/s, `K_i` in 1/s².
//!
//! Gains switch on the XY-plane distance to the target `d_xy` (vertical
//! separation ignored): fine below `switch_distance` (20 mm), gross above
//! `switch_distance + hysteresis`. Switching is bumpless: at the switch the
//! integral state is re-initialised, `I ← K_p,old e + I − K_p,new e`, so the
//! output at that tick equals what the old gains would have commanded (the
//! command's rate is continuous, not just the command). With
//! `K_i = 0` (the fine set) the transferred term would otherwise stay forever
//! as a velocity bias; it bleeds out instead with time constant
//! `bleed_time` (continuous, no jump) — a decision of this module, the seed
//! does not say.
//!
//! The output is limited to `±output_limit` per axis; the integrator does
//! not integrate further into the limit (conditional anti-windup).

use crate::config::{self, ConfigError};
use core::fmt;

/// Axes regulated (x, y, z).
pub const AXES: usize = 3;

/// One PI gain set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// Proportional gain `K_p` in 1/s (command rate per velocity error).
    pub kp: f64,
    /// Integral gain `K_i` in 1/s².
    pub ki: f64,
}

/// Seed 004 Table 1, gross motion: P 41.0, I 0.5.
pub const GROSS: Gains = Gains { kp: 41.0, ki: 0.5 };
/// Seed 004 Table 1, fine motion: P 2.5, I 0.0.
pub const FINE: Gains = Gains { kp: 2.5, ki: 0.0 };

/// Which gain set is active.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GainMode {
    /// Far from the target.
    Gross,
    /// Within the switch distance (XY) of the target.
    Fine,
}

/// Checked regulator configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegulatorConfig {
    gross: Gains,
    fine: Gains,
    switch_distance: f64,
    hysteresis: f64,
    bleed_time: f64,
    output_limit: f64,
}

impl RegulatorConfig {
    /// A configuration: gains, switch distance (m, XY), hysteresis band (m),
    /// bleed time constant of the held integral term when `K_i = 0` (s), and
    /// per-axis output limit (m/s).
    pub fn new(
        gross: Gains,
        fine: Gains,
        switch_distance: f64,
        hysteresis: f64,
        bleed_time: f64,
        output_limit: f64,
    ) -> Result<Self, ConfigError> {
        config::non_negative("regulator.gross.kp", gross.kp)?;
        config::non_negative("regulator.gross.ki", gross.ki)?;
        config::non_negative("regulator.fine.kp", fine.kp)?;
        config::non_negative("regulator.fine.ki", fine.ki)?;
        config::non_negative("regulator.switch_distance", switch_distance)?;
        config::non_negative("regulator.hysteresis", hysteresis)?;
        config::positive("regulator.bleed_time", bleed_time)?;
        config::positive("regulator.output_limit", output_limit)?;
        Ok(RegulatorConfig {
            gross,
            fine,
            switch_distance,
            hysteresis,
            bleed_time,
            output_limit,
        })
    }

    /// Seed 004 defaults: Table 1 gains, 20 mm XY switch distance, 1 mm
    /// hysteresis, 0.2 s bleed, 0.25 m/s limit.
    pub fn seed004() -> Self {
        RegulatorConfig {
            gross: GROSS,
            fine: FINE,
            switch_distance: 0.020,
            hysteresis: 0.001,
            bleed_time: 0.2,
            output_limit: 0.25,
        }
    }

    /// The gains of `mode`.
    pub fn gains(&self, mode: GainMode) -> Gains {
        match mode {
            GainMode::Gross => self.gross,
            GainMode::Fine => self.fine,
        }
    }
}

impl Default for RegulatorConfig {
    fn default() -> Self {
        Self::seed004()
    }
}

/// A regulator input was rejected (state unchanged).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum RegulatorError {
    /// A reference or measured velocity component is not finite.
    NonFiniteVelocity,
    /// The XY distance is NaN, infinite or negative.
    BadDistance,
    /// The time step is not finite and positive.
    BadTimeStep,
}

impl fmt::Display for RegulatorError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            RegulatorError::NonFiniteVelocity => "regulator velocity input not finite",
            RegulatorError::BadDistance => "regulator XY distance not finite and >= 0",
            RegulatorError::BadTimeStep => "regulator time step not finite and > 0",
        })
    }
}

/// The PI regulator state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Regulator {
    cfg: RegulatorConfig,
    mode: GainMode,
    integral: [f64; AXES],
    switches: u32,
}

impl Regulator {
    /// A regulator at rest, in gross mode.
    pub fn new(cfg: RegulatorConfig) -> Self {
        Regulator {
            cfg,
            mode: GainMode::Gross,
            integral: [0.0; AXES],
            switches: 0,
        }
    }

    /// Active gain set.
    pub fn mode(&self) -> GainMode {
        self.mode
    }
    /// The integral term `I` per axis (m/s).
    pub fn integral(&self) -> [f64; AXES] {
        self.integral
    }
    /// Gain switches so far.
    pub fn switches(&self) -> u32 {
        self.switches
    }
    /// Clear the state (gross mode, zero integral).
    pub fn reset(&mut self) {
        *self = Regulator::new(self.cfg);
    }

    /// One step: reference (predicted) velocity, current velocity command
    /// `measured` (the last command), XY distance to the target, time step.
    /// Returns the new velocity command `measured + Δt (K_p e + I)`.
    pub fn update(
        &mut self,
        reference: &[f64; AXES],
        measured: &[f64; AXES],
        xy_distance: f64,
        dt: f64,
    ) -> Result<[f64; AXES], RegulatorError> {
        if !reference
            .iter()
            .chain(measured.iter())
            .all(|v| v.is_finite())
        {
            return Err(RegulatorError::NonFiniteVelocity);
        }
        if !(xy_distance.is_finite() && xy_distance >= 0.0) {
            return Err(RegulatorError::BadDistance);
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(RegulatorError::BadTimeStep);
        }
        let mut e = [0.0; AXES];
        for (ei, (r, m)) in e.iter_mut().zip(reference.iter().zip(measured.iter())) {
            *ei = r - m;
        }
        let next = match self.mode {
            GainMode::Gross if xy_distance < self.cfg.switch_distance => GainMode::Fine,
            GainMode::Fine if xy_distance > self.cfg.switch_distance + self.cfg.hysteresis => {
                GainMode::Gross
            }
            m => m,
        };
        if next != self.mode {
            let (old, new) = (self.cfg.gains(self.mode), self.cfg.gains(next));
            for (i, ei) in self.integral.iter_mut().zip(e.iter()) {
                *i += (old.kp - new.kp) * ei;
            }
            self.mode = next;
            self.switches = self.switches.saturating_add(1);
        }
        let g = self.cfg.gains(self.mode);
        let lim = self.cfg.output_limit;
        let decay = libm::exp(-dt / self.cfg.bleed_time);
        let mut u = [0.0; AXES];
        for (((ui, i), ei), m) in u
            .iter_mut()
            .zip(self.integral.iter_mut())
            .zip(e.iter())
            .zip(measured.iter())
        {
            let raw = m + (g.kp * ei + *i) * dt;
            *ui = crate::num::clamp(raw, -lim, lim);
            if g.ki > 0.0 {
                let pushing_out = (raw >= lim && *ei > 0.0) || (raw <= -lim && *ei < 0.0);
                if !pushing_out {
                    *i += g.ki * ei * dt;
                }
            } else {
                *i *= decay;
            }
        }
        Ok(u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1e-3;

    fn unlimited() -> RegulatorConfig {
        RegulatorConfig::new(GROSS, FINE, 0.020, 0.001, 0.2, 1e9).unwrap()
    }

    #[test]
    fn defaults_are_table_1() {
        let c = RegulatorConfig::seed004();
        assert_eq!(c.gains(GainMode::Gross), Gains { kp: 41.0, ki: 0.5 });
        assert_eq!(c.gains(GainMode::Fine), Gains { kp: 2.5, ki: 0.0 });
    }

    #[test]
    fn pi_closed_form_in_gross_mode() {
        // Constant error e (command held at 0): u_k = Δt (Kp e + Ki e k Δt).
        let mut r = Regulator::new(unlimited());
        let e = 0.01;
        for k in 0..1000 {
            let u = r.update(&[e, -e, 0.0], &[0.0; 3], 1.0, DT).unwrap();
            let want = (41.0 * e + 0.5 * e * (k as f64) * DT) * DT;
            assert!((u[0] - want).abs() < 1e-15, "k={k} u={} want={want}", u[0]);
            assert!((u[1] + want).abs() < 1e-15);
            assert_eq!(u[2], 0.0);
        }
        // the rate adds to the current command
        let u = r
            .update(&[0.3, 0.0, 0.0], &[0.2, 0.0, 0.0], 1.0, DT)
            .unwrap();
        let i = r.integral()[0] - 0.5 * 0.1 * DT;
        assert!((u[0] - (0.2 + (41.0 * 0.1 + i) * DT)).abs() < 1e-15);
    }

    #[test]
    fn switches_to_fine_inside_20_mm_with_hysteresis() {
        let mut r = Regulator::new(unlimited());
        r.update(&[0.0; 3], &[0.0; 3], 0.0205, DT).unwrap();
        assert_eq!(r.mode(), GainMode::Gross);
        r.update(&[0.0; 3], &[0.0; 3], 0.0199, DT).unwrap();
        assert_eq!(r.mode(), GainMode::Fine);
        r.update(&[0.0; 3], &[0.0; 3], 0.0205, DT).unwrap(); // inside the band
        assert_eq!(r.mode(), GainMode::Fine);
        r.update(&[0.0; 3], &[0.0; 3], 0.0211, DT).unwrap();
        assert_eq!(r.mode(), GainMode::Gross);
        assert_eq!(r.switches(), 2);
    }

    /// The command's rate at the switching tick equals what the old gains
    /// would have commanded; the following ticks change it smoothly.
    #[test]
    fn switching_is_bumpless() {
        let mut r = Regulator::new(unlimited());
        let mut twin = r; // never switches
        let e = |k: usize| 0.02 * libm::sin(k as f64 * 0.01) + 0.01;
        let mut last = 0.0;
        let mut held = 0.0;
        for k in 0..3000 {
            let d = if k < 1500 { 0.05 } else { 0.01 };
            let a = r.update(&[e(k), 0.0, 0.0], &[0.0; 3], d, DT).unwrap()[0] / DT;
            let at = twin.update(&[e(k), 0.0, 0.0], &[0.0; 3], 0.05, DT).unwrap()[0] / DT;
            if k == 1500 {
                assert_eq!(r.mode(), GainMode::Fine);
                assert!((a - at).abs() < 1e-9, "bump at switch: {a} vs {at}");
            }
            if k > 0 {
                // no step larger than the proportional change of either set
                let de = (e(k) - e(k - 1)).abs();
                // plus the integrator's own step (gross) or its bleed (fine)
                let bleed = held * (1.0 - libm::exp(-DT / 0.2));
                assert!(
                    (a - last).abs() <= 41.0 * de + 0.5 * 0.05 * DT + bleed + 1e-9,
                    "k={k} jump {}",
                    a - last
                );
            }
            held = r.integral()[0].abs();
            last = a;
        }
        // A naive switch (integral kept) would have jumped by (41 - 2.5) e ≈ 0.5 m/s².
        assert!(38.5 * e(1500) > 0.4);
    }

    #[test]
    fn fine_mode_bleeds_transferred_term() {
        let mut r = Regulator::new(unlimited());
        for _ in 0..100 {
            r.update(&[0.01, 0.0, 0.0], &[0.0; 3], 1.0, DT).unwrap();
        }
        r.update(&[0.01, 0.0, 0.0], &[0.0; 3], 0.0, DT).unwrap();
        let i0 = r.integral()[0];
        assert!(i0 > 0.3);
        for _ in 0..1000 {
            r.update(&[0.0; 3], &[0.0; 3], 0.0, DT).unwrap();
        }
        // 1 s at τ = 0.2 s: e^-5
        assert!((r.integral()[0] - i0 * libm::exp(-5.0)).abs() < 1e-9 * i0.abs().max(1.0));
    }

    #[test]
    fn velocity_loop_steady_states() {
        // As in the kernel: the regulator's input is its own last command.
        let run = |d: f64, secs: f64| {
            let mut r = Regulator::new(unlimited());
            let mut v = [0.0; 3];
            let mut trace = [0.0; 200];
            for k in 0..(secs / DT) as usize {
                v = r.update(&[0.05, -0.02, 0.0], &v, d, DT).unwrap();
                if let Some(t) = trace.get_mut(k) {
                    *t = v[0];
                }
            }
            (v, trace)
        };
        // Gross from rest: no transferred term, a first-order lag with
        // τ = 1/K_p: 63 % of v_ref after ≈ 24 ms. The integral (slow pole
        // K_i/K_p ≈ 0.012 /s) adds an overshoot of ≈ K_i/K_p² ≈ 0.03 %.
        let (v, trace) = run(1.0, 5.0);
        assert!(
            (v[0] - 0.05).abs() < 2e-5 && (v[1] + 0.02).abs() < 1e-5,
            "{v:?}"
        );
        let k63 = trace
            .iter()
            .position(|&x| x >= 0.05 * (1.0 - (-1.0f64).exp()))
            .unwrap();
        assert!((22..=26).contains(&k63), "{k63}");
        assert!(trace.iter().all(|&x| x <= 0.05 * 1.02), "overshoot");
        // Fine (K_i = 0): no offset either (the transferred term of the first
        // tick's switch bleeds out), slower.
        let (v, _) = run(0.0, 8.0);
        assert!(
            (v[0] - 0.05).abs() < 1e-4 && (v[1] + 0.02).abs() < 1e-4,
            "{v:?}"
        );
    }

    #[test]
    fn limit_and_anti_windup() {
        let cfg = RegulatorConfig::new(GROSS, FINE, 0.02, 0.001, 0.2, 0.1).unwrap();
        let mut r = Regulator::new(cfg);
        let mut u = [0.0; 3];
        for _ in 0..1000 {
            u = r.update(&[1.0, 0.0, 0.0], &u, 1.0, DT).unwrap();
            assert!(u[0] <= 0.1);
        }
        assert_eq!(u[0], 0.1);
        // integrated only on the few ticks before the limit, then frozen
        assert!(r.integral()[0] < 0.5 * 1.0 * 0.01, "{}", r.integral()[0]);
    }

    #[test]
    fn bad_inputs_rejected_state_unchanged() {
        let mut r = Regulator::new(RegulatorConfig::seed004());
        r.update(&[0.01, 0.0, 0.0], &[0.0; 3], 1.0, DT).unwrap();
        let before = r;
        assert_eq!(
            r.update(&[f64::NAN, 0.0, 0.0], &[0.0; 3], 1.0, DT),
            Err(RegulatorError::NonFiniteVelocity)
        );
        assert_eq!(
            r.update(&[0.0; 3], &[0.0, f64::INFINITY, 0.0], 1.0, DT),
            Err(RegulatorError::NonFiniteVelocity)
        );
        assert_eq!(
            r.update(&[0.0; 3], &[0.0; 3], f64::NAN, DT),
            Err(RegulatorError::BadDistance)
        );
        assert_eq!(
            r.update(&[0.0; 3], &[0.0; 3], -1.0, DT),
            Err(RegulatorError::BadDistance)
        );
        assert_eq!(
            r.update(&[0.0; 3], &[0.0; 3], 1.0, 0.0),
            Err(RegulatorError::BadTimeStep)
        );
        assert_eq!(r, before);
        assert!(RegulatorConfig::new(GROSS, FINE, -1.0, 0.0, 0.2, 1.0).is_err());
        assert_eq!(
            RegulatorConfig::new(
                Gains {
                    kp: f64::NAN,
                    ki: 0.0
                },
                FINE,
                0.02,
                0.0,
                0.2,
                1.0
            )
            .unwrap_err()
            .field,
            "regulator.gross.kp"
        );
    }
}
