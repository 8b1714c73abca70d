//! Private helpers of the text formats: a line scanner, whitespace tokens, number parsing that
//! never allocates on the common path, and shortest round-trip float printing.
//!
//! Everything here works on bytes, not `str`: mesh files are ASCII in practice but any byte may
//! turn up, and a reader must report it rather than fail on UTF-8 validation of the whole file.

use std::io::Write;

/// True for the bytes that separate tokens within a line (`\n` ends the line instead).
#[inline]
pub(crate) fn is_blank(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | 0x0b | 0x0c)
}

/// `line` without leading and trailing blanks.
pub(crate) fn trim(line: &[u8]) -> &[u8] {
    let start = line
        .iter()
        .position(|&b| !is_blank(b))
        .unwrap_or(line.len());
    let end = line
        .iter()
        .rposition(|&b| !is_blank(b))
        .map_or(start, |e| e + 1);
    &line[start..end.max(start)]
}

/// The physical lines of a file, numbered from 1, without their `\n` (a `\r` before it stays
/// and counts as a blank).
pub(crate) struct Lines<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> Lines<'a> {
    pub(crate) fn new(bytes: &'a [u8]) -> Self {
        Lines {
            bytes,
            pos: 0,
            line: 0,
        }
    }

    /// Number of the line returned last (0 before the first).
    pub(crate) fn line_no(&self) -> usize {
        self.line
    }

    /// Byte offset of the next line to be returned.
    pub(crate) fn offset(&self) -> usize {
        self.pos.min(self.bytes.len())
    }
}

impl<'a> Iterator for Lines<'a> {
    type Item = (usize, &'a [u8]);

    #[inline]
    fn next(&mut self) -> Option<Self::Item> {
        if self.pos >= self.bytes.len() {
            return None;
        }
        let rest = &self.bytes[self.pos..];
        let len = find_newline(rest).unwrap_or(rest.len());
        self.pos += len + 1;
        self.line += 1;
        Some((self.line, &rest[..len]))
    }
}

/// Position of the first `\n` in `s`.
#[inline]
fn find_newline(s: &[u8]) -> Option<usize> {
    find_byte(s, b'\n')
}

/// Position of the first `needle` in `s`, eight bytes at a time.
#[inline]
pub(crate) fn find_byte(s: &[u8], needle: u8) -> Option<usize> {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    let pattern = LO * needle as u64;
    let mut i = 0;
    while i + 8 <= s.len() {
        let mut word = [0u8; 8];
        word.copy_from_slice(&s[i..i + 8]);
        let x = u64::from_le_bytes(word) ^ pattern;
        let found = x.wrapping_sub(LO) & !x & HI;
        if found != 0 {
            // The lowest flagged byte is a true match (borrows only run upwards).
            return Some(i + (found.trailing_zeros() / 8) as usize);
        }
        i += 8;
    }
    s[i..].iter().position(|&b| b == needle).map(|p| p + i)
}

/// Blank-separated tokens of one line.
pub(crate) struct Tokens<'a> {
    s: &'a [u8],
    pos: usize,
}

impl<'a> Tokens<'a> {
    pub(crate) fn new(s: &'a [u8]) -> Self {
        Tokens { s, pos: 0 }
    }

    /// What follows the tokens taken so far, trimmed.
    pub(crate) fn rest(&self) -> &'a [u8] {
        trim(&self.s[self.pos.min(self.s.len())..])
    }
}

impl<'a> Iterator for Tokens<'a> {
    type Item = &'a [u8];

    #[inline]
    fn next(&mut self) -> Option<&'a [u8]> {
        let s = self.s;
        let mut i = self.pos;
        while i < s.len() && is_blank(s[i]) {
            i += 1;
        }
        if i >= s.len() {
            self.pos = i;
            return None;
        }
        let start = i;
        while i < s.len() && !is_blank(s[i]) {
            i += 1;
        }
        self.pos = i;
        Some(&s[start..i])
    }
}

/// Whitespace-separated tokens of a whole file, counting lines; for formats where line breaks
/// carry no meaning (ASCII PLY data, ASCII STL).
pub(crate) struct Scanner<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> Scanner<'a> {
    /// A scanner over `bytes`, whose first line is number `first_line`.
    pub(crate) fn new(bytes: &'a [u8], first_line: usize) -> Self {
        Scanner {
            bytes,
            pos: 0,
            line: first_line,
        }
    }

    /// The line of the token returned last (or of the scan position before any).
    pub(crate) fn line(&self) -> usize {
        self.line
    }

    /// The next token, or `None` at the end of the file.
    #[inline]
    pub(crate) fn next_token(&mut self) -> Option<&'a [u8]> {
        let s = self.bytes;
        let mut i = self.pos;
        while i < s.len() {
            match s[i] {
                b'\n' => self.line += 1,
                b if is_blank(b) => {}
                _ => break,
            }
            i += 1;
        }
        if i >= s.len() {
            self.pos = i;
            return None;
        }
        let start = i;
        while i < s.len() && !is_blank(s[i]) && s[i] != b'\n' {
            i += 1;
        }
        self.pos = i;
        Some(&s[start..i])
    }

    /// The rest of the current line, trimmed; the scan goes on at the next line.
    pub(crate) fn rest_of_line(&mut self) -> &'a [u8] {
        let s = &self.bytes[self.pos.min(self.bytes.len())..];
        let len = find_newline(s).unwrap_or(s.len());
        self.pos += len;
        trim(&s[..len])
    }
}

/// Powers of ten that are exact in `f64`.
const POW10_F64: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// A plain decimal `[+-]digits[.digits][(e|E)[+-]digits]` as sign, mantissa and power of ten,
/// when it has at most 19 significant digits; `None` for anything else (which then goes to the
/// standard library's parser).
#[inline(always)]
fn decompose(tok: &[u8]) -> Option<(bool, u64, i64)> {
    let n = tok.len();
    let mut i = 0;
    let neg = match tok.first()? {
        b'-' => {
            i = 1;
            true
        }
        b'+' => {
            i = 1;
            false
        }
        _ => false,
    };
    let mut mant: u64 = 0;
    let mut n_digits = 0u32;
    let mut exp: i64 = 0;
    let mut seen = false;
    let mut fraction = false;
    loop {
        while i < n {
            let d = tok[i].wrapping_sub(b'0');
            if d > 9 {
                break;
            }
            seen = true;
            if mant != 0 || d != 0 {
                if n_digits >= 19 {
                    return None;
                }
                mant = mant * 10 + d as u64;
                n_digits += 1;
            }
            if fraction {
                exp -= 1;
            }
            i += 1;
        }
        if !fraction && i < n && tok[i] == b'.' {
            fraction = true;
            i += 1;
            continue;
        }
        break;
    }
    if !seen {
        return None;
    }
    if i < n && (tok[i] == b'e' || tok[i] == b'E') {
        i += 1;
        let eneg = match tok.get(i) {
            Some(b'-') => {
                i += 1;
                true
            }
            Some(b'+') => {
                i += 1;
                false
            }
            _ => false,
        };
        let start = i;
        let mut e: i64 = 0;
        while i < n && tok[i].is_ascii_digit() {
            e = (e * 10 + (tok[i] - b'0') as i64).min(1_000_000);
            i += 1;
        }
        if i == start {
            return None;
        }
        exp += if eneg { -e } else { e };
    }
    if i != n {
        return None;
    }
    Some((neg, mant, exp))
}

/// Parse a decimal number, correctly rounded; `nan` and `inf` are accepted.
///
/// Short decimals take Clinger's fast path (an exact mantissa times an exact power of ten is
/// one correctly rounded operation); everything else goes to `str::parse`.
#[inline(always)]
pub(crate) fn parse_f64(tok: &[u8]) -> Option<f64> {
    if let Some((neg, mant, exp)) = decompose(tok) {
        if mant == 0 {
            return Some(if neg { -0.0 } else { 0.0 });
        }
        if mant <= 1 << 53 && (-22..=22).contains(&exp) {
            let m = mant as f64;
            let v = if exp < 0 {
                m / POW10_F64[(-exp) as usize]
            } else {
                m * POW10_F64[exp as usize]
            };
            return Some(if neg { -v } else { v });
        }
    }
    std::str::from_utf8(tok).ok()?.parse().ok()
}

/// [`parse_f64`] for single precision, correctly rounded (as if rounded once).
///
/// The `f64` fast path gives the correctly rounded double `d`; rounding `d` to `f32` can only
/// differ from rounding the decimal directly when `d` falls exactly halfway between two `f32`
/// (every such midpoint is a double, and rounding is monotonic), so that case, like every case
/// off the fast path, goes to `str::parse::<f32>`.
#[inline]
pub(crate) fn parse_f32(tok: &[u8]) -> Option<f32> {
    if let Some((neg, mant, exp)) = decompose(tok) {
        if mant == 0 {
            return Some(if neg { -0.0 } else { 0.0 });
        }
        if mant <= 1 << 53 && (-22..=22).contains(&exp) {
            let m = mant as f64;
            let d = if exp < 0 {
                m / POW10_F64[(-exp) as usize]
            } else {
                m * POW10_F64[exp as usize]
            };
            let f = d as f32;
            if f as f64 == d {
                return Some(if neg { -f } else { f });
            }
            if f.is_finite() && f > 0.0 {
                let bits = f.to_bits();
                let other = f32::from_bits(if (f as f64) < d { bits + 1 } else { bits - 1 });
                if (f as f64 + other as f64) * 0.5 != d {
                    return Some(if neg { -f } else { f });
                }
            }
        }
    }
    std::str::from_utf8(tok).ok()?.parse().ok()
}

/// Parse an unsigned decimal integer (optional `+`); `None` on overflow or any other byte.
#[inline(always)]
pub(crate) fn parse_u64(tok: &[u8]) -> Option<u64> {
    let digits = match tok.first()? {
        b'+' => &tok[1..],
        _ => tok,
    };
    if digits.is_empty() {
        return None;
    }
    if digits.len() <= 19 {
        // Cannot overflow: 19 digits stay below 10^19 < 2^64.
        let mut v: u64 = 0;
        for &b in digits {
            let d = b.wrapping_sub(b'0');
            if d > 9 {
                return None;
            }
            v = v * 10 + d as u64;
        }
        return Some(v);
    }
    let mut v: u64 = 0;
    for &b in digits {
        let d = b.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        v = v.checked_mul(10)?.checked_add(d as u64)?;
    }
    Some(v)
}

/// Parse a signed decimal integer; `None` on overflow or any other byte.
#[inline(always)]
pub(crate) fn parse_i64(tok: &[u8]) -> Option<i64> {
    match tok.first()? {
        b'-' => {
            if tok.get(1) == Some(&b'+') {
                return None;
            }
            0i64.checked_sub_unsigned(parse_u64(&tok[1..])?)
        }
        _ => i64::try_from(parse_u64(tok)?).ok(),
    }
}

/// Append the shortest decimal that parses back to exactly `x`.
///
/// Plain notation between 1e-5 and 1e16, exponent notation (`1.5e300`) outside, so extreme
/// magnitudes stay short; `NaN`, `inf` and `-inf` for the non-finite values.
#[inline]
pub(crate) fn push_f64(buf: &mut Vec<u8>, x: f64) {
    let a = x.abs();
    // Writing into a Vec cannot fail.
    let _ = if a == 0.0 || !a.is_finite() || (1e-5..1e16).contains(&a) {
        write!(buf, "{x}")
    } else {
        write!(buf, "{x:e}")
    };
}

/// [`push_f64`] for single precision.
#[inline]
pub(crate) fn push_f32(buf: &mut Vec<u8>, x: f32) {
    let a = x.abs();
    let _ = if a == 0.0 || !a.is_finite() || (1e-5..1e16).contains(&a) {
        write!(buf, "{x}")
    } else {
        write!(buf, "{x:e}")
    };
}

/// Append a decimal integer.
#[inline]
/// Append `x y z` (shortest round-trip forms, space-separated, no newline).
pub(crate) fn push_f64_triple(buf: &mut Vec<u8>, p: [f64; 3]) {
    push_f64(buf, p[0]);
    buf.push(b' ');
    push_f64(buf, p[1]);
    buf.push(b' ');
    push_f64(buf, p[2]);
}

/// Append `a b c` (space-separated vertex indices, no newline).
pub(crate) fn push_index_triple(buf: &mut Vec<u8>, f: [u32; 3]) {
    push_int(buf, f[0] as i64);
    buf.push(b' ');
    push_int(buf, f[1] as i64);
    buf.push(b' ');
    push_int(buf, f[2] as i64);
}

pub(crate) fn push_int(buf: &mut Vec<u8>, v: i64) {
    let mut tmp = [0u8; 20];
    let mut i = tmp.len();
    let mut u = v.unsigned_abs();
    loop {
        i -= 1;
        tmp[i] = b'0' + (u % 10) as u8;
        u /= 10;
        if u == 0 {
            break;
        }
    }
    if v < 0 {
        buf.push(b'-');
    }
    buf.extend_from_slice(&tmp[i..]);
}

/// A byte buffer in front of a writer, flushed in large chunks.
pub(crate) struct Chunked<'w> {
    pub(crate) buf: Vec<u8>,
    w: &'w mut dyn Write,
}

impl<'w> Chunked<'w> {
    const CHUNK: usize = 1 << 16;

    pub(crate) fn new(w: &'w mut dyn Write) -> Self {
        Chunked {
            buf: Vec::with_capacity(Self::CHUNK + 4096),
            w,
        }
    }

    /// Hand the buffer to the writer when it is full.
    #[inline]
    pub(crate) fn maybe_flush(&mut self) -> std::io::Result<()> {
        if self.buf.len() >= Self::CHUNK {
            self.w.write_all(&self.buf)?;
            self.buf.clear();
        }
        Ok(())
    }

    /// Hand everything to the writer.
    pub(crate) fn finish(mut self) -> std::io::Result<()> {
        self.w.write_all(&self.buf)?;
        self.buf.clear();
        self.w.flush()
    }
}

/// Parse `cellmesh-marker <id> <name>` (the text of a comment, after `#` or `comment`).
pub(crate) fn parse_marker_comment(text: &[u8]) -> Option<(i32, String)> {
    let text = trim(text);
    let rest = text.strip_prefix(b"cellmesh-marker")?;
    if !rest.first().is_some_and(|&b| is_blank(b)) {
        return None;
    }
    let mut tokens = Tokens::new(rest);
    let id = i32::try_from(parse_i64(tokens.next()?)?).ok()?;
    let name = tokens.rest();
    if name.is_empty() {
        return None;
    }
    Some((id, String::from_utf8_lossy(name).into_owned()))
}

/// Parse `cellmesh-marker-color <id> <r> <g> <b> <a>` (RGBA in 0..=1; the text of a comment).
pub(crate) fn parse_marker_color_comment(text: &[u8]) -> Option<(i32, [f32; 4])> {
    let rest = trim(text).strip_prefix(b"cellmesh-marker-color")?;
    if !rest.first().is_some_and(|&b| is_blank(b)) {
        return None;
    }
    let mut tokens = Tokens::new(rest);
    let id = i32::try_from(parse_i64(tokens.next()?)?).ok()?;
    let mut c = [0f32; 4];
    for x in c.iter_mut() {
        *x = parse_f32(tokens.next()?)?;
    }
    (tokens.next().is_none() && c.iter().all(|x| (0.0..=1.0).contains(x))).then_some((id, c))
}

/// The `cellmesh-marker-color` comment text of a colour (without `#` / `comment`).
pub(crate) fn marker_color_comment(id: i32, c: [f32; 4]) -> String {
    format!(
        "cellmesh-marker-color {id} {} {} {} {}",
        c[0], c[1], c[2], c[3]
    )
}

/// Give the table's entries the colours read from `cellmesh-marker-color` comments (a colour
/// for an id without a table entry is ignored).
pub(crate) fn apply_marker_colors(
    table: &mut crate::mesh::MarkerTable,
    colors: &[(i32, [f32; 4])],
) {
    for &(id, c) in colors {
        if let Some(name) = table.name_of(id).map(str::to_owned) {
            table.insert(id, name, Some(c));
        }
    }
}

/// A name as written on one line: line breaks become spaces and surrounding blanks go, so that
/// the comment holding it parses back to the same text.
pub(crate) fn one_line_name(name: &str) -> String {
    name.replace(['\n', '\r'], " ").trim().to_string()
}

/// Blank-separated words joined by single spaces, the form group names take on reading.
pub(crate) fn normalize_words(s: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(s.len());
    for (i, word) in Tokens::new(s).enumerate() {
        if i > 0 {
            out.push(b' ');
        }
        out.extend_from_slice(word);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_parse_like_std() {
        for s in [
            "0",
            "-0",
            "1",
            "-1.5",
            "3.14159",
            "1e10",
            "1E-10",
            "+2.5e+3",
            ".5",
            "5.",
            "-.5e1",
            "123456789012345678",
            "1234567890123456789012",
            "0.000000000000000000000000001",
            "1.7976931348623157e308",
            "4.9e-324",
            "2.2250738585072014e-308",
            "9007199254740993",
            "0.1",
            "0.30000000000000004",
            "1e22",
            "1e23",
            "00012.5000",
            "16777217",
            "-0.04818675124",
            "3.4028235e38",
            "3.4028236e38",
            "1e-45",
            "7e-46",
            "1.17549435e-38",
            "0.000000059604645",
        ] {
            let want: f64 = s.parse().unwrap();
            let got = parse_f64(s.as_bytes()).unwrap();
            assert_eq!(got.to_bits(), want.to_bits(), "{s}");
            let want32: f32 = s.parse().unwrap();
            let got32 = parse_f32(s.as_bytes()).unwrap();
            assert_eq!(got32.to_bits(), want32.to_bits(), "{s}");
        }
        assert!(parse_f64(b"nan").unwrap().is_nan());
        assert_eq!(parse_f64(b"-inf"), Some(f64::NEG_INFINITY));
        for bad in ["", "-", ".", "e5", "1e", "1.2.3", "1,5", "0x10", "1e+"] {
            assert_eq!(parse_f64(bad.as_bytes()), None, "{bad}");
        }
    }

    #[test]
    fn floats_print_shortest_and_round_trip() {
        for x in [
            0.0,
            -0.0,
            1.0,
            0.1,
            1e300,
            -1e-300,
            5e-324,
            1.5e16,
            123.456,
            1e-5,
            f64::MAX,
        ] {
            let mut b = Vec::new();
            push_f64(&mut b, x);
            assert!(b.len() < 26, "{}", String::from_utf8_lossy(&b));
            assert_eq!(parse_f64(&b).unwrap().to_bits(), x.to_bits());
        }
    }

    #[test]
    fn integers() {
        assert_eq!(parse_i64(b"-12"), Some(-12));
        assert_eq!(parse_i64(b"-9223372036854775808"), Some(i64::MIN));
        assert_eq!(parse_i64(b"9223372036854775808"), None);
        assert_eq!(parse_i64(b"--1"), None);
        assert_eq!(parse_i64(b"-+1"), None);
        assert_eq!(parse_u64(b"18446744073709551616"), None);
        let mut b = Vec::new();
        push_int(&mut b, i64::MIN);
        assert_eq!(b, b"-9223372036854775808");
    }

    #[test]
    fn lines_and_tokens() {
        let v: Vec<_> = Lines::new(b"a b\r\n\nccccccccccccccccc d\n").collect();
        assert_eq!(v.len(), 3);
        assert_eq!(v[2], (3, &b"ccccccccccccccccc d"[..]));
        let t: Vec<_> = Tokens::new(b"  a\tbb \r").collect();
        assert_eq!(t, vec![&b"a"[..], &b"bb"[..]]);
        let mut s = Scanner::new(b"solid x y \n facet\n", 1);
        assert_eq!(s.next_token(), Some(&b"solid"[..]));
        assert_eq!(s.rest_of_line(), b"x y");
        assert_eq!(s.next_token(), Some(&b"facet"[..]));
        assert_eq!(s.line(), 2);
        assert_eq!(
            parse_marker_comment(b" cellmesh-marker -3 PSD top\r"),
            Some((-3, "PSD top".to_string()))
        );
        assert_eq!(
            parse_marker_comment(b" cellmesh-marker-color 3 1 0 0 1"),
            None
        );
        let c = [0.8392157f32, 0.15294118, 0.15686275, 1.0];
        assert_eq!(
            parse_marker_color_comment(marker_color_comment(-3, c).as_bytes()),
            Some((-3, c))
        );
        assert_eq!(
            parse_marker_color_comment(b"cellmesh-marker-color 3 1 0 2 1"),
            None
        );
    }
}
