//! TFRecord framing: `u64 LE length | u32 masked_crc32c(length bytes) | data | u32 masked_crc32c(data)`.
//!
//! Both checksums are verified on read and written on write. The reader streams one record at a
//! time (bounded memory) and reports every defect with the file, the record index and the byte
//! offset at which the record starts.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use crate::error::{Result, SceneError};
use crate::shard::RecordFilter;

/// Records larger than this are rejected as corrupt rather than allocated (a WOMD scenario is
/// about 1 MB; a garbage length field could otherwise ask for exabytes).
pub const MAX_RECORD_BYTES: u64 = 1 << 30;

const MASK_DELTA: u32 = 0xA282_EAD8;

/// The TFRecord checksum: CRC-32C, rotated right by 15 bits, plus a constant.
pub fn masked_crc32c(data: &[u8]) -> u32 {
    let c = crc32c::crc32c(data);
    c.rotate_right(15).wrapping_add(MASK_DELTA)
}

/// One raw record and where it was found.
#[derive(Debug, Clone)]
pub struct Record {
    /// 0-based index of the record in its file.
    pub index: usize,
    /// Byte offset of the record's length field.
    pub offset: u64,
    pub data: Vec<u8>,
}

/// Streams the records of one TFRecord file.
pub struct RecordReader<R: Read = BufReader<File>> {
    path: PathBuf,
    input: R,
    offset: u64,
    index: usize,
    done: bool,
    /// Reuse of the record buffer is left to the caller; we hand out owned data.
    empty_ok: bool,
    /// The records handed out; the others are stepped over (their length CRC checked, their
    /// data neither kept nor checked: another shard owns them).
    keep: RecordFilter,
}

impl RecordReader<BufReader<File>> {
    /// Opens `path`. An empty file is an error on the first `next()` (a shard with no record is
    /// almost always a failed download).
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path).map_err(|e| SceneError::io(&path, e))?;
        Ok(Self::new(path, BufReader::with_capacity(1 << 20, file)))
    }
}

impl<R: Read> RecordReader<R> {
    /// Wraps any reader; `path` is used in error messages.
    pub fn new(path: impl Into<PathBuf>, input: R) -> Self {
        Self {
            path: path.into(),
            input,
            offset: 0,
            index: 0,
            done: false,
            empty_ok: false,
            keep: RecordFilter::ALL,
        }
    }

    /// Hand out only the records `filter` keeps (a shard's part of a file, see
    /// [`crate::shard`]); indices and offsets stay those of the whole file.
    pub fn only(mut self, filter: RecordFilter) -> Self {
        self.keep = filter;
        self
    }

    /// Accept a file with no records at all (default: error).
    pub fn allow_empty(mut self, yes: bool) -> Self {
        self.empty_ok = yes;
        self
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Reads as many bytes as possible into `buf`; returns how many were read (short only at EOF).
    fn fill(&mut self, buf: &mut [u8]) -> Result<usize> {
        let mut got = 0;
        while got < buf.len() {
            match self.input.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(SceneError::io(&self.path, e)),
            }
        }
        Ok(got)
    }

    fn truncated(&self, start: u64, what: String) -> SceneError {
        SceneError::Truncated {
            path: self.path.clone(),
            record: self.index,
            offset: start,
            what,
        }
    }

    /// `Ok(None)` at the end of the file, `Ok(Some(None))` for a record the filter skips.
    fn read_record(&mut self) -> Result<Option<Option<Record>>> {
        let start = self.offset;
        let mut header = [0u8; 12];
        let got = self.fill(&mut header)?;
        if got == 0 {
            if self.index == 0 && !self.empty_ok {
                return Err(SceneError::EmptyFile {
                    path: self.path.clone(),
                });
            }
            return Ok(None);
        }
        if got < 12 {
            return Err(self.truncated(
                start,
                format!("record header needs 12 bytes, file ends after {got}"),
            ));
        }
        let len_bytes: [u8; 8] = header[..8].try_into().expect("8 bytes");
        let stored = u32::from_le_bytes(header[8..12].try_into().expect("4 bytes"));
        let computed = masked_crc32c(&len_bytes);
        if stored != computed {
            return Err(SceneError::LengthCrc {
                path: self.path.clone(),
                record: self.index,
                offset: start,
                stored,
                computed,
            });
        }
        let length = u64::from_le_bytes(len_bytes);
        if length > MAX_RECORD_BYTES {
            return Err(SceneError::RecordTooLarge {
                path: self.path.clone(),
                record: self.index,
                offset: start,
                length,
                limit: MAX_RECORD_BYTES,
            });
        }
        if !self.keep.keeps(self.index) {
            // Another shard's record: step over its data and footer unchecked.
            let skip = length + 4;
            let got = std::io::copy(&mut (&mut self.input).take(skip), &mut std::io::sink())
                .map_err(|e| SceneError::io(&self.path, e))?;
            if got < skip {
                return Err(self.truncated(
                    start,
                    format!("record data and CRC need {skip} bytes, file ends after {got}"),
                ));
            }
            self.offset += 16 + length;
            self.index += 1;
            return Ok(Some(None));
        }
        let mut data = vec![0u8; length as usize];
        let got = self.fill(&mut data)?;
        if got < data.len() {
            return Err(self.truncated(
                start,
                format!("record data needs {length} bytes, file ends after {got}"),
            ));
        }
        let mut footer = [0u8; 4];
        let got = self.fill(&mut footer)?;
        if got < 4 {
            return Err(self.truncated(
                start,
                format!("data CRC needs 4 bytes, file ends after {got}"),
            ));
        }
        let stored = u32::from_le_bytes(footer);
        let computed = masked_crc32c(&data);
        let index = self.index;
        // The length CRC held, so the next record starts right after this one whether or not
        // its data is intact: the reader moves on either way.
        self.offset += 16 + length;
        self.index += 1;
        if stored != computed {
            return Err(SceneError::DataCrc {
                path: self.path.clone(),
                record: index,
                offset: start,
                stored,
                computed,
            });
        }
        Ok(Some(Some(Record {
            index,
            offset: start,
            data,
        })))
    }
}

impl<R: Read> Iterator for RecordReader<R> {
    type Item = Result<Record>;

    /// A record whose data CRC is wrong is an error for that record only: its frame is intact
    /// (the length CRC held), so the stream goes on with the next record and a caller may skip
    /// it. After any other error (a bad length CRC, truncation, an I/O error) the stream
    /// ends: the framing is lost and every later "record" would be garbage.
    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        loop {
            return match self.read_record() {
                // Another shard's record.
                Ok(Some(None)) => continue,
                Ok(Some(Some(r))) => Some(Ok(r)),
                Ok(None) => {
                    self.done = true;
                    None
                }
                Err(e) if e.is_skippable_record() => Some(Err(e)),
                Err(e) => {
                    self.done = true;
                    Some(Err(e))
                }
            };
        }
    }
}

/// Writes TFRecord framing around each record.
pub struct RecordWriter<W: Write = BufWriter<File>> {
    path: PathBuf,
    output: W,
    records: usize,
}

impl RecordWriter<BufWriter<File>> {
    /// Creates (truncates) `path`, creating parent directories.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| SceneError::io(parent, e))?;
        }
        let file = File::create(&path).map_err(|e| SceneError::io(&path, e))?;
        Ok(Self::new(path, BufWriter::with_capacity(1 << 20, file)))
    }
}

impl<W: Write> RecordWriter<W> {
    pub fn new(path: impl Into<PathBuf>, output: W) -> Self {
        Self {
            path: path.into(),
            output,
            records: 0,
        }
    }

    /// Appends one record.
    pub fn write(&mut self, data: &[u8]) -> Result<()> {
        let len = (data.len() as u64).to_le_bytes();
        let io = |e| SceneError::io(&self.path, e);
        self.output.write_all(&len).map_err(io)?;
        self.output
            .write_all(&masked_crc32c(&len).to_le_bytes())
            .map_err(io)?;
        self.output.write_all(data).map_err(io)?;
        self.output
            .write_all(&masked_crc32c(data).to_le_bytes())
            .map_err(io)?;
        self.records += 1;
        Ok(())
    }

    /// Number of records written so far.
    pub fn records(&self) -> usize {
        self.records
    }

    /// Flushes and returns the inner writer.
    pub fn finish(mut self) -> Result<W> {
        self.output
            .flush()
            .map_err(|e| SceneError::io(&self.path, e))?;
        Ok(self.output)
    }
}

/// Frames `records` into one in-memory TFRecord byte string (tests and fuzzing).
pub fn encode_records<'a>(records: impl IntoIterator<Item = &'a [u8]>) -> Vec<u8> {
    let mut w = RecordWriter::new("<memory>", Vec::new());
    for r in records {
        w.write(r).expect("writing to memory cannot fail");
    }
    w.finish().expect("flushing memory cannot fail")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_all(bytes: &[u8]) -> Vec<Result<Record>> {
        RecordReader::new("<test>", bytes).collect()
    }

    #[test]
    fn crc32c_check_value() {
        assert_eq!(crc32c::crc32c(b"123456789"), 0xE306_9283);
    }

    #[test]
    fn round_trip_several_records() {
        let bytes = encode_records([&b"abc"[..], b"", b"hello world"]);
        let recs: Vec<_> = read_all(&bytes).into_iter().map(|r| r.unwrap()).collect();
        assert_eq!(recs.len(), 3);
        assert_eq!(recs[0].data, b"abc");
        assert_eq!(recs[1].data, b"");
        assert_eq!(recs[2].data, b"hello world");
        assert_eq!(recs[1].offset, 16 + 3);
        assert_eq!(recs[2].offset, 16 + 3 + 16);
    }

    /// A shard's filter hands out its records with their whole-file indices and offsets, steps
    /// over the others without checking their data (another shard owns them), and still stops
    /// at a truncated record.
    #[test]
    fn a_record_filter_keeps_a_shards_records() {
        let mut bytes = encode_records([&b"r0"[..], b"r1", b"r2", b"r3", b"r4"]);
        // Damage record 1's data: the shard that skips it does not notice.
        bytes[16 + 2 + 12] ^= 0xff;
        let filter = RecordFilter {
            stride: 2,
            offset: 0,
        };
        let recs: Vec<Record> = RecordReader::new("<t>", &bytes[..])
            .only(filter)
            .map(|r| r.unwrap())
            .collect();
        let got: Vec<(usize, u64, &[u8])> = recs
            .iter()
            .map(|r| (r.index, r.offset, r.data.as_slice()))
            .collect();
        assert_eq!(
            got,
            vec![(0, 0, &b"r0"[..]), (2, 36, &b"r2"[..]), (4, 72, &b"r4"[..])]
        );
        let odd = RecordFilter {
            stride: 2,
            offset: 1,
        };
        let r: Vec<_> = RecordReader::new("<t>", &bytes[..]).only(odd).collect();
        assert!(matches!(r[0], Err(SceneError::DataCrc { record: 1, .. })));
        assert_eq!(r[1].as_ref().unwrap().index, 3);
        let cut = &bytes[..bytes.len() - 3];
        let r: Vec<_> = RecordReader::new("<t>", cut).only(filter).collect();
        assert!(matches!(r.last(), Some(Err(SceneError::Truncated { .. }))));
    }

    #[test]
    fn empty_input_is_an_error_unless_allowed() {
        let r = read_all(b"");
        assert!(matches!(r[0], Err(SceneError::EmptyFile { .. })));
        let ok: Vec<_> = RecordReader::new("<t>", &b""[..])
            .allow_empty(true)
            .collect();
        assert!(ok.is_empty());
    }

    #[test]
    fn bad_length_crc() {
        let mut bytes = encode_records([&b"abc"[..]]);
        bytes[8] ^= 1;
        let r = read_all(&bytes);
        assert!(matches!(
            r[0],
            Err(SceneError::LengthCrc {
                record: 0,
                offset: 0,
                ..
            })
        ));
    }

    #[test]
    fn bad_data_crc_names_record_and_offset() {
        let mut bytes = encode_records([&b"abc"[..], b"defg"]);
        let second = 16 + 3;
        bytes[second + 12] ^= 0xFF; // first data byte of record 1
        let r = read_all(&bytes);
        assert!(r[0].is_ok());
        match &r[1] {
            Err(SceneError::DataCrc { record, offset, .. }) => {
                assert_eq!((*record, *offset), (1, second as u64));
            }
            other => panic!("expected DataCrc, got {other:?}"),
        }
        assert_eq!(r.len(), 2);
    }

    #[test]
    fn a_bad_data_crc_costs_one_record_and_the_stream_goes_on() {
        let mut bytes = encode_records([&b"abc"[..], b"defg", b"hi"]);
        bytes[16 + 3 + 12] ^= 0xFF; // first data byte of record 1
        let r = read_all(&bytes);
        assert_eq!(r.len(), 3);
        assert!(matches!(r[1], Err(SceneError::DataCrc { record: 1, .. })));
        let last = r[2].as_ref().expect("record 2 is intact");
        assert_eq!(
            (last.index, last.offset, &last.data[..]),
            (2, 16 + 3 + 16 + 4, &b"hi"[..])
        );
    }

    #[test]
    fn the_stream_ends_after_a_framing_error() {
        let mut bytes = encode_records([&b"abc"[..], b"defg", b"hi"]);
        bytes[16 + 3 + 8] ^= 1; // length CRC of record 1
        let r = read_all(&bytes);
        assert_eq!(r.len(), 2, "{r:?}");
        assert!(matches!(r[1], Err(SceneError::LengthCrc { record: 1, .. })));
    }

    #[test]
    fn truncation_everywhere_is_reported() {
        let bytes = encode_records([&b"some record data"[..]]);
        for cut in 1..bytes.len() {
            let r = read_all(&bytes[..cut]);
            assert!(
                matches!(r[0], Err(SceneError::Truncated { .. })),
                "cut at {cut}: {:?}",
                r[0]
            );
        }
    }

    #[test]
    fn garbage_is_rejected() {
        let garbage: Vec<u8> = (0..200u32).map(|i| (i * 37 % 251) as u8).collect();
        let r = read_all(&garbage);
        assert!(matches!(r[0], Err(SceneError::LengthCrc { .. })));
    }

    #[test]
    fn huge_length_is_rejected_without_allocating() {
        let len = u64::MAX.to_le_bytes();
        let mut bytes = len.to_vec();
        bytes.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
        let r = read_all(&bytes);
        assert!(matches!(r[0], Err(SceneError::RecordTooLarge { .. })));
    }
}
