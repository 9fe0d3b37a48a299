//! What a CI job asks of a session (`surfcast play --expect-*`): a first frame within a time,
//! at most so many stalls, a share of frames drawn at the top texture level, and motions
//! fetched in a given order. [`Expect::check`] names the first that failed.

use crate::session::{Logs, Report};

/// The expectations; `None` asks nothing.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Expect {
    /// The first frame within this many milliseconds.
    pub ttff_ms: Option<f64>,
    /// At most this many stalls.
    pub stalls: Option<u64>,
    /// At least this percentage of the frames drawn at the top texture level.
    pub top_level_pct: Option<f64>,
    /// These motions' first fetches in this order (others may come between them).
    pub order: Option<Vec<String>>,
}

/// An expectation that failed: its flag and what was seen.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{flag} failed: {seen}")]
pub struct Failed {
    pub flag: &'static str,
    pub seen: String,
}

impl Expect {
    /// Reads `--expect-order`'s file: one motion a line, `#` comments.
    pub fn parse_order(text: &str) -> Vec<String> {
        text.lines().map(|l| l.split('#').next().unwrap_or("").trim()).filter(|l| !l.is_empty()).map(str::to_owned).collect()
    }

    /// The first expectation the session does not meet, in the order of the fields.
    pub fn check(&self, report: &Report, logs: &Logs) -> Result<(), Failed> {
        let fail = |flag, seen: String| Err(Failed { flag, seen });
        if let Some(limit) = self.ttff_ms {
            match report.ttff_ms {
                Some(t) if t <= limit => {}
                Some(t) => return fail("--expect-ttff-ms", format!("first frame after {t:.0} ms, more than {limit:.0}")),
                None => return fail("--expect-ttff-ms", "no frame was drawn".into()),
            }
        }
        if let Some(limit) = self.stalls
            && report.stalls > limit
        {
            return fail("--expect-stalls", format!("{} stalls ({:.0} ms), more than {limit}", report.stalls, report.stall_ms));
        }
        if let Some(pct) = self.top_level_pct {
            let drawn: u64 = report.texture_level_histogram.iter().sum();
            let top = report.texture_level_histogram.first().copied().unwrap_or(0);
            let share = if drawn == 0 { 0.0 } else { 100.0 * top as f64 / drawn as f64 };
            if share < pct {
                return fail("--expect-top-level", format!("{share:.1}% of {drawn} frames at the top level, less than {pct}%"));
            }
        }
        if let Some(order) = &self.order {
            let seen = logs.motion_order();
            let positions: Vec<Option<usize>> = order.iter().map(|m| seen.iter().position(|s| s == m)).collect();
            if let Some(i) = positions.iter().position(Option::is_none) {
                return fail("--expect-order", format!("{} was never fetched (fetched: {})", order[i], seen.join(", ")));
            }
            if positions.windows(2).any(|w| w[0] > w[1]) {
                let first: Vec<&str> = seen.iter().copied().filter(|s| order.iter().any(|m| m == s)).collect();
                return fail("--expect-order", format!("fetched in the order {}, not {}", first.join(", "), order.join(", ")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(ttff: Option<f64>, stalls: u64, histogram: Vec<u64>) -> Report {
        let session = surfcast_client::session::Report { ttff_ms: ttff, stalls, texture_level_histogram: histogram, ..Default::default() };
        Report { session, bandwidth_bytes_per_s: 1e6, rtt_ms: 50.0 }
    }

    fn logs(motions: &[&str]) -> Logs {
        Logs { motion_fetches: motions.iter().enumerate().map(|(i, m)| (i as f64, (*m).to_owned())).collect(), ..Logs::default() }
    }

    #[test]
    fn each_expectation_fails_by_its_flag() {
        let r = report(Some(900.0), 2, vec![90, 10]);
        let l = logs(&["idle", "walk", "idle", "run"]);
        assert_eq!(Expect::default().check(&r, &l), Ok(()));
        let met =
            Expect { ttff_ms: Some(1000.0), stalls: Some(2), top_level_pct: Some(90.0), order: Some(vec!["walk".into(), "run".into()]) };
        assert_eq!(met.check(&r, &l), Ok(()));
        let flag = |e: Expect| e.check(&r, &l).expect_err("fails").flag;
        assert_eq!(flag(Expect { ttff_ms: Some(500.0), ..met.clone() }), "--expect-ttff-ms");
        assert_eq!(flag(Expect { stalls: Some(1), ..met.clone() }), "--expect-stalls");
        assert_eq!(flag(Expect { top_level_pct: Some(95.0), ..met.clone() }), "--expect-top-level");
        assert_eq!(flag(Expect { order: Some(vec!["run".into(), "walk".into()]), ..met.clone() }), "--expect-order");
        assert_eq!(flag(Expect { order: Some(vec!["jump".into()]), ..met.clone() }), "--expect-order");
        // The first that fails is named.
        assert_eq!(flag(Expect { ttff_ms: Some(1.0), stalls: Some(0), ..met.clone() }), "--expect-ttff-ms");
        assert_eq!(report(None, 0, vec![]).ttff_ms, None);
        assert!(Expect { ttff_ms: Some(1e9), ..Expect::default() }.check(&report(None, 0, vec![]), &l).is_err(), "no frame fails a ttff");
        assert_eq!(Expect::parse_order("# the dance\nwalk\n\n run # then\n"), vec!["walk".to_string(), "run".to_string()]);
    }
}
