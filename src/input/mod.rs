//! Input devices: everything the operator does arrives as an `InputSnapshot` (a virtual PS4 pad plus
//! one-shot actions). Keyboard, gilrs gamepads, ROS `/joy` and headless scripts all implement
//! `InputDevice`; the control loop polls each device once per tick and merges them.

pub mod gamepad;
pub mod joy;
pub mod keyboard;

use crate::teleop::InputSnapshot;

/// Connection state of a device, for the console's device list.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceState {
    Connected,
    /// Present but nothing heard recently (the console shows it dim).
    Idle,
    /// The device was lost (unplugged pad, dead publisher, closed script); it contributes nothing.
    Lost,
    /// Never seen (e.g. no gamepad on this machine).
    Absent,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceStatus {
    pub name: String,
    pub state: DeviceState,
    /// Free text for the console, e.g. "DualShock 4 (hidraw)", "release events", "auto-repeat hold".
    pub detail: String,
}

pub trait InputDevice: Send {
    /// This tick's snapshot. Never blocks. `now` is the loop's clock (s).
    fn snapshot(&mut self, now: f64) -> InputSnapshot;
    fn status(&self) -> DeviceStatus;
}
