//! A simulated CiA 402 drive in cyclic synchronous position mode.
//!
//! State machine (CiA 402 figure "state machine of the power drive system";
//! transition numbers as (T n)): not ready → switch on disabled (T 1) →
//! ready to switch on (T 2, shutdown) → switched on (T 3, switch on) → operation
//! enabled (T 4, enable operation); back with shutdown (T 6, 8), switch on (T 5),
//! disable voltage (T 7, 9, 10, 12); quick stop from operation enabled (T 11) →
//! quick stop active, which decelerates on the quick-stop ramp and then goes
//! to switch on disabled (T 12); a fault in any state → fault reaction active
//! (T 13) (decelerate on the quick-stop ramp) → fault (T 14); fault reset (rising
//! edge of controlword bit 7) → switch on disabled (T 15).
//!
//! Dynamics, each SYNC with period `dt`, while operation enabled: the drive's
//! own position loop (stiffness `ω²`, damping `2ζω`) accelerates toward the
//! set-point `p*` with velocity feed-forward `v*`:
//! `a = ω²(p* − p) + 2ζω(v* − v)`, clamped to `±a_max`; `v` clamped to
//! `±v_max`; semi-implicit Euler `v += a dt; p += v dt`. Effort =
//! `m a + b v + f_ext` (moving mass m, viscous friction b, external load
//! f_ext from the plant). Checks, before any motion of the cycle: a
//! set-point outside `[p_min, p_max]` → fault 0x8612 (position limit); a
//! velocity offset beyond `±v_max` → fault 0x8400 (velocity limit); a torque
//! offset beyond `±f_max` → fault 0x8300 (torque limit); `|p* − p| > e_max`
//! → fault 0x8611 (following error); `|effort| > f_max` → fault 0x2310
//! (over-current). The position never leaves `[p_min, p_max]`, whatever
//! the set-points: a step that would cross a limit stops the drive at it
//! (and, operation enabled, faults with 0x8612), in the quick-stop and
//! fault-reaction ramps too.
//!
//! Controlword bit 7 acts only in fault (its rising edge is the fault
//! reset); in every other state the command of bits 0–3 is obeyed, so
//! 0x80 from operation enabled is disable voltage at once
//! ([`cia402::command_from_controlword`]).
//!
//! CiA 402 "abort connection" ([`Drive::abort_connection`], object 0x6007)
//! and the application reset ([`Drive::power_on_reset`]) are the NMT
//! effects the CANopen node emulation applies.

use tandem_canopen::cia402::{
    self, SW_FOLLOWING_ERROR, SW_FOLLOWS_COMMAND, SW_REMOTE, SW_TARGET_REACHED, SW_VOLTAGE_ENABLED,
};
use tandem_canopen::{emcy_code, Emergency, JointRpdo, JointTpdo};
use tandem_hal::{DriveRequest, DriveState};

/// Parameters of one drive (the scenario file's `[plant.drive]`; every key
/// optional, defaults below).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveParams {
    /// Position-loop natural frequency ω, rad/s.
    pub omega: f64,
    /// Position-loop damping ratio ζ.
    pub zeta: f64,
    /// Velocity limit, m/s.
    pub max_velocity: f64,
    /// Acceleration limit, m/s².
    pub max_acceleration: f64,
    /// Quick-stop deceleration, m/s².
    pub quick_stop_deceleration: f64,
    /// Following-error limit e_max, m.
    pub following_error_limit: f64,
    /// Software position limits `[p_min, p_max]`, m.
    pub position_limits: [f64; 2],
    /// Moving mass m, kg.
    pub mass: f64,
    /// Viscous friction b, N·s/m.
    pub friction: f64,
    /// Effort limit f_max, N.
    pub max_effort: f64,
}

impl Default for DriveParams {
    fn default() -> Self {
        DriveParams {
            omega: 150.0,
            zeta: 1.0,
            max_velocity: 2.0,
            max_acceleration: 20.0,
            quick_stop_deceleration: 10.0,
            following_error_limit: 0.05,
            position_limits: [-3.0, 3.0],
            mass: 8.0,
            friction: 20.0,
            max_effort: 2000.0,
        }
    }
}

/// One simulated drive.
#[derive(Debug, Clone)]
pub struct Drive {
    /// Parameters.
    pub params: DriveParams,
    state: DriveState,
    position: f64,
    velocity: f64,
    acceleration: f64,
    effort: f64,
    target: f64,
    velocity_offset: f64,
    torque_offset: f64,
    controlword: u16,
    previous_controlword: u16,
    following_error: bool,
    pending_fault: Option<u16>,
    last_fault: u16,
}

impl Drive {
    /// A drive at `position`, at rest, in "not ready to switch on".
    pub fn new(params: DriveParams, position: f64) -> Self {
        Drive {
            params,
            state: DriveState::NotReadyToSwitchOn,
            position,
            velocity: 0.0,
            acceleration: 0.0,
            effort: 0.0,
            target: position,
            velocity_offset: 0.0,
            torque_offset: 0.0,
            controlword: 0,
            previous_controlword: 0,
            following_error: false,
            pending_fault: None,
            last_fault: 0,
        }
    }

    /// The current state.
    pub fn state(&self) -> DriveState {
        self.state
    }
    /// Actual position.
    pub fn position(&self) -> f64 {
        self.position
    }
    /// Actual velocity.
    pub fn velocity(&self) -> f64 {
        self.velocity
    }
    /// Actual acceleration of the last step.
    pub fn acceleration(&self) -> f64 {
        self.acceleration
    }
    /// The last fault code (0 = none since power-up or the last reset).
    pub fn last_fault(&self) -> u16 {
        self.last_fault
    }

    /// The latest controlword (object 0x6040).
    pub fn controlword(&self) -> u16 {
        self.controlword
    }
    /// The latest target position (object 0x607A).
    pub fn target(&self) -> f64 {
        self.target
    }
    /// The latest velocity offset (object 0x60B1).
    pub fn velocity_offset(&self) -> f64 {
        self.velocity_offset
    }
    /// The latest torque offset (object 0x60B2).
    pub fn torque_offset(&self) -> f64 {
        self.torque_offset
    }
    /// The latest effort (object 0x6077).
    pub fn effort(&self) -> f64 {
        self.effort
    }

    /// Take a new set-point (RPDO1); applied, and range-checked, at the next SYNC.
    pub fn on_rpdo(&mut self, pdo: &JointRpdo) {
        self.controlword = pdo.controlword;
        if pdo.target_position.is_finite()
            && pdo.velocity_offset.is_finite()
            && pdo.torque_offset.is_finite()
        {
            self.target = pdo.target_position;
            self.velocity_offset = pdo.velocity_offset;
            self.torque_offset = pdo.torque_offset;
        }
    }

    /// A controlword written on its own (SDO to 0x6040); acts at the next SYNC.
    pub fn set_controlword(&mut self, cw: u16) {
        self.controlword = cw;
    }
    /// A target position written on its own (SDO to 0x607A).
    pub fn set_target(&mut self, target: f64) {
        if target.is_finite() {
            self.target = target;
        }
    }
    /// A velocity offset written on its own (SDO to 0x60B1).
    pub fn set_velocity_offset(&mut self, v: f64) {
        if v.is_finite() {
            self.velocity_offset = v;
        }
    }
    /// A torque offset written on its own (SDO to 0x60B2).
    pub fn set_torque_offset(&mut self, t: f64) {
        if t.is_finite() {
            self.torque_offset = t;
        }
    }

    /// CiA 402 abort connection (object 0x6007), applied when the master's
    /// connection is lost (NMT stop or pre-operational, or the master's
    /// heartbeat lost) while operation is enabled: option 0 no action;
    /// 1 fault (EMCY `code`, returned); 2 disable voltage (switch on
    /// disabled at once, brake); 3 quick stop (the quick-stop ramp, then
    /// switch on disabled). Any other option acts as 1. Either way the
    /// set-point is the actual position from now on, and the drive needs
    /// the enable sequence again (options 1–3).
    pub fn abort_connection(&mut self, option: i16, code: u16) -> Option<Emergency> {
        if self.state != DriveState::OperationEnabled || option == 0 {
            return None;
        }
        self.target = self.position;
        self.velocity_offset = 0.0;
        self.torque_offset = 0.0;
        // The stored controlword is the master's; it stays, but it cannot
        // re-enable the drive without shutdown → switch on → enable.
        match option {
            2 => {
                self.state = DriveState::SwitchOnDisabled;
                self.velocity = 0.0;
                self.acceleration = 0.0;
                None
            }
            3 => {
                self.state = DriveState::QuickStopActive;
                None
            }
            _ => Some(self.enter_fault(code)),
        }
    }

    /// CiA 301 application reset (NMT reset node): the drive's power-on
    /// state — not ready to switch on (switch on disabled at the next
    /// SYNC), at rest where it stands, set-points and controlword cleared,
    /// no fault, parameters `params` (the dictionary's defaults).
    pub fn power_on_reset(&mut self, params: DriveParams) {
        *self = Drive::new(params, self.position);
    }

    /// Raise a fault (e.g. injected by a test, or from the plant).
    pub fn inject_fault(&mut self, code: u16) {
        self.pending_fault = Some(code);
    }

    fn enter_fault(&mut self, code: u16) -> Emergency {
        self.state = DriveState::FaultReactionActive;
        self.last_fault = code;
        Emergency {
            code,
            register: 0x01
                | if code == emcy_code::OVER_CURRENT {
                    0x02
                } else {
                    0
                },
            manufacturer: [0; 5],
        }
    }

    fn decelerate(&mut self, decel: f64, dt: f64) -> bool {
        let dv = decel * dt;
        if self.velocity.abs() <= dv {
            self.acceleration = -self.velocity / dt;
            self.velocity = 0.0;
        } else {
            self.acceleration = -decel * self.velocity.signum();
            self.velocity -= dv * self.velocity.signum();
        }
        self.position += self.velocity * dt;
        self.velocity == 0.0
    }

    /// Keep the position inside the software limits: a step that crossed
    /// one ends at it, at rest (true: it did).
    fn hold_limits(&mut self, dt: f64) -> bool {
        let [lo, hi] = self.params.position_limits;
        if self.position >= lo && self.position <= hi {
            return false;
        }
        self.position = self.position.clamp(lo, hi);
        self.acceleration = -self.velocity / dt;
        self.velocity = 0.0;
        true
    }

    /// One SYNC period: run the state machine on the latest controlword,
    /// integrate the dynamics with external load `external_force`, and
    /// return the TPDO and, on a new fault, the EMCY to send.
    pub fn on_sync(&mut self, dt: f64, external_force: f64) -> (JointTpdo, Option<Emergency>) {
        let mut emcy = None;
        // Bit 7's rising edge resets a fault; in any other state the command
        // of bits 0–3 holds, whatever bit 7 says.
        let request = if matches!(self.state, DriveState::Fault)
            && cia402::fault_reset_edge(self.controlword, self.previous_controlword)
        {
            DriveRequest::FaultReset
        } else {
            cia402::command_from_controlword(self.controlword)
        };
        self.previous_controlword = self.controlword;
        use DriveState as S;
        if let Some(code) = self.pending_fault.take() {
            if !matches!(self.state, S::Fault | S::FaultReactionActive) {
                emcy = Some(self.enter_fault(code));
            }
        }
        self.state = match (self.state, request) {
            (S::NotReadyToSwitchOn, _) => S::SwitchOnDisabled,
            (S::Fault, DriveRequest::FaultReset) => {
                self.last_fault = 0;
                emcy = Some(Emergency {
                    code: emcy_code::NO_ERROR,
                    register: 0,
                    manufacturer: [0; 5],
                });
                S::SwitchOnDisabled
            }
            (S::Fault | S::FaultReactionActive, _) => self.state,
            (_, DriveRequest::Disable) => S::SwitchOnDisabled,
            (S::SwitchOnDisabled, DriveRequest::Shutdown) => S::ReadyToSwitchOn,
            (S::SwitchOnDisabled, _) => S::SwitchOnDisabled,
            (S::ReadyToSwitchOn, DriveRequest::SwitchOn | DriveRequest::EnableOperation) => {
                S::SwitchedOn
            }
            (S::ReadyToSwitchOn, DriveRequest::QuickStop) => S::SwitchOnDisabled,
            (S::ReadyToSwitchOn, _) => S::ReadyToSwitchOn,
            (S::SwitchedOn, DriveRequest::EnableOperation) => {
                // Take over the actual position: no jump on enable.
                self.target = self.position;
                S::OperationEnabled
            }
            (S::SwitchedOn, DriveRequest::Shutdown) => S::ReadyToSwitchOn,
            (S::SwitchedOn, DriveRequest::QuickStop) => S::SwitchOnDisabled,
            (S::SwitchedOn, _) => S::SwitchedOn,
            (S::OperationEnabled, DriveRequest::QuickStop) => S::QuickStopActive,
            (S::OperationEnabled, DriveRequest::Shutdown) => S::ReadyToSwitchOn,
            (S::OperationEnabled, DriveRequest::SwitchOn) => S::SwitchedOn,
            (S::OperationEnabled, _) => S::OperationEnabled,
            (S::QuickStopActive, _) => S::QuickStopActive,
        };
        self.following_error = false;
        match self.state {
            S::OperationEnabled => {
                let p = &self.params;
                let [lo, hi] = p.position_limits;
                let err = self.target - self.position;
                if self.target < lo || self.target > hi {
                    emcy = Some(self.enter_fault(emcy_code::POSITION_LIMIT));
                } else if self.velocity_offset.abs() > p.max_velocity {
                    emcy = Some(self.enter_fault(emcy_code::VELOCITY_LIMIT));
                } else if self.torque_offset.abs() > p.max_effort {
                    emcy = Some(self.enter_fault(emcy_code::TORQUE_LIMIT));
                } else if err.abs() > p.following_error_limit {
                    self.following_error = true;
                    emcy = Some(self.enter_fault(emcy_code::FOLLOWING_ERROR));
                } else {
                    let a = p.omega * p.omega * err
                        + 2.0 * p.zeta * p.omega * (self.velocity_offset - self.velocity);
                    let a = a.clamp(-p.max_acceleration, p.max_acceleration);
                    self.velocity = (self.velocity + a * dt).clamp(-p.max_velocity, p.max_velocity);
                    self.acceleration = a;
                    self.position += self.velocity * dt;
                    if self.hold_limits(dt) {
                        emcy = Some(self.enter_fault(emcy_code::POSITION_LIMIT));
                    }
                }
            }
            S::QuickStopActive => {
                let stopped = self.decelerate(self.params.quick_stop_deceleration, dt);
                if stopped | self.hold_limits(dt) {
                    self.state = S::SwitchOnDisabled;
                }
            }
            S::FaultReactionActive => {
                let stopped = self.decelerate(self.params.quick_stop_deceleration, dt);
                if stopped | self.hold_limits(dt) {
                    self.state = S::Fault;
                }
            }
            _ => {
                // Brake engaged.
                self.velocity = 0.0;
                self.acceleration = 0.0;
            }
        }
        self.effort = self.params.mass * self.acceleration
            + self.params.friction * self.velocity
            + external_force;
        if self.effort.abs() > self.params.max_effort && self.state == S::OperationEnabled {
            emcy = Some(self.enter_fault(emcy_code::OVER_CURRENT));
        }
        (self.tpdo(), emcy)
    }

    /// The TPDO1 this drive sends for its current state: statusword
    /// (state, voltage enabled, remote, target reached, bit 12 "follows
    /// the command value" while operation enabled, following error),
    /// actual position, velocity and effort.
    pub fn tpdo(&self) -> JointTpdo {
        use DriveState as S;
        let mut sw = cia402::statusword_for_state(self.state) | SW_REMOTE;
        if !matches!(
            self.state,
            S::NotReadyToSwitchOn | S::SwitchOnDisabled | S::Fault
        ) {
            sw |= SW_VOLTAGE_ENABLED;
        }
        if (self.target - self.position).abs() < 1e-4 && self.velocity.abs() < 1e-3 {
            sw |= SW_TARGET_REACHED;
        }
        if self.following_error {
            sw |= SW_FOLLOWING_ERROR;
        }
        // Cyclic synchronous position mode: operation enabled follows the
        // command value (target position and offsets).
        if self.state == S::OperationEnabled {
            sw |= SW_FOLLOWS_COMMAND;
        }
        JointTpdo {
            statusword: sw,
            position: self.position,
            velocity: self.velocity,
            effort: self.effort.clamp(-83_000.0, 83_000.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem_canopen::cia402::controlword_for;

    fn step(d: &mut Drive, req: DriveRequest, target: f64) -> (JointTpdo, Option<Emergency>) {
        d.on_rpdo(&JointRpdo {
            controlword: controlword_for(req),
            target_position: target,
            velocity_offset: 0.0,
            torque_offset: 0.0,
        });
        d.on_sync(1e-3, 0.0)
    }

    fn enabled() -> Drive {
        let mut d = Drive::new(DriveParams::default(), 0.1);
        for r in [
            DriveRequest::Disable,
            DriveRequest::Shutdown,
            DriveRequest::SwitchOn,
            DriveRequest::EnableOperation,
        ] {
            step(&mut d, r, 0.1);
        }
        assert_eq!(d.state(), DriveState::OperationEnabled);
        d
    }

    #[test]
    fn enable_sequence_visits_every_state() {
        let mut d = Drive::new(DriveParams::default(), 0.0);
        let mut seen = vec![];
        for r in [
            DriveRequest::Disable,
            DriveRequest::Shutdown,
            DriveRequest::SwitchOn,
            DriveRequest::EnableOperation,
        ] {
            let (t, _) = step(&mut d, r, 0.0);
            seen.push(cia402::state_from_statusword(t.statusword).unwrap());
        }
        assert_eq!(
            seen,
            [
                DriveState::SwitchOnDisabled,
                DriveState::ReadyToSwitchOn,
                DriveState::SwitchedOn,
                DriveState::OperationEnabled
            ]
        );
        // Enable from switch-on-disabled directly is refused (needs shutdown first).
        let mut d = Drive::new(DriveParams::default(), 0.0);
        step(&mut d, DriveRequest::Disable, 0.0);
        step(&mut d, DriveRequest::EnableOperation, 0.0);
        assert_eq!(d.state(), DriveState::SwitchOnDisabled);
    }

    #[test]
    fn tracks_a_step_like_a_critically_damped_loop() {
        // ω = 150 rad/s, ζ = 1: a 1 mm step settles to < 1 µm within 100 ms and
        // never overshoots (critically damped, the limits are not reached).
        let mut d = enabled();
        let mut max = 0.0f64;
        for _ in 0..100 {
            step(&mut d, DriveRequest::EnableOperation, 0.101);
            max = max.max(d.position());
        }
        assert!((d.position() - 0.101).abs() < 1e-6, "{}", d.position());
        assert!(max <= 0.101 + 1e-9);
    }

    #[test]
    fn following_error_faults_with_emcy_and_decelerates() {
        let mut d = enabled();
        let (_, emcy) = step(&mut d, DriveRequest::EnableOperation, 0.2);
        assert_eq!(emcy.map(|e| e.code), Some(emcy_code::FOLLOWING_ERROR));
        assert_eq!(d.state(), DriveState::FaultReactionActive);
        let (t, _) = step(&mut d, DriveRequest::EnableOperation, 0.2);
        assert_eq!(
            cia402::state_from_statusword(t.statusword),
            Some(DriveState::Fault)
        );
        // Fault reset needs a rising edge of bit 7, then the drive is in switch on disabled.
        let (_, e) = step(&mut d, DriveRequest::FaultReset, 0.1);
        assert_eq!(e.map(|e| e.code), Some(emcy_code::NO_ERROR));
        assert_eq!(d.state(), DriveState::SwitchOnDisabled);
    }

    #[test]
    fn quick_stop_ramps_down_at_the_configured_rate() {
        let mut d = enabled();
        // Run at the velocity limit: a target accelerating at 10 m/s² to 2 m/s.
        let mut target = 0.1;
        let mut v = 0.0f64;
        for _ in 0..400 {
            v = (v + 0.01).min(2.0);
            target += v * 1e-3;
            step(&mut d, DriveRequest::EnableOperation, target);
        }
        assert_eq!(d.state(), DriveState::OperationEnabled);
        assert!((d.velocity() - 2.0).abs() < 1e-6, "{}", d.velocity());
        let mut n = 0;
        while d.state() != DriveState::SwitchOnDisabled {
            step(&mut d, DriveRequest::QuickStop, target);
            n += 1;
            assert!(n < 1000);
        }
        // 2 m/s at 10 m/s² → 200 cycles of 1 ms.
        assert_eq!(n, 200);
    }

    #[test]
    fn limits() {
        let mut d = enabled();
        let (_, e) = step(&mut d, DriveRequest::EnableOperation, 3.5);
        assert_eq!(e.map(|e| e.code), Some(emcy_code::POSITION_LIMIT));
        let mut d = enabled();
        let (_, e) = d.on_sync(1e-3, 5000.0);
        assert_eq!(e.map(|e| e.code), Some(emcy_code::OVER_CURRENT));
    }

    fn rpdo(d: &mut Drive, cw: u16, target: f64, v: f64, t: f64) -> (JointTpdo, Option<Emergency>) {
        d.on_rpdo(&JointRpdo {
            controlword: cw,
            target_position: target,
            velocity_offset: v,
            torque_offset: t,
        });
        d.on_sync(1e-3, 0.0)
    }

    #[test]
    fn an_offset_beyond_its_limit_faults_before_any_motion() {
        // The case: velocity offset 0x80000000 counts = −2147.483648 m/s.
        let mut d = enabled();
        let p0 = d.position();
        let (t, e) = rpdo(&mut d, 0x0F, p0, f64::from(i32::MIN) * 1e-6, 0.0);
        assert_eq!(e.map(|e| e.code), Some(emcy_code::VELOCITY_LIMIT));
        assert_eq!(t.position, p0);
        assert_eq!(d.state(), DriveState::FaultReactionActive);
        let mut d = enabled();
        let (t, e) = rpdo(&mut d, 0x0F, p0, 0.0, -3276.8);
        assert_eq!(e.map(|e| e.code), Some(emcy_code::TORQUE_LIMIT));
        assert_eq!(t.position, p0);
        // At the limit itself: accepted.
        let mut d = enabled();
        let (_, e) = rpdo(&mut d, 0x0F, p0, 0.0, 2000.0);
        assert_eq!(e, None);
        assert_eq!(d.state(), DriveState::OperationEnabled);
    }

    #[test]
    fn no_set_point_moves_the_drive_beyond_its_limits() {
        for (target, v) in [(0.2f64, 2.0), (0.2, -2.0), (-0.2, -2.0), (0.2, 0.0)] {
            let params = DriveParams {
                position_limits: [-0.2, 0.2],
                ..DriveParams::default()
            };
            let mut d = Drive::new(params, 0.0);
            for cw in [0x00, 0x06, 0x07, 0x0F] {
                rpdo(&mut d, cw, 0.0, 0.0, 0.0);
            }
            assert_eq!(d.state(), DriveState::OperationEnabled);
            // A target walking to the limit with the largest offset allowed,
            // then a quick stop and a fault reaction at full speed.
            let mut p = 0.0f64;
            for k in 0..3000 {
                p = (p + 0.002 * target.signum()).clamp(-0.2, 0.2);
                let cw = if k > 2500 { 0x02 } else { 0x0F };
                let _ = rpdo(&mut d, cw, if target == 0.2 { p } else { -p.abs() }, v, 0.0);
                assert!(d.position().abs() <= 0.2, "{} at {k}", d.position());
            }
        }
    }

    #[test]
    fn bit_12_is_set_while_following_the_command_in_csp() {
        let mut d = Drive::new(DriveParams::default(), 0.0);
        for cw in [0x00, 0x06, 0x07] {
            let (t, _) = rpdo(&mut d, cw, 0.0, 0.0, 0.0);
            assert_eq!(t.statusword & SW_FOLLOWS_COMMAND, 0, "{cw:#x}");
        }
        let (t, _) = rpdo(&mut d, 0x0F, 0.0, 0.0, 0.0);
        assert_ne!(t.statusword & SW_FOLLOWS_COMMAND, 0);
        assert_eq!(t.statusword & 0x106F, 0x1027);
        let (t, _) = rpdo(&mut d, 0x02, 0.0, 0.0, 0.0);
        assert_eq!(t.statusword & SW_FOLLOWS_COMMAND, 0);
    }

    #[test]
    fn controlword_0x80_disables_voltage_at_once() {
        let mut d = enabled();
        let (t, _) = rpdo(&mut d, 0x80, 0.1, 0.0, 0.0);
        assert_eq!(d.state(), DriveState::SwitchOnDisabled);
        assert_eq!(
            cia402::state_from_statusword(t.statusword),
            Some(DriveState::SwitchOnDisabled)
        );
        // 0x8F (bit 7 with enable operation) outside fault is enable operation.
        let mut d = enabled();
        rpdo(&mut d, 0x8F, 0.1, 0.0, 0.0);
        assert_eq!(d.state(), DriveState::OperationEnabled);
        // In fault, the rising edge of bit 7 resets, whatever bits 0–3 say.
        d.inject_fault(emcy_code::GENERIC);
        for _ in 0..3 {
            rpdo(&mut d, 0x0F, 0.1, 0.0, 0.0);
        }
        assert_eq!(d.state(), DriveState::Fault);
        rpdo(&mut d, 0x8F, 0.1, 0.0, 0.0);
        assert_eq!(d.state(), DriveState::SwitchOnDisabled);
    }

    #[test]
    fn abort_connection_options_and_no_resume_without_the_enable_sequence() {
        for (option, after) in [
            (0, DriveState::OperationEnabled),
            (1, DriveState::Fault),
            (2, DriveState::SwitchOnDisabled),
            (3, DriveState::SwitchOnDisabled),
        ] {
            let mut d = enabled();
            let e = d.abort_connection(option, emcy_code::COMMUNICATION);
            assert_eq!(
                e.map(|e| e.code),
                (option == 1).then_some(emcy_code::COMMUNICATION)
            );
            // The master comes back and sends "enable operation" again.
            for _ in 0..300 {
                rpdo(&mut d, 0x0F, 0.1, 0.0, 0.0);
            }
            assert_eq!(d.state(), after, "option {option}");
        }
        // Not enabled: nothing to abort.
        let mut d = Drive::new(DriveParams::default(), 0.0);
        assert_eq!(d.abort_connection(1, emcy_code::HEARTBEAT), None);
    }

    #[test]
    fn power_on_reset_clears_state_set_points_and_parameters() {
        let mut d = enabled();
        d.params.max_velocity = 0.5;
        rpdo(&mut d, 0x0F, 0.11, 0.3, 10.0);
        let p = d.position();
        d.power_on_reset(DriveParams::default());
        assert_eq!(d.state(), DriveState::NotReadyToSwitchOn);
        assert_eq!(
            (
                d.target(),
                d.velocity_offset(),
                d.torque_offset(),
                d.controlword()
            ),
            (p, 0.0, 0.0, 0)
        );
        assert_eq!(d.params, DriveParams::default());
        assert_eq!(d.position(), p);
        d.on_sync(1e-3, 0.0);
        assert_eq!(d.state(), DriveState::SwitchOnDisabled);
    }
}
