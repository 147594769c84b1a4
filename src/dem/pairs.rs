//! What the world remembers of its contacts between steps (YADE's "interactions"): each
//! candidate pair (i, j, image n) with its touching points, and each point's sub-shape
//! features, stored tangential force, last overlap and force. [`ContactHistory`] is the
//! saved form that a packing file carries.

use glam::DVec3;

use super::broad::PairKey;
use super::contact::Overlap;

/// One contact point's memory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointState {
    pub feature: (u16, u16),
    /// Stored tangential force on j, N.
    pub tangential_n: DVec3,
    /// The overlap as of the last force computation.
    pub overlap: Overlap,
    /// Force on j at the last computation, N.
    pub force_n: DVec3,
}

/// What a contact remembers between steps, in a form that can be saved: grain i, grain j
/// through image n, and per point its sub-shape features and stored tangential force on j (N).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactHistory {
    pub i: u32,
    pub j: u32,
    pub n: [i64; 3],
    pub points: Vec<((u16, u16), DVec3)>,
}

/// A candidate pair with the contact points it currently has.
#[derive(Debug, Clone, PartialEq)]
pub struct Pair {
    pub key: PairKey,
    pub points: Points,
}

/// The contact points of a pair, read as a slice: one inline (a sphere pair never has more,
/// nor do most others), or all on the heap. The sphere force loop reaches its one point
/// without the slice ([`Points::sole`]), which a `SmallVec` could not give it cheaply
/// (docs/perf.md, "DEM").
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Points {
    /// The only point, when `more` holds none.
    one: Option<PointState>,
    /// Every point, when there are several (then `one` is `None`). The box is a thin
    /// pointer, so a pair is 16 bytes shorter than with a bare `Vec`, and it keeps its buffer
    /// for the pairs that do have more.
    #[allow(clippy::box_collection)]
    more: Option<Box<Vec<PointState>>>,
}

impl Points {
    fn more_is_empty(&self) -> bool {
        self.more.as_ref().is_none_or(|m| m.is_empty())
    }

    pub fn push(&mut self, p: PointState) {
        if self.one.is_none() && self.more_is_empty() {
            self.one = Some(p);
        } else {
            let more = self.more.get_or_insert_with(Box::default);
            more.extend(self.one.take());
            more.push(p);
        }
    }

    pub fn pop(&mut self) -> Option<PointState> {
        self.more
            .as_mut()
            .and_then(|m| m.pop())
            .or_else(|| self.one.take())
    }

    /// Make these points `points` (the heap's buffer is kept for the next time).
    pub fn set(&mut self, points: &[PointState]) {
        if let Some(m) = &mut self.more {
            m.clear();
        }
        if let [p] = points {
            self.one = Some(*p);
        } else {
            self.one = None;
            if !points.is_empty() {
                self.more
                    .get_or_insert_with(Box::default)
                    .extend_from_slice(points);
            }
        }
    }

    /// The first point, made by `new` if there is none.
    #[inline(always)]
    pub fn sole(&mut self, new: impl FnOnce() -> PointState) -> &mut PointState {
        match &mut self.more {
            Some(m) if !m.is_empty() => &mut m[0],
            _ => self.one.get_or_insert_with(new),
        }
    }
}

impl std::ops::Deref for Points {
    type Target = [PointState];
    fn deref(&self) -> &[PointState] {
        match (&self.one, &self.more) {
            (Some(p), _) => std::slice::from_ref(p),
            (None, Some(m)) => m,
            (None, None) => &[],
        }
    }
}

impl std::ops::DerefMut for Points {
    fn deref_mut(&mut self) -> &mut [PointState] {
        match (&mut self.one, &mut self.more) {
            (Some(p), _) => std::slice::from_mut(p),
            (None, Some(m)) => m,
            (None, None) => &mut [],
        }
    }
}

impl<'a> IntoIterator for &'a Points {
    type Item = &'a PointState;
    type IntoIter = std::slice::Iter<'a, PointState>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl<'a> IntoIterator for &'a mut Points {
    type Item = &'a mut PointState;
    type IntoIter = std::slice::IterMut<'a, PointState>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter_mut()
    }
}

impl FromIterator<PointState> for Points {
    fn from_iter<I: IntoIterator<Item = PointState>>(iter: I) -> Self {
        let mut out = Points::default();
        for p in iter {
            out.push(p);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`Points`] hold one point inline or several on the heap, and read back what they
    /// were given either way.
    #[test]
    fn points_read_as_the_slice_they_were_given() {
        let point = |k: u16| PointState {
            feature: (k, 0),
            tangential_n: DVec3::splat(k as f64),
            overlap: Overlap {
                normal: DVec3::Z,
                depth_m: 1e-6,
                radius_m: 1e-3,
            },
            force_n: DVec3::ZERO,
        };
        let features = |p: &Points| p.iter().map(|q| q.feature.0).collect::<Vec<_>>();
        let mut p = Points::default();
        assert!(p.is_empty());
        p.sole(|| point(7)).tangential_n = DVec3::X;
        assert_eq!(features(&p), [7]);
        assert_eq!(p[0].tangential_n, DVec3::X);
        // An existing point is the sole one: `new` is not called.
        assert_eq!(p.sole(|| unreachable!()).feature.0, 7);
        p.push(point(8));
        p.push(point(9));
        assert_eq!(features(&p), [7, 8, 9]);
        assert_eq!(p.sole(|| unreachable!()).feature.0, 7);
        assert_eq!(p.pop().map(|q| q.feature.0), Some(9));
        p.set(&[point(1)]);
        assert_eq!(features(&p), [1]);
        p.set(&[point(2), point(3)]);
        assert_eq!(features(&p), [2, 3]);
        p.set(&[]);
        assert!(p.is_empty() && p.pop().is_none());
        let q: Points = [point(4), point(5)].into_iter().collect();
        assert_eq!(features(&q), [4, 5]);
        assert_eq!(q.len(), 2);
    }
}
