//! Scenario files: parsing, validation, and errors that name the file, the line and the field.
//!
//! A scenario is one TOML file. Every section is optional in the file's grammar; each command
//! says which ones it needs (`sweep` needs `[sweep]`). Unknown keys are errors.
//!
//! - `schema`: the sections, their fields and defaults (`[area]`'s table is `area`'s);
//! - `loaded`: [`load`] and [`parse`], and what the commands ask of a [`Loaded`] scenario;
//! - `validate`: its checks, in named pieces, and its warnings;
//! - `locate`: [`ScenarioError`], which names the line of a dotted field path;
//! - [`expect`], [`operator`], [`site`]: `[[expect]]`, `[[operator]]` and GeoJSON site files;
//!   [`paths`]: a scenario's fields by dotted path; [`load_with`]: a scenario with fields set
//!   otherwise ([`Override`], `orchestrator run --set`, a campaign's points).

mod area;
pub mod expect;
mod loaded;
mod locate;
pub mod operator;
mod overrides;
pub mod paths;
mod read;
mod schema;
pub mod site;
mod validate;

pub use area::{AreaSection, Shape};
pub use loaded::{Loaded, load, parse};
pub use locate::ScenarioError;
pub use overrides::{Override, inline as inline_value, load_with};
pub use read::kind_of as file_kind;
pub use schema::*;

#[cfg(test)]
mod tests;
