//! Regression tests, one module per issue and area that found the bugs.

mod issue_0010_cli;
mod issue_0010_hangs;
mod issue_0010_sanity;
mod issue_0015_speed;
mod issue_0016_angles;
mod issue_0016_c3d_writeback;
mod issue_0016_couplers;
mod issue_0016_events;
mod issue_0016_filter;
mod issue_0016_setups;
