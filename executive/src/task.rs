//! The task trait and the task table, fixed at start-up.
//!
//! A task is anything with a `run(frame, bus)`; the bus `B` is the data the tasks exchange,
//! owned by the caller between frames, so data crosses only at frame boundaries (the caller
//! writes the inputs before a frame and reads the outputs after it). A control law written as a
//! plain `step(&mut self, input) -> output` becomes a task with a one-line closure adapter,
//! because every `FnMut(u64, &mut B)` is a `Task<B>`.
//!
//! The table is a `heapless::Vec` of capacity `N`: it is validated once in
//! [`TableBuilder::build`] (non-empty, non-zero periods, offsets inside their period, harmonic
//! periods) and cannot be changed afterwards, so an executive never holds an invalid table.
//! Entries are stored in rate-monotonic priority order: shorter period first, ties in declared
//! order (the data-dependency order of the design).

use core::fmt;
use core::time::Duration;

/// One schedulable unit. `frame` is the index of the frame the task is released in.
pub trait Task<B: ?Sized = ()> {
    /// Runs one release of the task. Must not block; should not allocate.
    fn run(&mut self, frame: u64, bus: &mut B);
}

impl<B: ?Sized, F: FnMut(u64, &mut B)> Task<B> for F {
    fn run(&mut self, frame: u64, bus: &mut B) {
        self(frame, bus)
    }
}

/// Static description of a task: name, period and offset in frames, execution-time budget.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TaskSpec {
    name: &'static str,
    period: u32,
    offset: u32,
    budget: Duration,
}

impl TaskSpec {
    /// A task released every `period` frames at offset 0 with an unlimited budget.
    pub const fn new(name: &'static str, period: u32) -> Self {
        Self {
            name,
            period,
            offset: 0,
            budget: Duration::MAX,
        }
    }

    /// Released in the frames `k` with `k % period == offset` (checked: `offset < period`).
    pub const fn offset(mut self, offset: u32) -> Self {
        self.offset = offset;
        self
    }

    /// Execution-time budget; a release that takes longer (wall time) is a budget violation.
    pub const fn budget(mut self, budget: Duration) -> Self {
        self.budget = budget;
        self
    }

    /// The task's name.
    pub fn name(&self) -> &'static str {
        self.name
    }
    /// Period in frames.
    pub fn period(&self) -> u32 {
        self.period
    }
    /// Offset in frames.
    pub fn phase(&self) -> u32 {
        self.offset
    }
    /// Execution-time budget.
    pub fn budget_time(&self) -> Duration {
        self.budget
    }
    /// Whether the task is released in frame `frame`.
    pub fn released(&self, frame: u64) -> bool {
        frame % u64::from(self.period) == u64::from(self.offset)
    }
}

/// Why a task table was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum TableError {
    /// No task was declared.
    #[error("task table is empty: declare at least one task")]
    Empty,
    /// More tasks than the table's capacity.
    #[error(
        "task table capacity {capacity} exceeded: {declared} tasks declared (first over: `{task}`)"
    )]
    CapacityExceeded {
        /// The const-generic capacity.
        capacity: usize,
        /// How many tasks were declared.
        declared: usize,
        /// The first task that did not fit.
        task: &'static str,
    },
    /// A period of zero frames.
    #[error("task `{task}`: period must be >= 1 frame, got 0")]
    ZeroPeriod {
        /// The task.
        task: &'static str,
    },
    /// An offset not inside its period.
    #[error("task `{task}`: offset {offset} must be < period {period} frames")]
    OffsetOutsidePeriod {
        /// The task.
        task: &'static str,
        /// Its offset in frames.
        offset: u32,
        /// Its period in frames.
        period: u32,
    },
    /// Two periods of which neither divides the other.
    #[error(
        "periods not harmonic: task `{task}` has period {period} frames and task `{other}` \
         {other_period} frames; neither divides the other"
    )]
    NonHarmonic {
        /// The later-declared task.
        task: &'static str,
        /// Its period.
        period: u32,
        /// The earlier-declared task it conflicts with.
        other: &'static str,
        /// That task's period.
        other_period: u32,
    },
    /// Two tasks with the same name (the evidence is keyed by name).
    #[error("task name `{task}` declared twice")]
    DuplicateName {
        /// The name.
        task: &'static str,
    },
}

pub(crate) struct Entry<'a, B: ?Sized> {
    pub(crate) spec: TaskSpec,
    pub(crate) declared: usize,
    pub(crate) task: &'a mut dyn Task<B>,
}

/// The validated task table, in rate-monotonic priority order (index 0 = highest priority).
pub struct TaskTable<'a, B: ?Sized, const N: usize> {
    pub(crate) entries: heapless::Vec<Entry<'a, B>, N>,
}

impl<B: ?Sized, const N: usize> fmt::Debug for TaskTable<'_, B, N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.specs()).finish()
    }
}

impl<'a, B: ?Sized, const N: usize> TaskTable<'a, B, N> {
    /// Starts declaring tasks.
    pub fn builder() -> TableBuilder<'a, B, N> {
        TableBuilder {
            entries: heapless::Vec::new(),
            declared: 0,
            overflow: None,
        }
    }

    /// The specs in priority order (first = highest priority).
    pub fn specs(&self) -> impl Iterator<Item = &TaskSpec> + use<'_, 'a, B, N> {
        self.entries.iter().map(|e| &e.spec)
    }

    /// Names in priority order.
    pub fn priority_order(&self) -> heapless::Vec<&'static str, N> {
        self.entries.iter().map(|e| e.spec.name).collect()
    }

    /// Number of tasks.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Always false: an empty table is refused.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The longest period: the hyperperiod of a harmonic set, in frames.
    pub fn hyperperiod(&self) -> u32 {
        self.entries
            .iter()
            .map(|e| e.spec.period)
            .max()
            .unwrap_or(1)
    }
}

/// Collects tasks for a [`TaskTable`]; errors are reported by [`TableBuilder::build`].
pub struct TableBuilder<'a, B: ?Sized, const N: usize> {
    entries: heapless::Vec<Entry<'a, B>, N>,
    declared: usize,
    overflow: Option<&'static str>,
}

impl<'a, B: ?Sized, const N: usize> TableBuilder<'a, B, N> {
    /// Declares a task; declaration order breaks priority ties.
    pub fn task<T: Task<B> + 'a>(mut self, spec: TaskSpec, task: &'a mut T) -> Self {
        let entry = Entry {
            spec,
            declared: self.declared,
            task,
        };
        self.declared += 1;
        if self.entries.push(entry).is_err() && self.overflow.is_none() {
            self.overflow = Some(spec.name);
        }
        self
    }

    /// Validates and orders the table.
    pub fn build(self) -> Result<TaskTable<'a, B, N>, TableError> {
        if let Some(task) = self.overflow {
            return Err(TableError::CapacityExceeded {
                capacity: N,
                declared: self.declared,
                task,
            });
        }
        let mut entries = self.entries;
        if entries.is_empty() {
            return Err(TableError::Empty);
        }
        for (i, e) in entries.iter().enumerate() {
            let s = e.spec;
            if s.period == 0 {
                return Err(TableError::ZeroPeriod { task: s.name });
            }
            if s.offset >= s.period {
                return Err(TableError::OffsetOutsidePeriod {
                    task: s.name,
                    offset: s.offset,
                    period: s.period,
                });
            }
            for earlier in &entries[..i] {
                let o = earlier.spec;
                if o.name == s.name {
                    return Err(TableError::DuplicateName { task: s.name });
                }
                let (lo, hi) = (o.period.min(s.period), o.period.max(s.period));
                if hi % lo != 0 {
                    return Err(TableError::NonHarmonic {
                        task: s.name,
                        period: s.period,
                        other: o.name,
                        other_period: o.period,
                    });
                }
            }
        }
        // Insertion sort (stable, in place, no allocation): N is small.
        let key = |e: &Entry<'a, B>| (e.spec.period, e.declared);
        for i in 1..entries.len() {
            let mut j = i;
            while j > 0 && key(&entries[j - 1]) > key(&entries[j]) {
                entries.swap(j - 1, j);
                j -= 1;
            }
        }
        Ok(TaskTable { entries })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noop(_: u64, _: &mut ()) {}

    #[test]
    fn rate_monotonic_order_shorter_period_first_ties_by_declaration() {
        let (mut a, mut b, mut c, mut d) = (noop, noop, noop, noop);
        let t = TaskTable::<(), 4>::builder()
            .task(TaskSpec::new("slow", 10), &mut a)
            .task(TaskSpec::new("fast1", 1), &mut b)
            .task(TaskSpec::new("mid", 2).offset(1), &mut c)
            .task(TaskSpec::new("fast2", 1), &mut d)
            .build()
            .unwrap();
        assert_eq!(
            t.priority_order().as_slice(),
            ["fast1", "fast2", "mid", "slow"]
        );
        assert_eq!(t.hyperperiod(), 10);
    }

    fn check(specs: &[TaskSpec], expected: TableError, message: &str) {
        let mut tasks = [noop; 4];
        let mut b = TaskTable::<(), 3>::builder();
        for (s, t) in specs.iter().zip(tasks.iter_mut()) {
            b = b.task(*s, t);
        }
        let err = b.build().unwrap_err();
        assert_eq!(err, expected);
        assert_eq!(err.to_string(), message);
    }

    #[test]
    fn validation_errors_name_the_tasks_and_values() {
        check(
            &[],
            TableError::Empty,
            "task table is empty: declare at least one task",
        );
        check(
            &[
                TaskSpec::new("ml1", 1),
                TaskSpec::new("gps", 4),
                TaskSpec::new("tm", 6),
            ],
            TableError::NonHarmonic {
                task: "tm",
                period: 6,
                other: "gps",
                other_period: 4,
            },
            "periods not harmonic: task `tm` has period 6 frames and task `gps` 4 frames; \
             neither divides the other",
        );
        check(
            &[TaskSpec::new("hk", 10).offset(10)],
            TableError::OffsetOutsidePeriod {
                task: "hk",
                offset: 10,
                period: 10,
            },
            "task `hk`: offset 10 must be < period 10 frames",
        );
        check(
            &[TaskSpec::new("z", 0)],
            TableError::ZeroPeriod { task: "z" },
            "task `z`: period must be >= 1 frame, got 0",
        );
        check(
            &[TaskSpec::new("a", 1), TaskSpec::new("a", 2)],
            TableError::DuplicateName { task: "a" },
            "task name `a` declared twice",
        );
        let specs = [1, 2, 4, 8].map(|p| TaskSpec::new("t", p));
        let names = ["a", "b", "c", "d"];
        let specs: Vec<_> = specs
            .iter()
            .zip(names)
            .map(|(s, n)| TaskSpec { name: n, ..*s })
            .collect();
        check(
            &specs,
            TableError::CapacityExceeded {
                capacity: 3,
                declared: 4,
                task: "d",
            },
            "task table capacity 3 exceeded: 4 tasks declared (first over: `d`)",
        );
    }

    #[test]
    fn release_pattern_follows_period_and_offset() {
        let s = TaskSpec::new("x", 4).offset(1);
        let frames: Vec<u64> = (0..12).filter(|&k| s.released(k)).collect();
        assert_eq!(frames, [1, 5, 9]);
    }
}
