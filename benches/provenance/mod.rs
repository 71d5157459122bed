//! The line every results file opens with after its title: when the bench ran and on what
//! machine, so that a figure can be read with its circumstances and made again.

/// "Run 2026-12-23T14:05:09Z on AMD EPYC 7B13, 2 threads."
pub fn line() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|name| name.trim().to_owned())
        })
        .unwrap_or_else(|| "an unknown CPU".into());
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let date = humantime::format_rfc3339_seconds(std::time::SystemTime::now());
    format!("Run {date} on {cpu}, {threads} threads.")
}
