//! The far side of the joint bus: the simulation's plant
//! ([`tandem_sim::plant`]) as CANopen nodes — one CiA 402 drive per joint
//! and the F/T sensor — each with NMT state, heartbeat and EMCY producers.
//!
//! - [`plant`]: the `tandem plant` loop that answers the kernel's SYNCs;
//! - [`ft_node`]: the F/T sensor's TPDO encoding;
//! - [`od`]: the object dictionaries behind each node's default SDO server.

pub mod ft_node;
pub mod od;
pub mod plant;

#[cfg(test)]
mod tests;
