//! The view as HTML: the data as JSON, three.js and OrbitControls as `data:` modules in an
//! import map, and the viewer script, all inline.

use super::View;
use crate::report::html::{escape_html, page_end, page_start};

/// The vendored three.js release (`vendor/README.md`).
pub const THREE_VERSION: &str = "0.160.0";

const THREE: &str = include_str!("vendor/three.module.min.js");
const ORBIT: &str = include_str!("vendor/OrbitControls.js");
const VIEWER: &str = include_str!("viewer.js");
const STYLE: &str = include_str!("viewer.css");

/// The id of the `<script type="application/json">` that holds the view.
pub(super) const DATA_ID: &str = "anatomik-view-data";

fn data_url(js: &str) -> String {
    format!("data:text/javascript;base64,{}", super::b64(js.as_bytes()))
}

/// The view's part of a page: its container, its data, the import map and the viewer. Put it
/// in a page once (ids are fixed); the page must hold no other import map.
pub fn view_section(view: &View) -> String {
    // `</` cannot appear in JSON outside strings; inside them `<\/` is the same string.
    let json = serde_json::to_string(view)
        .expect("a View serialises")
        .replace("</", "<\\/");
    let imports = serde_json::json!({
        "imports": {
            "three": data_url(THREE),
            "three/addons/controls/OrbitControls.js": data_url(ORBIT),
        }
    });
    format!(
        "<style>{STYLE}</style>\n<section id=\"anatomik-view\" aria-label=\"3D view of {title}\"></section>\n\
         <script type=\"application/json\" id=\"{DATA_ID}\">{json}</script>\n\
         <script type=\"importmap\">{imports}</script>\n<script type=\"module\">\n{VIEWER}\n</script>\n",
        title = escape_html(&view.title),
    )
}

/// A standalone page (`view.html`) with the view of one trial.
pub fn view_html(view: &View) -> String {
    let mut s = page_start(&format!("3D view: {}", view.title));
    s.push_str(&format!(
        "<p>Drag to orbit, right-drag to pan, scroll to zoom; <kbd>space</kbd> plays, <kbd>←</kbd>/<kbd>→</kbd> step. \
         Link to a time with <code>#t=SECONDS</code>. three.js {THREE_VERSION} is inline: the page works offline.</p>\n"
    ));
    s.push_str(&view_section(view));
    s.push_str(page_end());
    s
}
