//! Responsiveness: how long a request waits for the transition that answers it. Shared by the
//! headless session (`surfcast play`) and the web player, so both report the same figure.

use super::Event;

/// A summary of latencies in milliseconds.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Latency {
    pub count: usize,
    pub mean: f64,
    pub p95: f64,
    pub max: f64,
}

impl Latency {
    pub fn of(mut v: Vec<f64>) -> Self {
        if v.is_empty() {
            return Self::default();
        }
        v.sort_by(f64::total_cmp);
        let p95 = v[((v.len() as f64 * 0.95).ceil() as usize).clamp(1, v.len()) - 1];
        Self { count: v.len(), mean: v.iter().sum::<f64>() / v.len() as f64, p95, max: v[v.len() - 1] }
    }
}

/// Request-to-answer latencies (ms): for each request `(time s, engine tick)`, the time of the
/// first event at or after its tick that answers it (a transition starts, the motion arrives, a
/// cut, or the request is found unreachable), from `events` as `(time s, tick, event)`.
pub fn latencies(events: &[(f64, u64, Event)], requests: &[(f64, u64)]) -> Vec<f64> {
    requests
        .iter()
        .filter_map(|&(t, tick)| {
            events
                .iter()
                .find(|(_, k, e)| {
                    *k >= tick
                        && matches!(
                            e,
                            Event::TransitionStart { .. } | Event::Arrived { .. } | Event::Cut { .. } | Event::Unreachable { .. }
                        )
                })
                .map(|(at, _, _)| ((at - t) * 1000.0).max(0.0))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_waits_for_its_answer_and_the_summary_orders_them() {
        let start = Event::TransitionStart { from: 0, to: 1, from_frame: 4, to_frame: 2, half_window: 2 };
        let events = vec![
            (0.0, 0, Event::Requested { motion: 1 }),
            (0.5, 12, start),
            (2.0, 50, Event::Arrived { motion: 1 }),
            (3.0, 75, Event::Unreachable { motion: 3 }),
        ];
        // Requested at tick 0 (t 0.1): answered by the transition at 0.5 s. At tick 40: by the
        // arrival at 2.0 s. At tick 75: unreachable, found at once. After every event: none.
        let v = latencies(&events, &[(0.1, 0), (1.5, 40), (3.0, 75), (4.0, 90)]);
        assert_eq!(v.len(), 3);
        assert!((v[0] - 400.0).abs() < 1e-9 && (v[1] - 500.0).abs() < 1e-9 && v[2] == 0.0, "{v:?}");
        let s = Latency::of(v);
        assert_eq!((s.count, s.max), (3, 500.0));
        assert!((s.mean - 300.0).abs() < 1e-9 && s.p95 == 500.0, "{s:?}");
        assert_eq!(Latency::of(Vec::new()), Latency::default());
    }
}
