//! A spec written back as RON loads again to the same spec: every shipped
//! spec, through serde both ways (what the Python binding's `to_ron` does).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail by panicking

use qpstack_specs::load::load_spec;
use std::path::Path;

#[test]
fn every_shipped_spec_written_back_as_ron_loads_to_the_same_spec() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("qpstack-roundtrip-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let mut checked = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "ron") {
            continue;
        }
        let loaded = load_spec(&path, &[]).unwrap();
        let config = ron::ser::PrettyConfig::default().struct_names(true);
        let text = ron::ser::to_string_pretty(&loaded.spec, config).unwrap();
        let again = out.join(path.file_name().unwrap());
        std::fs::write(&again, &text).unwrap();
        let reloaded = load_spec(&again, &[]).unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_eq!(reloaded.spec, loaded.spec, "{}", path.display());
        checked += 1;
    }
    assert!(checked >= 10, "{checked} specs");
    std::fs::remove_dir_all(&out).unwrap();
}
