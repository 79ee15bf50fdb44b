//! A grid scan with `-o DIR` in checkpointed chunks: each chunk is scanned on all cores,
//! appended to `points.chunks` and fsync'd before the next one starts; `--resume` picks up
//! after the last whole chunk.

use std::ops::Range;
use std::path::Path;
use std::time::Instant;

use anyhow::{anyhow, Result};
use gaitfind_search::{CountingMap, Par, Progress, ScanPoint};

use super::chunks::{self, Writer};
use super::manifest::{first_difference, Manifest, IDENTITY};
use super::{clear_results, POINTS};
use crate::config::search::SearchConfig;
use crate::error::{coded, INVALID_INPUT};

/// Checks that the manifest in `dir` is that of the run `want` (same identity, shard and
/// range), for `--resume`.
fn check_resumable(dir: &Path, want: &Manifest) -> Result<()> {
    let (_, have) = Manifest::read(dir).map_err(|e| {
        coded(
            INVALID_INPUT,
            anyhow!("--resume: nothing to resume in {}: {e:#}", dir.display()),
        )
    })?;
    let mut fields = IDENTITY.to_vec();
    fields.extend(["shard", "range"]);
    if let Some((k, was, now)) = first_difference(&have, &want.value(), &fields) {
        return Err(coded(
            INVALID_INPUT,
            anyhow!(
                "--resume: {} holds another run: its {k} is {was}, this run's is {now} \
                 (run without --resume to start afresh there)",
                dir.join(super::MANIFEST).display()
            ),
        ));
    }
    Ok(())
}

/// Points per chunk: about `seconds` of work at the rate seen so far (none yet: a small
/// first chunk that measures it), at most four times the last chunk, even, at least one
/// pair per thread.
fn chunk_len(threads: usize, last: Option<(usize, f64)>, seconds: f64) -> usize {
    let min = 2 * threads.max(1);
    let n = match last {
        None => 8 * min,
        Some((len, secs)) => {
            let rate = len as f64 / secs.max(1e-6);
            ((rate * seconds) as usize).min(4 * len)
        }
    };
    n.max(min).div_ceil(2) * 2
}

/// Scans `range` of the run `c` into `dir` in chunks (resuming when `c.resume`), keeping
/// `manifest` on disk up to date; `progress` counts the points of the range. Returns the
/// range's points, those read back from disk and those computed.
///
/// # Errors
/// A manifest that does not match (resume), the scan's errors, writing the files.
pub fn scan(
    c: &SearchConfig,
    dir: &Path,
    range: Range<usize>,
    manifest: &mut Manifest,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Vec<ScanPoint>> {
    let grid = c
        .grid
        .as_ref()
        .expect("invariant: a checkpointed run scans");
    let path = dir.join(POINTS);
    let mut points = Vec::new();
    let mut writer = if c.resume {
        check_resumable(dir, manifest)?;
        let on_disk = chunks::read(&path, &range).map_err(|e| coded(INVALID_INPUT, e))?;
        crate::io::note!(
            "resuming {}: {} of {} points on disk in {} chunks{}",
            dir.display(),
            on_disk.points.len(),
            range.len(),
            on_disk.chunks,
            on_disk
                .torn
                .as_ref()
                .map_or(String::new(), |(b, why)| format!(
                    "; dropped a torn chunk of {b} bytes ({why})"
                ))
        );
        points = on_disk.points;
        Writer::resume(&path, on_disk.valid_len)?
    } else {
        clear_results(dir)?;
        let w = Writer::create(&path)?;
        manifest.write(dir)?;
        w
    };
    let threads = match c.options.par {
        Par::Seq => 1,
        Par::Threads(t) => t.get(),
    };
    let started = Instant::now();
    let counted = CountingMap::new(&c.map);
    let (mut computed, mut last) = (0usize, None);
    while range.start + points.len() < range.end {
        let first = range.start + points.len();
        let end = (first + chunk_len(threads, last, c.chunk_seconds)).min(range.end);
        let t0 = Instant::now();
        let before = points.len();
        let chunk = grid
            .run_range(&counted, c.options.par, first..end, &|p: Progress| {
                progress(Progress {
                    done: before + p.done,
                    total: range.len(),
                })
            })
            .map_err(|e| coded(INVALID_INPUT, e))?;
        writer.append(&chunk)?;
        last = Some((chunk.len(), t0.elapsed().as_secs_f64()));
        computed += chunk.len();
        points.extend(chunk);
    }
    if points.len() == range.len() && computed == 0 {
        progress(Progress {
            done: points.len(),
            total: range.len(),
        });
    }
    let seconds = started.elapsed().as_secs_f64();
    manifest.status = "scanned".into();
    manifest.counts.points = points.len();
    manifest.counts.failed_points = points.iter().filter(|p| p.outcome.is_err()).count();
    let t = &mut manifest.timing;
    t.points_computed = computed;
    t.maps_computed = counted.maps();
    t.scan_seconds = seconds;
    if computed > 0 && seconds > 0.0 {
        t.points_per_second = Some(computed as f64 / seconds);
        t.seconds_per_point = Some(seconds / computed as f64);
    }
    manifest.write(dir)?;
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::chunk_len;

    #[test]
    fn chunks_follow_the_rate_and_stay_even() {
        assert_eq!(chunk_len(2, None, 10.0), 32);
        // 100 points/s for 10 s, but at most four times the last chunk.
        assert_eq!(chunk_len(2, Some((32, 0.32)), 10.0), 128);
        assert_eq!(chunk_len(2, Some((1000, 10.0)), 10.0), 1000);
        assert_eq!(chunk_len(4, Some((10, 100.0)), 1.0), 8);
        assert_eq!(chunk_len(1, Some((999, 1.0)), 0.0031), 4);
    }
}
