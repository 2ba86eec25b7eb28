//! Seed 002's interaction and planning layers on the host (design §11):
//!
//! - [`object`]: the planar object — outline, mass, COM, contact points with
//!   normals, friction — from a TOML file;
//! - [`planner`]: the A* contact-change planner over (object angle, right
//!   contact, left contact), every rule of seed 002 §IV, and replanning;
//! - [`constraints`]: each planned action as constraints of the kernel's
//!   minimum-jerk generator in an object-centred task space (seed 002 §V);
//! - [`interaction`]: intention from filtered, thresholded force cues over a
//!   graph of abstract object states, and execution synchronisation
//!   (seed 002 §III);
//! - [`turn`]: the layers together against a reactive partner model, a
//!   simulated joint turn (seed 002 Fig. 6–7).
//!
//! The crate allocates (it is host side); it depends on `tandem-kernel` only
//! for the trajectory types and the generator, run here with the task
//! space's 8 DoFs.

#![warn(missing_docs)]

pub mod constraints;
pub mod geometry;
pub mod interaction;
pub mod object;
pub mod path;
pub mod planner;
pub mod turn;

pub use object::{Contact, Object, ObjectError};
pub use planner::{
    Action, ContactPlan, Goal, Hand, PlanError, Planner, PlannerConfig, Replanner, Rule, State,
};
