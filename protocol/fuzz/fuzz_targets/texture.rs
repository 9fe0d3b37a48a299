#![no_main]
use libfuzzer_sys::fuzz_target;
use surfcast_protocol::Limits;
use surfcast_protocol::texture::{self, ImageFormat};

// A chunk that decodes encodes back to the same bytes, in its own format (JPEG as version 1,
// AV1 as version 2, H.264 as version 3). The one other form that decodes: a chunk under a later
// version than its format's (SPEC.md allows it, no encoder writes it), whose bytes are its own
// version's but for the version field.
fuzz_target!(|data: &[u8]| {
    if let Ok(c) = texture::decode(data, &Limits::default()) {
        let images: Vec<Vec<u8>> = c.images.iter().map(|i| i.to_vec()).collect();
        let again = match c.format {
            ImageFormat::Jpeg => texture::encode(c.width, c.height, &images),
            ImageFormat::Av1 => texture::encode_av1(c.width, c.height, &images),
            ImageFormat::H264 => texture::encode_h264(c.width, c.height, &images),
        }
        .expect("encodes");
        if again != data {
            assert!(u16::from(data[4]) > c.format.version() && data[5] == 0, "not canonical");
            assert_eq!((&again[..4], &again[6..]), (&data[..4], &data[6..]));
        }
    }
});
