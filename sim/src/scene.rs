//! A simulator scene: the triangle mesh the sensor renders, the semantic instances (category
//! and box) the episodes and metrics use, the rooms, and the 2D collision geometry (obstacle
//! rectangles and walkable floor) the agent and the navigability grid are computed from.
//! Coordinates follow Habitat: metres, Y up, the agent's forward is -Z.

use crate::mesh::{Aabb, TriangleMesh};
use nalgebra::Vector3;

/// An axis-aligned rectangle in the floor plane: `min = [x, z]`, `max = [x, z]` (metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    pub min: [f32; 2],
    pub max: [f32; 2],
}

impl Rect {
    #[must_use]
    pub fn new(x0: f32, z0: f32, x1: f32, z1: f32) -> Self {
        Self { min: [x0.min(x1), z0.min(z1)], max: [x0.max(x1), z0.max(z1)] }
    }

    #[must_use]
    pub fn from_aabb(b: &Aabb) -> Self {
        Self::new(b.min.x, b.min.z, b.max.x, b.max.z)
    }

    #[must_use]
    pub fn contains(&self, p: [f32; 2]) -> bool {
        p[0] >= self.min[0] && p[0] <= self.max[0] && p[1] >= self.min[1] && p[1] <= self.max[1]
    }

    /// Euclidean distance from a point to the rectangle (0 inside).
    #[must_use]
    pub fn distance_to(&self, p: [f32; 2]) -> f32 {
        let dx = (self.min[0] - p[0]).max(p[0] - self.max[0]).max(0.0);
        let dz = (self.min[1] - p[1]).max(p[1] - self.max[1]).max(0.0);
        dx.hypot(dz)
    }

    #[must_use]
    pub fn overlaps(&self, o: &Rect, margin: f32) -> bool {
        self.min[0] < o.max[0] + margin && o.min[0] < self.max[0] + margin && self.min[1] < o.max[1] + margin && o.min[1] < self.max[1] + margin
    }

    #[must_use]
    pub fn inflate(&self, m: f32) -> Rect {
        Rect { min: [self.min[0] - m, self.min[1] - m], max: [self.max[0] + m, self.max[1] + m] }
    }

    #[must_use]
    pub fn area(&self) -> f32 {
        (self.max[0] - self.min[0]).max(0.0) * (self.max[1] - self.min[1]).max(0.0)
    }

    #[must_use]
    pub fn centre(&self) -> [f32; 2] {
        [(self.min[0] + self.max[0]) / 2.0, (self.min[1] + self.max[1]) / 2.0]
    }
}

/// Room types of the procedural houses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RoomKind {
    Bedroom,
    Bathroom,
    Kitchen,
    LivingRoom,
    DiningRoom,
    Office,
    Hallway,
}

impl RoomKind {
    pub const ALL: [RoomKind; 7] = [Self::Bedroom, Self::Bathroom, Self::Kitchen, Self::LivingRoom, Self::DiningRoom, Self::Office, Self::Hallway];

    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Bedroom => "bedroom",
            Self::Bathroom => "bathroom",
            Self::Kitchen => "kitchen",
            Self::LivingRoom => "living_room",
            Self::DiningRoom => "dining_room",
            Self::Office => "office",
            Self::Hallway => "hallway",
        }
    }
}

/// A room: its kind and its floor rectangle (walls included).
#[derive(Clone, Debug, PartialEq)]
pub struct Room {
    pub kind: RoomKind,
    pub rect: Rect,
}

/// A semantic instance: every triangle with `tri_instance == id` belongs to it.
#[derive(Clone, Debug, PartialEq)]
pub struct Instance {
    pub id: u32,
    /// Category name (ObjectNav names for goal objects: chair, bed, plant, toilet, tv_monitor, sofa).
    pub category: String,
    pub aabb: Aabb,
    /// Index into `Scene::rooms`, when known.
    pub room: Option<usize>,
    /// False for structure (wall, floor, ceiling), true for objects.
    pub is_object: bool,
    /// True when the object was placed against the real-home prior (e.g. a bed in a kitchen).
    pub breaks_prior: bool,
}

/// Where the agent may stand.
#[derive(Clone, Debug, PartialEq)]
pub enum Floor {
    /// The union of these rectangles is floor (procedural houses).
    Rects(Vec<Rect>),
    /// A grid of floor cells (mesh scenes): cell (i, j) covers `origin + [i, j] * cell_m`.
    Grid { origin: [f32; 2], cell_m: f32, width: usize, height: usize, cells: Vec<bool> },
}

impl Floor {
    #[must_use]
    pub fn contains(&self, p: [f32; 2]) -> bool {
        match self {
            Self::Rects(r) => r.iter().any(|r| r.contains(p)),
            Self::Grid { origin, cell_m, width, height, cells } => {
                let i = ((p[0] - origin[0]) / cell_m).floor();
                let j = ((p[1] - origin[1]) / cell_m).floor();
                i >= 0.0 && j >= 0.0 && (i as usize) < *width && (j as usize) < *height && cells[j as usize * width + i as usize]
            }
        }
    }

    #[must_use]
    pub fn bounds(&self) -> Rect {
        match self {
            Self::Rects(r) => r.iter().fold(Rect { min: [f32::INFINITY; 2], max: [f32::NEG_INFINITY; 2] }, |a, b| Rect {
                min: [a.min[0].min(b.min[0]), a.min[1].min(b.min[1])],
                max: [a.max[0].max(b.max[0]), a.max[1].max(b.max[1])],
            }),
            Self::Grid { origin, cell_m, width, height, .. } => {
                Rect::new(origin[0], origin[1], origin[0] + *width as f32 * cell_m, origin[1] + *height as f32 * cell_m)
            }
        }
    }
}

/// Everything an environment needs about a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Name used as `scene_id` in episode files (e.g. `gsnav/house_00000042.house`).
    pub name: String,
    pub mesh: TriangleMesh,
    pub instances: Vec<Instance>,
    pub rooms: Vec<Room>,
    /// Footprints of everything the agent's cylinder may not overlap (walls, furniture).
    pub obstacles: Vec<Rect>,
    pub floor: Floor,
    /// Height of the walkable floor (metres).
    pub floor_y_m: f32,
    /// Direction toward the main light (world, unit), for shading.
    pub light_dir: Vector3<f32>,
    /// Colour of pixels where nothing is hit.
    pub background: [f32; 3],
}

impl Scene {
    /// The instance with this id.
    #[must_use]
    pub fn instance(&self, id: u32) -> Option<&Instance> {
        self.instances.iter().find(|i| i.id == id)
    }

    /// The category of an instance id (semantic pixel value), if any.
    #[must_use]
    pub fn category_of(&self, id: u32) -> Option<&str> {
        self.instance(id).map(|i| i.category.as_str())
    }

    /// Objects (not structure) of a category.
    pub fn objects_of<'a>(&'a self, category: &'a str) -> impl Iterator<Item = &'a Instance> + 'a {
        self.instances.iter().filter(move |i| i.is_object && i.category == category)
    }

    /// The room containing a floor point, if any.
    #[must_use]
    pub fn room_at(&self, p: [f32; 2]) -> Option<usize> {
        self.rooms.iter().position(|r| r.rect.contains(p))
    }
}
