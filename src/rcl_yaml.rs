//! A ROS 2 parameter YAML text read as rcl reads it (`rcl_yaml_param_parser`,
//! which both parameter files and `-p name:=value` go through): a tree whose
//! scalars keep whether they were quoted, and the typing of a scalar by rcl's
//! rules, which are not YAML 1.2's.
//!
//! rcl types a scalar that is not single- or double-quoted by trying, in
//! turn (`get_value` in rcl_yaml_param_parser/src/parse.c):
//! - a bool: `true`, `yes`, `on`, `y` and `false`, `no`, `off`, `n`, each in
//!   lower case, capitalised or upper case (`Y` and `N` as such);
//! - an integer: C's `strtol` in base 0 over the whole text, so `0x1F` is
//!   hexadecimal and `010` octal (8); one that overflows int64 is not an
//!   integer;
//! - a double: `.nan`, `.inf`, `-.inf` and their capitalised and upper-case
//!   forms, else C's `strtod` over the whole text (`1e3`, `inf`, `nan`,
//!   `0x1p-3`); one that overflows or underflows is not a double;
//! - else a string, `null` and `~` included.
//!
//! A quoted scalar is always a string, and a plain scalar with no text has no
//! value (an error). YAML 1.2 instead reads `yes` and `on` as strings, `010` as
//! ten and `null` as no value, so a file written for a ROS 2 node would mean
//! something else here if it were typed as YAML 1.2.
//!
//! Like rcl, aliases (`*name`) are refused; so are tags (`!!str`, which rcl
//! would ignore) and more than one document.

use saphyr_parser::{Event, Parser, ScalarStyle};
use std::collections::HashMap;

/// How deep sequences and mappings may nest (as serde_yaml_ng's limit): a
/// deeper text is refused instead of exhausting memory or the stack.
pub const MAX_DEPTH: usize = 128;

/// A scalar as written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Scalar {
    /// The scalar's text, escapes resolved.
    pub text: String,
    /// Single- or double-quoted (then always a string).
    pub quoted: bool,
    /// The line it starts on, from 1.
    pub line: usize,
}

/// A node of the YAML tree.
#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    /// A scalar.
    Scalar(Scalar),
    /// A sequence, in order.
    Seq(Vec<Node>),
    /// A mapping's entries, in the order written (a repeated key is kept
    /// twice: read in order, the later one wins, as in rcl).
    Map(Vec<(Scalar, Node)>),
}

/// A scalar typed by rcl's rules.
#[derive(Debug, Clone, PartialEq)]
pub enum Typed {
    /// `bool`.
    Bool(bool),
    /// `integer` (int64).
    Integer(i64),
    /// `double`.
    Double(f64),
    /// `string`.
    String(String),
    /// A plain scalar with no text: rcl's "No value".
    Empty,
}

enum Open {
    Seq(Vec<Node>),
    /// The entries, the key waiting for its value, and the keys so far with
    /// their lines (a hash, so that a mapping of a million keys is not a
    /// million squared comparisons).
    Map(Vec<(Scalar, Node)>, Option<Scalar>, HashMap<String, usize>),
}

/// Parses one YAML document; `Ok(None)` for a text with none (empty, or only
/// comments). The error says what and where.
pub fn parse(text: &str) -> Result<Option<Node>, String> {
    // saphyr's scanner holds every token of a flow collection until it
    // closes: `[[[[...` would be held whole before the first event could
    // show the depth.
    if let Some(line) = flow_too_deep(text, MAX_DEPTH) {
        return Err(format!(
            "line {line}: nested deeper than {MAX_DEPTH} sequences and mappings"
        ));
    }
    let mut stack: Vec<Open> = Vec::new();
    let mut root: Option<Node> = None;
    let mut documents = 0usize;
    for event in Parser::new_from_str(text) {
        let (event, span) = event.map_err(|e| e.to_string())?;
        let line = span.start.line();
        let no_tag = |tag: Option<&saphyr_parser::Tag>| match tag {
            Some(t) => {
                // The core schema's tags as written (`!!str`), others in full.
                let written = match t.handle.as_str() {
                    "tag:yaml.org,2002:" => format!("!!{}", t.suffix),
                    handle => format!("{handle}{}", t.suffix),
                };
                Err(format!(
                    "line {line}: tag {written} is not read (rcl ignores tags); quote a value to \
                     make it a string"
                ))
            }
            None => Ok(()),
        };
        let node = match event {
            Event::Nothing | Event::StreamStart | Event::StreamEnd | Event::DocumentEnd => continue,
            Event::DocumentStart(_) => {
                documents += 1;
                if documents > 1 {
                    return Err(format!(
                        "line {line}: a second YAML document; a parameter text holds one"
                    ));
                }
                continue;
            }
            Event::Alias(_) => {
                return Err(format!(
                    "line {line}: an alias (*name) is not read, as rcl does not read one"
                ))
            }
            Event::Scalar(value, style, _anchor, tag) => {
                no_tag(tag.as_deref())?;
                Node::Scalar(Scalar {
                    text: value.into_owned(),
                    quoted: matches!(style, ScalarStyle::SingleQuoted | ScalarStyle::DoubleQuoted),
                    line,
                })
            }
            Event::SequenceStart(_anchor, tag) => {
                no_tag(tag.as_deref())?;
                open(&mut stack, Open::Seq(Vec::new()), line)?;
                continue;
            }
            Event::MappingStart(_anchor, tag) => {
                no_tag(tag.as_deref())?;
                open(
                    &mut stack,
                    Open::Map(Vec::new(), None, HashMap::new()),
                    line,
                )?;
                continue;
            }
            Event::SequenceEnd => match stack.pop() {
                Some(Open::Seq(items)) => Node::Seq(items),
                _ => return Err(format!("line {line}: a sequence ends that did not start")),
            },
            Event::MappingEnd => match stack.pop() {
                Some(Open::Map(entries, None, _)) => Node::Map(entries),
                _ => return Err(format!("line {line}: a mapping ends that did not start")),
            },
        };
        match stack.last_mut() {
            None => root = Some(node),
            Some(Open::Seq(items)) => items.push(node),
            Some(Open::Map(entries, key, seen)) => match key.take() {
                Some(k) => entries.push((k, node)),
                None => match node {
                    Node::Scalar(s) => {
                        // A repeated key is refused, as YAML requires (and as
                        // before this reader): rcl would take the later value
                        // silently, which in a flight's file is a mistake.
                        if let Some(first) = seen.insert(s.text.clone(), s.line) {
                            return Err(format!(
                                "line {}: key '{}' repeated (first at line {first})",
                                s.line, s.text
                            ));
                        }
                        *key = Some(s)
                    }
                    Node::Seq(_) | Node::Map(_) => {
                        return Err(format!(
                            "line {line}: a key must be a name, not a sequence or mapping"
                        ))
                    }
                },
            },
        }
    }
    // A document of nothing but `---` holds one empty plain scalar.
    Ok(root.filter(|n| !matches!(n, Node::Scalar(s) if !s.quoted && s.text.is_empty())))
}

/// The line where `[` and `{` first nest deeper than `max`, by a look at
/// the text alone: outside quotes and comments, an opener counts inside a
/// flow collection, and outside one where a value or key starts (after a
/// line's indentation, `:`, `-` or `?`). A guard for memory, not the rule
/// (the parser's own depth check still applies): it errs toward counting (a
/// literal block's lines that start with `[` count).
fn flow_too_deep(text: &str, max: usize) -> Option<usize> {
    // Blanks, the byte-order mark among them.
    let blank = |c: char| matches!(c, ' ' | '\t' | '\u{feff}');
    let mut depth = 0usize;
    let mut line = 1usize;
    // The last character, and the last one that is not a blank.
    let mut prev = '\n';
    let mut prev_mark = '\n';
    // Outside any flow collection: a plain scalar's text seen on this line
    // since it began or since a `:` (then a `-` is text, not an entry), and
    // whether the last `-` was an entry.
    let mut plain_on_line = false;
    let mut dash_entry = false;
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        let after_mark = match prev_mark {
            '\n' | ':' | '?' | ',' | '[' | '{' => true,
            '-' => dash_entry,
            _ => false,
        };
        let token_start = after_mark && (depth > 0 || prev == '\n' || blank(prev));
        match c {
            '\n' => {
                line += 1;
                plain_on_line = false;
            }
            '#' if prev == '\n' || blank(prev) => {
                while chars.next_if(|&n| n != '\n').is_some() {}
                continue;
            }
            // An anchor or a tag before a value: the value may still open.
            '&' | '!' if token_start => {
                while chars.next_if(|&n| n != '\n' && !blank(n)).is_some() {}
                continue;
            }
            '\'' if token_start => {
                // To the closing quote; '' is a quote inside.
                while let Some(q) = chars.next() {
                    if q == '\n' {
                        line += 1;
                    } else if q == '\'' && chars.next_if_eq(&'\'').is_none() {
                        break;
                    }
                }
            }
            '"' if token_start => {
                while let Some(q) = chars.next() {
                    match q {
                        '\n' => line += 1,
                        // An escape: the next character is taken as it is.
                        '\\' if chars.next() == Some('\n') => line += 1,
                        '"' => break,
                        _ => {}
                    }
                }
            }
            '[' | '{' if depth > 0 || token_start => {
                depth += 1;
                if depth > max {
                    return Some(line);
                }
            }
            ']' | '}' if depth > 0 => depth -= 1,
            '-' if depth == 0 => dash_entry = !plain_on_line,
            ':' if depth == 0 => plain_on_line = false,
            _ if depth == 0 && !blank(c) && !matches!(c, '?' | '|' | '>') => {
                plain_on_line = true;
            }
            _ => {}
        }
        prev = c;
        if !blank(c) {
            prev_mark = c;
        }
    }
    None
}

fn open(stack: &mut Vec<Open>, collection: Open, line: usize) -> Result<(), String> {
    if stack.len() >= MAX_DEPTH {
        return Err(format!(
            "line {line}: nested deeper than {MAX_DEPTH} sequences and mappings"
        ));
    }
    stack.push(collection);
    Ok(())
}

/// Types a scalar as rcl's `get_value` does (see the module's notes).
pub fn type_scalar(s: &Scalar) -> Typed {
    if s.quoted {
        return Typed::String(s.text.clone());
    }
    let t = s.text.as_str();
    if t.is_empty() {
        return Typed::Empty;
    }
    match t {
        "Y" | "y" | "yes" | "Yes" | "YES" | "true" | "True" | "TRUE" | "on" | "On" | "ON" => {
            return Typed::Bool(true)
        }
        "N" | "n" | "no" | "No" | "NO" | "false" | "False" | "FALSE" | "off" | "Off" | "OFF" => {
            return Typed::Bool(false)
        }
        _ => {}
    }
    if let Some(i) = strtol_whole(t) {
        return Typed::Integer(i);
    }
    if let Some(d) = rcl_double(t) {
        return Typed::Double(d);
    }
    Typed::String(s.text.clone())
}

/// C's `isspace` in the C locale.
fn is_c_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | 0x0b | 0x0c | b'\r')
}

/// Leading C white space and one sign skipped: (negative, the rest).
fn sign_and_rest(t: &str) -> (bool, &str) {
    let t = t.trim_start_matches(|c: char| c.is_ascii() && is_c_space(c as u8));
    match t.as_bytes().first() {
        Some(b'-') => (true, &t[1..]),
        Some(b'+') => (false, &t[1..]),
        _ => (false, t),
    }
}

/// `strtol(t, &end, 0)` when it reads all of `t` without overflow (as rcl
/// requires: errno 0, something read, nothing left).
pub fn strtol_whole(t: &str) -> Option<i64> {
    let (negative, rest) = sign_and_rest(t);
    let b = rest.as_bytes();
    // "0x" counts as the prefix only when a hex digit follows (else strtol
    // reads the "0" and stops at the "x").
    let (radix, digits) = match b {
        [b'0', b'x' | b'X', d, ..] if d.is_ascii_hexdigit() => (16u32, &rest[2..]),
        [b'0', ..] => (8, rest),
        _ => (10, rest),
    };
    if digits.is_empty() {
        return None;
    }
    let mut magnitude: i128 = 0;
    for c in digits.chars() {
        let d = c.to_digit(radix)?;
        magnitude = magnitude * i128::from(radix) + i128::from(d);
        if magnitude > i128::from(i64::MAX) + 1 {
            // ERANGE.
            return None;
        }
    }
    i64::try_from(if negative { -magnitude } else { magnitude }).ok()
}

/// rcl's double: its YAML special forms, else [`strtod_whole`].
pub fn rcl_double(t: &str) -> Option<f64> {
    match t {
        ".nan" | ".NaN" | ".NAN" => Some(f64::NAN),
        ".inf" | ".Inf" | ".INF" | "+.inf" | "+.Inf" | "+.INF" => Some(f64::INFINITY),
        "-.inf" | "-.Inf" | "-.INF" => Some(f64::NEG_INFINITY),
        _ => strtod_whole(t),
    }
}

/// `strtod(t, &end)` (glibc, C locale) when it reads all of `t` and sets no
/// ERANGE: decimal and hexadecimal forms, `inf`, `infinity`, `nan` and
/// `nan(chars)`, any case. A finite text whose value overflows, or underflows
/// to zero or below the normal range, is ERANGE (glibc sets it for an inexact
/// subnormal; a subnormal is taken as inexact here, which only an exact
/// hexadecimal subnormal contradicts).
pub fn strtod_whole(t: &str) -> Option<f64> {
    let (negative, rest) = sign_and_rest(t);
    let signed = |v: f64| if negative { -v } else { v };
    let lower = rest.to_ascii_lowercase();
    if lower == "inf" || lower == "infinity" {
        return Some(signed(f64::INFINITY));
    }
    if lower == "nan" {
        return Some(signed(f64::NAN));
    }
    if let Some(inner) = lower.strip_prefix("nan(").and_then(|r| r.strip_suffix(')')) {
        if inner
            .bytes()
            .all(|c| c.is_ascii_alphanumeric() || c == b'_')
        {
            return Some(signed(f64::NAN));
        }
        return None;
    }
    let b = lower.as_bytes();
    if let [b'0', b'x', ..] = b {
        // "0x" with no hex digit after it reads as "0" and stops: not whole.
        return hex_float(&lower[2..]).map(signed);
    }
    // Decimal: digits, an optional point, digits (one at least in all), then
    // an optional exponent with one digit at least.
    let mantissa_end = lower
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(lower.len());
    let mantissa = &lower[..mantissa_end];
    if mantissa.matches('.').count() > 1 || !mantissa.bytes().any(|c| c.is_ascii_digit()) {
        return None;
    }
    let exponent = &lower[mantissa_end..];
    let written = match exponent.strip_prefix('e') {
        None if exponent.is_empty() => 0,
        None => return None,
        Some(e) => exponent_value(e)?,
    };
    // The digits without leading zeros as 0.DDD x 10^e, with e worked out
    // here (Rust's parser saturates a long written exponent, which a long
    // run of zeros could otherwise have brought back into range).
    let (whole, fraction) = mantissa.split_once('.').unwrap_or((mantissa, ""));
    let digits: String = whole.chars().chain(fraction.chars()).collect();
    let Some(first) = digits.find(|c: char| c != '0') else {
        // Zero, whatever the exponent: no underflow.
        return Some(signed(0.0));
    };
    let point = i64::try_from(whole.len()).ok()? - i64::try_from(first).ok()?;
    let e = point + written;
    // Past these the value overflows or underflows to zero: ERANGE.
    if !(-330..=310).contains(&e) {
        return None;
    }
    let v: f64 = format!("0.{}e{e}", &digits[first..]).parse().ok()?;
    // Overflow, or an underflow to zero or below the normal range (inexact,
    // as a decimal subnormal all but always is).
    if v.is_infinite() || v == 0.0 || v.abs() < f64::MIN_POSITIVE {
        return None;
    }
    Some(signed(v))
}

/// An exponent's text after its `e` or `p`: an optional sign and one digit
/// at least, saturated at 2^40 either way, where no mantissa of a text this
/// reader takes (16 MiB) can bring the value back into range.
fn exponent_value(e: &str) -> Option<i64> {
    let digits = e.strip_prefix(['+', '-']).unwrap_or(e);
    if digits.is_empty() || !digits.bytes().all(|c| c.is_ascii_digit()) {
        return None;
    }
    let magnitude: i64 = digits.parse().unwrap_or(i64::MAX).min(1 << 40);
    Some(if e.starts_with('-') {
        -magnitude
    } else {
        magnitude
    })
}

/// A hexadecimal float's digits after "0x" (`1.8p3`), when well formed and in
/// the normal range: correctly rounded (to nearest, ties to even).
fn hex_float(t: &str) -> Option<f64> {
    let (mantissa, exponent) = match t.find('p') {
        Some(i) => (&t[..i], Some(&t[i + 1..])),
        None => (t, None),
    };
    let binary_exponent = match exponent {
        None => 0,
        Some(e) => exponent_value(e)?,
    };
    if mantissa.matches('.').count() > 1 || !mantissa.bytes().any(|c| c.is_ascii_hexdigit()) {
        return None;
    }
    // Up to 31 significant hex digits exactly (124 bits), then a sticky bit
    // for any nonzero digit dropped: enough for a correct rounding to 53 bits.
    let mut bits: u128 = 0;
    let mut kept = 0u32;
    let mut scale: i64 = 0;
    let mut sticky = false;
    let mut after_point = false;
    for c in mantissa.chars() {
        if c == '.' {
            after_point = true;
            continue;
        }
        let d = c.to_digit(16)?;
        if bits == 0 && d == 0 {
            if after_point {
                scale -= 4;
            }
            continue;
        }
        if kept < 31 {
            bits = (bits << 4) | u128::from(d);
            kept += 1;
            if after_point {
                scale -= 4;
            }
        } else {
            sticky |= d != 0;
            if !after_point {
                scale += 4;
            }
        }
    }
    if bits == 0 {
        return Some(0.0);
    }
    if sticky {
        bits = (bits << 1) | 1;
        scale -= 1;
    }
    let width = i64::from(128 - bits.leading_zeros());
    // The value is in [2^top, 2^(top+1)).
    let top = width - 1 + scale + binary_exponent;
    if top > 1023 {
        return None;
    }
    // `as f64` rounds a u128 to nearest, ties to even: `unit` is the value's
    // 53-bit mantissa in [1, 2]; the scalings by powers of two are exact while
    // in the normal range.
    let unit = bits as f64 * pow2(-(width - 1))?;
    if top >= -1022 {
        let v = unit * pow2(top)?;
        return v.is_finite().then_some(v);
    }
    // Below the normal range. Rounded to 53 bits, a value just under DBL_MIN
    // becomes DBL_MIN, which glibc (tininess after rounding) returns without
    // ERANGE.
    if top == -1023 && unit == 2.0 {
        return Some(f64::MIN_POSITIVE);
    }
    // An exact subnormal is no ERANGE either: every bit at or above 2^-1074,
    // none dropped. Its mantissa then has at most 52 bits.
    let zeros = bits.trailing_zeros();
    let lowest = scale + binary_exponent + i64::from(zeros);
    if sticky || lowest < -1074 {
        return None;
    }
    let m = u64::try_from(bits >> zeros).ok()?;
    // m * 2^lowest in two exact steps: to a normal value, then down by 2^-1022.
    Some(m as f64 * pow2(lowest + 1022)? * pow2(-1022)?)
}

/// 2^k for k in the normal range.
fn pow2(k: i64) -> Option<f64> {
    let biased = u64::try_from(k + 1023)
        .ok()
        .filter(|b| (1..=2046).contains(b))?;
    Some(f64::from_bits(biased << 52))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plain(text: &str) -> Typed {
        type_scalar(&Scalar {
            text: text.into(),
            quoted: false,
            line: 1,
        })
    }

    fn scalar_of(text: &str) -> Scalar {
        match parse(text) {
            Ok(Some(Node::Scalar(s))) => s,
            other => panic!("{text}: {other:?}"),
        }
    }

    #[test]
    fn plain_scalars_are_typed_as_rcl_types_them() {
        use Typed::*;
        for t in [
            "Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON",
        ] {
            assert_eq!(plain(t), Bool(true), "{t}");
        }
        for t in [
            "N", "n", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF",
        ] {
            assert_eq!(plain(t), Bool(false), "{t}");
        }
        // Not in rcl's lists: strings.
        for t in [
            "yES", "tRUE", "oN", "nO", "Yes!", "y ", "null", "~", "Null", "-",
        ] {
            assert_eq!(plain(t), String(t.into()), "{t}");
        }
        let cases: &[(&str, Typed)] = &[
            ("0", Integer(0)),
            ("-0", Integer(0)),
            ("+7", Integer(7)),
            ("010", Integer(8)),
            ("0777", Integer(511)),
            ("0x1F", Integer(31)),
            ("0X1f", Integer(31)),
            ("-0x10", Integer(-16)),
            ("9223372036854775807", Integer(i64::MAX)),
            ("-9223372036854775808", Integer(i64::MIN)),
            ("-0x8000000000000000", Integer(i64::MIN)),
            // strtol overflows (ERANGE): strtod reads it.
            ("9223372036854775808", Double(9_223_372_036_854_775_808.0)),
            ("0x8000000000000000", Double(9_223_372_036_854_775_808.0)),
            // Not octal: strtol stops at the 8, strtod reads it.
            ("08", Double(8.0)),
            ("1.5", Double(1.5)),
            ("1.", Double(1.0)),
            (".5", Double(0.5)),
            ("-2.5e-3", Double(-0.0025)),
            ("1E3", Double(1000.0)),
            ("1e+3", Double(1000.0)),
            ("inf", Double(f64::INFINITY)),
            ("-Infinity", Double(f64::NEG_INFINITY)),
            (".inf", Double(f64::INFINITY)),
            ("+.INF", Double(f64::INFINITY)),
            ("-.Inf", Double(f64::NEG_INFINITY)),
            ("0x1p-3", Double(0.125)),
            ("0x1.8P1", Double(3.0)),
            ("-0x.8", Double(-0.5)),
            // YAML 1.2's forms that strtol and strtod do not read whole.
            ("0o17", String("0o17".into())),
            ("1_000", String("1_000".into())),
            ("1e", String("1e".into())),
            ("1e+", String("1e+".into())),
            ("0x", String("0x".into())),
            ("0x1g", String("0x1g".into())),
            ("1.2.3", String("1.2.3".into())),
            (".", String(".".into())),
            ("+", String("+".into())),
            ("- 5", String("- 5".into())),
            ("infin", String("infin".into())),
            (".Nan", String(".Nan".into())),
            // ERANGE: overflow and underflow are strings to rcl.
            ("1e999", String("1e999".into())),
            ("-1e999", String("-1e999".into())),
            ("1e-400", String("1e-400".into())),
            ("1e-310", String("1e-310".into())),
            ("0x1p1024", String("0x1p1024".into())),
            // Zero is no underflow.
            ("0e-999", Double(0.0)),
            ("0x0p-99999", Double(0.0)),
            ("", Empty),
        ];
        for (text, want) in cases {
            assert_eq!(&plain(text), want, "{text:?}");
        }
        for t in ["nan", "NaN", "-nan", "nan(0x7ff_a)", ".nan", ".NaN", ".NAN"] {
            assert!(matches!(plain(t), Double(d) if d.is_nan()), "{t}");
        }
        assert_eq!(plain("nan(.)"), String("nan(.)".into()));
    }

    #[test]
    fn quoted_scalars_are_strings_and_block_scalars_are_typed() {
        for text in ["'yes'", "\"yes\"", "'5'", "\"0x10\"", "''"] {
            let s = scalar_of(text);
            assert!(s.quoted, "{text}");
            assert!(matches!(type_scalar(&s), Typed::String(_)), "{text}");
        }
        // rcl exempts only the quoted styles: a stripped literal block is typed.
        assert_eq!(type_scalar(&scalar_of("|-\n  yes\n")), Typed::Bool(true));
        // A kept newline makes it no bool, integer or double.
        assert_eq!(
            type_scalar(&scalar_of("|\n  5\n")),
            Typed::String("5\n".into())
        );
        assert_eq!(type_scalar(&scalar_of("yes")), Typed::Bool(true));
    }

    #[test]
    fn what_rcl_refuses_is_refused_with_the_line() {
        let alias = parse("a: &x 1\nb: *x\n").unwrap_err();
        assert!(
            alias.contains("line 2") && alias.contains("alias"),
            "{alias}"
        );
        let tag = parse("a: !!str 5\n").unwrap_err();
        assert!(tag.contains("tag !!str"), "{tag}");
        let two = parse("a: 1\n---\nb: 2\n").unwrap_err();
        assert!(two.contains("second YAML document"), "{two}");
        let key = parse("? [1, 2]\n: 3\n").unwrap_err();
        assert!(key.contains("key must be a name"), "{key}");
        assert!(parse("a: [1, 2").is_err());
        assert_eq!(parse("").unwrap(), None);
        assert_eq!(parse("# only a comment\n").unwrap(), None);
    }

    #[test]
    fn depth_is_bounded_not_the_stack() {
        let deep = format!("{}{}", "[".repeat(MAX_DEPTH + 1), "]".repeat(MAX_DEPTH + 1));
        let e = parse(&deep).unwrap_err();
        assert!(e.contains("nested deeper than 128"), "{e}");
        let fits = format!("{}{}", "[".repeat(MAX_DEPTH), "]".repeat(MAX_DEPTH));
        assert!(parse(&fits).is_ok());
        // Caught by the look ahead of the parser, closed or not: the scanner
        // would hold every token first.
        for huge in [
            "[".repeat(1_000_000),
            format!("a:\n  - {}", "{x: [".repeat(100_000)),
        ] {
            assert_eq!(
                flow_too_deep(&huge, MAX_DEPTH),
                Some(if huge.starts_with('a') { 2 } else { 1 })
            );
        }
        // Brackets in quotes, comments and plain text do not count.
        let text = format!(
            "a: '{0}'\nb: \"{0}\\\"\"\nc: x{0}\n# {0}\nd: [1, [2]]\n",
            "[".repeat(200)
        );
        assert_eq!(flow_too_deep(&text, MAX_DEPTH), None);
        assert!(parse(&text).is_ok(), "{:?}", parse(&text));
        // After an anchor, a tag or a byte-order mark, a value still opens.
        let deep = "[".repeat(MAX_DEPTH + 1);
        for text in [
            format!("x: &a {deep}"),
            format!("x: !t {deep}"),
            format!("\u{feff}{deep}"),
            format!("- - {deep}"),
        ] {
            assert_eq!(flow_too_deep(&text, MAX_DEPTH), Some(1), "{text:.12}");
        }
        // A dash inside plain text starts no entry, so a quote after it is
        // text too: the brackets after it count.
        let text = format!("msg: a - 'x\ny: {deep}\n");
        assert_eq!(flow_too_deep(&text, MAX_DEPTH), Some(2));
    }

    #[test]
    fn mappings_keep_order_and_refuse_a_repeated_key() {
        let Some(Node::Map(m)) = parse("b: 1\na: 2\nc: 3\n").unwrap() else {
            panic!("a mapping");
        };
        let keys: Vec<&str> = m.iter().map(|(k, _)| k.text.as_str()).collect();
        assert_eq!(keys, ["b", "a", "c"]);
        assert_eq!(m[2].0.line, 3);
        assert_eq!(
            parse("b: 1\na: 2\nb: 3\n").unwrap_err(),
            "line 3: key 'b' repeated (first at line 1)"
        );
        assert_eq!(parse("---\n").unwrap(), None);
        // Repeats are found by hash: a mapping of many keys is read in
        // linear time (compared pairwise, these would be 5e9 comparisons).
        let many: String = (0..100_000).map(|i| format!("k{i}: {i}\n")).collect();
        let Some(Node::Map(m)) = parse(&many).unwrap() else {
            panic!("a mapping");
        };
        assert_eq!(m.len(), 100_000);
    }

    #[test]
    fn the_edges_of_strtol_and_strtod() {
        use Typed::*;
        // Leading C white space is skipped (a block scalar can hold it).
        assert_eq!(plain(" 5"), Integer(5));
        assert_eq!(plain("\t-0x10"), Integer(-16));
        assert_eq!(plain(" 1.5"), Double(1.5));
        assert_eq!(plain("5 "), String("5 ".into()));
        // A written exponent past any range, brought back by the digits.
        let hex_small = format!("0x0.{}1p100004", "0".repeat(25_000));
        assert_eq!(plain(&hex_small), Double(1.0));
        let hex_large = format!("0x1{}p-100004", "0".repeat(25_001));
        assert_eq!(plain(&hex_large), Double(1.0));
        let dec_small = format!("0.{}1e1000000", "0".repeat(999_999));
        assert_eq!(plain(&dec_small), Double(1.0));
        let dec_large = format!("1{}e-1000000", "0".repeat(1_000_000));
        assert_eq!(plain(&dec_large), Double(1.0));
        // Just under DBL_MIN, rounded to 53 bits: DBL_MIN, no ERANGE.
        assert_eq!(plain("0x1.fffffffffffff8p-1023"), Double(f64::MIN_POSITIVE));
        assert_eq!(
            plain("0x1.fffffffffffff7p-1023"),
            String("0x1.fffffffffffff7p-1023".into())
        );
        // An exact subnormal is no ERANGE; an inexact one is.
        assert_eq!(plain("0x1p-1074"), Double(f64::from_bits(1)));
        assert_eq!(plain("0x1.8p-1073"), Double(f64::from_bits(3)));
        assert_eq!(plain("0x1.8p-1074"), String("0x1.8p-1074".into()));
        assert_eq!(plain("0x1p-1075"), String("0x1p-1075".into()));
        // The largest double and one past it.
        assert_eq!(plain("0x1.fffffffffffffp1023"), Double(f64::MAX));
        assert_eq!(plain("1.7976931348623157e308"), Double(f64::MAX));
        assert_eq!(
            plain("1.7976931348623159e308"),
            String("1.7976931348623159e308".into())
        );
    }

    /// `bits` as a C99 hexadecimal float, `0x1.<52 bits>p<exponent>`.
    fn hex_text(v: f64) -> std::string::String {
        let bits = v.to_bits();
        let exponent = ((bits >> 52) & 0x7ff) as i64 - 1023;
        let fraction = bits & ((1u64 << 52) - 1);
        let sign = if v < 0.0 { "-" } else { "" };
        format!("{sign}0x1.{fraction:013x}p{exponent}")
    }

    proptest::proptest! {
        #[test]
        fn every_int64_reads_back_in_each_base(v in proptest::prelude::any::<i64>()) {
            let m = v.unsigned_abs();
            let sign = if v < 0 { "-" } else { "" };
            for text in [format!("{v}"), format!("{sign}0x{m:x}"), format!("{sign}0{m:o}"), format!("+{v}").replace("+-", "-")] {
                proptest::prop_assert_eq!(strtol_whole(&text), Some(v), "{}", text);
                proptest::prop_assert_eq!(plain(&text), Typed::Integer(v), "{}", text);
            }
        }

        #[test]
        fn every_normal_double_reads_back_decimal_and_hexadecimal(
            bits in proptest::prelude::any::<u64>(),
        ) {
            let v = f64::from_bits(bits);
            proptest::prop_assume!(v.is_normal());
            // Rust prints the shortest text that reads back.
            for text in [format!("{v:e}"), format!("{v:?}")] {
                proptest::prop_assert_eq!(strtod_whole(&text).map(f64::to_bits), Some(bits), "{}", text);
            }
            let hex = hex_text(v);
            proptest::prop_assert_eq!(strtod_whole(&hex).map(f64::to_bits), Some(bits), "{}", hex);
        }

        #[test]
        fn long_hex_mantissas_round_to_nearest(
            top in (1u64 << 52)..(1 << 53),
            rest in proptest::prelude::any::<u128>(),
            tie in proptest::prelude::any::<bool>(),
            zeros in 0usize..40,
        ) {
            // 53 bits (14 hex digits), a point, then 32 hex digits and some
            // zeros: 46 or more digits, past the 31 kept, so the dropped
            // digits and the sticky bit decide, ties included.
            let rest = if tie { 1u128 << 127 } else { rest };
            let text = format!("0x{top:x}.{rest:032x}{}p3", "0".repeat(zeros));
            let half = 1u128 << 127;
            let rounded = match rest.cmp(&half) {
                std::cmp::Ordering::Less => top,
                std::cmp::Ordering::Greater => top + 1,
                std::cmp::Ordering::Equal => top + (top & 1),
            };
            proptest::prop_assert_eq!(strtod_whole(&text), Some(rounded as f64 * 8.0), "{}", text);
        }

        #[test]
        fn no_text_panics_the_parser(text in "[\\[\\]{}:,'\"&*!#|>?\\- \\n\\ta-c0-9.]{0,64}") {
            if let Ok(Some(n)) = parse(&text) {
                fn walk(n: &Node) {
                    match n {
                        Node::Scalar(s) => { let _ = type_scalar(s); }
                        Node::Seq(items) => items.iter().for_each(walk),
                        Node::Map(m) => m.iter().for_each(|(k, v)| { let _ = type_scalar(k); walk(v); }),
                    }
                }
                walk(&n);
            }
        }

        #[test]
        fn no_scalar_text_panics_the_typing(text in "\\PC{0,24}") {
            let _ = plain(&text);
        }
    }
}
