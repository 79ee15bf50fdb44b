//! `points.chunks`: a scan's points on disk, appended a chunk at a time.
//!
//! ```text
//! chunk FIRST COUNT
//! …COUNT point records (records.rs), indices FIRST.. in order…
//! end FIRST COUNT SHA256
//! ```
//!
//! SHA256 is the hash of the chunk's bytes from its `chunk` line through its last record.
//! Each chunk is written with one append and fsync'd before the next one is computed, so
//! after a crash the file is a run of whole chunks, perhaps followed by a torn one (no
//! `end` line, a short one, or a hash that does not match), which a reader drops.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::ops::Range;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use gaitfind_search::ScanPoint;

use super::records::{parse_point, write_point};
use super::sha256_hex;

/// The text of one chunk of consecutive points.
pub fn encode(points: &[ScanPoint]) -> String {
    let first = points.first().map_or(0, |p| p.index);
    let mut s = format!("chunk {first} {}\n", points.len());
    for p in points {
        write_point(&mut s, p);
    }
    let hash = sha256_hex(s.as_bytes());
    s.push_str(&format!("end {first} {} {hash}\n", points.len()));
    s
}

/// What a chunk file holds.
pub struct Chunks {
    /// The points of the whole chunks, in order.
    pub points: Vec<ScanPoint>,
    /// Whole chunks.
    pub chunks: usize,
    /// Bytes of the whole chunks (where a resumed run appends).
    pub valid_len: u64,
    /// Bytes after them (a torn chunk), and why they do not count.
    pub torn: Option<(u64, String)>,
}

/// Reads the whole chunks of `path`, which must start at point `first` and stay within
/// `range`.
///
/// # Errors
/// Reading the file; a whole chunk whose points are not the ones that follow (a file of
/// another run, or edited).
pub fn read(path: &Path, range: &Range<usize>) -> Result<Chunks> {
    let text = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Chunks {
        points: Vec::new(),
        chunks: 0,
        valid_len: 0,
        torn: None,
    };
    let mut pos = 0usize;
    while pos < text.len() {
        match next_chunk(&text[pos..], range.start + out.points.len()) {
            Ok((len, pts)) => {
                if pts.last().is_some_and(|p| p.index >= range.end) {
                    return Err(anyhow!(
                        "{}: chunk {} reaches point {}, beyond this run's points {}..{}",
                        path.display(),
                        out.chunks + 1,
                        pts.last().map_or(0, |p| p.index),
                        range.start,
                        range.end
                    ));
                }
                pos += len;
                out.points.extend(pts);
                out.chunks += 1;
                out.valid_len = pos as u64;
            }
            Err(why) => {
                out.torn = Some(((text.len() - pos) as u64, why));
                break;
            }
        }
    }
    Ok(out)
}

/// The chunk at the start of `bytes`, which must begin with point `first`: its length in
/// bytes and its points, or why it is not whole.
fn next_chunk(bytes: &[u8], first: usize) -> Result<(usize, Vec<ScanPoint>), String> {
    let mut lines = Lines { bytes, pos: 0 };
    let head = lines.next().ok_or("a chunk header without its newline")?;
    let count = match head.split(' ').collect::<Vec<_>>()[..] {
        ["chunk", f, n] if f.parse::<usize>() == Ok(first) => n
            .parse::<usize>()
            .map_err(|_| format!("bad header `{head}`"))?,
        _ => {
            return Err(format!(
                "`{head}` is not the header of a chunk from point {first}"
            ))
        }
    };
    let mut pts = Vec::with_capacity(count);
    for k in 0..count {
        let line = lines.next().ok_or("the chunk ends before its last point")?;
        let p = parse_point(line).map_err(|e| format!("point {}: {e}", first + k))?;
        if p.index != first + k {
            return Err(format!("point {} where {} was due", p.index, first + k));
        }
        pts.push(p);
    }
    let body = lines.pos;
    let end = lines.next().ok_or("the chunk has no end line")?;
    let hash = sha256_hex(&bytes[..body]);
    if end != format!("end {first} {count} {hash}") {
        return Err(format!("its end line `{end}` does not match its contents"));
    }
    Ok((lines.pos, pts))
}

/// Whole lines (ending in a newline) of UTF-8 text.
struct Lines<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Lines<'a> {
    fn next(&mut self) -> Option<&'a str> {
        let rest = &self.bytes[self.pos..];
        let n = rest.iter().position(|b| *b == b'\n')?;
        let line = std::str::from_utf8(&rest[..n]).ok()?;
        self.pos += n + 1;
        Some(line)
    }
}

/// The chunk file of a running scan, open for appending.
pub struct Writer {
    path: PathBuf,
    file: File,
}

impl Writer {
    /// A new, empty chunk file (replacing one there was).
    ///
    /// # Errors
    /// Creating the file.
    pub fn create(path: &Path) -> Result<Self> {
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        file.sync_all()
            .with_context(|| format!("writing {}", path.display()))?;
        if let Some(d) = path.parent() {
            crate::io::sync_dir(d);
        }
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    /// The chunk file `path` cut to its whole chunks (`valid_len` bytes), for appending.
    ///
    /// # Errors
    /// Opening or truncating the file.
    pub fn resume(path: &Path, valid_len: u64) -> Result<Self> {
        let file = OpenOptions::new()
            .write(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        file.set_len(valid_len)
            .and_then(|()| file.sync_all())
            .with_context(|| format!("truncating {} to its whole chunks", path.display()))?;
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Appends one chunk and waits until it is on disk.
    ///
    /// # Errors
    /// Writing or syncing the file.
    pub fn append(&mut self, points: &[ScanPoint]) -> Result<()> {
        let text = encode(points);
        self.file
            .write_all(text.as_bytes())
            .and_then(|()| self.file.sync_data())
            .with_context(|| format!("writing {}", self.path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitfind_search::PointFailure;

    fn pts(r: Range<usize>) -> Vec<ScanPoint> {
        r.map(|i| ScanPoint {
            index: i,
            grid: vec![i as f64 * 0.1, 1.0],
            x: vec![i as f64 * 0.1, 1.0],
            outcome: if i % 3 == 0 {
                Err(PointFailure::Recorded(format!("failed {i}")))
            } else {
                Ok((vec![i as f64 / 7.0], 0.5))
            },
        })
        .collect()
    }

    #[test]
    fn a_torn_tail_is_dropped_and_whole_chunks_are_kept() {
        let dir = std::env::temp_dir().join(format!("gaitfind-chunks-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("points.chunks");
        let mut w = Writer::create(&path).unwrap();
        w.append(&pts(4..10)).unwrap();
        w.append(&pts(10..12)).unwrap();
        let whole = std::fs::metadata(&path).unwrap().len();
        let third = encode(&pts(12..16));
        // Every cut of the third chunk short of its end is a torn chunk.
        for cut in [0, 1, 10, third.len() / 2, third.len() - 1] {
            let mut bytes = std::fs::read(&path).unwrap()[..whole as usize].to_vec();
            bytes.extend_from_slice(&third.as_bytes()[..cut]);
            std::fs::write(&path, &bytes).unwrap();
            let c = read(&path, &(4..20)).unwrap();
            assert_eq!(
                (c.chunks, c.points.len(), c.valid_len),
                (2, 8, whole),
                "cut {cut}"
            );
            assert_eq!(c.torn.is_some(), cut > 0, "cut {cut}");
            assert_eq!(format!("{:?}", c.points), format!("{:?}", pts(4..12)));
        }
        // A changed byte inside a chunk is caught by its hash.
        let mut bytes = std::fs::read(&path).unwrap()[..whole as usize].to_vec();
        bytes.extend_from_slice(&third.replace("0.5", "0.6").into_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let c = read(&path, &(4..20)).unwrap();
        assert_eq!(c.chunks, 2);
        assert!(c.torn.unwrap().1.contains("does not match"));
        // Resuming cuts the torn bytes and appends after the whole chunks.
        let mut w = Writer::resume(&path, whole).unwrap();
        w.append(&pts(12..16)).unwrap();
        let c = read(&path, &(4..20)).unwrap();
        assert_eq!((c.chunks, c.points.len()), (3, 12));
        assert!(c.torn.is_none());
        // A file of another range is refused, not misread.
        assert!(read(&path, &(4..8)).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
