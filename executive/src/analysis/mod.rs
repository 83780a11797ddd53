//! Analysis of a task set and its measured timing: schedulability ([`rta`]) and the
//! probabilistic WCET estimate ([`pwcet`]). Pure functions of numbers, no clock.

pub mod pwcet;
pub mod rta;
