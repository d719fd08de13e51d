//! Compact, exact serialisation of pixel buffers: the pixels' little-endian bytes in base64.
//!
//! A recorded FPV or composite as a JSON array of numbers is about ten times its raw size and
//! slow to parse; as base64 it is 4/3 of it, bit-exact for floats, and any reader decodes it
//! with a base64 decoder and the pixel type's name ([`Pixel::NAME`], e.g. `rgb8`, `f32`).
//! 8-bit RGB images go as PNG instead (`png`, lossless: a composite of 740 kB raw is 20 kB).

use crate::image::Image;
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A pixel type with a fixed little-endian byte layout.
pub trait Pixel: Copy {
    /// Its name in a serialised image (`rgb8`, `f32`, `u32`, `f32x3`, ...).
    const NAME: &'static str;
    /// Bytes per pixel.
    const BYTES: usize;
    fn write_le(&self, out: &mut Vec<u8>);
    /// The pixel from exactly [`Self::BYTES`] bytes.
    fn read_le(bytes: &[u8]) -> Self;
}

impl Pixel for u8 {
    const NAME: &'static str = "u8";
    const BYTES: usize = 1;
    fn write_le(&self, out: &mut Vec<u8>) {
        out.push(*self);
    }
    fn read_le(bytes: &[u8]) -> Self {
        bytes[0]
    }
}

impl Pixel for [u8; 3] {
    const NAME: &'static str = "rgb8";
    const BYTES: usize = 3;
    fn write_le(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(self);
    }
    fn read_le(bytes: &[u8]) -> Self {
        [bytes[0], bytes[1], bytes[2]]
    }
}

macro_rules! scalar_pixel {
    ($t:ty, $name:literal) => {
        impl Pixel for $t {
            const NAME: &'static str = $name;
            const BYTES: usize = size_of::<$t>();
            fn write_le(&self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn read_le(bytes: &[u8]) -> Self {
                let mut b = [0u8; size_of::<$t>()];
                b.copy_from_slice(&bytes[..size_of::<$t>()]);
                <$t>::from_le_bytes(b)
            }
        }
    };
}
scalar_pixel!(f32, "f32");
scalar_pixel!(u32, "u32");
scalar_pixel!(u16, "u16");
scalar_pixel!(i32, "i32");

macro_rules! vector_pixel {
    ($n:literal, $name:literal) => {
        impl Pixel for [f32; $n] {
            const NAME: &'static str = $name;
            const BYTES: usize = 4 * $n;
            fn write_le(&self, out: &mut Vec<u8>) {
                for v in self {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
            fn read_le(bytes: &[u8]) -> Self {
                std::array::from_fn(|i| f32::read_le(&bytes[4 * i..]))
            }
        }
    };
}
vector_pixel!(3, "f32x3");
vector_pixel!(4, "f32x4");

/// The pixels' little-endian bytes.
#[must_use]
pub fn to_bytes<T: Pixel>(data: &[T]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len() * T::BYTES);
    for p in data {
        p.write_le(&mut out);
    }
    out
}

/// Pixels from their little-endian bytes; `None` when the length is no whole number of pixels.
#[must_use]
pub fn from_bytes<T: Pixel>(bytes: &[u8]) -> Option<Vec<T>> {
    bytes.len().is_multiple_of(T::BYTES).then(|| bytes.chunks_exact(T::BYTES).map(T::read_le).collect())
}

fn encode<T: Pixel>(data: &[T]) -> String {
    use base64::Engine as _;
    base64::engine::general_purpose::STANDARD.encode(to_bytes(data))
}

fn decode<T: Pixel, E: serde::de::Error>(text: &str) -> Result<Vec<T>, E> {
    use base64::Engine as _;
    let bytes = base64::engine::general_purpose::STANDARD.decode(text).map_err(|e| E::custom(format!("pixels: not base64: {e}")))?;
    from_bytes(&bytes).ok_or_else(|| E::custom(format!("pixels: {} bytes are no whole number of {}-byte {} pixels", bytes.len(), T::BYTES, T::NAME)))
}

/// `#[serde(with = "gsnav_renderer::pixels")]` for a `Vec` of pixels outside an [`Image`].
pub fn serialize<T: Pixel, S: Serializer>(data: &[T], s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&encode(data))
}

/// See [`serialize`].
pub fn deserialize<'de, T: Pixel, D: Deserializer<'de>>(d: D) -> Result<Vec<T>, D::Error> {
    let text = String::deserialize(d)?;
    decode(&text)
}

/// `#[serde(with = "gsnav_renderer::pixels::option")]` for an `Option<Vec<_>>` of pixels.
pub mod option {
    use super::{Pixel, decode, encode};
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<T: Pixel, S: Serializer>(data: &Option<Vec<T>>, s: S) -> Result<S::Ok, S::Error> {
        match data {
            Some(d) => s.serialize_some(&encode(d)),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, T: Pixel, D: Deserializer<'de>>(d: D) -> Result<Option<Vec<T>>, D::Error> {
        Option::<String>::deserialize(d)?.map(|t| decode(&t)).transpose()
    }
}

#[derive(Serialize)]
struct ImageOut<'a> {
    width: u32,
    height: u32,
    pixel: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    data: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    png: Option<&'a str>,
}

#[derive(Deserialize)]
struct ImageIn {
    width: u32,
    height: u32,
    pixel: String,
    #[serde(default)]
    data: Option<String>,
    #[serde(default)]
    png: Option<String>,
}

/// An 8-bit RGB image as PNG bytes (lossless; what `rgb8` images are stored as).
pub fn rgb8_png(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Fast);
    let mut w = enc.write_header().map_err(|e| e.to_string())?;
    w.write_image_data(rgb).map_err(|e| e.to_string())?;
    w.finish().map_err(|e| e.to_string())?;
    Ok(out)
}

/// The pixels of an 8-bit RGB PNG and its size.
pub fn rgb8_from_png(bytes: &[u8]) -> Result<(u32, u32, Vec<u8>), String> {
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(|e| e.to_string())?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or("a PNG too large")?];
    let info = reader.next_frame(&mut buf).map_err(|e| e.to_string())?;
    if info.color_type != png::ColorType::Rgb || info.bit_depth != png::BitDepth::Eight {
        return Err(format!("a {:?} {:?} PNG where 8-bit RGB was expected", info.color_type, info.bit_depth));
    }
    buf.truncate(info.buffer_size());
    Ok((info.width, info.height, buf))
}

impl<T: Pixel> Serialize for Image<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use base64::Engine as _;
        use serde::ser::Error as _;
        if T::NAME == "rgb8" {
            let png = rgb8_png(self.width, self.height, &to_bytes(&self.data)).map_err(S::Error::custom)?;
            let png = base64::engine::general_purpose::STANDARD.encode(png);
            return ImageOut { width: self.width, height: self.height, pixel: T::NAME, data: None, png: Some(&png) }.serialize(s);
        }
        ImageOut { width: self.width, height: self.height, pixel: T::NAME, data: Some(&encode(&self.data)), png: None }.serialize(s)
    }
}

impl<'de, T: Pixel> Deserialize<'de> for Image<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use base64::Engine as _;
        let raw = ImageIn::deserialize(d)?;
        if raw.pixel != T::NAME {
            return Err(D::Error::custom(format!("image: {} pixels where {} were expected", raw.pixel, T::NAME)));
        }
        let (w, h) = (raw.width, raw.height);
        let data = match (raw.data, raw.png) {
            (Some(text), None) => decode::<T, D::Error>(&text)?,
            (None, Some(text)) if T::NAME == "rgb8" => {
                let png = base64::engine::general_purpose::STANDARD.decode(text).map_err(|e| D::Error::custom(format!("image: the PNG is not base64: {e}")))?;
                let (pw, ph, bytes) = rgb8_from_png(&png).map_err(|e| D::Error::custom(format!("image: {e}")))?;
                if (pw, ph) != (w, h) {
                    return Err(D::Error::custom(format!("image: a {pw}x{ph} PNG for a {w}x{h} image")));
                }
                from_bytes(&bytes).ok_or_else(|| D::Error::custom("image: the PNG's pixels"))?
            }
            _ => return Err(D::Error::custom("image: exactly one of `data` (raw pixels) and `png` (rgb8 only) is expected")),
        };
        Image::from_vec(w, h, data).ok_or_else(|| D::Error::custom(format!("image: the pixels do not fill {w}x{h}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn images_round_trip_exactly_and_bad_ones_are_named() {
        let depth = Image::from_vec(3, 2, vec![0.0f32, 1.5, f32::MIN_POSITIVE, -0.0, 1e30, 7.25]).unwrap();
        let text = serde_json::to_string(&depth).unwrap();
        assert!(text.contains(r#""pixel":"f32""#), "{text}");
        let back: Image<f32> = serde_json::from_str(&text).unwrap();
        assert_eq!(back.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), depth.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        let labels = Image::from_vec(2, 1, vec![0x0302_0100u32, 7]).unwrap();
        let text = serde_json::to_string(&labels).unwrap();
        // Independent check of the layout: base64 of the little-endian bytes 0 1 2 3 7 0 0 0.
        assert!(text.contains(r#""data":"AAECAwcAAAA=""#), "{text}");
        assert_eq!(serde_json::from_str::<Image<u32>>(&text).unwrap(), labels);
        let rgb = Image::from_vec(2, 1, vec![[1u8, 2, 3], [250, 251, 252]]).unwrap();
        let text = serde_json::to_string(&rgb).unwrap();
        assert!(text.contains(r#""png":"iVBORw0KGgo"#), "rgb8 as PNG: {text}");
        assert_eq!(serde_json::from_str::<Image<[u8; 3]>>(&text).unwrap(), rgb);
        let err = serde_json::from_str::<Image<f32>>(&text).unwrap_err().to_string();
        assert!(err.contains("rgb8 pixels where f32"), "{err}");
        let short = r#"{"width":3,"height":1,"pixel":"rgb8","data":"AQID+vv8"}"#;
        let err = serde_json::from_str::<Image<[u8; 3]>>(short).unwrap_err().to_string();
        assert!(err.contains("do not fill 3x1"), "{err}");
    }
}
