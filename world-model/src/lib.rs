//! The world's models, free of any transport, each tested on its own: [`hull`] (planar dynamics
//! of both designs), [`wind`], [`current`], [`sensors`] (GPS and compass), [`battery`], [`shore`] (where the water ends), [`waves`] (a sea from its spectrum; not yet run by the world); [`class`]
//! holds the two designs' parameters. The `world` process runs them in its tick loop; the scenario
//! format names their parameters. Sources: `docs/world-models.md`.

pub mod battery;
pub mod class;
pub mod current;
pub mod hull;
pub mod sensors;
pub mod shore;
pub mod waves;
pub mod wind;
