//! The constraint rule of Sec. IV-D, written once for every task: a
//! requirement `γ ⋈ γ_d` with gain `k`, margin `m` and optional time
//! feed-forward becomes bounds on the velocity-level row
//!
//! ```text
//! ∂γ/∂q · q̇ + ν  ⋈  −k((γ − γ_d) ± m) − ∂γ/∂t        (Sec. IV-D.1, IV-D.2)
//! ```
//!
//! with `+m` for `≤` (stay `m` inside the upper limit) and `−m` for `≥`.

use thiserror::Error;

/// The relation `⋈` between a task value and its desired value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Relation {
    /// `γ = γ_d` (no margin).
    Equal,
    /// `γ ≤ γ_d`.
    AtMost,
    /// `γ ≥ γ_d`.
    AtLeast,
    /// `γ_d + lower ≤ γ ≤ γ_d + upper`.
    Band {
        /// Offset of the lower edge from `γ_d`.
        lower: f64,
        /// Offset of the upper edge from `γ_d`.
        upper: f64,
    },
}

impl Relation {
    /// How far `value` is outside the set this relation allows around
    /// `desired` (0 when satisfied).
    pub fn violation(self, value: f64, desired: f64) -> f64 {
        let e = value - desired;
        match self {
            Relation::Equal => e.abs(),
            Relation::AtMost => e.max(0.0),
            Relation::AtLeast => (-e).max(0.0),
            Relation::Band { lower, upper } => (lower - e).max(e - upper).max(0.0),
        }
    }
}

/// A constraint rule that failed validation.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RuleError {
    /// A gain below zero or not a number.
    #[error("gain must be a finite number ≥ 0, got {0}")]
    Gain(f64),
    /// A margin below zero or not a number.
    #[error("margin must be a finite number ≥ 0, got {0}")]
    Margin(f64),
    /// A slack weight that is not positive.
    #[error("slack weight must be a finite number > 0, got {0}")]
    SlackWeight(f64),
    /// A band whose edges are crossed or not numbers.
    #[error("band edges must be finite with lower ≤ upper, got [{0}, {1}]")]
    Band(f64, f64),
    /// An equality with a margin.
    #[error("an equality takes no margin (got {0})")]
    EqualityMargin(f64),
}

/// The rule: relation, gain `k`, margin `m`, slack weight `w` (a hard
/// constraint without it) and whether `−∂γ/∂t` is fed forward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstraintRule {
    relation: Relation,
    gain: f64,
    margin: f64,
    slack_weight: Option<f64>,
    feed_forward: bool,
}

impl ConstraintRule {
    /// A validated rule. Feed-forward is on; use [`without_feed_forward`](Self::without_feed_forward) to drop it.
    pub fn new(
        relation: Relation,
        gain: f64,
        margin: f64,
        slack_weight: Option<f64>,
    ) -> Result<Self, RuleError> {
        if !(gain.is_finite() && gain >= 0.0) {
            return Err(RuleError::Gain(gain));
        }
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(RuleError::Margin(margin));
        }
        if relation == Relation::Equal && margin != 0.0 {
            return Err(RuleError::EqualityMargin(margin));
        }
        if let Relation::Band { lower, upper } = relation {
            if !(lower.is_finite() && upper.is_finite() && lower <= upper) {
                return Err(RuleError::Band(lower, upper));
            }
        }
        if let Some(w) = slack_weight {
            if !(w.is_finite() && w > 0.0) {
                return Err(RuleError::SlackWeight(w));
            }
        }
        Ok(Self {
            relation,
            gain,
            margin,
            slack_weight,
            feed_forward: true,
        })
    }

    /// The same rule with gain `gain` (finite, ≥ 0).
    pub fn with_gain(mut self, gain: f64) -> Result<Self, RuleError> {
        if !(gain.is_finite() && gain >= 0.0) {
            return Err(RuleError::Gain(gain));
        }
        self.gain = gain;
        Ok(self)
    }

    /// The same soft rule with slack weight `weight` (finite, > 0).
    pub fn with_slack_weight(mut self, weight: f64) -> Result<Self, RuleError> {
        if !(weight.is_finite() && weight > 0.0) {
            return Err(RuleError::SlackWeight(weight));
        }
        self.slack_weight = Some(weight);
        Ok(self)
    }

    /// The same rule without the time feed-forward term.
    pub fn without_feed_forward(mut self) -> Self {
        self.feed_forward = false;
        self
    }

    /// The relation.
    pub fn relation(&self) -> Relation {
        self.relation
    }

    /// The gain `k`.
    pub fn gain(&self) -> f64 {
        self.gain
    }

    /// The margin `m`.
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// The slack weight `w`, if the constraint is soft.
    pub fn slack_weight(&self) -> Option<f64> {
        self.slack_weight
    }

    /// Bounds `(lower, upper)` on `∂γ/∂q · q̇ + ν` for one row with value
    /// `value`, desired value `desired` and time derivative `dt` (`∂γ/∂t`).
    pub fn bounds(&self, value: f64, desired: f64, dt: f64) -> (f64, f64) {
        let ff = if self.feed_forward { dt } else { 0.0 };
        let e = value - desired;
        let k = self.gain;
        let m = self.margin;
        match self.relation {
            Relation::Equal => {
                let b = -k * e - ff;
                (b, b)
            }
            Relation::AtMost => (f64::NEG_INFINITY, -k * (e + m) - ff),
            Relation::AtLeast => (-k * (e - m) - ff, f64::INFINITY),
            Relation::Band { lower, upper } => {
                (-k * (e - lower - m) - ff, -k * (e - upper + m) - ff)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rule_matches_sec_iv_d() {
        // γ ≤ γ_d: ∂γ/∂q q̇ ≤ −k((γ − γ_d) + m) − ∂γ/∂t.
        let r = ConstraintRule::new(Relation::AtMost, 2.0, 0.1, Some(10.0)).unwrap();
        assert_eq!(
            r.bounds(1.0, 1.5, 0.3),
            (f64::NEG_INFINITY, -2.0 * (-0.5 + 0.1) - 0.3)
        );
        assert_eq!(
            r.without_feed_forward().bounds(1.0, 1.5, 0.3).1,
            -2.0 * (-0.5 + 0.1)
        );
        let e = ConstraintRule::new(Relation::Equal, 1.0, 0.0, None).unwrap();
        assert_eq!(e.bounds(2.0, 1.0, 0.5), (-1.5, -1.5));
        // k = 0 is the paper's velocity-level tracking: the target's velocity only.
        let track = ConstraintRule::new(Relation::Equal, 0.0, 0.0, None).unwrap();
        assert_eq!(track.bounds(7.0, 0.0, -0.25), (0.25, 0.25));
        let ge = ConstraintRule::new(Relation::AtLeast, 1.0, 0.2, None).unwrap();
        assert_eq!(ge.bounds(0.0, 1.0, 0.0), (1.0 + 0.2, f64::INFINITY));
        let band = ConstraintRule::new(
            Relation::Band {
                lower: -1.0,
                upper: 1.0,
            },
            1.0,
            0.0,
            None,
        )
        .unwrap();
        assert_eq!(band.bounds(0.5, 0.0, 0.0), (-1.5, 0.5));
        // A margin narrows the band from both sides: γ_d + l + m ≤ γ ≤ γ_d + u − m,
        // and the feed-forward shifts both rows.
        let narrowed = ConstraintRule::new(
            Relation::Band {
                lower: -1.0,
                upper: 1.0,
            },
            2.0,
            0.25,
            None,
        )
        .unwrap();
        let (e, ff) = (0.5, 0.125);
        assert_eq!(
            narrowed.bounds(e, 0.0, ff),
            (-2.0 * (e + 1.0 - 0.25) - ff, -2.0 * (e - 1.0 + 0.25) - ff)
        );
    }

    #[test]
    fn a_satisfied_inequality_allows_standing_still_and_a_violated_one_pushes_back() {
        let r = ConstraintRule::new(Relation::AtMost, 1.0, 0.05, None).unwrap();
        assert!(r.bounds(0.5, 1.0, 0.0).1 > 0.0); // inside: q̇ = 0 is allowed
        assert!(r.bounds(1.2, 1.0, 0.0).1 < 0.0); // outside: must decrease
    }

    #[test]
    fn constructors_say_what_is_wrong() {
        assert_eq!(
            ConstraintRule::new(Relation::Equal, -1.0, 0.0, None),
            Err(RuleError::Gain(-1.0))
        );
        assert!(matches!(
            ConstraintRule::new(Relation::AtMost, f64::NAN, 0.0, None),
            Err(RuleError::Gain(_))
        ));
        assert_eq!(
            ConstraintRule::new(Relation::AtMost, 1.0, -0.1, None),
            Err(RuleError::Margin(-0.1))
        );
        assert_eq!(
            ConstraintRule::new(Relation::Equal, 1.0, 0.1, None),
            Err(RuleError::EqualityMargin(0.1))
        );
        assert_eq!(
            ConstraintRule::new(Relation::AtMost, 1.0, 0.0, Some(0.0)),
            Err(RuleError::SlackWeight(0.0))
        );
        let crossed = Relation::Band {
            lower: 1.0,
            upper: -1.0,
        };
        assert_eq!(
            ConstraintRule::new(crossed, 1.0, 0.0, None),
            Err(RuleError::Band(1.0, -1.0))
        );
        let msg = RuleError::Gain(-1.0).to_string();
        assert!(msg.contains("≥ 0") && msg.contains("-1"));
    }
}
