//! Values of one kind written to a file and read back in order or one by
//! one: how jobs keep long recordings (frames, passes, held descriptors) out
//! of memory. The file has no name: it goes when the spool does, or with the
//! process, so a killed replica leaves nothing behind in a shared folder.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

use super::error::ApiError;

/// A spool of `T`. Records are MessagePack with field names, one after
/// another; where each begins is kept (8 bytes a value). A descriptor as a JSON line cost about five times
/// the time to write and read back.
pub struct Spool<T> {
    file: BufWriter<File>,
    /// Bytes written, and a buffer for the record being written.
    written: u64,
    record: Vec<u8>,
    offsets: Vec<u64>,
    /// The reader of [`Spool::read_at`], the record it stands at, and a
    /// buffer for records.
    reader: Option<(BufReader<ReadAt>, usize, Vec<u8>)>,
    kind: std::marker::PhantomData<T>,
}

pub fn spool_error(e: impl std::fmt::Display) -> ApiError {
    ApiError::Internal(format!("job spool: {e}"))
}

impl<T: Serialize + DeserializeOwned> Spool<T> {
    /// An empty spool in a new file of `dir`.
    pub fn new(dir: &Path) -> Result<Spool<T>, ApiError> {
        let file = tempfile::tempfile_in(dir)
            .map_err(|e| ApiError::Unavailable(format!("cannot store a job's frames: {e}")))?;
        Ok(Spool {
            file: BufWriter::with_capacity(1 << 16, file),
            written: 0,
            record: Vec::new(),
            offsets: Vec::new(),
            reader: None,
            kind: std::marker::PhantomData,
        })
    }

    /// Values written.
    pub fn len(&self) -> usize {
        self.offsets.len()
    }

    pub fn is_empty(&self) -> bool {
        self.offsets.is_empty()
    }

    pub fn push(&mut self, value: &T) -> Result<(), ApiError> {
        // Encoded whole first: many small writes to the file's buffer cost
        // a third more, and a record cut short would shift every later one.
        self.record.clear();
        rmp_serde::encode::write_named(&mut self.record, value).map_err(spool_error)?;
        self.file.write_all(&self.record).map_err(spool_error)?;
        self.offsets.push(self.written);
        self.written += self.record.len() as u64;
        Ok(())
    }

    /// A reader of the records from `offset`, beside the writer.
    fn open(&mut self, offset: u64) -> Result<BufReader<ReadAt>, ApiError> {
        self.file.flush().map_err(spool_error)?;
        let file = self.file.get_ref().try_clone().map_err(spool_error)?;
        Ok(BufReader::with_capacity(1 << 16, ReadAt::new(file, offset)))
    }

    /// Record `k`'s length: up to the next record, or the end.
    fn length(&self, k: usize) -> usize {
        let end = self.offsets.get(k + 1).copied().unwrap_or(self.written);
        (end - self.offsets[k]) as usize
    }

    /// Every value in the order written.
    pub fn read_all(
        &mut self,
    ) -> Result<impl Iterator<Item = Result<T, ApiError>> + use<T>, ApiError> {
        let mut reader = self.open(0)?;
        let lengths: Vec<usize> = (0..self.len()).map(|k| self.length(k)).collect();
        let mut record = Vec::new();
        Ok(lengths
            .into_iter()
            .map(move |length| read_record(&mut reader, length, &mut record)))
    }

    /// The values as a serde sequence, to encode them elsewhere.
    pub fn as_seq(&mut self) -> impl Serialize + '_ {
        SpoolSeq(std::cell::RefCell::new(self))
    }

    /// The `k`-th value written.
    pub fn read_at(&mut self, k: usize) -> Result<T, ApiError> {
        let offset = *self
            .offsets
            .get(k)
            .ok_or_else(|| spool_error("no such record"))?;
        let length = self.length(k);
        // Reading on keeps the read buffer; a jump starts a new one.
        match &mut self.reader {
            Some((_, at, _)) if *at == k => {}
            _ => self.reader = Some((self.open(offset)?, k, Vec::new())),
        }
        let (reader, at, record) = self.reader.as_mut().unwrap_or_else(|| unreachable!());
        *at = k + 1;
        read_record(reader, length, record)
    }
}

/// A spool's values as one serde sequence, read back as it is encoded.
struct SpoolSeq<'a, T>(std::cell::RefCell<&'a mut Spool<T>>);

impl<T: Serialize + DeserializeOwned> Serialize for SpoolSeq<'_, T> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::{Error, SerializeSeq};
        let mut spool = self.0.borrow_mut();
        let mut seq = serializer.serialize_seq(Some(spool.len()))?;
        for value in spool.read_all().map_err(S::Error::custom)? {
            seq.serialize_element(&value.map_err(S::Error::custom)?)?;
        }
        seq.end()
    }
}

/// Reads a record whole, then decodes it: decoding from a reader reads it
/// a few bytes at a time, a third slower.
fn read_record<T: DeserializeOwned>(
    reader: &mut impl Read,
    length: usize,
    record: &mut Vec<u8>,
) -> Result<T, ApiError> {
    record.resize(length, 0);
    reader.read_exact(record).map_err(spool_error)?;
    rmp_serde::from_slice(record).map_err(spool_error)
}

/// Reads a file from an offset of its own. A writer shares the file's
/// position with every handle cloned from it, so readers must not move it.
pub struct ReadAt {
    file: File,
    offset: u64,
}

impl ReadAt {
    /// Reads `file` from `offset` on.
    pub fn new(file: File, offset: u64) -> ReadAt {
        ReadAt { file, offset }
    }
}

impl Read for ReadAt {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        #[cfg(unix)]
        let n = std::os::unix::fs::FileExt::read_at(&self.file, buf, self.offset)?;
        #[cfg(windows)]
        let n = std::os::windows::fs::FileExt::seek_read(&self.file, buf, self.offset)?;
        self.offset += n as u64;
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spool_gives_back_what_was_written_in_order_and_one_by_one_while_written() {
        let dir = tempfile::tempdir().unwrap();
        let mut spool = Spool::<(f64, String)>::new(dir.path()).unwrap();
        for k in 0..100 {
            spool.push(&(k as f64, "x".repeat(k))).unwrap();
        }
        assert_eq!(spool.read_at(7).unwrap(), (7.0, "x".repeat(7)));
        assert_eq!(spool.read_at(8).unwrap().0, 8.0, "read on");
        assert_eq!(spool.read_at(3).unwrap().0, 3.0, "read back");
        // Written after a read: reading must not have moved the writer.
        spool.push(&(100.0, "end".into())).unwrap();
        assert_eq!(spool.read_at(100).unwrap().1, "end");
        let all: Vec<f64> = spool.read_all().unwrap().map(|r| r.unwrap().0).collect();
        assert_eq!(all, (0..=100).map(f64::from).collect::<Vec<_>>());
        assert!(spool.read_at(101).is_err());
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "a spool's file has no name"
        );
    }
}
