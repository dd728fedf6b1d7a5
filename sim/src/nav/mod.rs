//! Navmesh and geodesics.
