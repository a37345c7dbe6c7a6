//! The vendored RustDDS's datagram packer (`vendor/rustdds/src/network/coalesce.rs`,
//! a patch of ours: vendor/rustdds/PATCHED.md), compiled here so that its unit
//! tests run with this package's: a path dependency outside the workspace
//! cannot be tested with `cargo test -p`. End to end, over DDS:
//! `tests/dds_loopback.rs::a_burst_of_several_writers_leaves_in_one_datagram_and_every_sample_arrives`.

#[path = "../vendor/rustdds/src/network/coalesce.rs"]
mod coalesce;
