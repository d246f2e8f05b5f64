//! Fuzz the dynamic CDR decoder: the first byte picks a schema (JointState, Image,
//! CompressedImage, or one with nested fixed, bounded and unbounded arrays), the rest is the
//! message. Decoding must return Ok or Err, never panic, hang or allocate without bound.
#![no_main]

use libfuzzer_sys::fuzz_target;
use momo_data::sources::mcap::{cdr, msg};
use std::sync::OnceLock;

fn schemas() -> &'static [msg::Schema] {
    static S: OnceLock<Vec<msg::Schema>> = OnceLock::new();
    S.get_or_init(|| {
        vec![
            msg::parse("sensor_msgs/msg/JointState", &msg::defs::joint_state()).unwrap(),
            msg::parse("sensor_msgs/msg/Image", &msg::defs::image()).unwrap(),
            msg::parse("sensor_msgs/msg/CompressedImage", &msg::defs::compressed_image()).unwrap(),
            msg::parse(
                "fuzz/msg/Nested",
                "Header header\nInner[3] fixed\nInner[<=4] bounded\nInner[] items\nbool flag\nint16 s\nfloat32[] f\nstring[<=2] names\n\
                 ================================================================================\nMSG: fuzz/Inner\nuint64 a\nint8 b\nfloat64[2] c\nstring d\n\
                 ================================================================================\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n",
            )
            .unwrap(),
        ]
    })
}

fuzz_target!(|data: &[u8]| {
    if let Some((&which, rest)) = data.split_first() {
        let s = &schemas()[which as usize % 4];
        let _ = cdr::decode(s, rest);
    }
});
