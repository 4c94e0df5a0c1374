//! Regression tests, one module per issue and area that found the bugs.

mod issue_0010_cli;
mod issue_0010_hangs;
mod issue_0010_sanity;
mod issue_0015_speed;
