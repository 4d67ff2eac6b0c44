//! The physics stage: the observed contact force applied to the tool body, and one Rapier
//! step of the arm to `t + dt` (the motors tracking the inner loop's targets).

use super::observe::Observer;
use crate::arm::ArmSim;

/// One physics step of `arm`: this step's contact forces (from `observer`'s sample) queued
/// on the tool body, then Rapier steps.
pub(super) fn physics(observer: &Observer, arm: &mut ArmSim) {
    observer.apply_contact(arm);
    arm.step();
}
