//! Triangle meshes as the simulator's scene geometry: positions, triangles, per-triangle
//! material and semantic instance id, optional per-vertex colours (scanned meshes). Builders for
//! the primitive parts furniture is made of (boxes, cylinders, ellipsoids). Front faces are
//! counter-clockwise seen from outside, so the normal `(b - a) x (c - a)` points outward.

use nalgebra::{Point3, Vector3};

/// An axis-aligned box in world coordinates (metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: Point3<f32>,
    pub max: Point3<f32>,
}

impl Aabb {
    /// The empty box (min = +inf, max = -inf); growing it with a point gives that point.
    #[must_use]
    pub fn empty() -> Self {
        Self { min: Point3::new(f32::INFINITY, f32::INFINITY, f32::INFINITY), max: Point3::new(f32::NEG_INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY) }
    }

    #[must_use]
    pub fn new(a: Point3<f32>, b: Point3<f32>) -> Self {
        Self { min: a.inf(&b), max: a.sup(&b) }
    }

    pub fn grow(&mut self, p: &Point3<f32>) {
        self.min = self.min.inf(p);
        self.max = self.max.sup(p);
    }

    pub fn union(&mut self, o: &Aabb) {
        self.min = self.min.inf(&o.min);
        self.max = self.max.sup(&o.max);
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        !(self.min.x <= self.max.x && self.min.y <= self.max.y && self.min.z <= self.max.z)
    }

    #[must_use]
    pub fn centre(&self) -> Point3<f32> {
        nalgebra::center(&self.min, &self.max)
    }

    #[must_use]
    pub fn size(&self) -> Vector3<f32> {
        self.max - self.min
    }

    /// Euclidean distance from a point to the box (0 inside).
    #[must_use]
    pub fn distance_to(&self, p: &Point3<f32>) -> f32 {
        let d = (self.min - p).sup(&(p - self.max)).sup(&Vector3::zeros());
        d.norm()
    }
}

/// A procedural surface pattern, evaluated from the world position at each pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pattern {
    Plain,
    /// Square tiles of two colours.
    Checker {
        cell_m: f32,
        other: [f32; 3],
    },
    /// Tiles of the base colour separated by grout lines.
    Tiles {
        cell_m: f32,
        grout: [f32; 3],
    },
    /// Wooden planks along one axis with per-plank brightness and thin gaps.
    Planks {
        width_m: f32,
        length_m: f32,
    },
    /// Stripes (wallpaper), alternating base and `other`.
    Stripes {
        width_m: f32,
        other: [f32; 3],
    },
    /// Value noise (carpet, plaster) with the given amplitude.
    Noise {
        scale_m: f32,
        amplitude: f32,
    },
}

/// A surface material: base colour (linear 0-1) and pattern.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    pub base: [f32; 3],
    pub pattern: Pattern,
    /// Light emitted regardless of shading (0 = none), e.g. a TV screen glow.
    pub emissive: f32,
}

impl Material {
    #[must_use]
    pub const fn plain(base: [f32; 3]) -> Self {
        Self { base, pattern: Pattern::Plain, emissive: 0.0 }
    }

    #[must_use]
    pub const fn with(base: [f32; 3], pattern: Pattern) -> Self {
        Self { base, pattern, emissive: 0.0 }
    }
}

/// Scene geometry. `tri_material[i]` indexes `materials`; `tri_instance[i]` is the semantic
/// instance id (0 = none) of triangle `i`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangleMesh {
    pub positions: Vec<Point3<f32>>,
    /// Per-vertex colours (linear 0-1), multiplied with the material; `None` for procedural scenes.
    pub colours: Option<Vec<[f32; 3]>>,
    pub triangles: Vec<[u32; 3]>,
    pub tri_material: Vec<u16>,
    pub tri_instance: Vec<u32>,
    pub materials: Vec<Material>,
    /// Draw back faces too (scanned meshes have no consistent winding).
    pub double_sided: bool,
}

impl TriangleMesh {
    #[must_use]
    pub fn bounds(&self) -> Aabb {
        let mut b = Aabb::empty();
        for p in &self.positions {
            b.grow(p);
        }
        b
    }

    /// Adds a material and returns its index.
    pub fn add_material(&mut self, m: Material) -> u16 {
        if let Some(i) = self.materials.iter().position(|x| *x == m) {
            return i as u16;
        }
        self.materials.push(m);
        (self.materials.len() - 1) as u16
    }

    /// The three corners of triangle `t`.
    #[must_use]
    pub fn corners(&self, t: usize) -> [Point3<f32>; 3] {
        let [a, b, c] = self.triangles[t];
        [self.positions[a as usize], self.positions[b as usize], self.positions[c as usize]]
    }

    /// Checks indices, lengths and finiteness.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.positions.len();
        if self.tri_material.len() != self.triangles.len() || self.tri_instance.len() != self.triangles.len() {
            return Err("per-triangle arrays have different lengths".into());
        }
        if let Some(c) = &self.colours
            && c.len() != n
        {
            return Err(format!("{} vertex colours for {n} vertices", c.len()));
        }
        if let Some(p) = self.positions.iter().position(|p| !p.coords.iter().all(|v| v.is_finite())) {
            return Err(format!("vertex {p} is not finite"));
        }
        for (i, t) in self.triangles.iter().enumerate() {
            if t.iter().any(|&v| v as usize >= n) {
                return Err(format!("triangle {i} indexes vertex {t:?} of {n}"));
            }
        }
        if let Some(&m) = self.tri_material.iter().find(|&&m| m as usize >= self.materials.len()) {
            return Err(format!("material {m} of {}", self.materials.len()));
        }
        Ok(())
    }

    /// Appends another mesh (materials are merged, instance ids kept).
    pub fn append(&mut self, other: &TriangleMesh) {
        let base = self.positions.len() as u32;
        let remap: Vec<u16> = other.materials.iter().map(|m| self.add_material(*m)).collect();
        self.positions.extend_from_slice(&other.positions);
        self.triangles.extend(other.triangles.iter().map(|t| t.map(|v| v + base)));
        self.tri_material.extend(other.tri_material.iter().map(|&m| remap[m as usize]));
        self.tri_instance.extend_from_slice(&other.tri_instance);
    }

    fn push_tri(&mut self, a: u32, b: u32, c: u32, material: u16, instance: u32) {
        self.triangles.push([a, b, c]);
        self.tri_material.push(material);
        self.tri_instance.push(instance);
    }

    /// A quad `p0 p1 p2 p3` (counter-clockwise seen from the front) as two triangles.
    pub fn add_quad(&mut self, p: [Point3<f32>; 4], material: u16, instance: u32) {
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(&p);
        self.push_tri(base, base + 1, base + 2, material, instance);
        self.push_tri(base, base + 2, base + 3, material, instance);
    }

    /// An axis-aligned box with outward faces. `skip_bottom` omits the face at min.y (boxes
    /// that stand on the floor never show it).
    pub fn add_box(&mut self, b: &Aabb, material: u16, instance: u32, skip_bottom: bool) {
        let (l, h) = (b.min, b.max);
        let p = |x: f32, y: f32, z: f32| Point3::new(x, y, z);
        // +x
        self.add_quad([p(h.x, l.y, h.z), p(h.x, l.y, l.z), p(h.x, h.y, l.z), p(h.x, h.y, h.z)], material, instance);
        // -x
        self.add_quad([p(l.x, l.y, l.z), p(l.x, l.y, h.z), p(l.x, h.y, h.z), p(l.x, h.y, l.z)], material, instance);
        // +z
        self.add_quad([p(l.x, l.y, h.z), p(h.x, l.y, h.z), p(h.x, h.y, h.z), p(l.x, h.y, h.z)], material, instance);
        // -z
        self.add_quad([p(h.x, l.y, l.z), p(l.x, l.y, l.z), p(l.x, h.y, l.z), p(h.x, h.y, l.z)], material, instance);
        // +y
        self.add_quad([p(l.x, h.y, l.z), p(l.x, h.y, h.z), p(h.x, h.y, h.z), p(h.x, h.y, l.z)], material, instance);
        if !skip_bottom {
            self.add_quad([p(l.x, l.y, l.z), p(h.x, l.y, l.z), p(h.x, l.y, h.z), p(l.x, l.y, h.z)], material, instance);
        }
    }

    /// A vertical cylinder (or truncated cone when the radii differ) with caps.
    pub fn add_cylinder(&mut self, centre_xz: [f32; 2], y0: f32, y1: f32, r0: f32, r1: f32, segments: u32, material: u16, instance: u32) {
        let n = segments.max(3);
        let ring = |r: f32, y: f32, i: u32| {
            let a = std::f32::consts::TAU * i as f32 / n as f32;
            Point3::new(centre_xz[0] + r * a.cos(), y, centre_xz[1] - r * a.sin())
        };
        for i in 0..n {
            let (a0, a1) = (ring(r0, y0, i), ring(r0, y0, i + 1));
            let (b0, b1) = (ring(r1, y1, i), ring(r1, y1, i + 1));
            // Angle increases counter-clockwise seen from above (+y): x = cos, z = -sin.
            self.add_quad([a0, a1, b1, b0], material, instance);
            let top = Point3::new(centre_xz[0], y1, centre_xz[1]);
            let base = self.positions.len() as u32;
            self.positions.extend_from_slice(&[top, b0, b1]);
            self.push_tri(base, base + 1, base + 2, material, instance);
            let bottom = Point3::new(centre_xz[0], y0, centre_xz[1]);
            let base = self.positions.len() as u32;
            self.positions.extend_from_slice(&[bottom, a1, a0]);
            self.push_tri(base, base + 1, base + 2, material, instance);
        }
    }

    /// An ellipsoid from a latitude-longitude grid.
    pub fn add_ellipsoid(&mut self, centre: Point3<f32>, radii: Vector3<f32>, stacks: u32, slices: u32, material: u16, instance: u32) {
        let (stacks, slices) = (stacks.max(2), slices.max(3));
        let point = |i: u32, j: u32| {
            let theta = std::f32::consts::PI * i as f32 / stacks as f32; // 0 at the top
            let phi = std::f32::consts::TAU * j as f32 / slices as f32;
            Point3::new(centre.x + radii.x * theta.sin() * phi.cos(), centre.y + radii.y * theta.cos(), centre.z - radii.z * theta.sin() * phi.sin())
        };
        for i in 0..stacks {
            for j in 0..slices {
                let (a, b, c, d) = (point(i, j), point(i + 1, j), point(i + 1, j + 1), point(i, j + 1));
                let base = self.positions.len() as u32;
                self.positions.extend_from_slice(&[a, b, c, d]);
                if i != 0 {
                    self.push_tri(base, base + 1, base + 3, material, instance);
                }
                if i + 1 != stacks {
                    self.push_tri(base + 1, base + 2, base + 3, material, instance);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outward(m: &TriangleMesh, centre: Point3<f32>) -> bool {
        (0..m.triangles.len()).all(|t| {
            let [a, b, c] = m.corners(t);
            let n = (b - a).cross(&(c - a));
            let mid = Point3::from((a.coords + b.coords + c.coords) / 3.0);
            n.norm() < 1e-9 || n.dot(&(mid - centre)) > 0.0
        })
    }

    #[test]
    fn primitives_face_outward() {
        let mut m = TriangleMesh::default();
        let mat = m.add_material(Material::plain([1.0; 3]));
        m.add_box(&Aabb::new(Point3::new(-1.0, -2.0, -3.0), Point3::new(1.0, 2.0, 3.0)), mat, 1, false);
        assert_eq!(m.triangles.len(), 12);
        assert!(outward(&m, Point3::origin()));
        let mut c = TriangleMesh::default();
        c.add_cylinder([0.0, 0.0], -1.0, 1.0, 0.5, 0.3, 12, mat, 1);
        assert!(outward(&c, Point3::origin()));
        let mut e = TriangleMesh::default();
        e.add_ellipsoid(Point3::origin(), Vector3::new(1.0, 0.5, 0.7), 6, 8, mat, 1);
        assert!(outward(&e, Point3::origin()));
    }

    #[test]
    fn aabb_distance() {
        let b = Aabb::new(Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 1.0, 1.0));
        assert_eq!(b.distance_to(&Point3::new(0.5, 0.5, 0.5)), 0.0);
        assert!((b.distance_to(&Point3::new(4.0, 5.0, 0.5)) - 5.0).abs() < 1e-6);
    }
}
