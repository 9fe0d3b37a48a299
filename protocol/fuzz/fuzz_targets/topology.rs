#![no_main]
use libfuzzer_sys::fuzz_target;
use surfcast_protocol::{Limits, Topology};

fuzz_target!(|data: &[u8]| {
    if let Ok(t) = Topology::decode(data, &Limits::default()) {
        assert_eq!(t.encode().expect("a decoded topology encodes"), data);
    }
});
