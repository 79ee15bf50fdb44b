//! Which shard of a scan a `gaitfind search` runs: `--shard I/N`, or the Slurm array
//! variables when it is not given.

use anyhow::{anyhow, Result};

use crate::error::{coded, INVALID_INPUT};

/// The I-th (1-based) of N shards.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

fn invalid(e: anyhow::Error) -> anyhow::Error {
    coded(INVALID_INPUT, e)
}

/// Parses `I/N` (1 ≤ I ≤ N).
///
/// # Errors
/// Invalid input naming `--shard` and what is wrong.
pub fn parse(s: &str) -> Result<Shard> {
    let bad = |why: &str| invalid(anyhow!("--shard `{s}`: {why}"));
    let (i, n) = s
        .split_once('/')
        .ok_or_else(|| bad("expected I/N, e.g. 2/8 for the second of eight shards"))?;
    let count = |t: &str, what: &str| {
        t.trim()
            .parse::<usize>()
            .map_err(|_| bad(&format!("{what} `{t}` is not a whole number")))
    };
    let (index, count) = (count(i, "the index")?, count(n, "the count")?);
    if count == 0 {
        return Err(bad("the count N must be at least 1"));
    }
    if !(1..=count).contains(&index) {
        return Err(bad(&format!(
            "the index must be between 1 and {count} (shards are numbered from 1)"
        )));
    }
    Ok(Shard { index, count })
}

/// The shard the Slurm array variables select, with the sentence saying so; `None` when
/// SLURM_ARRAY_TASK_ID is not set. `get` reads a variable (the environment, or a test's).
///
/// The index is SLURM_ARRAY_TASK_ID − SLURM_ARRAY_TASK_MIN + 1 (MIN defaults to 1) of
/// SLURM_ARRAY_TASK_COUNT, so `--array=0-3` and `--array=1-4` both run shards 1..4 of 4.
///
/// # Errors
/// Invalid input when a variable is missing or not a number, or the index falls outside
/// 1..=COUNT (an array with a step, or one whose tasks were not all submitted together).
pub fn from_env(get: impl Fn(&str) -> Option<String>) -> Result<Option<(Shard, String)>> {
    let Some(id) = get("SLURM_ARRAY_TASK_ID") else {
        return Ok(None);
    };
    let num = |name: &str, v: &str| {
        v.trim().parse::<i64>().map_err(|_| {
            invalid(anyhow!(
                "{name}={v} is not a whole number (pass --shard I/N or --no-shard)"
            ))
        })
    };
    let id = num("SLURM_ARRAY_TASK_ID", &id)?;
    let count = get("SLURM_ARRAY_TASK_COUNT").ok_or_else(|| {
        invalid(anyhow!(
            "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not: cannot tell which \
             shard to scan (pass --shard I/N, or --no-shard to scan the whole grid)"
        ))
    })?;
    let count = num("SLURM_ARRAY_TASK_COUNT", &count)?;
    let min = match get("SLURM_ARRAY_TASK_MIN") {
        Some(m) => num("SLURM_ARRAY_TASK_MIN", &m)?,
        None => 1,
    };
    let index = id - min + 1;
    if count < 1 || index < 1 || index > count {
        return Err(invalid(anyhow!(
            "SLURM_ARRAY_TASK_ID={id} − SLURM_ARRAY_TASK_MIN={min} + 1 = {index} is not a shard \
             of SLURM_ARRAY_TASK_COUNT={count} (an --array with a step or with gaps? use \
             --array=MIN-MAX, or pass --shard I/N)"
        )));
    }
    let shard = Shard {
        index: index as usize,
        count: count as usize,
    };
    let why = format!(
        "shard {shard} selected by the environment: SLURM_ARRAY_TASK_ID={id}, \
         SLURM_ARRAY_TASK_MIN={min}, SLURM_ARRAY_TASK_COUNT={count} (--no-shard scans the \
         whole grid)"
    );
    Ok(Some((shard, why)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_strings_are_checked() {
        assert_eq!(parse("2/3").unwrap(), Shard { index: 2, count: 3 });
        assert_eq!(parse("1/1").unwrap(), Shard { index: 1, count: 1 });
        for (s, why) in [
            ("0/3", "between 1 and 3"),
            ("4/3", "between 1 and 3"),
            ("1/0", "at least 1"),
            ("2", "expected I/N"),
            ("a/3", "`a` is not a whole number"),
            ("-1/3", "is not a whole number"),
        ] {
            let e = format!("{:#}", parse(s).unwrap_err());
            assert!(e.contains(why) && e.contains(s), "{s}: {e}");
        }
    }

    #[test]
    fn the_slurm_array_selects_id_minus_min_plus_one() {
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                vars.iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            }
        };
        assert!(from_env(env(&[])).unwrap().is_none());
        let (s, why) = from_env(env(&[
            ("SLURM_ARRAY_TASK_ID", "0"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]))
        .unwrap()
        .unwrap();
        assert_eq!(s, Shard { index: 1, count: 4 });
        assert!(why.contains("SLURM_ARRAY_TASK_ID=0"), "{why}");
        let (s, _) = from_env(env(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]))
        .unwrap()
        .unwrap();
        assert_eq!(s, Shard { index: 4, count: 4 });
        // --array=1-7:2: IDs 1, 3, 5, 7 of COUNT 4.
        let e = from_env(env(&[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]))
        .unwrap_err();
        assert!(format!("{e:#}").contains("= 5 is not a shard"), "{e:#}");
        let e = from_env(env(&[("SLURM_ARRAY_TASK_ID", "1")])).unwrap_err();
        assert!(
            format!("{e:#}").contains("SLURM_ARRAY_TASK_COUNT is not"),
            "{e:#}"
        );
    }
}
