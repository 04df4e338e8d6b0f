//! The one integration-test binary: every suite under `tests/suite/` is a module of it, so the crate
//! is linked once for all of them (eight links were most of a warm `cargo test` build on a 2-core
//! machine). `cargo test --test all ros::` runs one suite; the helpers are in `tests/support/`.
//! Snapshots live in `tests/suite/snapshots/` and are named after the module path
//! (`all__suite__ui__screens__*.snap`); proptest regressions sit beside their suite's source.

mod suite;
mod support;
