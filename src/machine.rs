//! What the machine a command runs on has: its memory (Linux `MemTotal`, or a cgroup's limit
//! where lower). The fit's default budget (`fit::budget`) and the simulator's size check
//! (`simulate::apparatus`) read it.

/// The machine's memory in bytes: `MemTotal` of `/proc/meminfo`, or the cgroup's
/// `memory.max` where lower; None where neither can be read.
pub fn memory_bytes() -> Option<u64> {
    let total = std::fs::read_to_string("/proc/meminfo").ok().and_then(|s| {
        let line = s.lines().find(|l| l.starts_with("MemTotal:"))?;
        Some(line.split_whitespace().nth(1)?.parse::<u64>().ok()? * 1024)
    });
    let cgroup = std::fs::read_to_string("/sys/fs/cgroup/memory.max")
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok());
    total.map(|t| cgroup.map_or(t, |c| c.min(t)))
}

#[cfg(test)]
mod tests {
    /// On Linux the machine's memory is found, and is more than a megabyte.
    #[test]
    fn memory_is_found_on_linux() {
        if cfg!(target_os = "linux") {
            assert!(super::memory_bytes().is_some_and(|m| m > 1 << 20));
        }
    }
}
