//! The task trait and the task table, fixed at start-up.
//!
//! A task is anything with a `run(frame, bus)`; the bus `B` is the data the tasks exchange,
//! owned by the caller between frames, so data crosses only at frame boundaries (the caller
//! writes the inputs before a frame and reads the outputs after it). A control law written as a
//! plain `step(&mut self, input) -> output` becomes a task with a one-line closure adapter,
//! because every `FnMut(u64, &mut B)` (returning `()` or `Result<(), TaskError>`) is a
//! `Task<B>`. A task that cannot produce its output returns a [`TaskError`]; the executive
//! counts it and applies the task's [`OnError`] policy.
//!
//! Two kinds of task:
//! * *direct* tasks ([`TableBuilder::task`]) run on the caller's bus in the dispatcher thread,
//!   in rate-monotonic order, each to completion (a cyclic executive);
//! * *LET* tasks ([`TableBuilder::let_task`]) have logical execution time (Giotto): each owns
//!   a view of the bus; at its release the executive copies its inputs from the bus into the
//!   view (`LetIo::sample`), the task runs on the view, and at its deadline, its next release,
//!   the executive copies its outputs back (`LetIo::publish`), never in between. The data flow
//!   is then the same whether the task ran at once or was preempted for most of its period:
//!   on [`crate::Executive::run_preemptive`] each LET task runs on its own thread at a
//!   rate-monotonic priority below the dispatcher's.
//!
//! The table is a `heapless::Vec` of capacity `N`: it is validated once in
//! [`TableBuilder::build`] (non-empty, non-zero periods, offsets inside their period, harmonic
//! periods) and cannot be changed afterwards, so an executive never holds an invalid table.
//! Entries are stored in rate-monotonic priority order: shorter period first, ties in declared
//! order (the data-dependency order of the design).

use core::fmt;
use core::time::Duration;

/// Why a release of a task produced no output (static text: reporting it never allocates).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TaskError(pub &'static str);

/// What the executive does when a task returns a [`TaskError`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnError {
    /// Count it; a LET task's output of that release is not published (its consumers keep
    /// the previous one); a direct task's contract is to leave its outputs untouched.
    #[default]
    Skip,
    /// Count it and latch safe mode: every later [`crate::FrameOutcome`] says so, and the
    /// caller commands its safe state.
    SafeMode,
}

/// What a task's `run` may return: `()` (infallible) or `Result<(), TaskError>`.
pub trait TaskResult {
    /// As a result.
    fn into_result(self) -> Result<(), TaskError>;
}

impl TaskResult for () {
    fn into_result(self) -> Result<(), TaskError> {
        Ok(())
    }
}

impl TaskResult for Result<(), TaskError> {
    fn into_result(self) -> Result<(), TaskError> {
        self
    }
}

/// One schedulable unit. `frame` is the index of the frame the task is released in.
pub trait Task<B: ?Sized = ()> {
    /// Runs one release of the task. Must not block; should not allocate.
    fn run(&mut self, frame: u64, bus: &mut B) -> Result<(), TaskError>;

    /// Once, before the first frame ([`crate::Executive::start`]): acquire and check what the
    /// task needs (off the real-time path). An error is counted and handled by the task's
    /// [`OnError`] policy, as a release's would be.
    fn start(&mut self) -> Result<(), TaskError> {
        Ok(())
    }

    /// Once, after the last frame ([`crate::Executive::stop`]): release what `start` took.
    fn stop(&mut self) {}
}

impl<B: ?Sized, R: TaskResult, F: FnMut(u64, &mut B) -> R> Task<B> for F {
    fn run(&mut self, frame: u64, bus: &mut B) -> Result<(), TaskError> {
        self(frame, bus).into_result()
    }
}

/// The inputs and outputs of a LET task: `sample(task, view, bus)` copies what the task
/// reads from the bus into its view at the release; `publish(task, bus, view)` copies what it
/// writes from its view to the bus at its deadline. Plain functions: no state, no allocation.
pub struct LetIo<B: ?Sized> {
    /// Inputs at the release.
    pub sample: fn(&mut B, &B),
    /// Outputs at the deadline.
    pub publish: fn(&mut B, &B),
}

impl<B: ?Sized> Clone for LetIo<B> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<B: ?Sized> Copy for LetIo<B> {}

/// Static description of a task: name, period and offset in frames, execution-time budget.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TaskSpec {
    name: &'static str,
    period: u32,
    offset: u32,
    budget: Duration,
    on_error: OnError,
}

impl TaskSpec {
    /// A task released every `period` frames at offset 0 with an unlimited budget.
    pub const fn new(name: &'static str, period: u32) -> Self {
        Self {
            name,
            period,
            offset: 0,
            budget: Duration::MAX,
            on_error: OnError::Skip,
        }
    }

    /// The reaction to a [`TaskError`] (default: skip).
    pub const fn on_error(mut self, policy: OnError) -> Self {
        self.on_error = policy;
        self
    }

    /// The reaction to a [`TaskError`].
    pub fn error_policy(&self) -> OnError {
        self.on_error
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
    /// A table needs a direct task: the dispatcher's frame is what the caller steps.
    #[error("task table has only LET tasks: declare at least one direct task")]
    NoDirectTask,
}

pub(crate) struct Entry<'a, B: ?Sized> {
    pub(crate) spec: TaskSpec,
    pub(crate) declared: usize,
    pub(crate) task: &'a mut dyn Task<B>,
}

pub(crate) struct LetEntry<'a, B: ?Sized> {
    pub(crate) spec: TaskSpec,
    pub(crate) declared: usize,
    /// `None` while lent to its worker thread.
    pub(crate) task: Option<&'a mut (dyn Task<B> + Send)>,
    /// `None` while a job holds it.
    pub(crate) view: Option<&'a mut B>,
    pub(crate) io: LetIo<B>,
}

/// The validated task table: direct tasks in rate-monotonic priority order (index 0 =
/// highest priority), then the LET tasks in rate-monotonic order.
pub struct TaskTable<'a, B: ?Sized, const N: usize> {
    pub(crate) entries: heapless::Vec<Entry<'a, B>, N>,
    pub(crate) lets: heapless::Vec<LetEntry<'a, B>, N>,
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
            lets: heapless::Vec::new(),
            declared: 0,
            overflow: None,
        }
    }

    /// The specs in evidence order: direct tasks by priority, then LET tasks by priority.
    pub fn specs(&self) -> impl Iterator<Item = &TaskSpec> + use<'_, 'a, B, N> {
        self.entries
            .iter()
            .map(|e| &e.spec)
            .chain(self.lets.iter().map(|e| &e.spec))
    }

    /// Names in priority order (direct tasks; see [`Self::specs`] for all).
    pub fn priority_order(&self) -> heapless::Vec<&'static str, N> {
        self.entries.iter().map(|e| e.spec.name).collect()
    }

    /// Number of tasks, direct and LET.
    pub fn len(&self) -> usize {
        self.entries.len() + self.lets.len()
    }

    /// Number of direct tasks (the first `direct_len` entries of [`Self::specs`]).
    pub fn direct_len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the task at evidence index `i` has logical execution time.
    pub fn is_let(&self, i: usize) -> bool {
        i >= self.entries.len()
    }

    /// Always false: an empty table is refused.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The longest period: the hyperperiod of a harmonic set, in frames.
    pub fn hyperperiod(&self) -> u32 {
        self.specs().map(|s| s.period).max().unwrap_or(1)
    }
}

/// Collects tasks for a [`TaskTable`]; errors are reported by [`TableBuilder::build`].
pub struct TableBuilder<'a, B: ?Sized, const N: usize> {
    entries: heapless::Vec<Entry<'a, B>, N>,
    lets: heapless::Vec<LetEntry<'a, B>, N>,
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
        if (self.entries.len() + self.lets.len() >= N || self.entries.push(entry).is_err())
            && self.overflow.is_none()
        {
            self.overflow = Some(spec.name);
        }
        self
    }

    /// Declares a task with logical execution time on its own `view` of the bus (see the
    /// module doc); `Send` so that it can run on its own thread.
    pub fn let_task<T: Task<B> + Send + 'a>(
        mut self,
        spec: TaskSpec,
        task: &'a mut T,
        view: &'a mut B,
        io: LetIo<B>,
    ) -> Self {
        let entry = LetEntry {
            spec,
            declared: self.declared,
            task: Some(task),
            view: Some(view),
            io,
        };
        self.declared += 1;
        if (self.entries.len() + self.lets.len() >= N || self.lets.push(entry).is_err())
            && self.overflow.is_none()
        {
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
        let (mut entries, mut lets) = (self.entries, self.lets);
        if entries.is_empty() {
            return Err(if lets.is_empty() {
                TableError::Empty
            } else {
                TableError::NoDirectTask
            });
        }
        // All specs in declaration order, for the checks.
        let mut all: heapless::Vec<(usize, TaskSpec), N> = heapless::Vec::new();
        for (d, s) in entries
            .iter()
            .map(|e| (e.declared, e.spec))
            .chain(lets.iter().map(|e| (e.declared, e.spec)))
        {
            // Cannot fail: at most N entries were accepted.
            let _ = all.push((d, s));
        }
        all.sort_unstable_by_key(|(d, _)| *d);
        for (i, (_, s)) in all.iter().enumerate() {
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
            for (_, o) in &all[..i] {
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
        // Rate-monotonic order: shorter period first, ties in declaration order.
        rm_sort(&mut entries, |e| (e.spec.period, e.declared));
        rm_sort(&mut lets, |e| (e.spec.period, e.declared));
        Ok(TaskTable { entries, lets })
    }
}

/// Insertion sort by `key` (stable, in place, no allocation: N is small).
fn rm_sort<T>(v: &mut [T], key: impl Fn(&T) -> (u32, usize)) {
    for i in 1..v.len() {
        let mut j = i;
        while j > 0 && key(&v[j - 1]) > key(&v[j]) {
            v.swap(j - 1, j);
            j -= 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noop(_: u64, _: &mut ()) {}

    #[test]
    fn let_tasks_follow_the_direct_ones_and_are_validated_together() {
        let io = LetIo::<u32> {
            sample: |v, b| *v = *b,
            publish: |b, v| *b = *v,
        };
        let (mut a, mut b, mut c) = (
            |_: u64, _: &mut u32| {},
            |_: u64, _: &mut u32| {},
            |_: u64, _: &mut u32| {},
        );
        let (mut v1, mut v2, mut v3) = (0u32, 0u32, 0u32);
        {
            let t = TaskTable::<u32, 4>::builder()
                .let_task(TaskSpec::new("slow", 10).offset(3), &mut a, &mut v1, io)
                .task(TaskSpec::new("fast", 1), &mut b)
                .build()
                .unwrap();
            let names: Vec<_> = t.specs().map(|s| s.name()).collect();
            assert_eq!(names, ["fast", "slow"]);
            assert!(t.is_let(1) && !t.is_let(0) && t.direct_len() == 1);
        }
        {
            let err = TaskTable::<u32, 4>::builder()
                .task(TaskSpec::new("fast", 2), &mut c)
                .let_task(TaskSpec::new("slow", 3), &mut a, &mut v2, io)
                .build()
                .unwrap_err();
            assert!(
                matches!(err, TableError::NonHarmonic { task: "slow", .. }),
                "{err}"
            );
        }
        let err = TaskTable::<u32, 4>::builder()
            .let_task(TaskSpec::new("slow", 10), &mut b, &mut v3, io)
            .build()
            .unwrap_err();
        assert_eq!(err, TableError::NoDirectTask);
    }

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
