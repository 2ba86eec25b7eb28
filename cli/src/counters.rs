//! The counters a telemetry sample carries, named: per host-link channel
//! (accepted, rejected, lost, late), the host link's rejections per reason,
//! the kernel's vision rejections per reason, the trust gate's stale
//! periods, and the kernel's own error counts. One formatter for every
//! place that shows them (`tandem telemetry --counters`, `tandem host-link`,
//! the report's counters table).

use tandem_hal::msg::Telemetry;
use tandem_hostio::link::{RejectReason, INBOUND};
use tandem_kernel::trust::VisionReject;

/// One named count.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Count {
    /// What is counted, e.g. `link.vision.accepted`, `link.reject.bad-code`,
    /// `vision.reject.stale`.
    pub name: String,
    /// The count.
    pub value: u64,
}

/// Every counter of `t`, in a fixed order: the kernel's counts, the gate's
/// stale periods, each channel's four counts, then the reasons (every
/// reason, zero or not, so that a table has the same rows in every run).
pub fn counts(t: &Telemetry) -> Vec<Count> {
    let mut out = Vec::new();
    let mut push = |name: String, value: u32| {
        out.push(Count {
            name,
            value: u64::from(value),
        })
    };
    for (name, v) in [
        ("kernel.host-rejects", t.host_rejects),
        ("kernel.host-errors", t.host_errors),
        ("kernel.sensor-rejects", t.sensor_rejects),
        ("kernel.bus-errors", t.bus_errors),
        ("kernel.late-ticks", t.late_ticks),
        ("kernel.missed-ticks", t.missed_ticks),
        ("kernel.overruns", t.overruns),
        ("gate.stale-periods", t.gate_stale_periods),
    ] {
        push(name.to_string(), v);
    }
    for (c, ch) in t.link.iter().zip(INBOUND) {
        let n = ch.name();
        push(format!("link.{n}.accepted"), c.accepted);
        push(format!("link.{n}.rejected"), c.rejected);
        push(format!("link.{n}.lost"), c.lost);
        push(format!("link.{n}.late"), c.late);
    }
    for (v, r) in t.link_rejects.iter().zip(RejectReason::ALL) {
        push(format!("link.reject.{}", r.name()), *v);
    }
    for (v, r) in t.vision_rejects.iter().zip(VisionReject::ALL) {
        push(format!("vision.reject.{}", r.name()), *v);
    }
    out
}

/// The counters of `t` as a JSON object `{name: value}` (the per-reason
/// counts only where they are not zero), for the session record's end line
/// and the report's counters table.
pub fn json(t: &Telemetry) -> serde_json::Value {
    let m: serde_json::Map<String, serde_json::Value> = counts(t)
        .into_iter()
        .filter(|c| !(c.name.contains(".reject.") && c.value == 0))
        .map(|c| (c.name, c.value.into()))
        .collect();
    serde_json::Value::Object(m)
}

/// The counters of `t` on one line, `name=value` separated by spaces;
/// the per-reason counts only where they are not zero.
pub fn line(t: &Telemetry) -> String {
    counts(t)
        .into_iter()
        .filter(|c| !(c.name.contains(".reject.") && c.value == 0))
        .map(|c| format!("{}={}", c.name, c.value))
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem_hal::msg::ChannelCounters;

    #[test]
    fn every_counter_is_named_once_and_in_place() {
        let mut t = Telemetry::default();
        t.link[3] = ChannelCounters {
            accepted: 7,
            rejected: 2,
            lost: 1,
            late: 1,
        };
        t.link_rejects[RejectReason::BadCode.index()] = 2;
        t.vision_rejects[VisionReject::Stale.code() as usize] = 5;
        t.gate_stale_periods = 3;
        let c = counts(&t);
        let get = |n: &str| c.iter().find(|x| x.name == n).map(|x| x.value);
        assert_eq!(get("link.vision.accepted"), Some(7));
        assert_eq!(get("link.vision.late"), Some(1));
        assert_eq!(get("link.operator.accepted"), Some(0));
        assert_eq!(get("link.reject.bad-code"), Some(2));
        assert_eq!(get("vision.reject.stale"), Some(5));
        assert_eq!(get("gate.stale-periods"), Some(3));
        let mut names: Vec<&str> = c.iter().map(|x| x.name.as_str()).collect();
        let n = names.len();
        assert_eq!(n, 8 + 5 * 4 + RejectReason::COUNT + VisionReject::ALL.len());
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), n, "unique names");
        let l = line(&t);
        assert!(l.contains("link.reject.bad-code=2"), "{l}");
        assert!(!l.contains("link.reject.padding"), "{l}");
        assert!(l.contains("gate.stale-periods=3"), "{l}");
        let j = json(&t);
        assert_eq!(j["link.reject.bad-code"], 2);
        assert_eq!(j["link.vision.accepted"], 7);
        assert!(j.get("link.reject.padding").is_none());
    }
}
