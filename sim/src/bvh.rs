//! Ray casting against the scene mesh with a bounding volume hierarchy (median split on the
//! longest axis, 4 triangles per leaf, Moller-Trumbore intersection). Used for goal
//! visibility (view points) and as an independent reference for the rasteriser in tests.

use crate::mesh::{Aabb, TriangleMesh};
use nalgebra::{Point3, Vector3};

#[derive(Clone, Copy, Debug)]
struct Node {
    bounds: Aabb,
    /// Leaf: first triangle index into `order` and count; inner: left child index and 0.
    start: u32,
    count: u32,
    right: u32,
}

/// A ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray direction.
    pub t: f32,
    pub triangle: u32,
}

/// A BVH over a mesh's triangles.
#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
    tris: Vec<[Point3<f32>; 3]>,
}

impl Bvh {
    #[must_use]
    pub fn build(mesh: &TriangleMesh) -> Self {
        let tris: Vec<[Point3<f32>; 3]> = (0..mesh.triangles.len()).map(|t| mesh.corners(t)).collect();
        let centroids: Vec<Point3<f32>> = tris.iter().map(|t| Point3::from((t[0].coords + t[1].coords + t[2].coords) / 3.0)).collect();
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let mut nodes = Vec::new();
        if !tris.is_empty() {
            Self::split(&tris, &centroids, &mut order, 0, tris.len(), &mut nodes);
        }
        Self { nodes, order, tris }
    }

    fn split(tris: &[[Point3<f32>; 3]], cent: &[Point3<f32>], order: &mut [u32], start: usize, end: usize, nodes: &mut Vec<Node>) -> u32 {
        let mut b = Aabb::empty();
        let mut cb = Aabb::empty();
        for &t in &order[start..end] {
            for p in &tris[t as usize] {
                b.grow(p);
            }
            cb.grow(&cent[t as usize]);
        }
        let me = nodes.len() as u32;
        nodes.push(Node { bounds: b, start: start as u32, count: (end - start) as u32, right: 0 });
        if end - start <= 4 {
            return me;
        }
        let size = cb.size();
        let axis = if size.x >= size.y && size.x >= size.z {
            0
        } else if size.y >= size.z {
            1
        } else {
            2
        };
        let mid = (start + end) / 2;
        order[start..end].select_nth_unstable_by(mid - start, |&a, &b| cent[a as usize][axis].total_cmp(&cent[b as usize][axis]).then(a.cmp(&b)));
        Self::split(tris, cent, order, start, mid, nodes);
        let right = Self::split(tris, cent, order, mid, end, nodes);
        nodes[me as usize].count = 0;
        nodes[me as usize].right = right;
        me
    }

    /// The nearest hit with `t` in `(t_min, t_max)` along `dir` (any length; `t` is in units of `dir`).
    #[must_use]
    pub fn cast(&self, origin: &Point3<f32>, dir: &Vector3<f32>, t_min: f32, t_max: f32) -> Option<Hit> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = Vector3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z);
        let mut best: Option<Hit> = None;
        let mut t_best = t_max;
        // A fixed stack: the tree is balanced (median splits), so its depth is about log2(n / 4).
        let mut stack = [0u32; 64];
        let mut top = 1usize;
        while top > 0 {
            top -= 1;
            let n = stack[top];
            let node = &self.nodes[n as usize];
            if !slab(&node.bounds, origin, &inv, t_min, t_best) {
                continue;
            }
            if node.count > 0 {
                for &t in &self.order[node.start as usize..(node.start + node.count) as usize] {
                    if let Some(d) = intersect(&self.tris[t as usize], origin, dir)
                        && d > t_min
                        && (d < t_best || (d == t_best && best.is_some_and(|b| t < b.triangle)))
                    {
                        t_best = d;
                        best = Some(Hit { t: d, triangle: t });
                    }
                }
            } else if top + 2 <= stack.len() {
                stack[top] = node.right;
                stack[top + 1] = n + 1;
                top += 2;
            }
        }
        best
    }
}

fn slab(b: &Aabb, o: &Point3<f32>, inv: &Vector3<f32>, t0: f32, t1: f32) -> bool {
    let mut lo = t0;
    let mut hi = t1;
    for a in 0..3 {
        let ta = (b.min[a] - o[a]) * inv[a];
        let tb = (b.max[a] - o[a]) * inv[a];
        let (n, f) = if ta < tb { (ta, tb) } else { (tb, ta) };
        // NaN (0 * inf) means the ray lies in the slab's plane: keep the interval.
        if n.is_finite() || n == f32::INFINITY {
            lo = lo.max(n);
        }
        if f.is_finite() || f == f32::NEG_INFINITY {
            hi = hi.min(f);
        }
        if lo > hi * 1.000_001 + 1e-6 {
            return false;
        }
    }
    true
}

/// Moller-Trumbore, both faces.
fn intersect(t: &[Point3<f32>; 3], o: &Point3<f32>, d: &Vector3<f32>) -> Option<f32> {
    let e1 = t[1] - t[0];
    let e2 = t[2] - t[0];
    let p = d.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-12 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - t[0];
    let u = s.dot(&p) * inv;
    if !(-1e-6..=1.0 + 1e-6).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let v = d.dot(&q) * inv;
    if v < -1e-6 || u + v > 1.0 + 1e-6 {
        return None;
    }
    Some(e2.dot(&q) * inv)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Material;

    #[test]
    fn ray_hits_box_face() {
        let mut m = TriangleMesh::default();
        let mat = m.add_material(Material::plain([1.0; 3]));
        for k in 0..20 {
            let x = k as f32 * 2.0;
            m.add_box(&Aabb::new(Point3::new(x, 0.0, 0.0), Point3::new(x + 1.0, 1.0, 1.0)), mat, k + 1, false);
        }
        let bvh = Bvh::build(&m);
        let h = bvh.cast(&Point3::new(10.5, 0.5, -3.0), &Vector3::new(0.0, 0.0, 1.0), 0.0, 100.0).unwrap();
        assert!((h.t - 3.0).abs() < 1e-5);
        assert_eq!(m.tri_instance[h.triangle as usize], 6);
        assert!(bvh.cast(&Point3::new(11.5, 0.5, -3.0), &Vector3::new(0.0, 0.0, 1.0), 0.0, 100.0).is_none());
    }
}
