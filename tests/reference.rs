//! docs/reference.md is what `hivc-bench schema` makes from the code: a field added, renamed
//! or re-documented without regenerating the page fails here
//! (`cargo run --release -- schema > docs/reference.md`).

use crate::common::*;

#[test]
fn the_reference_page_is_what_the_code_makes() {
    let o = hivc(&["schema"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let made = String::from_utf8(o.stdout).unwrap();
    let page = std::fs::read_to_string(repo("docs/reference.md")).unwrap();
    assert!(
        made == page,
        "docs/reference.md differs from `hivc-bench schema`; regenerate it with `cargo run --release -- schema > docs/reference.md`"
    );
    for field in [
        "`runs[].disturbance{type = \"multisine\"}.frequencies_hz`",
        "`force_loop.kp`",
        "`tested.cylinder.c_ip_m3_s_pa`",
    ] {
        assert!(page.contains(field), "{field}");
    }
}
