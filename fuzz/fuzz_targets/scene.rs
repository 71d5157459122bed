#![no_main]
//! Scene files: any text is a scene file that reads back as itself once written, or an error
//! that names the file; never a panic.

use std::path::Path;

use demray::scene::file::SceneFile;

libfuzzer_sys::fuzz_target!(|bytes: &[u8]| {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return;
    };
    let path = Path::new("still.json");
    match SceneFile::parse(path, text) {
        Ok(file) => {
            let written = serde_json::to_string(&file.to_json(Default::default())).unwrap();
            let again = SceneFile::parse(path, &written).expect("a written scene file reads");
            assert_eq!(again, file);
        }
        Err(e) => assert!(e.to_string().starts_with("still.json"), "{e}"),
    }
});
