//! Measurements of a deposit or a flowing surface (docs/DESIGN.md layout: `analysis/`): the
//! slope-angle fit of supplement G.1 and runout.

pub mod slope;
