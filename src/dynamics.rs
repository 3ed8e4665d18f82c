//! Rigid-body dynamics of the planar arm (being written).
