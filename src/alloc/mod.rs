//! Allocators: given the configuration q and a desired end-effector increment w = Δy over one
//! sample, each returns the joint increment Δq to apply over that sample.
