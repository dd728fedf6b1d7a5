//! A small element tree over `quick-xml` events, with line numbers for error messages.

use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;

/// One XML element: name, attributes in document order, child elements, and the line it starts on.
#[derive(Clone, Debug, Default)]
pub struct Element {
    pub name: String,
    pub attrs: Vec<(String, String)>,
    pub children: Vec<Element>,
    pub line: usize,
}

impl Element {
    pub fn attr(&self, key: &str) -> Option<&str> {
        self.attrs.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
    /// Child elements with this name.
    pub fn children_named<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a Element> + 'a {
        self.children.iter().filter(move |c| c.name == name)
    }
    /// Every descendant element (depth first, document order) with this name.
    pub fn descendants_named<'a>(&'a self, name: &'a str, out: &mut Vec<&'a Element>) {
        for c in &self.children {
            if c.name == name {
                out.push(c);
            }
            c.descendants_named(name, out);
        }
    }
    /// `<name ... (line N)>`-style label for error messages: element name, its `name` attribute, line.
    pub fn label(&self) -> String {
        match self.attr("name").or_else(|| self.attr("id")) {
            Some(n) => format!("<{}> '{}' (line {})", self.name, n, self.line),
            None => format!("<{}> (line {})", self.name, self.line),
        }
    }
}

fn line_of(text: &str, byte: usize) -> usize {
    let end = byte.min(text.len());
    text.as_bytes()[..end].iter().filter(|&&b| b == b'\n').count() + 1
}

/// Line numbers of increasing byte positions, counting each newline once (a whole-prefix count per element made
/// parsing quadratic in the document's size).
struct Lines<'a> {
    text: &'a [u8],
    pos: usize,
    line: usize,
}

impl Lines<'_> {
    fn at(&mut self, byte: usize) -> usize {
        let end = byte.min(self.text.len());
        if end < self.pos {
            return line_of(std::str::from_utf8(self.text).unwrap_or(""), end);
        }
        self.line += self.text[self.pos..end].iter().filter(|&&b| b == b'\n').count();
        self.pos = end;
        self.line
    }
}

/// Deepest element nesting accepted. Sweet Home 3D homes nest furniture groups a few levels deep; far deeper
/// input would make every recursive walk (and dropping the tree) overflow the stack.
pub const MAX_DEPTH: usize = 256;

fn element(reader: &Reader<&[u8]>, e: &BytesStart, line: usize) -> Result<Element, String> {
    let name = String::from_utf8_lossy(e.name().as_ref()).into_owned();
    let mut attrs = Vec::new();
    for a in e.attributes() {
        let a = a.map_err(|err| format!("line {line}: bad attribute in <{name}>: {err}"))?;
        let key = String::from_utf8_lossy(a.key.as_ref()).into_owned();
        let value = a.decode_and_unescape_value(reader.decoder()).map_err(|err| format!("line {line}: bad value of {key} in <{name}>: {err}"))?.into_owned();
        attrs.push((key, value));
    }
    Ok(Element { name, attrs, children: Vec::new(), line })
}

/// Parse a whole document and return its root element. Errors carry the line number.
pub fn parse(text: &str) -> Result<Element, String> {
    let mut reader = Reader::from_str(text);
    reader.config_mut().check_end_names = true;
    let mut stack: Vec<Element> = Vec::new();
    let mut root: Option<Element> = None;
    let mut lines = Lines { text: text.as_bytes(), pos: 0, line: 1 };
    loop {
        let pos = reader.buffer_position() as usize;
        let ev = reader.read_event().map_err(|e| format!("line {}: malformed XML: {e}", line_of(text, reader.error_position() as usize)))?;
        match ev {
            Event::Start(e) => {
                let line = lines.at(pos);
                if stack.len() >= MAX_DEPTH {
                    return Err(format!("line {line}: elements nested deeper than {MAX_DEPTH} levels"));
                }
                let el = element(&reader, &e, line)?;
                stack.push(el);
            }
            Event::Empty(e) => {
                let el = element(&reader, &e, lines.at(pos))?;
                match stack.last_mut() {
                    Some(parent) => parent.children.push(el),
                    None if root.is_none() => root = Some(el),
                    None => return Err(format!("line {}: more than one root element", el.line)),
                }
            }
            Event::End(_) => {
                let el = stack.pop().ok_or_else(|| format!("line {}: unexpected closing tag", line_of(text, pos)))?;
                match stack.last_mut() {
                    Some(parent) => parent.children.push(el),
                    None if root.is_none() => root = Some(el),
                    None => return Err(format!("line {}: more than one root element", el.line)),
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    if let Some(open) = stack.last() {
        return Err(format!("malformed XML: <{}> opened on line {} is never closed", open.name, open.line));
    }
    root.ok_or_else(|| "malformed XML: no root element".to_string())
}

#[cfg(test)]
mod tests {
    #[test]
    fn parses_nested_elements_with_lines() {
        let t = "<?xml version='1.0'?>\n<home a='1'>\n  <room name='K&amp;B'>\n    <point x='1' y='2'/>\n  </room>\n</home>\n";
        let r = super::parse(t).unwrap();
        assert_eq!(r.name, "home");
        assert_eq!(r.attr("a"), Some("1"));
        let room = &r.children[0];
        assert_eq!(room.attr("name"), Some("K&B"));
        assert_eq!(room.line, 3);
        assert_eq!(room.children[0].line, 4);
    }

    #[test]
    fn line_numbers_stay_right_across_many_elements() {
        let text = format!("<home>\n{}<room/>\n</home>", "<p/>\n".repeat(5000));
        let r = super::parse(&text).unwrap();
        assert_eq!(r.children.len(), 5001);
        assert_eq!(r.children[0].line, 2);
        assert_eq!(r.children[4999].line, 5001);
        assert_eq!(r.children[5000].line, 5002);
    }

    #[test]
    fn reports_broken_xml_with_a_line() {
        let e = super::parse("<home>\n<room>\n</home>\n").unwrap_err();
        assert!(e.contains("line"), "{e}");
        let e = super::parse("<home>\n<room>\n").unwrap_err();
        assert!(e.contains("never closed"), "{e}");
    }
}
