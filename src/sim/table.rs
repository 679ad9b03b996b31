//! The paper's Table I: per tier and policy, the success rate, the median Node Deletion,
//! recovery and total actions per success, and the failure-mode counts.

use serde::Serialize;
use serde_json::{Value, json};
use untangle_hil::referee::Failure;

use super::trial::TrialReport;

/// One row of the table.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Cell {
    pub tier: u8,
    pub policy: String,
    pub perception: String,
    pub trials: u32,
    pub successes: u32,
    /// Per success.
    pub node_deletions: Vec<u32>,
    pub recovery: Vec<u32>,
    pub total: Vec<u32>,
    /// Counts of A, B, C, D, E.
    pub failures: [u32; 5],
    /// Failed trials with a host fault the paper has no letter for.
    pub host_faults: u32,
    /// Trials the referee did not score: the HIL physics failed (strands passed through
    /// each other). Counted in `trials`, never as successes.
    pub void: u32,
}

/// The median of `v` (the mean of the middle two for an even count), `None` if empty.
pub fn median(v: &[u32]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_unstable();
    let n = s.len();
    Some(if n % 2 == 1 {
        f64::from(s[n / 2])
    } else {
        0.5 * (f64::from(s[n / 2 - 1]) + f64::from(s[n / 2]))
    })
}

impl Cell {
    pub fn new(tier: u8, policy: &str, perception: &str) -> Self {
        Cell {
            tier,
            policy: policy.into(),
            perception: perception.into(),
            ..Cell::default()
        }
    }

    pub fn add(&mut self, r: &TrialReport) {
        self.trials += 1;
        if r.verdict.void {
            self.void += 1;
        } else if r.verdict.success {
            self.successes += 1;
            self.node_deletions.push(r.node_deletions);
            self.recovery.push(r.recovery);
            self.total.push(r.total);
        } else if let Some(f) = r.verdict.failure {
            let i = Failure::ALL.iter().position(|&x| x == f).unwrap_or(0);
            self.failures[i] += 1;
        } else {
            self.host_faults += 1;
        }
    }

    /// The issue's JSON row: medians are `null` without a success.
    pub fn to_json(&self) -> Value {
        let f = &self.failures;
        json!({
            "tier": self.tier,
            "policy": self.policy,
            "perception": self.perception,
            "trials": self.trials,
            "successes": self.successes,
            "median_node_deletions": median(&self.node_deletions),
            "median_recovery": median(&self.recovery),
            "median_total": median(&self.total),
            "failures": {"A": f[0], "B": f[1], "C": f[2], "D": f[3], "E": f[4]},
            "host_faults": self.host_faults,
            "void": self.void,
        })
    }
}

/// `{"results": [...], "logs": [...]}`.
pub fn to_json(cells: &[Cell], logs: &[String]) -> Value {
    json!({
        "results": cells.iter().map(Cell::to_json).collect::<Vec<_>>(),
        "logs": logs,
    })
}

fn fmt_median(m: Option<f64>) -> String {
    m.map_or("—".into(), |v| format!("{v}"))
}

/// The table as text, in the paper's layout.
pub fn to_text(cells: &[Cell]) -> String {
    let mut out = String::new();
    out.push_str(
        "tier  policy  perception  success      ND   recovery  total   A  B  C  D  E  fault  void\n",
    );
    for c in cells {
        let f = &c.failures;
        out.push_str(&format!(
            "{:<5} {:<7} {:<11} {:>2}/{:<2} {:>4.0}%  {:>4} {:>9} {:>6}  {:>2} {:>2} {:>2} {:>2} {:>2} {:>5} {:>5}\n",
            c.tier,
            c.policy,
            c.perception,
            c.successes,
            c.trials,
            100.0 * f64::from(c.successes) / f64::from(c.trials.max(1)),
            fmt_median(median(&c.node_deletions)),
            fmt_median(median(&c.recovery)),
            fmt_median(median(&c.total)),
            f[0],
            f[1],
            f[2],
            f[3],
            f[4],
            c.host_faults,
            c.void,
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn medians_follow_the_usual_definition() {
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[3]), Some(3.0));
        assert_eq!(median(&[5, 1, 3]), Some(3.0));
        assert_eq!(median(&[4, 1, 3, 2]), Some(2.5));
    }

    #[test]
    fn json_row_has_the_issues_shape_with_null_medians_without_success() {
        let c = Cell {
            trials: 2,
            failures: [0, 1, 0, 1, 0],
            ..Cell::new(1, "HLS", "oracle")
        };
        let v = to_json(&[c], &["out/a.mcap".into()]);
        let row = &v["results"][0];
        assert_eq!(row["tier"], 1);
        assert_eq!(row["policy"], "HLS");
        assert_eq!(row["perception"], "oracle");
        assert_eq!(row["trials"], 2);
        assert_eq!(row["successes"], 0);
        assert!(row["median_node_deletions"].is_null() && row["median_total"].is_null());
        assert_eq!(row["failures"]["B"], 1);
        assert_eq!(row["failures"]["D"], 1);
        assert_eq!(v["logs"][0], "out/a.mcap");
    }
}
