//! The session's task, chosen from the pad: `[recording] tasks` lists the session's tasks and, between
//! takes, R2 + D-pad up / down (or a script's `{"action":"task","arg":"next"}`) makes the next /
//! previous one the task of the takes that follow, so an operator at the robot never needs the keyboard
//! to answer "what is the robot doing?". Pure: the core keeps which task is current (the runtime tells it
//! about a typed task: `--task`, the console's editor) and turns a choice into `Effect::SetTask`; the
//! runtime hands the text to the recorder and the cue player says it.
//! May not touch: I/O, clocks.

use serde::{Deserialize, Serialize};

/// Which way through the list a choice goes (wrapping at either end).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskPick {
    Next,
    Previous,
}

impl TaskPick {
    pub fn name(self) -> &'static str {
        match self {
            TaskPick::Next => "next",
            TaskPick::Previous => "previous",
        }
    }
}

/// The current task, for the console and the trace.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TaskStatus {
    /// The task of the takes that follow (empty: none yet).
    pub text: String,
    /// Its place in `[recording] tasks` (from 0), `None` when it was typed and is not in the list.
    pub index: Option<usize>,
    /// How many tasks the list has.
    pub of: usize,
    /// Choices made from the list so far (the console fills its open task editor on a new one).
    pub chosen: u64,
}

/// The core's current task.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TaskChoice {
    text: String,
    index: Option<usize>,
    chosen: u64,
}

impl TaskChoice {
    /// A task typed or given on the command line: the list's entry when it is one of them.
    pub fn set(&mut self, list: &[String], text: &str) {
        self.text = text.trim().to_string();
        self.index = list.iter().position(|t| *t == self.text);
    }

    /// The next / previous task of the list (the first / last when the current one is not in it):
    /// its index and text. `None` for an empty list.
    pub fn pick(&mut self, list: &[String], p: TaskPick) -> Option<(usize, String)> {
        let n = list.len();
        if n == 0 {
            return None;
        }
        let i = match (self.index.filter(|&i| i < n), p) {
            (None, TaskPick::Next) => 0,
            (None, TaskPick::Previous) => n - 1,
            (Some(i), TaskPick::Next) => (i + 1) % n,
            (Some(i), TaskPick::Previous) => (i + n - 1) % n,
        };
        self.index = Some(i);
        self.text = list[i].clone();
        self.chosen += 1;
        Some((i, self.text.clone()))
    }

    pub fn text(&self) -> &str {
        &self.text
    }

    /// `None` when there is neither a list nor a task.
    pub fn status(&self, list: &[String]) -> Option<TaskStatus> {
        (!list.is_empty() || !self.text.is_empty()).then(|| TaskStatus {
            text: self.text.clone(),
            index: self.index,
            of: list.len(),
            chosen: self.chosen,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn list() -> Vec<String> {
        ["pick the cup", "wipe the table", "open the drawer"]
            .map(String::from)
            .to_vec()
    }

    #[test]
    fn choices_walk_the_list_both_ways_and_wrap() {
        let l = list();
        let mut c = TaskChoice::default();
        assert_eq!(c.status(&[]), None);
        assert_eq!(c.pick(&l, TaskPick::Next), Some((0, "pick the cup".into())));
        assert_eq!(c.pick(&l, TaskPick::Next).unwrap().0, 1);
        assert_eq!(c.pick(&l, TaskPick::Next).unwrap().0, 2);
        assert_eq!(c.pick(&l, TaskPick::Next).unwrap().0, 0);
        assert_eq!(c.pick(&l, TaskPick::Previous).unwrap().0, 2);
        let s = c.status(&l).unwrap();
        assert_eq!((s.index, s.of, s.chosen), (Some(2), 3, 5));
        assert_eq!(s.text, "open the drawer");
        // From nothing, previous is the last.
        let mut c = TaskChoice::default();
        assert_eq!(c.pick(&l, TaskPick::Previous).unwrap().0, 2);
        assert_eq!(c.pick(&[], TaskPick::Next), None);
    }

    #[test]
    fn a_typed_task_is_found_in_the_list_or_stands_alone() {
        let l = list();
        let mut c = TaskChoice::default();
        c.set(&l, " wipe the table ");
        assert_eq!(c.status(&l).unwrap().index, Some(1));
        assert_eq!(c.pick(&l, TaskPick::Next).unwrap().0, 2);
        c.set(&l, "fold the towel");
        let s = c.status(&l).unwrap();
        assert_eq!((s.index, s.text.as_str()), (None, "fold the towel"));
        // A typed task off the list: next starts the list from its first task.
        assert_eq!(c.pick(&l, TaskPick::Next).unwrap().0, 0);
        let mut c = TaskChoice::default();
        c.set(&[], "pick");
        assert_eq!(c.status(&[]).unwrap().of, 0);
    }
}
