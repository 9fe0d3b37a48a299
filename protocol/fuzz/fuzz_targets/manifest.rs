#![no_main]
use libfuzzer_sys::fuzz_target;
use surfcast_protocol::{Limits, Manifest};

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = Manifest::decode(data, &Limits::default()) {
        // Whatever decodes must re-encode and decode to the same manifest.
        let again = m.encode().expect("a decoded manifest encodes");
        assert_eq!(Manifest::decode(&again, &Limits::default()).expect("re-decodes"), m);
    }
});
