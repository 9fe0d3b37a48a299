#![no_main]
use libfuzzer_sys::fuzz_target;
use surfcast_protocol::Limits;
use surfcast_protocol::texture::{self, ImageFormat};

// A chunk that decodes encodes back to the same bytes, in its own format (JPEG v1, AV1 v2).
fuzz_target!(|data: &[u8]| {
    if let Ok(c) = texture::decode(data, &Limits::default()) {
        let images: Vec<Vec<u8>> = c.images.iter().map(|i| i.to_vec()).collect();
        let again = match c.format {
            ImageFormat::Jpeg => texture::encode(c.width, c.height, &images),
            ImageFormat::Av1 => texture::encode_av1(c.width, c.height, &images),
        };
        assert_eq!(again.expect("encodes"), data);
    }
});
