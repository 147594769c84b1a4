//! Frames for rendering (docs/DESIGN.md layout: `export/`; supplement H): particle positions and
//! deformation gradients as NumPy `.npy` files.

pub mod npy;
