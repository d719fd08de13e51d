//! A reader of OMG CDR as ROS 2 writes it (XCDR1: a 4-byte encapsulation header, then fields
//! aligned to their size from the header's end), with every length checked.

pub struct Cdr<'a> {
    data: &'a [u8],
    pos: usize,
    little: bool,
}

impl<'a> Cdr<'a> {
    /// A message: its encapsulation says the byte order.
    pub fn new(bytes: &'a [u8]) -> Result<Self, String> {
        let head = bytes.get(..4).ok_or("a CDR message shorter than its header")?;
        let little = match head[1] {
            0x01 | 0x03 => true,
            0x00 | 0x02 => false,
            other => return Err(format!("CDR encapsulation {other:#04x} is not CDR or PL_CDR")),
        };
        Ok(Self { data: &bytes[4..], pos: 0, little })
    }

    fn take(&mut self, n: usize, align: usize) -> Result<&'a [u8], String> {
        let start = self.pos.next_multiple_of(align);
        let end = start
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or_else(|| format!("a field of {n} bytes at {start} runs past the message's {} bytes", self.data.len()))?;
        self.pos = end;
        Ok(&self.data[start..end])
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], String> {
        let mut b: [u8; N] = self.take(N, N)?.try_into().map_err(|_| "a field")?;
        if !self.little {
            b.reverse();
        }
        Ok(b)
    }

    pub fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1, 1)?[0])
    }
    pub fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.array()?))
    }
    pub fn i32(&mut self) -> Result<i32, String> {
        Ok(i32::from_le_bytes(self.array()?))
    }
    pub fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_le_bytes(self.array()?))
    }
    /// A string: its length with the terminating NUL, the bytes, the NUL.
    pub fn string(&mut self) -> Result<String, String> {
        let n = self.u32()? as usize;
        let b = self.take(n, 1)?;
        let text = b.strip_suffix(&[0]).unwrap_or(b);
        String::from_utf8(text.to_vec()).map_err(|_| "a string that is not UTF-8".to_string())
    }
    /// A `sequence<uint8>`.
    pub fn bytes(&mut self) -> Result<&'a [u8], String> {
        let n = self.u32()? as usize;
        self.take(n, 1)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// std_msgs/Header {stamp {sec 7, nanosec 9}, frame_id "ab"} then a float64, little-endian:
    /// the string's length counts its NUL and the float is aligned to 8 from the header's end
    /// (the string ends at 15: one byte of padding).
    #[test]
    fn reads_aligned_fields_and_refuses_short_messages() {
        let mut m = vec![0, 1, 0, 0];
        m.extend(7i32.to_le_bytes());
        m.extend(9u32.to_le_bytes());
        m.extend(3u32.to_le_bytes());
        m.extend(b"ab\0");
        m.push(0xEE); // padding to 16
        m.extend(2.5f64.to_le_bytes());
        let mut c = Cdr::new(&m).unwrap();
        assert_eq!((c.i32().unwrap(), c.u32().unwrap(), c.string().unwrap(), c.f64().unwrap()), (7, 9, "ab".to_string(), 2.5));
        assert!(c.u8().unwrap_err().contains("runs past"));
        assert!(Cdr::new(&[0, 1]).is_err());
        let mut big = vec![0, 0, 0, 0];
        big.extend(258u32.to_be_bytes());
        assert_eq!(Cdr::new(&big).unwrap().u32().unwrap(), 258);
    }
}
