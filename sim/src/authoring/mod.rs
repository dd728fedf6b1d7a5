//! Making scenes rather than loading them: the Sweet Home 3D importer ([`sh3d`]), procedurally generated test
//! scenes ([`synth`]) and the GLB writer they share ([`export`]). Behind the `authoring` feature (on by default),
//! so the simulator's core path does not carry the XML and zip readers.

pub mod export;
pub mod sh3d;
pub mod synth;
