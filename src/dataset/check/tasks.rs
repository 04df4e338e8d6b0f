//! tasks.parquet rules: readable, int64 task_index + utf8 task, pandas index metadata, totals.

use super::InfoDoc;
use super::{read_all, schema_meta_json, Report};
use crate::dataset::layout::{Layout, INFO, TASKS};
use crate::dataset::meta::Parse;
use crate::dataset::read;
use arrow_schema::DataType;
use std::collections::BTreeMap;
use std::path::Path;

pub(super) fn check_tasks(rep: &mut Report, root: &Path, info: &InfoDoc) -> BTreeMap<i64, String> {
    let path = Layout::new(root).tasks();
    let f = TASKS;
    let mut tasks = BTreeMap::new();
    if !path.exists() {
        rep.err(
            "tasks-missing",
            f,
            "does not exist",
            "write meta/tasks.parquet (task_index int64, task utf8, pandas index 'task')",
        );
        return tasks;
    }
    let Some((schema, batches)) = read_all(rep, "tasks-unreadable", root, &path, &[]) else {
        return tasks;
    };
    let ti = schema.field_with_name("task_index").ok();
    let tt = schema.field_with_name("task").ok();
    if ti
        .map(|x| x.data_type() != &DataType::Int64)
        .unwrap_or(true)
        || tt
            .map(|x| !matches!(x.data_type(), DataType::Utf8 | DataType::LargeUtf8))
            .unwrap_or(true)
    {
        rep.err(
            "tasks-columns",
            f,
            format!(
                "columns are {:?}, need task_index (int64) and task (utf8)",
                schema
                    .fields()
                    .iter()
                    .map(|x| format!("{}: {}", x.name(), x.data_type()))
                    .collect::<Vec<_>>()
            ),
            "rewrite tasks.parquet with exactly these two columns",
        );
    }
    let pandas_ok = schema_meta_json(&schema, "pandas")
        .and_then(|p| p.get("index_columns").cloned())
        .is_some_and(|v| v == serde_json::json!(["task"]));
    if !pandas_ok {
        rep.err(
            "tasks-pandas-index",
            f,
            "lacks pandas metadata index_columns [\"task\"]: lerobot then loads every task as the integer 0",
            "rewrite it from pandas with the task as index (df.set_index(\"task\").to_parquet(...)) or with untether's writer",
        );
    }
    match read::read_tasks(&path, Parse::Lenient) {
        Ok(t) => tasks = t,
        Err(e) => rep.err("tasks-columns", f, e.to_string(), "rewrite tasks.parquet"),
    }
    for (i, t) in &tasks {
        if t.trim().is_empty() {
            rep.warn(
                "tasks-empty",
                f,
                format!(
                    "task {i} is {t:?}: its episodes train a language-conditioned policy on an empty prompt"
                ),
                "give them a text: `untether dataset tasks DIR --replace \"\"=TEXT` (or --set TEXT --episodes LIST)",
            );
        }
    }
    let n: usize = batches.iter().map(|b| b.num_rows()).sum();
    let idx: Vec<i64> = tasks.keys().copied().collect();
    if idx != (0..n as i64).collect::<Vec<_>>() {
        rep.err(
            "tasks-index",
            f,
            format!("task_index values are {idx:?}, not 0..{n}"),
            "renumber tasks 0..T-1 and the data's task_index with them",
        );
    }
    if let Some(t) = info.total("total_tasks") {
        if t as usize != n {
            rep.err(
                "totals-tasks",
                INFO,
                format!("total_tasks is {t} but tasks.parquet has {n} rows"),
                format!("set total_tasks to {n}"),
            );
        }
    }
    tasks
}
