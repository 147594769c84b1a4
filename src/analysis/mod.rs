//! Measurements of a deposit or a flowing surface (DESIGN.md layout: `analysis/`): the
//! slope-angle fit of supplement G.1 and runout.

pub mod slope;
