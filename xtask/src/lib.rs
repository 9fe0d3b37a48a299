//! The build steps' shared parts, used by `cargo xtask` and by the benchmarks
//! (`surfcast-bench`): child processes, `surfcast serve` for tests, the tools installed on
//! demand, the web player's build and its npm package, the synthetic characters, and folders walked
//! and copied (`tree`).

pub mod characters;
pub mod dist;
pub mod npm;
pub mod process;
pub mod serve;
pub mod tools;
pub mod tree;
