//! Plain row-major images shared by the renderer, the simulator and the viewer.

/// An 8-bit RGB pixel.
pub type Rgb8 = [u8; 3];

/// A row-major image: pixel `(x, y)` lives at `data[y * width + x]`. Serialised as
/// `{width, height, pixel, data}` with the pixels' little-endian bytes in base64
/// ([`crate::pixels`]): exact, and a fraction of the size of a JSON array of numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct Image<T> {
    pub width: u32,
    pub height: u32,
    pub data: Vec<T>,
}

impl<T: Clone> Image<T> {
    /// An image filled with one value.
    #[must_use]
    pub fn new(width: u32, height: u32, fill: T) -> Self {
        Self { width, height, data: vec![fill; width as usize * height as usize] }
    }
}

impl<T> Image<T> {
    /// Wraps a buffer; `None` when its length is not `width * height`.
    #[must_use]
    pub fn from_vec(width: u32, height: u32, data: Vec<T>) -> Option<Self> {
        (data.len() == width as usize * height as usize).then_some(Self { width, height, data })
    }

    #[must_use]
    pub fn index_of(&self, x: u32, y: u32) -> usize {
        y as usize * self.width as usize + x as usize
    }

    /// The pixel at `(x, y)`, or `None` outside the image.
    #[must_use]
    pub fn get(&self, x: u32, y: u32) -> Option<&T> {
        if x < self.width && y < self.height { self.data.get(self.index_of(x, y)) } else { None }
    }

    /// A mutable reference to the pixel at `(x, y)`, or `None` outside the image.
    pub fn get_mut(&mut self, x: u32, y: u32) -> Option<&mut T> {
        if x < self.width && y < self.height {
            let i = self.index_of(x, y);
            self.data.get_mut(i)
        } else {
            None
        }
    }

    /// Applies `f` to every pixel.
    #[must_use]
    pub fn map<U>(&self, f: impl FnMut(&T) -> U) -> Image<U> {
        Image { width: self.width, height: self.height, data: self.data.iter().map(f).collect() }
    }

    /// Number of pixels.
    #[must_use]
    pub fn len(&self) -> usize {
        self.data.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

/// A stable, well-spread colour per instance or label id (0, no label: gray), for pictures of
/// semantic images (`gsnav run --frames`, the viewer).
#[must_use]
pub fn label_colour(id: u32) -> Rgb8 {
    if id == 0 {
        return [128, 128, 128];
    }
    let mut x = id.wrapping_mul(0x9E37_79B9);
    x ^= x >> 15;
    x = x.wrapping_mul(0x85EB_CA6B);
    x ^= x >> 13;
    let [a, b, c, _] = x.to_le_bytes();
    [64 + a / 2, 64 + b / 2, 64 + c / 2]
}

/// Converts a linear [0, 1] colour to 8 bits (clamped, rounded).
#[must_use]
pub fn colour_to_rgb8(c: [f32; 3]) -> Rgb8 {
    c.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
}
