//! Fuzz the `ros2msg` schema parser; a schema that parses is then used to decode a few
//! buffers derived from the input. Must never panic or recurse without bound.
#![no_main]

use libfuzzer_sys::fuzz_target;
use momo_data::sources::mcap::{cdr, msg};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(s) = msg::parse("fuzz/msg/Top", text) {
        let mut buf = vec![0, 1, 0, 0];
        buf.extend_from_slice(data);
        let _ = cdr::decode(&s, &buf);
        let _ = cdr::decode(&s, &[0, 1, 0, 0, 255, 255, 255, 255]);
    }
});
