//! What a force law needs of a pair of grain kinds, worked out once per world (YADE's "Ip2"
//! functors, between the geometry and the law): the reduced mass that scales the dashpot,
//! `m* = m_i m_j / (m_i + m_j)` (kept as its square root, kg^½), and for two spheres their
//! radii and Hertz's effective radius `R* = R_i R_j / (R_i + R_j)`.

use crate::dem::body::{BodyShape, GrainKind};

/// What a pair's force law needs of its two grain kinds, computed once per world:
/// `table[k_i * kinds + k_j]`.
#[derive(Debug, Clone, Copy)]
pub struct KindPair {
    /// Square root of the reduced mass m_i m_j / (m_i + m_j), kg^½.
    pub sqrt_m_eff: f64,
    /// Both kinds are spheres: their radii (m), for the one-point path.
    pub spheres: Option<(f64, f64)>,
    /// Hertz's effective radius R* of two such spheres, m.
    pub sphere_r_star: f64,
}

impl KindPair {
    /// Every ordered pair of `kinds`, row by row.
    pub fn table(kinds: &[GrainKind]) -> Vec<KindPair> {
        let mut out = Vec::with_capacity(kinds.len() * kinds.len());
        for ki in kinds {
            for kj in kinds {
                let spheres = match (&ki.shape, &kj.shape) {
                    (BodyShape::Sphere { radius_m: a }, BodyShape::Sphere { radius_m: b }) => {
                        Some((*a, *b))
                    }
                    _ => None,
                };
                out.push(KindPair {
                    sqrt_m_eff: (ki.mass_kg * kj.mass_kg / (ki.mass_kg + kj.mass_kg)).sqrt(),
                    spheres,
                    sphere_r_star: spheres.map_or(0.0, |(a, b)| a * b / (a + b)),
                });
            }
        }
        out
    }
}
