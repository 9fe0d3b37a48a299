//! The player carried in this binary: the table `build.rs` made from what `cargo xtask dist`
//! built (None when it built none).

include!(concat!(env!("OUT_DIR"), "/player.rs"));
