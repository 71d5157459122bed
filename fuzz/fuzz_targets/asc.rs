#![no_main]

libfuzzer_sys::fuzz_target!(|bytes: &[u8]| {
    demray_fuzz::check(Some(demray::dem::format::Format::EsriAscii), bytes);
});
