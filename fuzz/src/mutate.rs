//! Input mutation: byte-level edits for any format, and token-level edits for text formats.
//!
//! Each call stacks 1–4 edits drawn from one seeded ChaCha stream, so a run is reproducible from its seed. The
//! edits are the usual ones of AFL-style havoc (bit flips, interesting integers and floats, block delete /
//! duplicate / splice, truncation) plus, for text, the edits that found this project's bugs: numbers swapped
//! for `nan`, `inf`, `1e38` or 2³¹, lines repeated thousands of times, nesting bombs and hostile paths in
//! quoted strings. Outputs are capped at [`Mutator::max_len`] bytes so one input cannot stall a run.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// How a target's seeds are best edited.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Binary formats: byte edits only.
    Binary,
    /// Text formats (JSON, XML, OBJ, TOML): byte edits and token edits.
    Text,
}

const INTERESTING_NUMBERS: &[&str] = &[
    "nan",
    "NaN",
    "inf",
    "-inf",
    "Infinity",
    "1e38",
    "-1e38",
    "3.4e38",
    "1e309",
    "1e-45",
    "0",
    "-0",
    "-1",
    "1",
    "0.0001",
    "65536",
    "2147483647",
    "2147483648",
    "-2147483649",
    "4294967295",
    "4294967296",
    "18446744073709551616",
    "200000",
    "99999999999999999999999",
];

const HOSTILE_STRINGS: &[&str] = &[
    "/dev/zero",
    "/dev/urandom",
    "../../../../../etc/passwd",
    "/etc/passwd",
    "",
    " ",
    "..",
    "/",
    "data:application/octet-stream;base64,AAAA",
    "\u{0}",
    "%s%n",
];

const NESTING: &[&str] = &["[", "{\"a\":", "<g>", "<a x=\"1\">", "(", "[[", "{"];

const INTERESTING_U32: &[u32] = &[0, 1, 0x7f, 0x80, 0xff, 0x100, 0xffff, 0x1_0000, 0x7fff_ffff, 0x8000_0000, 0xffff_ffff, 0xffff_fffe];
// f32 bit patterns: NaN, +∞, −∞, 1e38, −0, the smallest subnormal.
const INTERESTING_F32_BITS: &[u32] = &[0x7fc0_0000, 0x7f80_0000, 0xff80_0000, 0x7e96_76c7, 0x8000_0000, 0x0000_0001];

/// A seeded mutator.
pub struct Mutator {
    rng: ChaCha8Rng,
    /// The largest output produced.
    pub max_len: usize,
}

impl Mutator {
    pub fn new(seed: u64, max_len: usize) -> Mutator {
        Mutator { rng: ChaCha8Rng::seed_from_u64(seed), max_len }
    }

    /// A uniform index below `n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        self.rng.random_range(0..n)
    }

    pub fn chance(&mut self, p: f64) -> bool {
        self.rng.random_bool(p)
    }

    /// A mutant of `input`; `other` (another corpus entry) feeds splices.
    pub fn mutate(&mut self, input: &[u8], other: &[u8], kind: Kind) -> Vec<u8> {
        let mut v = input.to_vec();
        let n = 1 + self.below(4);
        for _ in 0..n {
            if kind == Kind::Text && self.chance(0.6) {
                self.text_edit(&mut v, other);
            } else {
                self.byte_edit(&mut v, other);
            }
            v.truncate(self.max_len);
        }
        v
    }

    fn range(&mut self, len: usize) -> (usize, usize) {
        if len == 0 {
            return (0, 0);
        }
        let a = self.below(len);
        // Mostly short blocks, sometimes long ones.
        let max = if self.chance(0.8) { 16.min(len - a) } else { len - a };
        (a, a + 1 + self.below(max.max(1)).min(len - a - 1))
    }

    fn byte_edit(&mut self, v: &mut Vec<u8>, other: &[u8]) {
        let len = v.len();
        match self.below(10) {
            0 if len > 0 => {
                let i = self.below(len);
                v[i] ^= 1 << self.below(8);
            }
            1 if len > 0 => {
                let i = self.below(len);
                v[i] = self.rng.random();
            }
            2 | 3 if len >= 4 => {
                let table = if self.chance(0.5) { INTERESTING_U32 } else { INTERESTING_F32_BITS };
                let x = table[self.below(table.len())];
                let i = self.below(len - 3);
                let bytes = if self.chance(0.8) { x.to_le_bytes() } else { x.to_be_bytes() };
                v[i..i + 4].copy_from_slice(&bytes);
            }
            4 if len > 0 => {
                let i = self.below(len);
                let d: i8 = self.rng.random_range(-16..=16);
                v[i] = v[i].wrapping_add(d as u8);
            }
            5 if len > 1 => {
                let (a, b) = self.range(len);
                v.drain(a..b);
            }
            6 if len > 0 => {
                let (a, b) = self.range(len);
                let block = v[a..b].to_vec();
                let at = self.below(len + 1);
                let times = if self.chance(0.9) { 1 } else { 1 + self.below(64) };
                for _ in 0..times {
                    v.splice(at..at, block.iter().copied());
                }
            }
            7 if !other.is_empty() => {
                let (a, b) = self.range(other.len());
                let at = self.below(len + 1);
                let end = (at + (b - a)).min(len);
                v.splice(at..end, other[a..b].iter().copied());
            }
            8 if len > 1 => {
                let at = self.below(len);
                v.truncate(at);
            }
            _ => {
                let at = self.below(len + 1);
                let k = 1 + self.below(8);
                let bytes: Vec<u8> = (0..k).map(|_| self.rng.random()).collect();
                v.splice(at..at, bytes);
            }
        }
    }

    fn text_edit(&mut self, v: &mut Vec<u8>, other: &[u8]) {
        match self.below(8) {
            0 | 1 => {
                // A number token replaced by an interesting one.
                let nums = number_spans(v);
                if let Some(&(a, b)) = nums.get(self.below(nums.len().max(1))) {
                    let s = INTERESTING_NUMBERS[self.below(INTERESTING_NUMBERS.len())];
                    v.splice(a..b, s.bytes());
                } else {
                    self.byte_edit(v, other);
                }
            }
            2 => {
                // A line repeated (a few times, or thousands).
                let lines = line_spans(v);
                if let Some(&(a, b)) = lines.get(self.below(lines.len().max(1))) {
                    let line = v[a..b].to_vec();
                    let times = if self.chance(0.7) { 1 + self.below(4) } else { 100 + self.below(5000) };
                    let mut block = Vec::with_capacity(line.len() * times);
                    for _ in 0..times {
                        block.extend_from_slice(&line);
                        if block.len() > self.max_len {
                            break;
                        }
                    }
                    v.splice(b..b, block);
                }
            }
            3 => {
                let lines = line_spans(v);
                if !lines.is_empty() {
                    let (a, b) = lines[self.below(lines.len())];
                    if self.chance(0.5) || lines.len() < 2 {
                        v.drain(a..b);
                    } else {
                        // Swap with another line.
                        let (c, d) = lines[self.below(lines.len())];
                        if d <= a || c >= b {
                            let (x, y) = if c < a { ((c, d), (a, b)) } else { ((a, b), (c, d)) };
                            let mut out = v[..x.0].to_vec();
                            out.extend_from_slice(&v[y.0..y.1]);
                            out.extend_from_slice(&v[x.1..y.0]);
                            out.extend_from_slice(&v[x.0..x.1]);
                            out.extend_from_slice(&v[y.1..]);
                            *v = out;
                        }
                    }
                }
            }
            4 => {
                // A quoted string's content replaced by a hostile one.
                let quotes = quoted_spans(v);
                if let Some(&(a, b)) = quotes.get(self.below(quotes.len().max(1))) {
                    let s = if self.chance(0.8) { HOSTILE_STRINGS[self.below(HOSTILE_STRINGS.len())].to_string() } else { "A".repeat(1 + self.below(20_000)) };
                    v.splice(a..b, s.bytes());
                } else {
                    self.byte_edit(v, other);
                }
            }
            5 => {
                // A nesting bomb.
                let s = NESTING[self.below(NESTING.len())];
                let most = if self.chance(0.5) { 50 } else { 100_000 };
                let times = 1 + self.below(most);
                let at = self.below(v.len() + 1);
                let bomb = s.repeat(times.min(self.max_len / s.len().max(1)));
                v.splice(at..at, bomb.bytes());
            }
            6 => {
                // A token (word) copied from another corpus entry.
                let words = word_spans(other);
                if let Some(&(a, b)) = words.get(self.below(words.len().max(1))) {
                    let at = self.below(v.len() + 1);
                    v.splice(at..at, other[a..b].iter().copied());
                }
            }
            _ => {
                // A word replaced by another word of the same input (a field name in another place).
                let words = word_spans(v);
                if words.len() >= 2 {
                    let (a, b) = words[self.below(words.len())];
                    let (c, d) = words[self.below(words.len())];
                    let w = v[c..d].to_vec();
                    v.splice(a..b, w);
                }
            }
        }
    }
}

fn spans(v: &[u8], is: impl Fn(u8) -> bool) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, &c) in v.iter().enumerate() {
        match (is(c), start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                out.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, v.len()));
    }
    out
}

fn number_spans(v: &[u8]) -> Vec<(usize, usize)> {
    spans(v, |c| c.is_ascii_digit() || c == b'.' || c == b'-' || c == b'e' || c == b'E' || c == b'+')
        .into_iter()
        .filter(|&(a, b)| v[a..b].iter().any(u8::is_ascii_digit))
        .collect()
}

fn word_spans(v: &[u8]) -> Vec<(usize, usize)> {
    spans(v, |c| c.is_ascii_alphanumeric() || c == b'_')
}

fn line_spans(v: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut a = 0;
    for (i, &c) in v.iter().enumerate() {
        if c == b'\n' {
            out.push((a, i + 1));
            a = i + 1;
        }
    }
    if a < v.len() {
        out.push((a, v.len()));
    }
    out
}

/// Contents of `"…"` strings (without the quotes), at most the first 4096.
fn quoted_spans(v: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut open = None;
    for (i, &c) in v.iter().enumerate() {
        if c == b'"' {
            match open {
                None => open = Some(i + 1),
                Some(a) => {
                    out.push((a, i));
                    open = None;
                    if out.len() >= 4096 {
                        break;
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_mutants_and_outputs_stay_capped() {
        let seed = br#"{"a": [1.5, 2, "x"], "b": {"c": -3e2}}
line two 42
"#;
        let run = |s| {
            let mut m = Mutator::new(s, 4096);
            (0..500).map(|_| m.mutate(seed, b"other words 7", Kind::Text)).collect::<Vec<_>>()
        };
        let a = run(7);
        assert_eq!(a, run(7));
        assert_ne!(a, run(8));
        assert!(a.iter().all(|m| m.len() <= 4096));
        assert!(a.iter().filter(|m| m.as_slice() != seed.as_slice()).count() > 450, "almost every mutant differs from its seed");
        // The text edits that found real bugs do occur.
        assert!(a.iter().any(|m| m.windows(3).any(|w| w == b"nan" || w == b"inf")));
        assert!(a.iter().any(|m| m.len() > 2 * seed.len()));
    }

    #[test]
    fn spans_find_numbers_lines_and_strings() {
        let v = b"v 1.5 -2 3e4\nname \"chair\"\n";
        assert_eq!(number_spans(v), vec![(2, 5), (6, 8), (9, 12)]);
        assert_eq!(line_spans(v).len(), 2);
        assert_eq!(quoted_spans(v), vec![(19, 24)]);
    }
}
