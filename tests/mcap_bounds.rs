//! Issue 31: the vendored mcap crate never trusts a length or count from a
//! file before bounding it (patches/mcap/0002-bound-untrusted-lengths).
//! Each test crafts a small bag whose headers claim petabytes (a chunk's
//! uncompressed size, a record length, a string length, an index offset)
//! and asserts that every mcap reader the project uses returns an error:
//! no panic, no abort. The whole binary runs with its address space capped
//! at 1 GiB (RLIMIT_AS), so an allocation sized by a header fails here even
//! where overcommit would let it pass unnoticed.

use mcap::read::{ChunkFlattener, ChunkReader, LinearReader, Options};
use mcap::records::{op, AttachmentIndex, ChunkIndex, Record};
use mcap::{McapError, MessageStream, Summary};
use std::collections::BTreeMap;
use std::io::Cursor;
use std::sync::Once;

/// Far more than any test here needs, far less than any header claims.
const ADDRESS_SPACE: u64 = 1 << 30;
/// 4 PiB.
const PETABYTES: u64 = 1 << 52;

fn cap_address_space() {
    static CAP: Once = Once::new();
    CAP.call_once(|| {
        let lim = libc::rlimit {
            rlim_cur: ADDRESS_SPACE,
            rlim_max: ADDRESS_SPACE,
        };
        assert_eq!(
            unsafe { libc::setrlimit(libc::RLIMIT_AS, &lim) },
            0,
            "setrlimit(RLIMIT_AS)"
        );
    });
}

fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![opcode];
    r.extend_from_slice(&(body.len() as u64).to_le_bytes());
    r.extend_from_slice(body);
    r
}

fn string(s: &str) -> Vec<u8> {
    let mut b = (s.len() as u32).to_le_bytes().to_vec();
    b.extend_from_slice(s.as_bytes());
    b
}

fn header_record() -> Vec<u8> {
    record(op::HEADER, &[string("ros2"), string("mcap_bounds")].concat())
}

fn channel_body(topic: &[u8]) -> Vec<u8> {
    let mut b = 1u16.to_le_bytes().to_vec(); // id
    b.extend_from_slice(&0u16.to_le_bytes()); // no schema
    b.extend_from_slice(topic);
    b.extend_from_slice(&string("cdr"));
    b.extend_from_slice(&0u32.to_le_bytes()); // empty metadata map
    b
}

fn message_body(data: &[u8]) -> Vec<u8> {
    let mut b = 1u16.to_le_bytes().to_vec(); // channel
    b.extend_from_slice(&7u32.to_le_bytes()); // sequence
    b.extend_from_slice(&5u64.to_le_bytes()); // log time
    b.extend_from_slice(&5u64.to_le_bytes()); // publish time
    b.extend_from_slice(data);
    b
}

/// A zstd frame holding `data` as one raw block: valid zstd, built without a
/// compressor (frame header: single segment, 1-byte content size).
fn zstd_raw(data: &[u8]) -> Vec<u8> {
    assert!(data.len() <= 255);
    let mut f = vec![0x28, 0xB5, 0x2F, 0xFD, 0x20, data.len() as u8];
    let block = ((data.len() as u32) << 3) | 1; // raw, last block
    f.extend_from_slice(&block.to_le_bytes()[..3]);
    f.extend_from_slice(data);
    f
}

/// A chunk record: `declared_uncompressed` is the header's claim, `data`
/// the records field as stored.
fn chunk_record(compression: &str, declared_uncompressed: u64, data: &[u8]) -> Vec<u8> {
    let mut b = 5u64.to_le_bytes().to_vec(); // start time
    b.extend_from_slice(&5u64.to_le_bytes()); // end time
    b.extend_from_slice(&declared_uncompressed.to_le_bytes());
    b.extend_from_slice(&0u32.to_le_bytes()); // no CRC
    b.extend_from_slice(&string(compression));
    b.extend_from_slice(&(data.len() as u64).to_le_bytes());
    b.extend_from_slice(data);
    record(op::CHUNK, &b)
}

/// Magic, header, `data` records, data end, `summary` records (if any),
/// footer, magic.
fn bag(data: &[Vec<u8>], summary: &[Vec<u8>]) -> Vec<u8> {
    let mut f = mcap::MAGIC.to_vec();
    f.extend_from_slice(&header_record());
    for r in data {
        f.extend_from_slice(r);
    }
    f.extend_from_slice(&record(op::DATA_END, &0u32.to_le_bytes()));
    let summary_start = if summary.is_empty() { 0 } else { f.len() as u64 };
    for r in summary {
        f.extend_from_slice(r);
    }
    let mut footer = summary_start.to_le_bytes().to_vec();
    footer.extend_from_slice(&0u64.to_le_bytes()); // no summary offsets
    footer.extend_from_slice(&0u32.to_le_bytes()); // no CRC
    f.extend_from_slice(&record(op::FOOTER, &footer));
    f.extend_from_slice(mcap::MAGIC);
    f
}

/// The records of one message on channel 1, as a chunk holds them.
fn chunk_content(data: &[u8]) -> Vec<u8> {
    [
        record(op::CHANNEL, &channel_body(&string("/t"))),
        record(op::MESSAGE, &message_body(data)),
    ]
    .concat()
}

/// Drains an iterator of results: the messages (or records) before the
/// first error, and that error.
fn drain<T>(it: impl Iterator<Item = Result<T, McapError>>) -> (usize, Option<McapError>) {
    let mut n = 0;
    for r in it {
        match r {
            Ok(_) => n += 1,
            Err(e) => return (n, Some(e)),
        }
    }
    (n, None)
}

/// Every data-section reader the project uses (and the ones it may switch
/// to), run over `bag` to its end: each one's messages and first error.
fn data_readers(bag: &[u8]) -> Vec<(&'static str, usize, Option<McapError>)> {
    cap_address_space();
    let mut out = Vec::new();
    // record::read::scan: the flattened data section.
    let (n, e) = match ChunkFlattener::new_with_options(bag, Options::IgnoreEndMagic.into()) {
        Ok(it) => drain(it.filter(|r| !matches!(r, Ok(r) if r.opcode() != op::MESSAGE))),
        Err(e) => (0, Some(e)),
    };
    out.push(("ChunkFlattener", n, e));
    let (n, e) = match MessageStream::new(bag) {
        Ok(it) => drain(it),
        Err(e) => (0, Some(e)),
    };
    out.push(("MessageStream", n, e));
    // Chunks whole, then each chunk's records (what Summary::stream_chunk does).
    let mut n = 0;
    let mut err = None;
    match LinearReader::new(bag) {
        Ok(records) => {
            for r in records {
                match r {
                    Ok(Record::Chunk { header, data }) => match ChunkReader::new(header, &data) {
                        Ok(it) => {
                            let (m, e) = drain(it.filter(|r| !matches!(r, Ok(r) if r.opcode() != op::MESSAGE)));
                            n += m;
                            if e.is_some() {
                                err = e;
                                break;
                            }
                        }
                        Err(e) => {
                            err = Some(e);
                            break;
                        }
                    },
                    Ok(Record::Message { .. }) => n += 1,
                    Ok(_) => {}
                    Err(e) => {
                        err = Some(e);
                        break;
                    }
                }
            }
        }
        Err(e) => err = Some(e),
    }
    out.push(("LinearReader + ChunkReader", n, err));
    // The sans-io reader as a std::io::Read drives it: it sizes its buffer by
    // the reader's read requests before any byte arrives.
    let (n, e) = drain(mcap::io::MessageReader::new(Cursor::new(bag)));
    out.push(("io::MessageReader", n, e));
    out
}

/// Every data-section reader fails on `bag` (after `before` messages).
#[track_caller]
fn assert_all_fail(bag: &[u8], before: usize, what: impl Fn(&McapError) -> bool) {
    for (reader, n, e) in data_readers(bag) {
        let e = e.unwrap_or_else(|| panic!("{reader}: read a damaged bag without an error"));
        assert!(what(&e), "{reader}: unexpected error {e:?}");
        assert_eq!(n, before, "{reader}: messages before the error");
    }
}

#[test]
fn an_intact_crafted_bag_reads_whole_with_every_reader() {
    // The control: the helpers build valid MCAP, so the errors below come
    // from the damage alone.
    let content = chunk_content(b"payload");
    let zstd = chunk_record("zstd", content.len() as u64, &zstd_raw(&content));
    let plain = chunk_record("", content.len() as u64, &content);
    for chunk in [zstd, plain] {
        let bag = bag(&[chunk], &[]);
        for (reader, n, e) in data_readers(&bag) {
            assert!(e.is_none(), "{reader}: {e:?}");
            assert_eq!(n, 1, "{reader}");
        }
    }
}

#[test]
fn a_record_in_a_zstd_chunk_claiming_petabytes_is_an_error() {
    // Issue 31's abort: `memory allocation of 4246963759291834923 bytes
    // failed` in decompress_inner. The chunk's sizes are true; the message
    // record inside claims 4 PiB (then one byte short of u64::MAX, where the
    // old reader overflowed into "capacity overflow").
    for claim in [PETABYTES, u64::MAX - 4] {
        let mut content = record(op::CHANNEL, &channel_body(&string("/t")));
        content.push(op::MESSAGE);
        content.extend_from_slice(&claim.to_le_bytes());
        content.extend_from_slice(&message_body(b"x"));
        let chunk = chunk_record("zstd", content.len() as u64, &zstd_raw(&content));
        assert_all_fail(&bag(&[chunk], &[]), 0, |e| {
            matches!(e, McapError::UnexpectedEoc | McapError::RecordTooLarge { .. })
        });
    }
}

#[test]
fn a_chunk_claiming_petabytes_uncompressed_is_an_error() {
    // More than a zstd or lz4 chunk of that compressed size can decode to.
    let content = chunk_content(b"payload");
    for compression in ["zstd", "lz4"] {
        let chunk = chunk_record(compression, PETABYTES, &zstd_raw(&content));
        assert_all_fail(
            &bag(&[chunk], &[]),
            0,
            |e| matches!(e, McapError::ChunkTooLarge(n) if *n == PETABYTES),
        );
    }
    // With a petabyte record inside as well.
    let mut content = record(op::CHANNEL, &channel_body(&string("/t")));
    content.push(op::MESSAGE);
    content.extend_from_slice(&PETABYTES.to_le_bytes());
    let chunk = chunk_record("zstd", PETABYTES, &zstd_raw(&content));
    assert_all_fail(&bag(&[chunk], &[]), 0, |e| matches!(e, McapError::ChunkTooLarge(_)));
}

#[test]
fn a_record_running_past_its_uncompressed_chunk_is_an_error() {
    // The old reader read on past the chunk (and wrapped its count of the
    // chunk's bytes left).
    let mut content = record(op::CHANNEL, &channel_body(&string("/t")));
    content.push(op::MESSAGE);
    content.extend_from_slice(&1000u64.to_le_bytes());
    content.extend_from_slice(&message_body(b"x"));
    let chunk = chunk_record("", content.len() as u64, &content);
    assert_all_fail(&bag(&[chunk], &[]), 0, |e| matches!(e, McapError::UnexpectedEoc));
}

#[test]
fn a_file_record_claiming_petabytes_is_an_error() {
    // An unknown record after one intact message. u64::MAX - 4 overflowed
    // opcode + length; 4 PiB made the std::io reader size its buffer by it.
    let content = chunk_content(b"payload");
    for claim in [PETABYTES, u64::MAX - 4] {
        let chunk = chunk_record("", content.len() as u64, &content);
        let mut damaged = vec![0x80];
        damaged.extend_from_slice(&claim.to_le_bytes());
        damaged.extend_from_slice(&[0; 16]);
        let bag = bag(&[chunk, damaged], &[]);
        assert_all_fail(&bag, 1, |e| {
            matches!(e, McapError::UnexpectedEof | McapError::RecordTooLarge { .. })
        });
    }
}

#[test]
fn a_string_claiming_4_gib_is_an_error() {
    // A channel topic whose length is u32::MAX: binrw reserved all of it.
    let mut topic = u32::MAX.to_le_bytes().to_vec();
    topic.extend_from_slice(b"/t");
    let channel = record(op::CHANNEL, &channel_body(&topic));
    assert_all_fail(&bag(&[channel], &[]), 0, |e| matches!(e, McapError::Parse(_)));
}

#[test]
fn a_chunk_compression_string_longer_than_its_chunk_is_an_error() {
    // foxglove/mcap PR 1823 (already in 0.26.0, kept as a regression test).
    let content = chunk_content(b"payload");
    let mut chunk = chunk_record("zstd", content.len() as u64, &zstd_raw(&content));
    // The compression length: after opcode, length, 2 times, size and CRC.
    chunk[1 + 8 + 28..1 + 8 + 32].copy_from_slice(&0x6400_0000u32.to_le_bytes());
    assert_all_fail(&bag(&[chunk], &[]), 0, |e| {
        matches!(e, McapError::BadChunkLength { .. } | McapError::Parse(_))
    });
}

#[test]
fn an_attachment_shorter_than_its_header_and_crc_is_an_error() {
    // No room for the CRC after the header: the old parse_record sliced
    // body[header_len..len - 4] and panicked.
    let mut body = 5u64.to_le_bytes().to_vec();
    body.extend_from_slice(&5u64.to_le_bytes());
    body.extend_from_slice(&string("a"));
    body.extend_from_slice(&string("b"));
    body.extend_from_slice(&0u64.to_le_bytes()); // data length
    let attachment = record(op::ATTACHMENT, &body);
    let is_length = |e: &McapError| matches!(e, McapError::BadAttachmentLength { .. });
    assert!(is_length(&mcap::parse_record(op::ATTACHMENT, &body).unwrap_err()));
    let bag = bag(&[attachment], &[]);
    for (reader, _, e) in data_readers(&bag) {
        // MessageStream and the io reader skip attachments unparsed.
        if let Some(e) = e {
            assert!(is_length(&e), "{reader}: {e:?}");
        }
    }
    let (_, e) = drain(LinearReader::new(&bag).unwrap());
    assert!(e.as_ref().is_some_and(is_length), "{e:?}");
}

#[test]
fn a_summary_string_claiming_4_gib_is_an_error() {
    // Summary::read (record::read::finalized): a schema name of u32::MAX bytes.
    cap_address_space();
    let mut schema = 1u16.to_le_bytes().to_vec();
    schema.extend_from_slice(&u32::MAX.to_le_bytes());
    schema.extend_from_slice(b"std_msgs/msg/Empty");
    let bag = bag(&[], &[record(op::SCHEMA, &schema)]);
    assert!(matches!(Summary::read(&bag), Err(McapError::Parse(_))));
}

#[test]
fn summary_indexes_pointing_past_the_file_are_errors() {
    // Offsets and lengths near u64::MAX: the old sums wrapped and the slices
    // panicked.
    cap_address_space();
    let content = chunk_content(b"payload");
    let bag = bag(&[chunk_record("", content.len() as u64, &content)], &[]);
    let chunk_index = |start: u64, length: u64| ChunkIndex {
        message_start_time: 5,
        message_end_time: 5,
        chunk_start_offset: start,
        chunk_length: length,
        message_index_offsets: BTreeMap::from([(1, u64::MAX - 2)]),
        message_index_length: 0,
        compression: String::new(),
        compressed_size: 0,
        uncompressed_size: 0,
    };
    let summary = Summary::default();
    for (start, length) in [(u64::MAX - 4, 16), (8, u64::MAX), (u64::MAX, 0), (30, 2)] {
        let index = chunk_index(start, length);
        assert!(
            matches!(summary.stream_chunk(&bag, &index), Err(McapError::BadIndex)),
            "{start} {length}"
        );
        let entry = mcap::records::MessageIndexEntry { log_time: 5, offset: 0 };
        assert!(matches!(
            summary.seek_message(&bag, &index, &entry),
            Err(McapError::BadIndex)
        ));
        assert!(matches!(
            summary.read_message_indexes(&bag, &index),
            Err(McapError::BadIndex)
        ));
        let attachment = AttachmentIndex {
            offset: start,
            length,
            log_time: 5,
            create_time: 5,
            data_size: 0,
            name: String::new(),
            media_type: String::new(),
        };
        // A range inside the file that holds no record is a read error instead.
        assert!(mcap::read::attachment(&bag, &attachment).is_err());
        let metadata = mcap::records::MetadataIndex {
            offset: start,
            length,
            name: String::new(),
        };
        assert!(mcap::read::metadata(&bag, &metadata).is_err());
    }
}
