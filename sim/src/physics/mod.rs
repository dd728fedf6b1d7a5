//! Static collision world (rapier).
