//! Shards of a job array (`pwc batch --shard INDEX/COUNT`, Slurm's and Kubernetes' variables):
//! which jobs of a manifest one process runs, and the folder of its results.

use super::{bad, Job};
use crate::error::Result;

/// A shard of a job array: jobs `i` with `i % count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// Checks index < count, count >= 1 (`field` names the source in errors).
    pub fn new(index: usize, count: usize, field: &str) -> Result<Shard> {
        if count == 0 || index >= count {
            return Err(bad(
                field,
                format!("shard {index} of {count}: the index must be 0 <= INDEX < COUNT"),
            ));
        }
        Ok(Shard { index, count })
    }

    /// Parses `INDEX/COUNT` (0-based index).
    pub fn parse(s: &str) -> Result<Shard> {
        let err = || {
            bad(
                "--shard",
                format!("'{s}' is not INDEX/COUNT (e.g. 0/4; INDEX from 0 to COUNT - 1)"),
            )
        };
        let (i, n) = s.split_once('/').ok_or_else(err)?;
        let (i, n) = (
            i.trim().parse().map_err(|_| err())?,
            n.trim().parse().map_err(|_| err())?,
        );
        Shard::new(i, n, "--shard")
    }

    /// The shard of this process: `--shard` (`arg`), else the job array's environment (`env`
    /// looks a variable up; see the module doc); None: not sharded.
    pub fn resolve(
        arg: Option<&str>,
        shard_count: Option<usize>,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<Option<Shard>> {
        if let Some(s) = arg {
            if shard_count.is_some() {
                return Err(bad(
                    "--shard-count",
                    "goes with JOB_COMPLETION_INDEX only: --shard INDEX/COUNT gives the count",
                ));
            }
            return Shard::parse(s).map(Some);
        }
        let num =
            |name: &str| -> Result<Option<usize>> {
                match env(name) {
                    None => Ok(None),
                    Some(v) if v.trim().is_empty() => Ok(None),
                    Some(v) => v.trim().parse().map(Some).map_err(|_| {
                        bad(name, format!("'{v}' is not a non-negative whole number"))
                    }),
                }
            };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let count = match (num("SLURM_ARRAY_TASK_COUNT")?, shard_count) {
                (_, Some(c)) | (Some(c), None) => c,
                (None, None) => {
                    return Err(bad(
                        "SLURM_ARRAY_TASK_COUNT",
                        "missing beside SLURM_ARRAY_TASK_ID: give --shard-count COUNT",
                    ))
                }
            };
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let index = id.checked_sub(min).ok_or_else(|| {
                bad(
                    "SLURM_ARRAY_TASK_ID",
                    format!("{id} is below SLURM_ARRAY_TASK_MIN = {min}"),
                )
            })?;
            return Shard::new(index, count, "SLURM_ARRAY_TASK_ID").map(Some);
        }
        if let Some(index) = num("JOB_COMPLETION_INDEX")? {
            let count = shard_count.ok_or_else(|| {
                bad(
                    "--shard-count",
                    "missing: JOB_COMPLETION_INDEX is set, give the job's completions as --shard-count COUNT",
                )
            })?;
            return Shard::new(index, count, "JOB_COMPLETION_INDEX").map(Some);
        }
        if shard_count.is_some() {
            return Err(bad(
                "--shard-count",
                "given, but neither JOB_COMPLETION_INDEX nor SLURM_ARRAY_TASK_ID is set: use --shard INDEX/COUNT",
            ));
        }
        Ok(None)
    }

    /// This shard's jobs.
    pub fn select<'a>(&self, jobs: &'a [Job]) -> Vec<&'a Job> {
        jobs.iter()
            .filter(|j| j.index % self.count == self.index)
            .collect()
    }

    /// The shard's folder inside `--out`: `shard-INDEX-of-COUNT`.
    pub fn folder(&self) -> String {
        format!("shard-{}-of-{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::Job;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn shards_from_arguments_and_environment() {
        let none = env(&[]);
        assert_eq!(Shard::resolve(None, None, &none).unwrap(), None);
        assert_eq!(
            Shard::resolve(Some("2/4"), None, &none).unwrap(),
            Some(Shard { index: 2, count: 4 })
        );
        for bad in ["4/4", "1", "a/b", "0/0", "-1/3"] {
            assert!(Shard::resolve(Some(bad), None, &none).is_err(), "{bad}");
        }
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
        ]);
        assert_eq!(
            Shard::resolve(None, None, &slurm).unwrap(),
            Some(Shard { index: 2, count: 4 })
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "1")]);
        assert!(Shard::resolve(None, None, &k8s).is_err());
        assert_eq!(
            Shard::resolve(None, Some(3), &k8s).unwrap(),
            Some(Shard { index: 1, count: 3 })
        );
        assert!(Shard::resolve(None, Some(3), &none).is_err());
        // --shard wins over the environment.
        assert_eq!(
            Shard::resolve(Some("0/2"), None, &slurm).unwrap(),
            Some(Shard { index: 0, count: 2 })
        );
    }

    #[test]
    fn shards_partition_the_jobs() {
        let jobs: Vec<Job> = (0..20)
            .map(|i| Job {
                index: i,
                name: "p.toml".into(),
                file: "p.toml".into(),
                params: toml::Table::new(),
            })
            .collect();
        let mut seen: Vec<usize> = (0..4)
            .flat_map(|i| Shard { index: i, count: 4 }.select(&jobs))
            .map(|j| j.index)
            .collect();
        seen.sort();
        assert_eq!(seen, (0..20).collect::<Vec<_>>());
    }
}
