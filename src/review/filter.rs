//! The episode table's filter language: what the operator types after the filter key, parsed into a
//! typed predicate over one row (never matched as a string). Terms separated by spaces are ANDed, a
//! leading `!` negates one. Pure: no I/O, no terminal; `app` applies it, `view` shows its errors.
//!
//! ```text
//! len<30  dur>=2  idle>0.5  idle>50%  jerk>40  lag>0.1  lag>100ms  grip<1  drop>0
//! flag:jerk  flag:any  flag:drop|dup      label:failure  label:success|none
//! decision:delete  decision:keep|review|none      ep:10-20  10-20  3,5,9  12
//! free words (substring of task, note, label, decision, flags)      !flag:any  !label:success
//! ```

use crate::dataset::metrics::{EpisodeMetrics, Flag};
use crate::dataset::sidecar::{Decision, EpisodeFlag, EpisodeNotes};

/// Every form a term can take, for error messages and the filter prompt.
pub const SYNTAX: &str = "len|dur|idle|jerk|lag|grip|drop <,<=,>,>=,=,!= N (idle 0.5 or 50%, lag 0.1 or 100ms) · flag:NAME|any · label:success|failure|none · decision:keep|delete|review|none · ep:10-20 or 3,5,9 · words · !term";

/// A column a term compares with a number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Frames.
    Len,
    /// Seconds.
    Dur,
    /// Fraction 0..1 of still frames.
    Idle,
    Jerk,
    /// Seconds.
    Lag,
    Grip,
    /// Dropped plus duplicated frames (the table's `drop` column).
    Drop,
}

impl Metric {
    const ALL: [(&'static str, Metric); 7] = [
        ("len", Metric::Len),
        ("dur", Metric::Dur),
        ("idle", Metric::Idle),
        ("jerk", Metric::Jerk),
        ("lag", Metric::Lag),
        ("grip", Metric::Grip),
        ("drop", Metric::Drop),
    ];
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cmp {
    Lt,
    Le,
    Gt,
    Ge,
    Eq,
    Ne,
}

impl Cmp {
    fn holds(self, a: f64, b: f64) -> bool {
        let close = (a - b).abs() <= 1e-9 * b.abs().max(1.0);
        match self {
            Cmp::Lt => a < b,
            Cmp::Le => a <= b || close,
            Cmp::Gt => a > b,
            Cmp::Ge => a >= b || close,
            Cmp::Eq => close,
            Cmp::Ne => !close,
        }
    }
}

/// What `flag:` names: a quality flag of the metrics, a recorder flag of the notes, or any of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlagSel {
    Any,
    Metric(Flag),
    Recorder(EpisodeFlag),
}

const FLAG_NAMES: [(&str, FlagSel); 12] = [
    ("any", FlagSel::Any),
    ("dur", FlagSel::Metric(Flag::Duration)),
    ("idle", FlagSel::Metric(Flag::Idle)),
    ("jerk", FlagSel::Metric(Flag::Jerk)),
    ("drop", FlagSel::Metric(Flag::Dropped)),
    ("dup", FlagSel::Metric(Flag::Duplicated)),
    ("frz", FlagSel::Metric(Flag::Frozen)),
    ("lag", FlagSel::Metric(Flag::Lag)),
    ("tele", FlagSel::Metric(Flag::Teleop)),
    ("slow", FlagSel::Recorder(EpisodeFlag::Slow)),
    ("stall", FlagSel::Recorder(EpisodeFlag::CameraStall)),
    ("stale", FlagSel::Recorder(EpisodeFlag::RobotStale)),
];

/// What `label:` names; `None` is an episode without a label.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LabelSel {
    Success,
    Failure,
    None,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Term {
    Not(Box<Term>),
    Compare {
        metric: Metric,
        cmp: Cmp,
        value: f64,
    },
    /// Any of these flags.
    Flag(Vec<FlagSel>),
    /// Any of these labels.
    Label(Vec<LabelSel>),
    /// Any of these decisions (`None`: undecided).
    Decision(Vec<Option<Decision>>),
    /// Episode numbers in any of these inclusive ranges.
    Episodes(Vec<(i64, i64)>),
    /// Lowercase substring of task, note, label, decision or flags.
    Word(String),
}

/// A parsed filter: every term must hold. The empty filter matches everything.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Filter {
    pub terms: Vec<Term>,
}

/// A term that does not parse: which one and why; `Display` adds every valid form.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("filter term \"{term}\": {why} (valid: {})", SYNTAX)]
pub struct FilterError {
    pub term: String,
    pub why: String,
}

/// One row of the episode table, as the filter sees it.
pub struct Row<'a> {
    pub episode: i64,
    pub length: u64,
    pub duration_s: f64,
    /// Every task of the episode (joined with " | " when several).
    pub task: std::borrow::Cow<'a, str>,
    pub metrics: Option<&'a EpisodeMetrics>,
    pub notes: Option<&'a EpisodeNotes>,
}

impl Row<'_> {
    fn value(&self, m: Metric) -> Option<f64> {
        let x = self.metrics;
        match m {
            Metric::Len => Some(self.length as f64),
            Metric::Dur => Some(self.duration_s),
            Metric::Idle => x.and_then(|x| x.idle_fraction),
            Metric::Jerk => x.and_then(|x| x.jerk_rms),
            Metric::Lag => x.and_then(|x| x.lag_s),
            Metric::Grip => x.and_then(|x| x.gripper_travel),
            Metric::Drop => x.map(|x| (x.dropped_frames + x.duplicate_frames) as f64),
        }
    }

    fn has_flag(&self, f: FlagSel) -> bool {
        let metric = |f: Flag| self.metrics.is_some_and(|m| m.flags.contains(&f));
        let recorder = |f: EpisodeFlag| self.notes.is_some_and(|n| n.flags.contains(&f));
        match f {
            FlagSel::Metric(f) => metric(f),
            FlagSel::Recorder(f) => recorder(f),
            FlagSel::Any => {
                self.metrics.is_some_and(|m| !m.flags.is_empty())
                    || FLAG_NAMES.iter().any(|(_, s)| match s {
                        FlagSel::Recorder(f) => recorder(*f),
                        _ => false,
                    })
            }
        }
    }

    /// What free words match (lowercase): task, note, label, decision, flags.
    fn haystack(&self) -> String {
        let mut s = self.task.to_string();
        if let Some(n) = self.notes {
            for part in [n.note.as_str(), n.label.as_str()] {
                s.push(' ');
                s.push_str(part);
            }
            if let Some(d) = n.decision {
                s.push(' ');
                s.push_str(d.label());
            }
        }
        if let Some(m) = self.metrics {
            for f in &m.flags {
                s.push(' ');
                s.push_str(f.label());
            }
        }
        s.to_lowercase()
    }
}

impl Filter {
    /// Parse what the operator typed. Never panics; the first bad term is the error.
    pub fn parse(text: &str) -> Result<Filter, FilterError> {
        let terms = text
            .split_whitespace()
            .map(parse_term)
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Filter { terms })
    }

    pub fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    pub fn matches(&self, row: &Row) -> bool {
        // The haystack is built once per row, and only when a word needs it.
        let mut hay: Option<String> = None;
        self.terms.iter().all(|t| holds(t, row, &mut hay))
    }
}

fn holds(t: &Term, row: &Row, hay: &mut Option<String>) -> bool {
    match t {
        Term::Not(t) => !holds(t, row, hay),
        Term::Compare { metric, cmp, value } => {
            row.value(*metric).is_some_and(|v| cmp.holds(v, *value))
        }
        Term::Flag(fs) => fs.iter().any(|&f| row.has_flag(f)),
        Term::Label(ls) => {
            let label = row.notes.map(|n| n.label.as_str()).unwrap_or("");
            ls.iter().any(|l| match l {
                LabelSel::Success => label == "success",
                LabelSel::Failure => label == "failure",
                LabelSel::None => label.is_empty(),
            })
        }
        Term::Decision(ds) => ds.contains(&row.notes.and_then(|n| n.decision)),
        Term::Episodes(rs) => rs.iter().any(|&(a, b)| (a..=b).contains(&row.episode)),
        Term::Word(w) => hay
            .get_or_insert_with(|| row.haystack())
            .contains(w.as_str()),
    }
}

fn err(term: &str, why: impl Into<String>) -> FilterError {
    FilterError {
        term: term.to_string(),
        why: why.into(),
    }
}

fn parse_term(term: &str) -> Result<Term, FilterError> {
    // Leading `!`s negate (counted, not recursed: a long run of them cannot overflow the stack).
    let body = term.trim_start_matches('!');
    let negations = term.len() - body.len();
    if body.is_empty() {
        return Err(err(term, "`!` negates the term after it, e.g. !flag:any"));
    }
    let t = parse_positive(term, body)?;
    Ok(if negations % 2 == 1 {
        Term::Not(Box::new(t))
    } else {
        t
    })
}

fn parse_positive(term: &str, body: &str) -> Result<Term, FilterError> {
    if let Some((key, value)) = body.split_once(':') {
        let is_key = !key.is_empty() && key.chars().all(|c| c.is_ascii_alphabetic() || c == '_');
        if is_key {
            return parse_keyed(term, &key.to_ascii_lowercase(), value);
        }
    }
    let name_len = body
        .find(|c: char| !c.is_ascii_alphabetic())
        .unwrap_or(body.len());
    let (name, rest) = body.split_at(name_len);
    if let Some((cmp, value)) = operator(rest) {
        let lower = name.to_ascii_lowercase();
        let Some(&(_, metric)) = Metric::ALL.iter().find(|(n, _)| *n == lower) else {
            let names: Vec<&str> = Metric::ALL.iter().map(|(n, _)| *n).collect();
            return Err(err(
                term,
                if name.is_empty() {
                    format!("compare a column: {}, e.g. len<30", names.join(" "))
                } else {
                    format!(
                        "no column \"{name}\" to compare; the numeric ones are {}",
                        names.join(" ")
                    )
                },
            ));
        };
        let value = parse_value(term, metric, value)?;
        return Ok(Term::Compare { metric, cmp, value });
    }
    if body.chars().any(|c| c.is_ascii_digit())
        && body
            .chars()
            .all(|c| c.is_ascii_digit() || c == ',' || c == '-')
    {
        return parse_episodes(term, body);
    }
    Ok(Term::Word(body.to_lowercase()))
}

/// `<30` -> (Lt, "30").
fn operator(rest: &str) -> Option<(Cmp, &str)> {
    const OPS: [(&str, Cmp); 7] = [
        ("<=", Cmp::Le),
        (">=", Cmp::Ge),
        ("!=", Cmp::Ne),
        ("==", Cmp::Eq),
        ("<", Cmp::Lt),
        (">", Cmp::Gt),
        ("=", Cmp::Eq),
    ];
    OPS.iter()
        .find_map(|(op, c)| rest.strip_prefix(op).map(|v| (*c, v)))
}

fn parse_value(term: &str, metric: Metric, text: &str) -> Result<f64, FilterError> {
    let lower = text.to_ascii_lowercase();
    let number = |s: &str| -> Result<f64, FilterError> {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| {
                let example = match metric {
                    Metric::Len => "len<30 (frames)",
                    Metric::Dur => "dur>2.5 (seconds)",
                    Metric::Idle => "idle>0.5 or idle>50%",
                    Metric::Jerk => "jerk>40",
                    Metric::Lag => "lag>0.1 (seconds) or lag>100ms",
                    Metric::Grip => "grip<0.5",
                    Metric::Drop => "drop>0",
                };
                if text.is_empty() {
                    err(term, format!("a number is missing, e.g. {example}"))
                } else {
                    err(term, format!("\"{text}\" is not a number, e.g. {example}"))
                }
            })
    };
    match metric {
        Metric::Idle => {
            if let Some(p) = lower.strip_suffix('%') {
                return Ok(number(p)? / 100.0);
            }
            let v = number(&lower)?;
            if v > 1.0 {
                return Err(err(
                    term,
                    format!(
                        "idle is a fraction 0..1 or a percentage: write idle>{} or idle>{v}%",
                        v / 100.0
                    ),
                ));
            }
            Ok(v)
        }
        Metric::Lag => {
            if let Some(ms) = lower.strip_suffix("ms") {
                return Ok(number(ms)? / 1000.0);
            }
            let v = number(lower.strip_suffix('s').unwrap_or(&lower))?;
            if v >= 1.0 && !lower.ends_with('s') {
                return Err(err(
                    term,
                    format!(
                        "lag is in seconds (0..0.5): write lag>{} or lag>{v}ms",
                        v / 1000.0
                    ),
                ));
            }
            Ok(v)
        }
        Metric::Dur => number(lower.strip_suffix('s').unwrap_or(&lower)),
        _ => number(&lower),
    }
}

fn parse_keyed(term: &str, key: &str, value: &str) -> Result<Term, FilterError> {
    let alternatives: Vec<&str> = value.split('|').collect();
    if alternatives.iter().any(|a| a.is_empty()) {
        return Err(err(
            term,
            format!("{key}: needs a value, e.g. {}", example_of(key)),
        ));
    }
    let pick = |valid: &str, f: &dyn Fn(&str) -> Option<()>| -> Result<(), FilterError> {
        for a in &alternatives {
            if f(&a.to_ascii_lowercase()).is_none() {
                return Err(err(term, format!("{key}: is one of {valid}, not \"{a}\"")));
            }
        }
        Ok(())
    };
    let lowered = || alternatives.iter().map(|a| a.to_ascii_lowercase());
    match key {
        "flag" | "flags" => {
            let names: Vec<&str> = FLAG_NAMES.iter().map(|(n, _)| *n).collect();
            let find = |a: &str| FLAG_NAMES.iter().find(|(n, _)| *n == a).map(|(_, f)| *f);
            pick(&names.join("|"), &|a| find(a).map(|_| ()))?;
            Ok(Term::Flag(lowered().filter_map(|a| find(&a)).collect()))
        }
        "label" => {
            let find = |a: &str| match a {
                "success" => Some(LabelSel::Success),
                "failure" => Some(LabelSel::Failure),
                "none" => Some(LabelSel::None),
                _ => None,
            };
            pick("success|failure|none", &|a| find(a).map(|_| ()))?;
            Ok(Term::Label(lowered().filter_map(|a| find(&a)).collect()))
        }
        "decision" | "dec" => {
            let find = |a: &str| match a {
                "keep" => Some(Some(Decision::Keep)),
                "delete" => Some(Some(Decision::Delete)),
                "review" | "needs_review" => Some(Some(Decision::NeedsReview)),
                "none" => Some(None),
                _ => None,
            };
            pick("keep|delete|review|none", &|a| find(a).map(|_| ()))?;
            Ok(Term::Decision(lowered().filter_map(|a| find(&a)).collect()))
        }
        "ep" | "episode" => parse_episodes(term, value),
        _ => Err(err(
            term,
            format!("no filter key \"{key}:\"; the keys are flag: label: decision: ep:"),
        )),
    }
}

fn example_of(key: &str) -> &'static str {
    match key {
        "flag" | "flags" => "flag:jerk",
        "label" => "label:failure",
        "decision" | "dec" => "decision:delete",
        _ => "ep:10-20",
    }
}

/// `3,5,10-20` (negative single numbers too: the lenient reader keeps them).
fn parse_episodes(term: &str, text: &str) -> Result<Term, FilterError> {
    let bad = |item: &str| {
        err(
            term,
            format!("\"{item}\" is not an episode or a range; write e.g. 12, 10-20 or 3,5,9"),
        )
    };
    let mut ranges = Vec::new();
    for item in text.split(',') {
        if item.is_empty() {
            return Err(bad(item));
        }
        if let Ok(e) = item.parse::<i64>() {
            ranges.push((e, e));
            continue;
        }
        // The range's dash is the first one after the first character (which may be a minus).
        let Some(p) = item
            .char_indices()
            .skip(1)
            .find(|&(_, c)| c == '-')
            .map(|(i, _)| i)
        else {
            return Err(bad(item));
        };
        let (a, b) = (&item[..p], &item[p + 1..]);
        let (Ok(a), Ok(b)) = (a.parse::<i64>(), b.parse::<i64>()) else {
            return Err(bad(item));
        };
        if a > b {
            return Err(err(
                term,
                format!("the range {item} runs backwards; write the smaller episode first"),
            ));
        }
        ranges.push((a, b));
    }
    Ok(Term::Episodes(ranges))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn row<'a>(
        episode: i64,
        length: u64,
        metrics: Option<&'a EpisodeMetrics>,
        notes: Option<&'a EpisodeNotes>,
    ) -> Row<'a> {
        Row {
            episode,
            length,
            duration_s: length as f64 / 50.0,
            task: "pick up the tube".into(),
            metrics,
            notes,
        }
    }

    #[test]
    fn numeric_terms_parse_with_their_units() {
        let f = Filter::parse("len<30 idle>50% lag>=100ms dur<=2s jerk!=3").unwrap();
        assert_eq!(
            f.terms,
            vec![
                Term::Compare {
                    metric: Metric::Len,
                    cmp: Cmp::Lt,
                    value: 30.0
                },
                Term::Compare {
                    metric: Metric::Idle,
                    cmp: Cmp::Gt,
                    value: 0.5
                },
                Term::Compare {
                    metric: Metric::Lag,
                    cmp: Cmp::Ge,
                    value: 0.1
                },
                Term::Compare {
                    metric: Metric::Dur,
                    cmp: Cmp::Le,
                    value: 2.0
                },
                Term::Compare {
                    metric: Metric::Jerk,
                    cmp: Cmp::Ne,
                    value: 3.0
                },
            ]
        );
        assert_eq!(
            Filter::parse("idle>0.5").unwrap(),
            Filter::parse("IDLE>50%").unwrap()
        );
    }

    #[test]
    fn keyed_terms_episode_lists_words_and_negation() {
        let f = Filter::parse(
            "flag:jerk|drop label:failure decision:review|none 10-20 ep:3,5 -2 Tube !flag:any",
        )
        .unwrap();
        assert_eq!(
            f.terms,
            vec![
                Term::Flag(vec![
                    FlagSel::Metric(Flag::Jerk),
                    FlagSel::Metric(Flag::Dropped)
                ]),
                Term::Label(vec![LabelSel::Failure]),
                Term::Decision(vec![Some(Decision::NeedsReview), None]),
                Term::Episodes(vec![(10, 20)]),
                Term::Episodes(vec![(3, 3), (5, 5)]),
                Term::Episodes(vec![(-2, -2)]),
                Term::Word("tube".into()),
                Term::Not(Box::new(Term::Flag(vec![FlagSel::Any]))),
            ]
        );
        assert_eq!(
            Filter::parse("!!12").unwrap().terms,
            vec![Term::Episodes(vec![(12, 12)])]
        );
    }

    #[test]
    fn bad_terms_name_the_term_and_the_valid_forms() {
        for (text, term, why) in [
            (
                "len<30 len<x",
                "len<x",
                "\"x\" is not a number, e.g. len<30",
            ),
            ("len<", "len<", "a number is missing"),
            ("idle>50", "idle>50", "write idle>0.5 or idle>50%"),
            ("lag>80", "lag>80", "write lag>0.08 or lag>80ms"),
            ("speed>3", "speed>3", "no column \"speed\""),
            ("<3", "<3", "compare a column"),
            ("flag:jrk", "flag:jrk", "not \"jrk\""),
            ("label:meh", "label:meh", "success|failure|none"),
            (
                "decision:",
                "decision:",
                "needs a value, e.g. decision:delete",
            ),
            ("ep:20-10", "ep:20-10", "runs backwards"),
            ("ep:1,,2", "ep:1,,2", "not an episode"),
            ("1-2-3", "1-2-3", "not an episode"),
            ("colour:red", "colour:red", "no filter key \"colour:\""),
            ("!", "!", "negates"),
            ("len<inf", "len<inf", "not a number"),
        ] {
            let e = Filter::parse(text).unwrap_err();
            assert_eq!(e.term, term, "{text}");
            assert!(e.why.contains(why), "{text}: {}", e.why);
            let shown = e.to_string();
            assert!(
                shown.starts_with(&format!("filter term \"{term}\"")),
                "{shown}"
            );
            assert!(shown.contains("label:success|failure|none"), "{shown}");
        }
    }

    #[test]
    fn predicates_match_rows() {
        let m = EpisodeMetrics {
            idle_fraction: Some(0.6),
            jerk_rms: Some(42.0),
            lag_s: Some(0.12),
            dropped_frames: 1,
            flags: vec![Flag::Jerk],
            ..Default::default()
        };
        let n = EpisodeNotes {
            label: "failure".into(),
            decision: Some(Decision::Delete),
            note: "Dropped the tube".into(),
            ..Default::default()
        };
        let a = row(12, 25, Some(&m), Some(&n));
        let b = row(40, 100, None, None);
        let yes = |t: &str, r: &Row| Filter::parse(t).unwrap().matches(r);
        for t in [
            "len<30",
            "len=25",
            "dur=0.5",
            "idle>0.5",
            "idle>=60%",
            "jerk>40",
            "lag>100ms",
            "lag<0.2",
            "drop>0",
            "flag:jerk",
            "flag:any",
            "label:failure",
            "decision:delete",
            "ep:10-20",
            "12",
            "3,12",
            "dropped tube",
            "DELETE",
            "!label:success",
            "",
        ] {
            assert!(yes(t, &a), "{t} should match episode 12");
        }
        for t in [
            "len>=30",
            "idle>0.7",
            "flag:drop",
            "label:none",
            "decision:none",
            "13-20",
            "slips",
            "!flag:any",
        ] {
            assert!(!yes(t, &a), "{t} should not match episode 12");
        }
        // No metrics yet: a comparison on a metric is false, its negation true.
        assert!(!yes("idle>0", &b) && yes("!idle>0", &b) && yes("label:none decision:none", &b));
        assert!(yes("len>=100 !flag:any ep:40", &b));
    }

    #[test]
    fn recorder_flags_match_from_the_notes() {
        let n = EpisodeNotes {
            flags: vec![EpisodeFlag::Slow],
            ..Default::default()
        };
        let r = row(0, 10, None, Some(&n));
        assert!(Filter::parse("flag:slow").unwrap().matches(&r));
        assert!(Filter::parse("flag:any").unwrap().matches(&r));
        assert!(!Filter::parse("flag:stale").unwrap().matches(&r));
    }

    proptest! {
        #[test]
        fn any_input_parses_or_errors_without_panicking(text in "\\PC{0,60}") {
            if let Ok(f) = Filter::parse(&text) {
                let m = EpisodeMetrics::default();
                let _ = f.matches(&row(3, 10, Some(&m), None));
            } else if let Err(e) = Filter::parse(&text) {
                prop_assert!(text.contains(e.term.as_str()));
            }
        }

        #[test]
        fn filter_like_input_never_panics(
            text in "[!a-z:<>=|%.,0-9 -]{0,40}"
        ) {
            match Filter::parse(&text) {
                Ok(f) => { let _ = f.matches(&row(-1, 0, None, None)); }
                Err(e) => prop_assert!(!e.why.is_empty() && text.contains(e.term.as_str())),
            }
        }
    }
}
