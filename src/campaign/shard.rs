//! `--shard K/N`: case i belongs to shard i mod N (round robin: neighbouring cases of a grid,
//! which cost about the same, go to different shards). K is 0-based; `auto` reads it from the
//! engine that started the process.

/// Where `--shard auto/N` reads K, in this order; each is 0-based.
/// - `JOB_COMPLETION_INDEX`: a Kubernetes Indexed Job's pod index.
/// - `SLURM_ARRAY_TASK_ID` (minus `SLURM_ARRAY_TASK_MIN` when set, so `--array=1-N` works).
/// - `DCT_SHARD_INDEX`: set it from a CI matrix (`DCT_SHARD_INDEX: ${{ matrix.shard }}`).
pub const SHARD_ENV: [&str; 3] = [
    "JOB_COMPLETION_INDEX",
    "SLURM_ARRAY_TASK_ID",
    "DCT_SHARD_INDEX",
];

/// One shard of a campaign.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub fn contains(&self, case_index: usize) -> bool {
        case_index % self.count == self.index
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// K from the environment (`get` looks a variable up).
fn index_from_env(get: &dyn Fn(&str) -> Option<String>) -> Result<usize, String> {
    let parse = |name: &str, v: &str| {
        v.trim()
            .parse::<usize>()
            .map_err(|_| format!("{name}={v} is not a shard index"))
    };
    let mut found: Vec<(String, usize)> = Vec::new();
    for name in SHARD_ENV {
        if let Some(v) = get(name) {
            let mut k = parse(name, &v)?;
            if name == "SLURM_ARRAY_TASK_ID" {
                if let Some(min) = get("SLURM_ARRAY_TASK_MIN") {
                    k = k
                        .checked_sub(parse("SLURM_ARRAY_TASK_MIN", &min)?)
                        .ok_or("SLURM_ARRAY_TASK_ID is below SLURM_ARRAY_TASK_MIN")?;
                }
            }
            found.push((name.to_string(), k));
        }
    }
    match found.as_slice() {
        [] => Err(format!(
            "--shard auto/N: none of {} is set",
            SHARD_ENV.join(", ")
        )),
        [(_, k), rest @ ..] if rest.iter().all(|(_, j)| j == k) => Ok(*k),
        _ => Err(format!(
            "--shard auto/N: the shard variables disagree: {found:?}"
        )),
    }
}

/// Parses `K/N` or `auto/N`.
pub fn parse(text: &str, get: &dyn Fn(&str) -> Option<String>) -> Result<Shard, String> {
    let (k, n) = text
        .split_once('/')
        .ok_or_else(|| format!("--shard {text}: expected K/N (K 0-based) or auto/N"))?;
    let count: usize = n
        .trim()
        .parse()
        .ok()
        .filter(|n| *n >= 1)
        .ok_or_else(|| format!("--shard {text}: N must be a whole number >= 1"))?;
    let index = if k.trim() == "auto" {
        index_from_env(get)?
    } else {
        k.trim()
            .parse()
            .map_err(|_| format!("--shard {text}: K must be a whole number or `auto`"))?
    };
    if index >= count {
        return Err(format!("--shard {text}: K must be 0..{}", count - 1));
    }
    Ok(Shard { index, count })
}

/// Reads the process environment.
pub fn env(name: &str) -> Option<String> {
    std::env::var(name).ok().filter(|v| !v.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vars(v: &'static [(&'static str, &'static str)]) -> impl Fn(&str) -> Option<String> {
        move |n| v.iter().find(|(k, _)| *k == n).map(|(_, x)| x.to_string())
    }

    #[test]
    fn explicit_and_auto_shards() {
        let none = vars(&[]);
        assert_eq!(parse("1/3", &none), Ok(Shard { index: 1, count: 3 }));
        assert!(parse("3/3", &none).is_err());
        assert!(parse("x/3", &none).is_err());
        assert!(parse("0/0", &none).is_err());
        assert!(parse("auto/3", &none)
            .unwrap_err()
            .contains("JOB_COMPLETION_INDEX"));
        assert_eq!(
            parse("auto/3", &vars(&[("JOB_COMPLETION_INDEX", "2")]))
                .unwrap()
                .index,
            2
        );
        let slurm = vars(&[("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_MIN", "1")]);
        assert_eq!(
            parse("auto/3", &slurm).unwrap().index,
            2,
            "1-based arrays work"
        );
        assert_eq!(
            parse("auto/4", &vars(&[("DCT_SHARD_INDEX", "3")]))
                .unwrap()
                .index,
            3
        );
        let clash = vars(&[("JOB_COMPLETION_INDEX", "1"), ("DCT_SHARD_INDEX", "2")]);
        assert!(parse("auto/3", &clash).unwrap_err().contains("disagree"));
    }

    #[test]
    fn shards_partition_the_cases() {
        let shards: Vec<Shard> = (0..3).map(|index| Shard { index, count: 3 }).collect();
        for i in 0..100 {
            assert_eq!(shards.iter().filter(|s| s.contains(i)).count(), 1);
        }
    }
}
