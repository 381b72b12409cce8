//! Key path <-> byte span <-> line:column lookups in the scenario text, so that every error can
//! name the file, the line and the field.

use std::fmt;
use std::ops::Range;

use toml_edit::{ImDocument, Item, Table, Value};

/// One step of a field path: a key or an array index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Seg {
    /// A table key.
    Key(String),
    /// An index into an array or an array of tables (0-based).
    Index(usize),
}

/// A path to a field of the file, such as `follower[2].neighbours[1]`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub(crate) struct FieldPath(pub(crate) Vec<Seg>);

impl FieldPath {
    /// A path of plain keys, `section.key`.
    pub(crate) fn keys(keys: &[&str]) -> Self {
        FieldPath(keys.iter().map(|k| Seg::Key((*k).to_string())).collect())
    }

    /// `follower[i]`.
    pub(crate) fn follower(i: usize) -> Self {
        FieldPath(vec![Seg::Key("follower".into()), Seg::Index(i)])
    }

    /// This path extended by a key.
    pub(crate) fn key(mut self, key: &str) -> Self {
        self.0.push(Seg::Key(key.to_string()));
        self
    }

    /// This path extended by an index.
    pub(crate) fn index(mut self, i: usize) -> Self {
        self.0.push(Seg::Index(i));
        self
    }

    fn prefix(&self, len: usize) -> FieldPath {
        FieldPath(self.0[..len].to_vec())
    }
}

impl fmt::Display for FieldPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.is_empty() {
            return f.write_str("(top level)");
        }
        for (n, seg) in self.0.iter().enumerate() {
            match seg {
                Seg::Key(k) if n == 0 => write!(f, "{k}")?,
                Seg::Key(k) => write!(f, ".{k}")?,
                Seg::Index(i) => write!(f, "[{i}]")?,
            }
        }
        Ok(())
    }
}

/// One located entry of the document.
#[derive(Debug)]
struct Entry {
    path: FieldPath,
    /// Where an error about this entry points: the value of a key, the header of a table.
    anchor: Range<usize>,
    /// Everything the entry covers (key through value), for span -> path lookups.
    extent: Range<usize>,
    /// `true` for a `[table]` / `[[table]]` header.
    header: bool,
}

/// Index of a scenario text: line starts and (if the text is valid TOML) the span of every key.
pub(crate) struct Locator {
    line_starts: Vec<usize>,
    text_len: usize,
    entries: Vec<Entry>,
    /// Byte offsets of header lines found textually (used when the TOML does not parse).
    raw_headers: Vec<(usize, String)>,
}

impl Locator {
    /// Index `text`; `doc` is its parse, when it parsed.
    pub(crate) fn new(text: &str, doc: Option<&ImDocument<&str>>) -> Self {
        let mut line_starts = vec![0];
        line_starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
        let mut entries = Vec::new();
        if let Some(doc) = doc {
            walk_table(doc.as_table(), &FieldPath::default(), &mut entries);
        }
        Locator {
            line_starts,
            text_len: text.len(),
            entries,
            raw_headers: raw_headers(text),
        }
    }

    /// 1-based line and column (in characters) of a byte offset.
    pub(crate) fn line_col(&self, text: &str, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.text_len);
        let line = self.line_starts.partition_point(|&s| s <= offset);
        let start = self.line_starts[line - 1];
        let col = text
            .get(start..offset)
            .map_or(offset - start, |s| s.chars().count())
            + 1;
        (line, col)
    }

    /// Byte offset an error about `path` should point at: the field's value if it is in the file,
    /// else the nearest enclosing table header that is, else the start of the file.
    pub(crate) fn offset_of(&self, path: &FieldPath) -> usize {
        for len in (0..=path.0.len()).rev() {
            let prefix = path.prefix(len);
            if let Some(e) = self.entries.iter().find(|e| e.path == prefix) {
                return e.anchor.start;
            }
        }
        0
    }

    /// The deepest field whose text contains `offset`, else the table whose header precedes it.
    pub(crate) fn path_at(&self, offset: usize) -> FieldPath {
        let containing = self
            .entries
            .iter()
            .filter(|e| e.extent.start <= offset && offset < e.extent.end.max(e.extent.start + 1))
            .max_by_key(|e| (e.path.0.len(), std::cmp::Reverse(e.extent.len())));
        if let Some(e) = containing {
            return e.path.clone();
        }
        let enclosing = self
            .entries
            .iter()
            .filter(|e| e.header && e.anchor.start <= offset)
            .max_by_key(|e| e.anchor.start);
        if let Some(e) = enclosing {
            return e.path.clone();
        }
        FieldPath::default()
    }

    /// The name of the last `[header]` line at or before `offset`, found textually: used for
    /// syntax errors, where no parse tree exists.
    pub(crate) fn raw_header_at(&self, offset: usize) -> String {
        self.raw_headers
            .iter()
            .rev()
            .find(|(start, _)| *start <= offset)
            .map_or_else(|| "(top level)".to_string(), |(_, name)| name.clone())
    }
}

fn raw_headers(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let t = line.trim();
        if let Some(inner) = t.strip_prefix('[') {
            let inner = inner.trim_start_matches('[');
            if let Some(end) = inner.find(']') {
                let name = inner[..end].trim();
                if !name.is_empty() {
                    out.push((offset, name.to_string()));
                }
            }
        }
        offset += line.len();
    }
    out
}

fn walk_table(table: &Table, path: &FieldPath, out: &mut Vec<Entry>) {
    if let Some(span) = table.span() {
        out.push(Entry {
            path: path.clone(),
            anchor: span.clone(),
            extent: span,
            header: true,
        });
    }
    for (key, item) in table.iter() {
        let child = path.clone().key(key);
        let key_span = table.get_key_value(key).and_then(|(k, _)| k.span());
        walk_item(item, key_span, &child, out);
    }
}

fn walk_item(item: &Item, key_span: Option<Range<usize>>, path: &FieldPath, out: &mut Vec<Entry>) {
    match item {
        Item::None => {}
        Item::Value(v) => walk_value(v, key_span, path, out),
        Item::Table(t) => {
            // A dotted-key table (`eso.g1 = 1` inside `[position]`) has no header: locate it by
            // its key.
            if let (None, Some(k)) = (t.span(), key_span) {
                out.push(Entry {
                    path: path.clone(),
                    anchor: k.clone(),
                    extent: k,
                    header: false,
                });
            }
            walk_table(t, path, out)
        }
        Item::ArrayOfTables(aot) => {
            for (i, t) in aot.iter().enumerate() {
                walk_table(t, &path.clone().index(i), out);
            }
        }
    }
}

fn walk_value(v: &Value, key_span: Option<Range<usize>>, path: &FieldPath, out: &mut Vec<Entry>) {
    if let Some(span) = v.span() {
        let start = key_span
            .as_ref()
            .map_or(span.start, |k| k.start.min(span.start));
        out.push(Entry {
            path: path.clone(),
            anchor: span.clone(),
            extent: start..span.end,
            header: false,
        });
    }
    match v {
        Value::Array(a) => {
            for (i, e) in a.iter().enumerate() {
                walk_value(e, None, &path.clone().index(i), out);
            }
        }
        Value::InlineTable(t) => {
            for (key, e) in t.iter() {
                let ks = t.get_key_value(key).and_then(|(k, _)| k.span());
                walk_value(e, ks, &path.clone().key(key), out);
            }
        }
        _ => {}
    }
}
