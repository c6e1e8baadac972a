//! Ports, the one place the simulator's sign convention is written.
//!
//! A component attaches to the network through ports. A [`Port`] names a node: a fluid lump
//! (across variables p, T, h) or a thermal node (across variable T). Through variables are
//! what components move between ports:
//!
//! - **mass flow** `ṁ` (kg/s) on a path is signed, positive from the path's first port to its
//!   second; it carries the enthalpy of the lump it leaves (upwind, well mixed);
//! - **heat flow** `Q` (W) is positive **into** the node it is added to;
//! - **work** `P` (W) is power delivered **to** the fluid (shaft power of a pump, negative for a
//!   motor). Boundary work of a moving wall is not a term of its own: it enters through `dV/dt`
//!   (PHYSICS.md 0.3).
//!
//! Every component adds its through variables with [`crate::network::system::Ctx`] methods, so
//! what leaves one node enters another exactly, and a node outside the system (a plenum, a
//! boundary temperature) books what crosses into it against the component that moved it.

/// A port: the node a component attaches to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Port {
    /// A fluid lump, by index.
    Fluid(usize),
    /// A thermal node, by index.
    Thermal(usize),
}
