//! Offscreen rendering with wgpu (see issue 2).
