//! Small helpers over `roxmltree` shared by the OpenSim readers (`osim`, `opensim_setup`).

use std::collections::HashMap;

use roxmltree::{Document, Node};

use crate::limits::{MAX_XML_ENTITY_EXPANSION, format_bytes};

/// A parsed document, plus a note when text after the root element had to be ignored.
pub(crate) struct Parsed<'a> {
    pub doc: Document<'a>,
    /// Set when stray text after the root element was ignored (line of the first such text).
    pub ignored_trailer: Option<u32>,
}

/// Where an XML syntax error is.
pub(crate) struct SyntaxError {
    pub line: u32,
    pub column: u32,
    pub message: String,
    /// Set when the document is well-formed but its entity references would expand past
    /// [`MAX_XML_ENTITY_EXPANSION`].
    pub amplification: bool,
}

/// Parses `text`. OpenSim's own files are sometimes not well-formed after the root element
/// (opensim-core's `gait2354_IK_Tasks.xml` ends with a stray `</OpenSimDocument>`); OpenSim's
/// reader stops at the end of the root element, and so does this one, with a note.
///
/// Entities declared in an internal DTD are expanded by roxmltree, which stops reference loops
/// and exponential nesting but not one large entity referenced many times; [`entity_budget`]
/// refuses such a document before it is expanded.
pub(crate) fn parse(text: &str) -> Result<Parsed<'_>, SyntaxError> {
    entity_budget(text, MAX_XML_ENTITY_EXPANSION)?;
    let opts = || roxmltree::ParsingOptions {
        allow_dtd: true,
        ..roxmltree::ParsingOptions::default()
    };
    match Document::parse_with_options(text, opts()) {
        Ok(doc) => Ok(Parsed {
            doc,
            ignored_trailer: None,
        }),
        Err(e) => {
            let first = SyntaxError {
                line: e.pos().row,
                column: e.pos().col,
                message: e.to_string(),
                amplification: false,
            };
            let Some(end) = root_end(text) else {
                return Err(first);
            };
            let rest = &text[end..];
            if rest.trim().is_empty() {
                return Err(first);
            }
            match Document::parse_with_options(&text[..end], opts()) {
                Ok(doc) => {
                    let skipped = rest.len() - rest.trim_start().len();
                    let line = 1 + text[..end + skipped].matches('\n').count() as u32;
                    Ok(Parsed {
                        doc,
                        ignored_trailer: Some(line),
                    })
                }
                Err(_) => Err(first),
            }
        }
    }
}

/// A general entity declared with a literal value in the internal DTD subset.
struct Entity<'a> {
    value: &'a str,
    /// Byte offset of its `<!ENTITY`.
    at: usize,
}

/// Refuses a document whose entity references would expand to more than `limit` bytes of
/// text (a "quadratic blow-up": one 100 KB entity referenced 20 000 times is 2 GB).
///
/// The internal DTD subset is scanned for `<!ENTITY name "value">` declarations; the expanded
/// size of each entity is its value's length with nested references expanded; every `&name;`
/// after the DTD counts that size (references in comments and CDATA too, so the sum is an
/// upper bound). Documents without a DTD, and anything this scan does not understand, are
/// left to roxmltree.
fn entity_budget(text: &str, limit: u64) -> Result<(), SyntaxError> {
    let Some((entities, body)) = internal_entities(text) else {
        return Ok(());
    };
    if entities.is_empty() {
        return Ok(());
    }
    let mut sizes: HashMap<&str, u64> = HashMap::new();
    let mut total: u64 = 0;
    let mut counts: HashMap<&str, u64> = HashMap::new();
    for name in references(&text[body..]) {
        if !entities.contains_key(name) {
            continue;
        }
        let size = expanded_size(name, &entities, &mut sizes, 0);
        total = total.saturating_add(size);
        *counts.entry(name).or_insert(0) += 1;
    }
    if total <= limit {
        return Ok(());
    }
    // The entity that contributes most, for the message.
    let (name, n) = counts
        .iter()
        .max_by_key(|(name, n)| sizes.get(*name).copied().unwrap_or(0).saturating_mul(**n))
        .map(|(name, n)| (*name, *n))
        .unwrap_or(("", 0));
    let size = sizes.get(name).copied().unwrap_or(0);
    let at = entities.get(name).map_or(0, |e| e.at);
    let line = 1 + text[..at].matches('\n').count() as u32;
    let column = 1 + text[..at].rfind('\n').map_or(at, |nl| at - nl - 1) as u32;
    Err(SyntaxError {
        line,
        column,
        message: format!(
            "entity references would expand to {} of text, more than the {} allowed: \
             &{name}; ({}) is referenced {n} times; refused (XML entity amplification)",
            format_bytes(total),
            format_bytes(limit),
            format_bytes(size),
        ),
        amplification: true,
    })
}

/// The general entities of the internal DTD subset and the byte offset where the document
/// after the DTD starts; `None` when there is no internal subset (or it cannot be scanned).
fn internal_entities(text: &str) -> Option<(HashMap<&str, Entity<'_>>, usize)> {
    let b = text.as_bytes();
    let mut i = skip_misc(text, 0)?;
    if !text[i..].starts_with("<!DOCTYPE") {
        return None;
    }
    // `<!DOCTYPE name ExternalID? [` — skip quoted literals up to `[` or `>`.
    i += "<!DOCTYPE".len();
    loop {
        match *b.get(i)? {
            b'[' => break,
            b'>' => return None,
            q @ (b'"' | b'\'') => i += 1 + text.get(i + 1..)?.find(q as char)?,
            _ => {}
        }
        i += 1;
    }
    i += 1;
    let mut entities = HashMap::new();
    loop {
        while i < b.len() && b[i].is_ascii_whitespace() {
            i += 1;
        }
        let r = text.get(i..)?;
        if r.starts_with(']') {
            let end = i + r.find('>')? + 1;
            return Some((entities, end));
        } else if r.starts_with("<!--") {
            i += r.find("-->")? + 3;
        } else if r.starts_with("<?") {
            i += r.find("?>")? + 2;
        } else if let Some(decl) = r.strip_prefix("<!ENTITY") {
            let start = i;
            let d = decl.trim_start();
            let mut j = i + "<!ENTITY".len() + (decl.len() - d.len());
            let parameter = d.starts_with('%');
            if parameter {
                let d2 = d[1..].trim_start();
                j += 1 + (d.len() - 1 - d2.len());
            }
            let rest = text.get(j..)?;
            let name_len = rest.find(|c: char| c.is_whitespace()).unwrap_or(rest.len());
            let name = &rest[..name_len];
            let after = rest[name_len..].trim_start();
            j += name_len + (rest.len() - name_len - after.len());
            // A quoted value; otherwise SYSTEM/PUBLIC: external, not loaded by roxmltree.
            if let q @ ('"' | '\'') = after.chars().next()? {
                let len = after[1..].find(q)?;
                if !parameter && !name.is_empty() {
                    entities.entry(name).or_insert(Entity {
                        value: &after[1..1 + len],
                        at: start,
                    });
                }
                j += len + 2;
            }
            i = j + skip_declaration(text.get(j..)?)?;
        } else if r.starts_with("<!") {
            i += skip_declaration(r)?;
        } else if r.starts_with('%') {
            i += r.find(';')? + 1;
        } else {
            return None;
        }
    }
}

/// Length up to and including the `>` that ends a declaration, skipping quoted literals.
fn skip_declaration(r: &str) -> Option<usize> {
    let b = r.as_bytes();
    let mut i = 0;
    loop {
        match *b.get(i)? {
            b'>' => return Some(i + 1),
            q @ (b'"' | b'\'') => i += 1 + r.get(i + 1..)?.find(q as char)?,
            _ => {}
        }
        i += 1;
    }
}

/// The names of the `&name;` references in `s` (character references `&#…;` excluded).
fn references(s: &str) -> impl Iterator<Item = &str> {
    s.match_indices('&').filter_map(move |(i, _)| {
        let r = &s[i + 1..];
        let end = r.find(';')?;
        let name = &r[..end];
        let ok = !name.is_empty()
            && !name.starts_with('#')
            && !name.contains(|c: char| c.is_whitespace() || c == '&' || c == '<');
        ok.then_some(name)
    })
}

/// The length of an entity's value with its nested references expanded (saturating; loops and
/// nesting deeper than roxmltree allows count as nothing, roxmltree reports them).
fn expanded_size<'a>(
    name: &'a str,
    entities: &HashMap<&'a str, Entity<'a>>,
    sizes: &mut HashMap<&'a str, u64>,
    depth: u32,
) -> u64 {
    if let Some(&s) = sizes.get(name) {
        return s;
    }
    let Some(e) = entities.get(name) else {
        return 0;
    };
    if depth > 10 {
        return 0;
    }
    sizes.insert(name, 0); // a loop back to `name` counts as nothing
    let mut size = e.value.len() as u64;
    for r in references(e.value) {
        if entities.contains_key(r) {
            let nested = expanded_size(r, entities, sizes, depth + 1);
            size = size.saturating_add(nested);
        }
    }
    sizes.insert(name, size);
    size
}

/// From `i`, past whitespace, a byte-order mark, processing instructions (`<?…?>`) and
/// comments: the offset of the next other construct (or the end).
fn skip_misc(text: &str, mut i: usize) -> Option<usize> {
    loop {
        let r = text.get(i..)?;
        let t = r.trim_start_matches(|c: char| c.is_ascii_whitespace() || c == '\u{feff}');
        i += r.len() - t.len();
        if t.starts_with("<?") {
            i += t.find("?>")? + 2;
        } else if t.starts_with("<!--") {
            i += t.find("-->")? + 3;
        } else {
            return Some(i);
        }
    }
}

/// Byte offset just after the last `</root>` of the first element's name.
fn root_end(text: &str) -> Option<usize> {
    // Skip the prolog: declarations, comments, doctype, whitespace.
    let mut i = skip_misc(text, 0)?;
    while text[i..].starts_with("<!") {
        i += text[i..].find('>')? + 1;
        i = skip_misc(text, i)?;
    }
    if !text[i..].starts_with('<') {
        return None;
    }
    let r = &text[i + 1..];
    let len = r
        .find(|c: char| c.is_whitespace() || c == '>' || c == '/')
        .unwrap_or(r.len());
    let name = &r[..len];
    if name.is_empty() {
        return None;
    }
    let close = format!("</{name}");
    let at = text.rfind(&close)?;
    let gt = text[at..].find('>')?;
    Some(at + gt + 1)
}

/// 1-based line of a node.
pub(crate) fn line(doc: &Document<'_>, node: Node<'_, '_>) -> u32 {
    doc.text_pos_at(node.range().start).row
}

/// The first element child called `name`.
pub(crate) fn child<'a, 'i>(node: Node<'a, 'i>, name: &str) -> Option<Node<'a, 'i>> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == name)
}

/// Element children called `name`.
pub(crate) fn children<'a, 'i: 'a>(
    node: Node<'a, 'i>,
    name: &'a str,
) -> impl Iterator<Item = Node<'a, 'i>> + 'a {
    node.children()
        .filter(move |c| c.is_element() && c.tag_name().name() == name)
}

/// Element children.
pub(crate) fn elements<'a, 'i: 'a>(node: Node<'a, 'i>) -> impl Iterator<Item = Node<'a, 'i>> + 'a {
    node.children().filter(|c| c.is_element())
}

/// The text of an element (all its text children, comments skipped), trimmed.
pub(crate) fn text(node: Node<'_, '_>) -> String {
    let mut s = String::new();
    for c in node.children() {
        if c.is_text()
            && let Some(t) = c.text()
        {
            s.push_str(t);
        }
    }
    s.trim().to_owned()
}

/// The `name` attribute, or `""`.
pub(crate) fn name_of<'a>(node: Node<'a, '_>) -> &'a str {
    node.attribute("name").unwrap_or("")
}

/// Parses one finite number (OpenSim writes `1e-005`, `-0`, `Inf`; non-finite is rejected).
pub(crate) fn number(s: &str) -> Option<f64> {
    let v: f64 = s.trim().parse().ok()?;
    v.is_finite().then_some(v)
}

/// Parses a whitespace-separated list of finite numbers.
pub(crate) fn numbers(s: &str) -> Option<Vec<f64>> {
    s.split_whitespace().map(number).collect()
}

/// Parses `true`/`false` (OpenSim also writes `1`/`0`), case-insensitive.
pub(crate) fn boolean(s: &str) -> Option<bool> {
    match s.trim().to_ascii_lowercase().as_str() {
        "true" | "1" => Some(true),
        "false" | "0" => Some(false),
        _ => None,
    }
}
