//! `dfac`: GOCE drag-free and attitude control tooling. The library is glue: scenarios, the
//! frame driver that wires the fine model (`dfac-sim`) to the flight software (`dfac-tasks`)
//! ([`driver`], [`flight`]), PIL, replay, timing and WCET, the report's inputs and files (the
//! analysis itself is `dfac-report`), and the commands ([`cli`]). The binary (`src/main.rs` of
//! `dfac-cli`) parses the command line, dispatches and maps errors to exit codes.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod cli;
pub mod driver;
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
