//! The MPM's fast machinery (docs/DESIGN.md, "The MPM"; the measurements behind each trick in
//! docs/perf.md). The physics these files compute is the textbook step of
//! [`super::reference`] — the same P2G, grid update and G2P equations and the same
//! constitutive update, colliders and time step — which a test runs beside them
//! (`tests/integration/mpm_reference.rs`); what is here only makes it fast:
//!
//! | file | what | why |
//! |---|---|---|
//! | [`p2g`] | counting sort into 4×4×4 blocks, 8 colours, blocks run by the thread owning their particles, prefetch, AVX2 / AVX-512 scatter | parallel P2G with no atomics and a sum order independent of threads |
//! | [`g2p`] | four particles a stencil base side by side (AVX2), block keys for the next sort, prefetch of the next block's nodes | one pass over the grid rows, no second pass to key particles |
//! | `constitutive` | the constitutive update of eight (AVX2) or sixteen (AVX-512) particles side by side, f32 in its middle; Drucker–Prager by series without the eigen-solve | the update was the step's largest stage |
//! | `curves` | a card's elasticity curves as pieces the lanes select without branches: modulus, integral, inverse | fitted cards at the constants card's speed |
//! | `envelope` | F's envelope R_env(m) as a cubic Hermite table in ln(m + T) | F's yield value without an inner Newton of powers |
//! | [`eigen`] | cyclic Jacobi of four symmetric matrices at once, and on lanes of either precision | the eigen-solve of `F_Eᵀ F_E` for the materials the kernel does not take |
//! | [`lanes`] | f64 and f32 lanes (portable arrays and AVX2/AVX-512 registers), 3-vectors and 3×3 matrices of lanes, `ln`/`exp` | the arithmetic the kernels are written in |
//!
//! Which vector build runs is chosen at run time (`crate::math::mpm_simd`, capped by
//! `SANDHOM_SIMD=plain|avx2|avx512`); every build is tested against the plain one, and CI runs
//! the MPM's tests once more with `SANDHOM_SIMD=plain`.

pub(crate) mod constitutive;
pub(crate) mod curves;
pub mod eigen;
pub(crate) mod envelope;
pub mod g2p;
pub mod lanes;
pub mod p2g;
