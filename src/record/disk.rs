//! The file under the mcap writer. What the writer produces between two
//! flushes goes to disk in one positioned write, followed by a provisional
//! tail: data end, a summary (schemas, channels, chunk indexes, statistics)
//! and the footer. After every chunk the file is therefore a complete,
//! indexed MCAP file that every reader opens, also after SIGKILL: rosbags
//! needs the footer, and an index once messages are not in log-time order
//! (a vibration batch starts before its tick). The next write overwrites the
//! tail; [`DiskFile::finish`] replaces it with the mcap writer's own summary.
//!
//! A provisional summary has no metadata index, so it never carries the
//! `rosbag2` record: that is how `info` and `repair` tell it from a
//! finished file. The writes themselves, and why a SIGKILL does not cut
//! them short, are in [`super::disk_io`].

use super::disk_io::{FileIo, SyncMode};
use binrw::BinWrite;
use mcap::records::{op, ChunkIndex, Footer, Record, SchemaHeader, Statistics};
use std::collections::BTreeMap;
use std::io::{self, Cursor, Seek, SeekFrom, Write};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Schema and channel records of the open file, as the summary repeats
/// them. Filled by the bag writer (the mcap writer puts them inside
/// compressed chunks, out of this file's sight).
#[derive(Debug, Clone, Default)]
pub(crate) struct ChannelRecords(Arc<Mutex<Records>>);

#[derive(Debug, Default)]
struct Records {
    bytes: Vec<u8>,
    schemas: Vec<u16>,
    channels: u32,
}

fn record(out: &mut Vec<u8>, opcode: u8, body: impl FnOnce(&mut Cursor<&mut Vec<u8>>)) {
    out.push(opcode);
    let len_at = out.len();
    out.extend_from_slice(&[0; 8]);
    let start = out.len();
    let mut c = Cursor::new(&mut *out);
    c.set_position(start as u64);
    body(&mut c);
    let len = (out.len() - start) as u64;
    out[len_at..len_at + 8].copy_from_slice(&len.to_le_bytes());
}

impl ChannelRecords {
    /// Adds a schema record unless `id` is already there (the mcap writer shares a schema between topics).
    pub fn add_schema(&self, id: u16, name: &str, encoding: &str, data: &[u8]) {
        let mut r = self.0.lock().expect("channel records");
        if r.schemas.contains(&id) {
            return;
        }
        r.schemas.push(id);
        let header = SchemaHeader {
            id,
            name: name.into(),
            encoding: encoding.into(),
        };
        record(&mut r.bytes, op::SCHEMA, |c| {
            header.write_le(c).expect("schema header to memory");
            let _ = c.write_all(&(data.len() as u32).to_le_bytes());
            let _ = c.write_all(data);
        });
    }

    pub fn add_channel(&self, channel: &mcap::records::Channel) {
        let mut r = self.0.lock().expect("channel records");
        r.channels += 1;
        record(&mut r.bytes, op::CHANNEL, |c| {
            channel.write_le(c).expect("channel to memory")
        });
    }
}

/// The output file: buffered between flushes, a valid MCAP file after each.
pub(crate) struct DiskFile {
    io: FileIo,
    /// Written by the mcap writer since the last flush.
    pending: Vec<u8>,
    /// Bytes of the data section on disk (the provisional tail follows).
    committed: u64,
    /// Length of the provisional tail on disk after `committed` (the tail
    /// itself is kept where it is written, to undo a failed commit).
    tail_len: usize,
    /// Bytes on disk, for size splitting (shared with the bag writer).
    size: Arc<AtomicU64>,
    sync: bool,
    records: ChannelRecords,
    chunk_indexes: Vec<u8>,
    stats: Statistics,
}

impl DiskFile {
    pub fn new(io: FileIo, size: Arc<AtomicU64>, sync: bool, records: ChannelRecords) -> Self {
        DiskFile {
            io,
            pending: Vec::with_capacity(1 << 16),
            committed: 0,
            tail_len: 0,
            size,
            sync,
            records,
            chunk_indexes: Vec::new(),
            stats: Statistics::default(),
        }
    }

    /// Indexes the chunks and message indexes in `pending` (at file offset `committed`).
    fn index_pending(&mut self) {
        let mut i = 0usize;
        let buf = &self.pending;
        while i + 9 <= buf.len() {
            let opcode = buf[i];
            let len = u64::from_le_bytes(buf[i + 1..i + 9].try_into().expect("8 bytes")) as usize;
            let Some(body) = buf.get(i + 9..i + 9 + len) else { break };
            let offset = self.committed + i as u64;
            match opcode {
                op::CHUNK => {
                    if let Ok(Record::Chunk { header, .. }) = mcap::parse_record(op::CHUNK, body) {
                        self.stats.chunk_count += 1;
                        let index = ChunkIndex {
                            message_start_time: header.message_start_time,
                            message_end_time: header.message_end_time,
                            chunk_start_offset: offset,
                            chunk_length: 9 + len as u64,
                            message_index_offsets: BTreeMap::new(),
                            message_index_length: 0,
                            compression: header.compression,
                            compressed_size: header.compressed_size,
                            uncompressed_size: header.uncompressed_size,
                        };
                        // Message indexes follow their chunk: finish its index record there.
                        let mut j = i + 9 + len;
                        let mut index = index;
                        let mut chunk_messages = 0;
                        while j + 9 + 6 <= buf.len() && buf[j] == op::MESSAGE_INDEX {
                            let l = u64::from_le_bytes(buf[j + 1..j + 9].try_into().expect("8 bytes")) as usize;
                            if j + 9 + l > buf.len() {
                                break;
                            }
                            let channel = u16::from_le_bytes([buf[j + 9], buf[j + 10]]);
                            let entries_bytes = u32::from_le_bytes(buf[j + 11..j + 15].try_into().expect("4 bytes"));
                            let n = u64::from(entries_bytes) / 16;
                            index.message_index_offsets.insert(channel, self.committed + j as u64);
                            index.message_index_length += 9 + l as u64;
                            *self.stats.channel_message_counts.entry(channel).or_default() += n;
                            self.stats.message_count += n;
                            chunk_messages += n;
                            j += 9 + l;
                        }
                        if chunk_messages > 0 {
                            let s = &mut self.stats;
                            if s.message_count == chunk_messages {
                                (s.message_start_time, s.message_end_time) =
                                    (index.message_start_time, index.message_end_time);
                            }
                            s.message_start_time = s.message_start_time.min(index.message_start_time);
                            s.message_end_time = s.message_end_time.max(index.message_end_time);
                        }
                        record(&mut self.chunk_indexes, op::CHUNK_INDEX, |c| {
                            index.write_le(c).expect("chunk index to memory")
                        });
                        i = j;
                        continue;
                    }
                }
                op::ATTACHMENT => self.stats.attachment_count += 1,
                op::METADATA => self.stats.metadata_count += 1,
                _ => {}
            }
            i += 9 + len;
        }
    }

    /// Appends to `out` the provisional tail for a data section ending at `data_end`.
    fn build_tail(&self, data_end: u64, out: &mut Vec<u8>) {
        let base = out.len();
        record(out, op::DATA_END, |c| {
            let _ = c.write_all(&0u32.to_le_bytes());
        });
        let summary_start = data_end + (out.len() - base) as u64;
        let (schemas, channels) = {
            let r = self.records.0.lock().expect("channel records");
            out.extend_from_slice(&r.bytes);
            (r.schemas.len() as u16, r.channels)
        };
        out.extend_from_slice(&self.chunk_indexes);
        let stats = Statistics {
            schema_count: schemas,
            channel_count: channels,
            ..self.stats.clone()
        };
        record(out, op::STATISTICS, |c| {
            stats.write_le(c).expect("statistics to memory")
        });
        let footer = Footer {
            summary_start,
            summary_offset_start: 0,
            summary_crc: 0,
        };
        record(out, op::FOOTER, |c| footer.write_le(c).expect("footer to memory"));
        out.extend_from_slice(mcap::MAGIC);
    }

    /// Completes the file with what the mcap writer wrote at `finish` (data end, summary, footer).
    pub fn finish(mut self) -> io::Result<()> {
        let n = self.pending.len();
        // The footer makes the file complete: always worth a sync, and
        // the answer says it is on disk (the chunks' before it, too).
        self.io.commit(&self.pending, n, SyncMode::Before)?;
        self.size.store(self.committed + n as u64, Ordering::Relaxed);
        Ok(())
    }
}

impl Write for DiskFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.pending.extend_from_slice(buf);
        Ok(buf.len())
    }

    /// Called by the mcap writer after each chunk: commits it with a fresh provisional tail.
    fn flush(&mut self) -> io::Result<()> {
        let data_len = self.pending.len();
        self.index_pending();
        // The tail goes right after the data, and both go in one commit (a failed one leaves the
        // file as it was: see `FileIo::commit`).
        let mut pending = std::mem::take(&mut self.pending);
        self.build_tail(self.committed + data_len as u64, &mut pending);
        let sync = if self.sync { SyncMode::After } else { SyncMode::Never };
        let r = self.io.commit(&pending, data_len, sync);
        let tail_len = pending.len() - data_len;
        pending.truncate(data_len);
        self.pending = pending;
        r?;
        self.committed += data_len as u64;
        self.pending.clear();
        self.tail_len = tail_len;
        self.size
            .store(self.committed + self.tail_len as u64, Ordering::Relaxed);
        Ok(())
    }
}

impl Seek for DiskFile {
    /// The mcap writer only asks for its position (buffered chunks, seeking disabled).
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        match pos {
            SeekFrom::Current(0) => Ok(self.committed + self.pending.len() as u64),
            _ => Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "the bag file is written in order",
            )),
        }
    }
    fn stream_position(&mut self) -> io::Result<u64> {
        Ok(self.committed + self.pending.len() as u64)
    }
}
