//! The walk over one file's records that every bag reader uses (`info`,
//! `export`, `repair`, `replay`). Nothing read from the file is believed
//! before it is bounded: a record length by the bytes left in the file (or
//! chunk), a chunk's uncompressed size by what its compression can produce
//! from its compressed bytes, and a chunk's content by its CRC. A damaged
//! region becomes a [`Damage`] (its offset and what was wrong) and the walk
//! goes on at the next record it can find; the decompression is done here,
//! growing with the bytes actually produced, so a header that claims
//! petabytes costs nothing.

use mcap::records::{op, Channel, ChunkHeader, Record, SchemaHeader};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fmt;
use std::io::Read;

/// One damaged region of a file: where it starts and what was wrong.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Damage {
    /// Byte offset in the file of the record (or chunk) found damaged.
    pub offset: u64,
    pub what: String,
}

impl fmt::Display for Damage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "at byte {}: {}", self.offset, self.what)
    }
}

/// How a walk ended.
#[derive(Debug, Default)]
pub(crate) struct Walk {
    /// The data end record was reached.
    pub data_end: bool,
    /// Why the walk stopped before a data end record (a cut file).
    pub cut: Option<String>,
    /// Damaged regions skipped, in file order.
    pub damage: Vec<Damage>,
}

/// What [`walk`] does at damage: skip it, or stop with it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum OnDamage {
    Skip,
    Stop,
}

/// A walk stopped by damage ([`OnDamage::Stop`]) or by the caller.
pub(crate) enum Stopped<E> {
    Damage(Damage),
    Caller(E),
}

/// The largest decompression ratio each chunk compression can reach: zstd
/// blocks decode to at most 128 KiB from at least 4 bytes (an RLE block),
/// an LZ4 sequence expands at most 255-fold per length byte.
fn max_uncompressed(compression: &str, compressed: u64) -> Option<u64> {
    match compression {
        "" => Some(compressed),
        "zstd" => compressed.checked_mul(1 << 15),
        "lz4" => compressed.checked_mul(256)?.checked_add(64),
        _ => None,
    }
}

/// What the summary section of a file offers the walk: where records start
/// (to resume after damage) and the schemas and channels (for messages
/// whose own channel record was in a lost chunk).
#[derive(Debug, Default)]
pub(crate) struct SummaryView {
    /// The summary's CRC checked out (or was not written) and it parsed whole.
    pub intact: bool,
    /// Metadata index names (the writer's `rosbag2` record marks a finished file).
    pub metadata_names: Vec<String>,
    /// Offsets of the data-section records the summary indexes, ascending.
    pub starts: Vec<u64>,
    pub schemas: BTreeMap<u16, (SchemaHeader, Vec<u8>)>,
    pub channels: BTreeMap<u16, Channel>,
    /// Start of the summary section (the data section ends before it).
    pub data_limit: usize,
}

/// Reads the footer and summary section of `buf`, if it has them.
pub(crate) fn summary(buf: &[u8]) -> SummaryView {
    let mut s = SummaryView {
        data_limit: buf.len(),
        ..Default::default()
    };
    // Footer record (opcode, length 20, summary start, summary offset start, CRC) + magic.
    const TAIL: usize = 1 + 8 + 20 + 8;
    if buf.len() < 8 + TAIL || buf[buf.len() - 8..] != *mcap::MAGIC {
        return s;
    }
    let foot = buf.len() - TAIL;
    if buf[foot] != op::FOOTER || u64_at(buf, foot + 1) != Some(20) {
        return s;
    }
    let Some(start) = u64_at(buf, foot + 9) else { return s };
    let crc = u32::from_le_bytes(buf[foot + 25..foot + 29].try_into().expect("4 bytes"));
    if start == 0 || start < 8 || start > foot as u64 {
        return s;
    }
    let start = start as usize;
    // The CRC covers the summary up to and including the footer's offset fields.
    if crc != 0 && crc32fast::hash(&buf[start..foot + 25]) != crc {
        return s;
    }
    let mut pos = start;
    let mut starts = Vec::new();
    while pos < foot {
        let Some((opcode, body, next)) = frame(buf, pos, foot) else {
            return s;
        };
        match opcode {
            op::CHUNK_INDEX | op::METADATA_INDEX | op::ATTACHMENT_INDEX | op::SCHEMA | op::CHANNEL => {
                match mcap::read::parse_record(opcode, body) {
                    Ok(Record::ChunkIndex(c)) => starts.push(c.chunk_start_offset),
                    Ok(Record::MetadataIndex(m)) => {
                        starts.push(m.offset);
                        s.metadata_names.push(m.name);
                    }
                    Ok(Record::AttachmentIndex(a)) => starts.push(a.offset),
                    Ok(Record::Schema { header, data }) => {
                        s.schemas.insert(header.id, (header, data.into_owned()));
                    }
                    Ok(Record::Channel(c)) => {
                        s.channels.insert(c.id, c);
                    }
                    _ => return s,
                }
            }
            _ => {}
        }
        pos = next;
    }
    starts.retain(|&o| o >= 8 && o < start as u64);
    starts.sort_unstable();
    starts.dedup();
    s.starts = starts;
    s.data_limit = start;
    s.intact = true;
    s
}

fn u64_at(buf: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(buf.get(at..at.checked_add(8)?)?.try_into().ok()?))
}

/// The record at `pos` of `buf[..limit]`: opcode, body, next position; `None`
/// when its header or body does not fit.
fn frame(buf: &[u8], pos: usize, limit: usize) -> Option<(u8, &[u8], usize)> {
    let opcode = *buf.get(pos)?;
    let len = u64_at(buf, pos + 1)?;
    let body = pos + 9;
    let end = (body as u64).checked_add(len)?;
    if end > limit as u64 {
        return None;
    }
    Some((opcode, &buf[body..end as usize], end as usize))
}

/// A chunk's header checks against its record: the compressed bytes fill the
/// record exactly, the compression is known and the uncompressed size is one
/// it can produce.
fn chunk_header(body: &[u8]) -> Result<(ChunkHeader, &[u8]), String> {
    let (header, data) = match mcap::read::parse_record(op::CHUNK, body) {
        Ok(Record::Chunk { header, data }) => (header, data),
        Ok(_) => unreachable!("parse_record(CHUNK) gives a chunk"),
        Err(e) => return Err(format!("chunk header unreadable ({e})")),
    };
    let Cow::Borrowed(data) = data else {
        unreachable!("parse_record borrows")
    };
    let fixed = 8 + 8 + 8 + 4 + 4 + header.compression.len() as u64 + 8;
    if fixed + header.compressed_size != body.len() as u64 {
        return Err(format!(
            "chunk of {} bytes claims {} compressed bytes",
            body.len(),
            header.compressed_size
        ));
    }
    match max_uncompressed(&header.compression, header.compressed_size) {
        None => Err(format!(
            "chunk compression {:?} is not one MCAP defines",
            header.compression
        )),
        Some(max) if header.uncompressed_size > max => Err(format!(
            "chunk claims {} uncompressed bytes, more than {} {} bytes can hold",
            header.uncompressed_size,
            header.compressed_size,
            if header.compression.is_empty() {
                "uncompressed"
            } else {
                &header.compression
            }
        )),
        Some(_) => Ok((header, data)),
    }
}

/// Decompresses a checked chunk into `out` (cleared first), growing with
/// what the decoder produces; exactly `uncompressed_size` bytes must come out
/// and match the CRC when one was written.
fn decompress(header: &ChunkHeader, data: &[u8], out: &mut Vec<u8>) -> Result<(), String> {
    out.clear();
    let want = header.uncompressed_size;
    // Fallible: a size this process cannot hold is the chunk's error, not an abort.
    usize::try_from(want)
        .ok()
        .and_then(|n| out.try_reserve_exact(n).ok())
        .ok_or_else(|| format!("chunk claims {want} uncompressed bytes, more than this process can allocate"))?;
    let mut decoder: Box<dyn Read + '_> = match header.compression.as_str() {
        "" => Box::new(data),
        "zstd" => Box::new(
            zstd::stream::read::Decoder::with_buffer(data).map_err(|e| format!("chunk does not decompress ({e})"))?,
        ),
        "lz4" => Box::new(lz4::Decoder::new(data).map_err(|e| format!("chunk does not decompress ({e})"))?),
        other => return Err(format!("chunk compression {other:?} is not one MCAP defines")),
    };
    // Never more than claimed (the buffer does not grow); then nothing may be left.
    let n = (&mut decoder)
        .take(want)
        .read_to_end(out)
        .map_err(|e| format!("chunk does not decompress ({e})"))? as u64;
    let more = decoder
        .read(&mut [0u8; 1])
        .map_err(|e| format!("chunk does not decompress ({e})"))?;
    if n != want || more != 0 {
        return Err(format!(
            "chunk decompresses to {} bytes, its header says {want}",
            if more != 0 { "more".to_string() } else { n.to_string() }
        ));
    }
    if header.uncompressed_crc != 0 && crc32fast::hash(out) != header.uncompressed_crc {
        return Err("chunk CRC mismatch (its bytes were damaged)".into());
    }
    Ok(())
}

/// Plausible start of a record the walk can resume at, at `q` of
/// `buf[..limit]`: a chunk whose header checks, a data end record, or an
/// attachment whose CRC checks.
fn resumes_at(buf: &[u8], q: usize, limit: usize) -> bool {
    let Some((opcode, body, _)) = frame(buf, q, limit) else {
        return false;
    };
    match opcode {
        op::CHUNK => chunk_header(body).is_ok(),
        op::DATA_END => body.len() == 4,
        op::ATTACHMENT => {
            matches!(mcap::read::parse_record(opcode, body), Ok(Record::Attachment { crc, .. }) if crc != 0)
        }
        _ => false,
    }
}

/// The next place after `from` where the walk can resume: a record start the
/// summary indexes, else the first plausible record found by search.
fn resume(buf: &[u8], from: usize, limit: usize, summary: &SummaryView) -> Option<usize> {
    let indexed = summary
        .starts
        .iter()
        .map(|&o| o as usize)
        .find(|&o| o > from && resumes_at(buf, o, limit));
    let searched = (from + 1..limit)
        .filter(|&q| matches!(buf[q], op::CHUNK | op::DATA_END | op::ATTACHMENT))
        .find(|&q| indexed.is_none_or(|i| q < i) && resumes_at(buf, q, limit));
    searched.or(indexed)
}

/// Opcodes the MCAP specification defines; others below 0x80 (the range
/// reserved for it) can only be damage.
fn is_defined(opcode: u8) -> bool {
    (op::HEADER..=op::DATA_END).contains(&opcode) || opcode >= 0x80
}

/// Walks the data section of `buf` (a whole file, starting with the magic),
/// calling `on` for every record in file order with chunks opened. A message
/// whose channel was not seen is preceded by its schema and channel from the
/// summary, or counted as damage when the summary lacks it.
pub(crate) fn walk<E>(
    buf: &[u8],
    summary: &SummaryView,
    on_damage: OnDamage,
    on: &mut dyn FnMut(Record<'_>) -> Result<(), E>,
) -> Result<Walk, Stopped<E>> {
    let mut w = Walk::default();
    if buf.len() < 8 || buf[..8] != *mcap::MAGIC {
        w.cut = Some(if buf.len() < 8 {
            format!("{} bytes, shorter than the MCAP magic", buf.len())
        } else {
            "does not start with the MCAP magic".into()
        });
        return Ok(w);
    }
    let limit = summary.data_limit;
    let mut seen_channels = vec![false; 1 << 16];
    let mut seen_schemas = vec![false; 1 << 16];
    let mut chunk = Vec::new();
    let mut pos = 8;
    loop {
        if pos >= limit {
            w.cut = Some(format!("ends at byte {pos} without a data end record"));
            return Ok(w);
        }
        let Some((opcode, body, next)) = frame(buf, pos, limit) else {
            // A record that does not fit: the cut end of the file, unless a
            // record further on shows that something follows.
            match resume(buf, pos, limit, summary) {
                Some(q) => {
                    let len = u64_at(buf, pos + 1).map_or("a cut length".into(), |l| l.to_string());
                    damaged(
                        on_damage,
                        &mut w,
                        pos,
                        format!(
                            "record (opcode 0x{:02x}) claims {len} bytes, {} are left; skipped {} bytes",
                            buf[pos],
                            (limit - pos).saturating_sub(9),
                            q - pos
                        ),
                    )?;
                    pos = q;
                    continue;
                }
                None => {
                    w.cut = Some(format!("cut at byte {pos}: its last record is incomplete"));
                    return Ok(w);
                }
            }
        };
        let lost = |w: &mut Walk, what: String| -> Result<usize, Stopped<E>> {
            damaged(on_damage, w, pos, what)?;
            Ok(next)
        };
        pos = match opcode {
            op::DATA_END => {
                w.data_end = true;
                return Ok(w);
            }
            // Indexes of the chunk before: the walk does not need them.
            op::MESSAGE_INDEX => next,
            op::CHUNK => match chunk_header(body).and_then(|(h, data)| decompress(&h, data, &mut chunk)) {
                Err(what) => lost(&mut w, what)?,
                Ok(()) => {
                    let mut at = 0;
                    while at < chunk.len() {
                        let Some((o, b, n)) = frame(&chunk, at, chunk.len()) else {
                            damaged(
                                on_damage,
                                &mut w,
                                pos,
                                format!("record at byte {at} of the chunk does not fit in it; rest of the chunk lost"),
                            )?;
                            break;
                        };
                        let r = emit(o, b, summary, &mut seen_schemas, &mut seen_channels, on)?;
                        if let Err(what) = r {
                            damaged(
                                on_damage,
                                &mut w,
                                pos,
                                format!("record at byte {at} of the chunk: {what}"),
                            )?;
                        }
                        at = n;
                    }
                    next
                }
            },
            o if !is_defined(o) => lost(
                &mut w,
                format!("unknown opcode 0x{o:02x} ({} bytes skipped)", body.len()),
            )?,
            // Data-section records only; a second header or a footer here is damage.
            op::HEADER if pos == 8 => next,
            op::HEADER | op::FOOTER => lost(&mut w, format!("opcode 0x{opcode:02x} inside the data section"))?,
            _ => match emit(opcode, body, summary, &mut seen_schemas, &mut seen_channels, on)? {
                Err(what) => lost(&mut w, what)?,
                Ok(()) => next,
            },
        };
    }
}

/// Records `what` at `offset`, or stops the walk with it.
fn damaged<E>(on_damage: OnDamage, w: &mut Walk, offset: usize, what: String) -> Result<(), Stopped<E>> {
    let d = Damage {
        offset: offset as u64,
        what,
    };
    match on_damage {
        OnDamage::Stop => Err(Stopped::Damage(d)),
        OnDamage::Skip => {
            w.damage.push(d);
            Ok(())
        }
    }
}

/// Parses one record and hands it on, with the summary's schema and channel
/// first for a message on a channel not yet seen. `Ok(Err)` is damage.
fn emit<E>(
    opcode: u8,
    body: &[u8],
    summary: &SummaryView,
    seen_schemas: &mut [bool],
    seen_channels: &mut [bool],
    on: &mut dyn FnMut(Record<'_>) -> Result<(), E>,
) -> Result<Result<(), String>, Stopped<E>> {
    let r = match mcap::read::parse_record(opcode, body) {
        Ok(r) => r,
        Err(e) => return Ok(Err(format!("opcode 0x{opcode:02x} record unreadable ({e})"))),
    };
    match &r {
        Record::Schema { header, .. } => seen_schemas[header.id as usize] = true,
        Record::Channel(c) => seen_channels[c.id as usize] = true,
        Record::Message { header, .. } if !seen_channels[header.channel_id as usize] => {
            let id = header.channel_id;
            let Some(c) = summary.channels.get(&id) else {
                return Ok(Err(format!("message on channel {id}, whose channel record was lost")));
            };
            if c.schema_id != 0 && !seen_schemas[c.schema_id as usize] {
                if let Some((h, data)) = summary.schemas.get(&c.schema_id) {
                    seen_schemas[c.schema_id as usize] = true;
                    on(Record::Schema {
                        header: h.clone(),
                        data: Cow::Borrowed(data),
                    })
                    .map_err(Stopped::Caller)?;
                }
            }
            seen_channels[id as usize] = true;
            on(Record::Channel(c.clone())).map_err(Stopped::Caller)?;
        }
        _ => {}
    }
    on(r).map_err(Stopped::Caller)?;
    Ok(Ok(()))
}
