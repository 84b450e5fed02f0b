//! The ROS recording readers on arbitrary bytes behind a real magic: opening, listing and
//! reading must end in a value or an error, never a panic, an abort or a hang.

#![no_main]

use gyrocal_bag::msg::{self, MsgType};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // The first byte chooses the format whose magic goes in front of the rest.
    let Some((&kind, body)) = data.split_first() else {
        return;
    };
    let magic: &[u8] = match kind % 2 {
        0 => gyrocal_bag::ros1::MAGIC,
        _ => gyrocal_bag::mcapfile::MAGIC,
    };
    let path = std::env::temp_dir().join(format!("gyrocal-fuzz-bag-{}", std::process::id()));
    let mut bytes = magic.to_vec();
    bytes.extend_from_slice(body);
    if std::fs::write(&path, &bytes).is_err() {
        return;
    }
    if let Ok(mut rec) = gyrocal_bag::open(&path) {
        let _ = rec.list();
    }
    if let Ok(mut rec) = gyrocal_bag::open(&path) {
        let wanted = ["/imu".to_string()];
        let _ = rec.read(&wanted, &mut |_, _, _, enc, data| {
            let _ = msg::decode(MsgType::Imu, enc, data);
            Ok(())
        });
    }
});
