#![no_main]
use libfuzzer_sys::fuzz_target;
use surfcast_protocol::{Limits, texture};

fuzz_target!(|data: &[u8]| {
    if let Ok(c) = texture::decode(data, &Limits::default()) {
        let images: Vec<Vec<u8>> = c.images.iter().map(|i| i.to_vec()).collect();
        assert_eq!(texture::encode(c.width, c.height, &images).expect("encodes"), data);
    }
});
