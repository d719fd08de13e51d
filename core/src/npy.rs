//! A small reader for numpy `.npy` files (format versions 1-3, C or Fortran order (returned in
//! C order), little-endian
//! `float64`/`float32`, `int32`/`int64`, `uint8`, `bool`): enough for the habitat top-down grids
//! and the reference outputs the tests compare against.

use std::path::Path;

use thiserror::Error;

use crate::grid::{Grid, GridError};

#[derive(Debug, Error)]
pub enum NpyError {
    #[error("cannot read {path}: {error}")]
    Io { path: String, error: std::io::Error },
    #[error("not a .npy file: {0}")]
    Format(String),
    #[error("unsupported dtype {0:?} (supported: <f8 <f4 <i4 <i8 |u1 |b1)")]
    Dtype(String),
    #[error("expected a {expected}-D array, got shape {shape:?}")]
    Rank { expected: usize, shape: Vec<usize> },
    #[error("expected dtype {expected}, got {got}")]
    WrongDtype { expected: &'static str, got: &'static str },
    #[error(transparent)]
    Grid(#[from] GridError),
}

/// The element data of an array, by dtype.
#[derive(Debug, Clone, PartialEq)]
pub enum NpyData {
    F64(Vec<f64>),
    F32(Vec<f32>),
    I32(Vec<i32>),
    I64(Vec<i64>),
    U8(Vec<u8>),
    Bool(Vec<bool>),
}

impl NpyData {
    fn dtype_name(&self) -> &'static str {
        match self {
            Self::F64(_) => "float64",
            Self::F32(_) => "float32",
            Self::I32(_) => "int32",
            Self::I64(_) => "int64",
            Self::U8(_) => "uint8",
            Self::Bool(_) => "bool",
        }
    }
}

/// A C-order array: `shape` and its elements in row-major order.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: NpyData,
}

/// Reads a `.npy` file.
pub fn load_npy(path: &Path) -> Result<NpyArray, NpyError> {
    let bytes = std::fs::read(path).map_err(|error| NpyError::Io { path: path.display().to_string(), error })?;
    parse_npy(&bytes)
}

fn header_value<'a>(header: &'a str, key: &str) -> Result<&'a str, NpyError> {
    let at = header.find(&format!("'{key}'")).ok_or_else(|| NpyError::Format(format!("header lacks '{key}'")))?;
    let rest = &header[at + key.len() + 2..];
    let colon = rest.find(':').ok_or_else(|| NpyError::Format(format!("no ':' after '{key}'")))?;
    Ok(rest[colon + 1..].trim_start())
}

/// Parses the bytes of a `.npy` file.
pub fn parse_npy(bytes: &[u8]) -> Result<NpyArray, NpyError> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(NpyError::Format("bad magic".into()));
    }
    let major = bytes[6];
    let (header_len, start): (usize, usize) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(NpyError::Format("truncated header".into()));
            }
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
        }
        v => return Err(NpyError::Format(format!("format version {v}"))),
    };
    let end = start.checked_add(header_len).filter(|&e| e <= bytes.len()).ok_or_else(|| NpyError::Format("truncated header".into()))?;
    let header = std::str::from_utf8(&bytes[start..end]).map_err(|_| NpyError::Format("header is not UTF-8".into()))?;
    let descr = header_value(header, "descr")?;
    let descr = descr.strip_prefix('\'').and_then(|d| d.split('\'').next()).ok_or_else(|| NpyError::Format("descr".into()))?;
    let fortran_order = header_value(header, "fortran_order")?.starts_with("True");
    let shape_text = header_value(header, "shape")?;
    let shape_text = shape_text.strip_prefix('(').and_then(|s| s.split(')').next()).ok_or_else(|| NpyError::Format("shape".into()))?;
    let shape = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| NpyError::Format(format!("shape entry {s:?}"))))
        .collect::<Result<Vec<_>, _>>()?;
    let count = shape.iter().try_fold(1_usize, |a, &d| a.checked_mul(d)).ok_or_else(|| NpyError::Format("shape overflows".into()))?;
    let body = &bytes[end..];
    let need = |size: usize| -> Result<&[u8], NpyError> {
        count
            .checked_mul(size)
            .and_then(|n| body.get(..n))
            .ok_or_else(|| NpyError::Format(format!("{} data bytes for {count} elements of {size} bytes", body.len())))
    };
    let data = match descr {
        "<f8" => NpyData::F64(need(8)?.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect()),
        "<f4" => NpyData::F32(need(4)?.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap_or([0; 4]))).collect()),
        "<i4" => NpyData::I32(need(4)?.chunks_exact(4).map(|c| i32::from_le_bytes(c.try_into().unwrap_or([0; 4]))).collect()),
        "<i8" => NpyData::I64(need(8)?.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect()),
        "|u1" => NpyData::U8(need(1)?.to_vec()),
        "|b1" => NpyData::Bool(need(1)?.iter().map(|&b| b != 0).collect()),
        other => return Err(NpyError::Dtype(other.to_string())),
    };
    let data = if fortran_order {
        let order = fortran_to_c_order(&shape);
        match data {
            NpyData::F64(v) => NpyData::F64(order.iter().map(|&i| v[i]).collect()),
            NpyData::F32(v) => NpyData::F32(order.iter().map(|&i| v[i]).collect()),
            NpyData::I32(v) => NpyData::I32(order.iter().map(|&i| v[i]).collect()),
            NpyData::I64(v) => NpyData::I64(order.iter().map(|&i| v[i]).collect()),
            NpyData::U8(v) => NpyData::U8(order.iter().map(|&i| v[i]).collect()),
            NpyData::Bool(v) => NpyData::Bool(order.iter().map(|&i| v[i]).collect()),
        }
    } else {
        data
    };
    Ok(NpyArray { shape, data })
}

/// For each element in C (row-major) order, its position in a Fortran (column-major) layout.
fn fortran_to_c_order(shape: &[usize]) -> Vec<usize> {
    let count: usize = shape.iter().product();
    let mut f_strides = vec![1_usize; shape.len()];
    for k in 1..shape.len() {
        f_strides[k] = f_strides[k - 1] * shape[k - 1];
    }
    let mut index = vec![0_usize; shape.len()];
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        out.push(index.iter().zip(&f_strides).map(|(i, s)| i * s).sum());
        // Advance the C-order multi-index (last axis fastest).
        for k in (0..shape.len()).rev() {
            index[k] += 1;
            if index[k] < shape[k] {
                break;
            }
            index[k] = 0;
        }
    }
    out
}

impl NpyArray {
    fn shape_2d(&self) -> Result<(usize, usize), NpyError> {
        match self.shape[..] {
            [h, w] => Ok((h, w)),
            _ => Err(NpyError::Rank { expected: 2, shape: self.shape.clone() }),
        }
    }

    /// A 2-D array as a grid (`array[row, col]` = `grid[(row, col)]`); any numeric or bool
    /// dtype, converted to f64.
    pub fn to_grid_f64(&self, cell_size_m: f64) -> Result<Grid<f64>, NpyError> {
        let (h, w) = self.shape_2d()?;
        let cells = match &self.data {
            NpyData::F64(v) => v.clone(),
            NpyData::F32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            NpyData::I32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            NpyData::I64(v) => v.iter().map(|&x| x as f64).collect(),
            NpyData::U8(v) => v.iter().map(|&x| f64::from(x)).collect(),
            NpyData::Bool(v) => v.iter().map(|&x| f64::from(u8::from(x))).collect(),
        };
        Ok(Grid::from_vec(w, h, cell_size_m, cells)?)
    }

    /// A 2-D bool or uint8 array as a grid of `value != 0`.
    pub fn to_grid_bool(&self, cell_size_m: f64) -> Result<Grid<bool>, NpyError> {
        let (h, w) = self.shape_2d()?;
        let cells = match &self.data {
            NpyData::Bool(v) => v.clone(),
            NpyData::U8(v) => v.iter().map(|&x| x != 0).collect(),
            other => return Err(NpyError::WrongDtype { expected: "bool or uint8", got: other.dtype_name() }),
        };
        Ok(Grid::from_vec(w, h, cell_size_m, cells)?)
    }

    /// A 2-D int32 array as a grid.
    pub fn to_grid_i32(&self, cell_size_m: f64) -> Result<Grid<i32>, NpyError> {
        let (h, w) = self.shape_2d()?;
        let NpyData::I32(v) = &self.data else {
            return Err(NpyError::WrongDtype { expected: "int32", got: self.data.dtype_name() });
        };
        Ok(Grid::from_vec(w, h, cell_size_m, v.clone())?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(descr: &str, shape: &str, body: &[u8]) -> Vec<u8> {
        npy_order(descr, "False", shape, body)
    }

    fn npy_order(descr: &str, fortran: &str, shape: &str, body: &[u8]) -> Vec<u8> {
        let mut header = format!("{{'descr': '{descr}', 'fortran_order': {fortran}, 'shape': {shape}, }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(body);
        out
    }

    #[test]
    fn parses_numpy_headers_and_rejects_damage() {
        let body: Vec<u8> = [1.5_f64, -2.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        let a = parse_npy(&npy("<f8", "(1, 2)", &body));
        assert!(matches!(a, Ok(NpyArray { ref shape, data: NpyData::F64(ref v) }) if shape == &[1, 2] && v == &[1.5, -2.0]));
        let b = parse_npy(&npy("|b1", "(3,)", &[1, 0, 1]));
        assert!(matches!(b, Ok(NpyArray { data: NpyData::Bool(ref v), .. }) if v == &[true, false, true]));
        assert!(matches!(parse_npy(&npy("<f8", "(2, 2)", &body)), Err(NpyError::Format(_))));
        assert!(matches!(parse_npy(&npy("<c16", "(1,)", &body)), Err(NpyError::Dtype(_))));
        assert!(matches!(parse_npy(b"not numpy at all"), Err(NpyError::Format(_))));
        // Fortran order [[1, 2, 3], [4, 5, 6]] is stored 1 4 2 5 3 6; returned row-major.
        let f = parse_npy(&npy_order("|u1", "True", "(2, 3)", &[1, 4, 2, 5, 3, 6]));
        assert!(matches!(f, Ok(NpyArray { data: NpyData::U8(ref v), .. }) if v == &[1, 2, 3, 4, 5, 6]));
        let one_d = parse_npy(&npy("|u1", "(3,)", &[1, 0, 1]));
        assert!(matches!(one_d.map(|a| a.to_grid_bool(1.0)), Ok(Err(NpyError::Rank { .. }))));
    }
}
