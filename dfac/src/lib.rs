//! `dfac`: GOCE drag-free and attitude control tooling. The root package is glue: scenarios,
//! runners that wire the fine model (`dfac-sim`) to the flight software (`dfac-tasks`), and
//! the report's inputs and files (the analysis itself is `dfac-report`), and the commands
//! ([`cli`]). The binary (`main.rs`) parses the command line, dispatches and maps errors to
//! exit codes.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod cli;
pub mod exit;
pub mod flight;
pub mod link;
pub mod monitor;
pub mod pil;
pub mod replay;
pub mod report;
pub mod results;
pub mod runner;
pub mod scenario;
pub mod telemetry;
pub mod timing;
pub mod wcet;
