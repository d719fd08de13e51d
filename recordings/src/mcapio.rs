//! The few MCAP records the indexed reader needs, parsed by hand from byte ranges: the footer,
//! the summary (schemas, channels, chunk indexes), chunk headers, and the records inside a
//! chunk, decompressed with pure-Rust decoders (`ruzstd`, `lz4_flex`) so the same code runs in
//! wasm32. Every length is checked against what is there: damaged input is an error, never a
//! panic or an allocation of a damaged size.

use std::collections::BTreeMap;

pub const OP_HEADER: u8 = 0x01;
pub const OP_FOOTER: u8 = 0x02;
pub const OP_SCHEMA: u8 = 0x03;
pub const OP_CHANNEL: u8 = 0x04;
pub const OP_MESSAGE: u8 = 0x05;
pub const OP_CHUNK: u8 = 0x06;
pub const OP_DATA_END: u8 = 0x0F;
pub const OP_CHUNK_INDEX: u8 = 0x08;

/// The most a chunk may claim to decompress to, absolutely and per compressed byte.
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;
const MAX_CHUNK_RATIO: u64 = 2000;

/// A cursor over a record body that fails instead of reading past its end.
#[derive(Debug)]
pub struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    #[must_use]
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, pos: 0 }
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.bytes.len()).ok_or_else(|| format!("a field of {n} bytes runs past its record"))?;
        let out = &self.bytes[self.pos..end];
        self.pos = end;
        Ok(out)
    }
    pub fn u16(&mut self) -> Result<u16, String> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into().map_err(|_| "u16")?))
    }
    pub fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().map_err(|_| "u32")?))
    }
    pub fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().map_err(|_| "u64")?))
    }
    pub fn string(&mut self) -> Result<String, String> {
        let n = self.u32()? as usize;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| "a string is not UTF-8".to_string())
    }
    pub fn bytes32(&mut self) -> Result<&'a [u8], String> {
        let n = self.u32()? as usize;
        self.take(n)
    }
    pub fn rest(&mut self) -> &'a [u8] {
        let out = &self.bytes[self.pos..];
        self.pos = self.bytes.len();
        out
    }
    fn skip_map(&mut self) -> Result<&'a [u8], String> {
        let n = self.u32()? as usize;
        self.take(n)
    }
}

/// A schema record.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SchemaRec {
    pub id: u16,
    pub name: String,
    pub encoding: String,
}

/// A channel record.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelRec {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    pub message_encoding: String,
}

/// Where a chunk lies and what it holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChunkRef {
    /// Offset of the chunk record (its opcode) and the record's whole length.
    pub offset: u64,
    pub record_len: u64,
    pub start_ns: u64,
    pub end_ns: u64,
    /// The channels with messages in it (`None`: not known without decompressing it).
    pub channels: Option<Vec<u16>>,
}

/// A message inside a chunk.
#[derive(Clone, Debug)]
pub struct RawMessage {
    pub channel_id: u16,
    pub log_time_ns: u64,
    pub data: Vec<u8>,
}

pub fn parse_schema(body: &[u8]) -> Result<SchemaRec, String> {
    let mut c = Cursor::new(body);
    Ok(SchemaRec { id: c.u16()?, name: c.string()?, encoding: c.string()? })
}

pub fn parse_channel(body: &[u8]) -> Result<ChannelRec, String> {
    let mut c = Cursor::new(body);
    Ok(ChannelRec { id: c.u16()?, schema_id: c.u16()?, topic: c.string()?, message_encoding: c.string()? })
}

/// A chunk index record: the chunk's place and the channels it holds.
pub fn parse_chunk_index(body: &[u8]) -> Result<ChunkRef, String> {
    let mut c = Cursor::new(body);
    let (start_ns, end_ns, offset, record_len) = (c.u64()?, c.u64()?, c.u64()?, c.u64()?);
    let map = c.skip_map()?;
    let mut m = Cursor::new(map);
    let mut channels = Vec::with_capacity(map.len() / 10);
    while m.pos < map.len() {
        channels.push(m.u16()?);
        m.u64()?;
    }
    Ok(ChunkRef { offset, record_len, start_ns, end_ns, channels: Some(channels) })
}

/// The top-level records of `bytes` (a summary section, or a file from its start): opcode
/// and body, until a record runs past the end.
pub fn records(bytes: &[u8]) -> impl Iterator<Item = (u8, &[u8])> {
    let mut pos = 0usize;
    std::iter::from_fn(move || {
        let head = bytes.get(pos..pos.checked_add(9)?)?;
        let op = head[0];
        let len = usize::try_from(u64::from_le_bytes(head[1..9].try_into().ok()?)).ok()?;
        let body = bytes.get(pos + 9..(pos + 9).checked_add(len)?)?;
        pos += 9 + len;
        Some((op, body))
    })
}

/// The summary section's start from a file's last bytes (footer + magic), `None` when the
/// file does not end with a footer (it was cut) or has no summary.
#[must_use]
pub fn summary_start(tail: &[u8], file_len: u64) -> Option<u64> {
    // Footer: opcode, length (20), summary_start, summary_offset_start, crc; then the magic.
    let n = tail.len();
    if n < 37 || &tail[n - 8..] != mcap::MAGIC || tail[n - 37] != OP_FOOTER {
        return None;
    }
    let mut c = Cursor::new(&tail[n - 28..n - 8]);
    let start = c.u64().ok()?;
    (start > 0 && start < file_len).then_some(start)
}

/// The header of a chunk record at the start of `head` (at least its first 40-odd bytes):
/// its time range, or why it is implausible (a damaged size field).
pub fn chunk_header(head: &[u8], record_len: u64) -> Result<(u64, u64), String> {
    let mut c = Cursor::new(head);
    let (start_ns, end_ns, uncompressed) = (c.u64()?, c.u64()?, c.u64()?);
    if uncompressed > MAX_CHUNK_BYTES || uncompressed > record_len.saturating_mul(MAX_CHUNK_RATIO).saturating_add(1 << 16) {
        return Err(format!("claims {uncompressed} uncompressed bytes from {record_len}"));
    }
    Ok((start_ns, end_ns))
}

/// The records of a chunk body, decompressed.
pub fn chunk_records(body: &[u8]) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let mut c = Cursor::new(body);
    let (_start, _end, uncompressed, _crc) = (c.u64()?, c.u64()?, c.u64()?, c.u32()?);
    let compression = c.string()?;
    let n = usize::try_from(c.u64()?).map_err(|e| e.to_string())?;
    let data = c.take(n)?;
    if uncompressed > MAX_CHUNK_BYTES {
        return Err(format!("a chunk claims {uncompressed} uncompressed bytes"));
    }
    let mut out = Vec::with_capacity(uncompressed as usize);
    match compression.as_str() {
        "" => out.extend_from_slice(data),
        "zstd" => {
            let d = ruzstd::decoding::StreamingDecoder::new(data).map_err(|e| format!("zstd: {e}"))?;
            d.take(uncompressed + 1).read_to_end(&mut out).map_err(|e| format!("zstd: {e}"))?;
        }
        "lz4" => {
            let d = lz4_flex::frame::FrameDecoder::new(data);
            d.take(uncompressed + 1).read_to_end(&mut out).map_err(|e| format!("lz4: {e}"))?;
        }
        other => return Err(format!("a chunk compressed with '{other}', which gsnav does not read")),
    }
    if out.len() as u64 != uncompressed {
        return Err(format!("a chunk decompressed to {} bytes, its header says {uncompressed}", out.len()));
    }
    Ok(out)
}

/// The channels and messages of a decompressed chunk.
pub fn chunk_messages(
    records_bytes: &[u8],
    channels: &mut BTreeMap<u16, ChannelRec>,
    schemas: &mut BTreeMap<u16, SchemaRec>,
) -> Result<Vec<RawMessage>, String> {
    let mut out = Vec::new();
    for (op, body) in records(records_bytes) {
        match op {
            OP_SCHEMA => {
                let s = parse_schema(body)?;
                schemas.insert(s.id, s);
            }
            OP_CHANNEL => {
                let ch = parse_channel(body)?;
                channels.insert(ch.id, ch);
            }
            OP_MESSAGE => {
                let mut c = Cursor::new(body);
                let (channel_id, _seq, log_time_ns, _publish) = (c.u16()?, c.u32()?, c.u64()?, c.u64()?);
                out.push(RawMessage { channel_id, log_time_ns, data: c.rest().to_vec() });
            }
            _ => {}
        }
    }
    Ok(out)
}
