//! The integration tests of `anatomik-solvers`: one binary, one module per subject.
//! (The allocation test is a separate binary, `no_alloc.rs`, because it installs a counting
//! global allocator.)

#[path = "../benches/chain.rs"]
mod chain;
mod problems;

mod api;
#[cfg(feature = "argmin")]
mod argmin;
mod arrow;
mod bounded;
mod mgh;
mod oracle;
mod robust;
mod terminates;
