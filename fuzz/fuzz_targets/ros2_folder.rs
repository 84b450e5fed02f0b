//! A ROS 2 bag folder from arbitrary bytes: the input is split at its first NUL into the text
//! of `metadata.yaml` and the bytes of its storage file (an SQLite database after its magic,
//! or an MCAP file, chosen by the first byte). Opening, listing and reading must end in a
//! value or an error, never a panic, an abort, a hang or a read outside the folder.

#![no_main]

use gyrocal_bag::msg::{self, MsgType};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&kind, rest)) = data.split_first() else {
        return;
    };
    let cut = rest.iter().position(|&b| b == 0).unwrap_or(rest.len());
    let (yaml, body) = rest.split_at(cut);
    let body = body.get(1..).unwrap_or(&[]);
    let dir = std::env::temp_dir().join(format!("gyrocal-fuzz-ros2-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    if std::fs::create_dir_all(&dir).is_err() {
        return;
    }
    let (name, magic): (&str, &[u8]) = match kind % 2 {
        0 => ("bag.db3", gyrocal_bag::ros2::SQLITE_MAGIC),
        _ => ("bag.mcap", gyrocal_bag::mcapfile::MAGIC),
    };
    let mut storage = magic.to_vec();
    storage.extend_from_slice(body);
    if std::fs::write(dir.join("metadata.yaml"), yaml).is_err()
        || std::fs::write(dir.join(name), &storage).is_err()
    {
        return;
    }
    if let Ok(mut rec) = gyrocal_bag::open(&dir) {
        let _ = rec.list();
    }
    if let Ok(mut rec) = gyrocal_bag::open(&dir) {
        let wanted = ["/imu".to_string()];
        let _ = rec.read(&wanted, &mut |_, _, _, enc, data| {
            let _ = msg::decode(MsgType::Imu, enc, data);
            Ok(())
        });
    }
});
