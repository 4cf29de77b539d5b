//! Result files: every figure the README quotes comes from a JSON file under `results/`
//! that the command which measured it wrote, with the command line, the commit it was
//! built from and the machine it ran on.

use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;

/// Where the figures were measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Machine {
    /// CPU model (`/proc/cpuinfo`), or `unknown`.
    pub cpu: String,
    /// Hardware threads available to this process.
    pub threads: usize,
    /// Physical memory in GiB (`/proc/meminfo`), 0 when unknown.
    pub memory_gib: f64,
    /// `std::env::consts::OS` / `ARCH`.
    pub os: String,
}

impl Machine {
    /// This machine.
    pub fn this() -> Self {
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let cpu = cpuinfo
            .lines()
            .find_map(|l| l.strip_prefix("model name").and_then(|r| r.split_once(':')))
            .map_or_else(|| "unknown".to_string(), |(_, v)| v.trim().to_string());
        let meminfo = std::fs::read_to_string("/proc/meminfo").unwrap_or_default();
        let kib: f64 = meminfo
            .lines()
            .find_map(|l| l.strip_prefix("MemTotal:"))
            .and_then(|r| r.split_whitespace().next()?.parse().ok())
            .unwrap_or(0.0);
        Self {
            cpu,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            memory_gib: (kib / (1024.0 * 1024.0) * 10.0).round() / 10.0,
            os: format!("{}/{}", std::env::consts::OS, std::env::consts::ARCH),
        }
    }
}

/// A result file: provenance, then the measured data.
#[derive(Clone, Debug, Serialize)]
pub struct ResultFile<'a, T: Serialize> {
    /// The command line that wrote it.
    pub command: String,
    /// `git describe --always --dirty` of the working tree at run time, or the build's
    /// `MRFLOW_COMMIT`, or `unknown`.
    pub commit: String,
    /// When it was written (UTC, RFC 3339).
    pub written: String,
    /// The machine.
    pub machine: Machine,
    /// The figures.
    pub data: &'a T,
}

/// The `MRFLOW_COMMIT` environment variable (set it when a binary runs outside the checkout
/// it was built from), else the commit of the working directory's checkout (`git describe
/// --always --dirty`), or `unknown`.
pub fn commit() -> String {
    if let Ok(c) = std::env::var("MRFLOW_COMMIT")
        && !c.trim().is_empty()
    {
        return c.trim().to_string();
    }
    std::process::Command::new("git")
        .args(["describe", "--always", "--dirty", "--abbrev=12"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

/// Now, UTC, as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn now_utc() -> String {
    utc(std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()))
}

/// `secs` after the Unix epoch, UTC, as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn utc(secs: u64) -> String {
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // days since 1970-01-01 to a civil date (Howard Hinnant's algorithm)
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Writes `data` with its provenance to `path` (JSON, atomically), creating the folder.
///
/// # Errors
/// When the file cannot be written.
pub fn write<T: Serialize>(path: &Path, data: &T) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let file = ResultFile {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        commit: commit(),
        written: now_utc(),
        machine: Machine::this(),
        data,
    };
    let json = serde_json::to_vec_pretty(&file)?;
    mrflow_io::write_atomic_bytes(path, &json)?;
    tracing::info!(path = %path.display(), "results written");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_date_is_civil_and_machine_readable() {
        // `date -u -d @SECS +%FT%TZ`
        assert_eq!(utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc(1_797_301_930), "2026-12-15T02:32:10Z");
        assert_eq!(utc(4_107_542_399), "2100-02-28T23:59:59Z");
        let now = now_utc();
        assert_eq!(now.len(), 20, "{now}");
        let year: i32 = now[..4].parse().unwrap();
        assert!((2024..2200).contains(&year), "{now}");
        assert!(now.ends_with('Z') && &now[4..5] == "-" && &now[10..11] == "T");
        let m = Machine::this();
        assert!(m.threads >= 1);
    }
}
