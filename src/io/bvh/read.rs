//! The BVH reader: a line splitter (LF, CRLF, CR), a tokenizer, the hierarchy parser and the
//! frame reader.

use std::fs::File;
use std::io::{self, BufRead, BufReader};
use std::path::Path;

use super::{Bvh, Channel, EndSite, Joint, Skeleton};
use crate::math::{Real, Vec3};

/// Everything that can go wrong reading a BVH file. Each variant names the file and the
/// 1-based line (and column, where a token is at fault), so that `{}` alone says where to look.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BvhError {
    /// The file could not be opened or read.
    #[error("{name}: {source}")]
    Io {
        /// File name or path.
        name: String,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
    /// The first token is not `HIERARCHY`.
    #[error("{name}:{line}:{column}: not a BVH file: it starts with {found:?}, expected HIERARCHY")]
    NotBvh {
        /// File name or path.
        name: String,
        /// Line.
        line: usize,
        /// Column (1-based, in characters).
        column: usize,
        /// What the file starts with.
        found: String,
    },
    /// A keyword written in the wrong case (`hierarchy`, `motion`).
    #[error(
        "{name}:{line}:{column}: keyword {found:?} must be written {expected:?}: BVH keywords are case-sensitive"
    )]
    KeywordCase {
        /// File name or path.
        name: String,
        /// Line.
        line: usize,
        /// Column.
        column: usize,
        /// As written.
        found: String,
        /// As it must be written.
        expected: &'static str,
    },
    /// A token other than the grammar allows here.
    #[error("{name}:{line}:{column}: expected {expected}, found {found:?}")]
    Unexpected {
        /// File name or path.
        name: String,
        /// Line.
        line: usize,
        /// Column.
        column: usize,
        /// What was found.
        found: String,
        /// What the grammar allows.
        expected: String,
    },
    /// The file ends where the grammar needs more.
    #[error("{name}:{line}: the file ends {context}; expected {expected}")]
    UnexpectedEnd {
        /// File name or path.
        name: String,
        /// The last line.
        line: usize,
        /// Where the file ended (`inside joint "LeftLeg" opened at line 12`).
        context: String,
        /// What was expected.
        expected: String,
    },
    /// A `ROOT` or `JOINT` without a name.
    #[error("{name}:{line}: {keyword} without a name")]
    MissingName {
        /// File name or path.
        name: String,
        /// Line.
        line: usize,
        /// `ROOT` or `JOINT`.
        keyword: &'static str,
    },
    /// A number that is not one (`OFFSET`, `Frames:`, `Frame Time:`, a `CHANNELS` count).
    #[error("{name}:{line}:{column}: {what}: {found:?} {reason}")]
    BadNumber {
        /// File name or path.
        name: String,
        /// Line.
        line: usize,
        /// Column.
        column: usize,
        /// What it should be (`OFFSET of joint "Hips"`, `Frames`, …).
        what: String,
        /// As written.
        found: String,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// `CHANNELS n` followed by a different number of channel names on its line.
    #[error(
        "{name}:{line}: joint {joint:?}: CHANNELS {declared} is followed by {found} channel name(s) on its line"
    )]
    ChannelCount {
        /// File name or path.
        name: String,
        /// Line of the `CHANNELS` keyword.
        line: usize,
        /// The joint.
        joint: String,
        /// The count written.
        declared: usize,
        /// The names that follow it on the line.
        found: usize,
    },
    /// A channel name that is none of the six, or one listed twice.
    #[error("{name}:{line}:{column}: joint {joint:?}: {found:?} {reason}")]
    BadChannel {
        /// File name or path.
        name: String,
        /// Line.
        line: usize,
        /// Column.
        column: usize,
        /// The joint.
        joint: String,
        /// As written.
        found: String,
        /// Why (`is not a channel name (Xposition … Zrotation, in any case)`, `is listed twice`).
        reason: &'static str,
    },
    /// A motion value that is not a finite number (`nan`, `inf`, garbage).
    #[error(
        "{name}:{line}:{column}: frame {frame} (0-based), channel {channel} ({joint} {kind}): {found:?} is not a finite number"
    )]
    BadValue {
        /// File name or path.
        name: String,
        /// Line.
        line: usize,
        /// Column.
        column: usize,
        /// The frame (0-based).
        frame: usize,
        /// The channel's index in the frame (0-based).
        channel: usize,
        /// Its joint.
        joint: String,
        /// Its kind (`Xrotation`).
        kind: &'static str,
        /// As written.
        found: String,
    },
    /// The motion ends before the declared number of frames.
    #[error(
        "{name}:{line}: the file declares {declared} frames of {per_frame} values but ends after {complete} complete frame(s){partial}"
    )]
    ShortMotion {
        /// File name or path.
        name: String,
        /// The last line.
        line: usize,
        /// `Frames:`.
        declared: usize,
        /// Values per frame.
        per_frame: usize,
        /// Complete frames read.
        complete: usize,
        /// `" and 17 values of the next"`, or empty.
        partial: String,
    },
    /// Values after the last declared frame.
    #[error(
        "{name}:{line}:{column}: {extra} value(s) after the {declared} declared frames of {per_frame} values ({frames_more}): the Frames count does not match the data"
    )]
    ExtraMotion {
        /// File name or path.
        name: String,
        /// Line of the first extra value.
        line: usize,
        /// Its column.
        column: usize,
        /// `Frames:`.
        declared: usize,
        /// Values per frame.
        per_frame: usize,
        /// How many values follow.
        extra: usize,
        /// `"1 frame more"`, `"2.5 frames more"`.
        frames_more: String,
    },
    /// A line longer than [`MAX_LINE_BYTES`](crate::limits::MAX_LINE_BYTES).
    #[error("{name}:{line}: the line is longer than {limit}, the limit for one line; not read")]
    LineTooLong {
        /// File name or path.
        name: String,
        /// Line.
        line: usize,
        /// The limit, formatted.
        limit: String,
    },
}

/// A streaming BVH reader over any [`BufRead`]: [`Reader::new`] parses the hierarchy and the
/// motion header; each [`Reader::read_frame`] then fills one frame's values (frames may wrap
/// over lines). Values are checked as they are read: a value that is not a finite number, a
/// motion shorter than `Frames:` or values beyond it are errors that name the line, the column,
/// the frame and the channel.
///
/// ```
/// use anatomik::io::bvh::Reader;
/// let text = "HIERARCHY\r\nROOT Pelvis {\r\n OFFSET 0 0 0\r\n CHANNELS 3 Xposition Yposition Zposition\r\n End Site\r\n {\r\n  OFFSET 0 10 0\r\n }\r\n}\r\nMOTION\r\nFrames:2\r\nFrame Time:.5\r\n1 2 3\r\n4 5\r\n6\r\n";
/// let mut r = Reader::new(text.as_bytes(), "p.bvh")?;
/// assert_eq!((r.frames(), r.frame_time()), (2, 0.5));
/// let mut frame = Vec::new();
/// while r.read_frame(&mut frame)? {}
/// assert_eq!(frame, [4.0, 5.0, 6.0]); // the last frame, wrapped over two lines
/// # Ok::<(), anatomik::io::bvh::BvhError>(())
/// ```
#[derive(Debug)]
pub struct Reader<R> {
    inner: R,
    name: String,
    skeleton: Skeleton,
    frames: usize,
    frame_time: Real,
    /// The current line (bytes, without its end).
    buf: Vec<u8>,
    /// 1-based number of the line in `buf`; 0 before the first.
    line: usize,
    /// Cursor into `buf`.
    pos: usize,
    eof: bool,
    frames_read: usize,
    /// Set when the data after the last frame was checked.
    done: bool,
    /// Where each channel belongs: (joint, channel kind), for messages.
    channel_owner: Vec<(usize, Channel)>,
    /// Channels of the joints read so far.
    channels_so_far: usize,
}

/// A token of the current line: its byte range.
#[derive(Clone, Copy, Debug)]
struct Tok {
    start: usize,
    end: usize,
    line: usize,
}

const KEYWORDS: [&str; 7] = [
    "HIERARCHY",
    "ROOT",
    "JOINT",
    "OFFSET",
    "CHANNELS",
    "MOTION",
    "End",
];

impl<R: BufRead> Reader<R> {
    /// Parses the hierarchy and the motion header (`MOTION`, `Frames:`, `Frame Time:`).
    ///
    /// # Errors
    /// [`BvhError`] for anything the grammar (docs/formats.md § BVH) does not allow.
    pub fn new(inner: R, name: impl Into<String>) -> Result<Self, BvhError> {
        let mut r = Reader {
            inner,
            name: name.into(),
            skeleton: Skeleton::default(),
            frames: 0,
            frame_time: 0.0,
            buf: Vec::new(),
            line: 0,
            pos: 0,
            eof: false,
            frames_read: 0,
            done: false,
            channel_owner: Vec::new(),
            channels_so_far: 0,
        };
        r.parse_header()?;
        Ok(r)
    }

    /// The skeleton.
    pub fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    /// The number of frames the file declares (`Frames:`).
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// `Frame Time` (s).
    pub fn frame_time(&self) -> Real {
        self.frame_time
    }

    /// Reads the next frame's values into `frame` (resized to the channel count). Returns
    /// `false` after the last declared frame, once it has checked that nothing but whitespace
    /// follows.
    ///
    /// # Errors
    /// [`BvhError::BadValue`], [`BvhError::ShortMotion`], [`BvhError::ExtraMotion`],
    /// [`BvhError::Io`], [`BvhError::LineTooLong`].
    pub fn read_frame(&mut self, frame: &mut Vec<Real>) -> Result<bool, BvhError> {
        if self.done {
            return Ok(false);
        }
        if self.frames_read == self.frames {
            self.check_trailing()?;
            self.done = true;
            return Ok(false);
        }
        let n = self.channel_owner.len();
        frame.clear();
        frame.reserve(n);
        for k in 0..n {
            let Some(t) = self.next_token()? else {
                return Err(BvhError::ShortMotion {
                    name: self.name.clone(),
                    line: self.line,
                    declared: self.frames,
                    per_frame: n,
                    complete: self.frames_read,
                    partial: if k > 0 {
                        format!(" and {k} value(s) of the next")
                    } else {
                        String::new()
                    },
                });
            };
            let text = &self.buf[t.start..t.end];
            match super::super::trc::parse_bytes(text) {
                Some(v) if v.is_finite() => frame.push(v),
                _ => {
                    let (joint, kind) = self.channel_owner[k];
                    return Err(BvhError::BadValue {
                        name: self.name.clone(),
                        line: t.line,
                        column: self.column(t.start),
                        frame: self.frames_read,
                        channel: k,
                        joint: self.skeleton.joints[joint].name.clone(),
                        kind: kind.name(),
                        found: super::super::trc::snippet(&String::from_utf8_lossy(text)),
                    });
                }
            }
        }
        self.frames_read += 1;
        Ok(true)
    }

    /// Reads the remaining frames into a [`Bvh`].
    ///
    /// # Errors
    /// As [`Reader::read_frame`].
    pub fn into_bvh(mut self) -> Result<Bvh, BvhError> {
        let n = self.skeleton.num_channels();
        // The declared count is only a hint: a wrong one must not allocate gigabytes.
        let mut values = Vec::with_capacity(n.saturating_mul(self.frames).min(1 << 24));
        let mut frame = Vec::with_capacity(n);
        while self.read_frame(&mut frame)? {
            values.extend_from_slice(&frame);
        }
        Ok(Bvh {
            skeleton: std::mem::take(&mut self.skeleton),
            frame_time: self.frame_time,
            frames: self.frames,
            values,
        })
    }

    // ---- lines and tokens ----

    /// Reads the next line into `buf` (LF, CRLF or CR ends). `false` at the end of the file.
    fn next_line(&mut self) -> Result<bool, BvhError> {
        self.buf.clear();
        self.pos = 0;
        if self.eof {
            return Ok(false);
        }
        let limit = crate::limits::MAX_LINE_BYTES as usize;
        let mut any = false;
        loop {
            let chunk = match self.inner.fill_buf() {
                Ok(c) => c,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    return Err(BvhError::Io {
                        name: self.name.clone(),
                        source,
                    });
                }
            };
            if chunk.is_empty() {
                self.eof = true;
                if any {
                    self.line += 1;
                }
                return Ok(any);
            }
            any = true;
            match chunk.iter().position(|&b| b == b'\n' || b == b'\r') {
                Some(i) => {
                    let cr = chunk[i] == b'\r';
                    self.buf.extend_from_slice(&chunk[..i]);
                    self.inner.consume(i + 1);
                    if cr {
                        // CRLF: swallow the LF (possibly at the start of the next chunk).
                        loop {
                            match self.inner.fill_buf() {
                                Ok(c) => {
                                    if c.first() == Some(&b'\n') {
                                        self.inner.consume(1);
                                    }
                                    break;
                                }
                                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                                Err(source) => {
                                    return Err(BvhError::Io {
                                        name: self.name.clone(),
                                        source,
                                    });
                                }
                            }
                        }
                    }
                    self.line += 1;
                    self.check_length(limit)?;
                    if self.line == 1 {
                        self.strip_bom();
                    }
                    return Ok(true);
                }
                None => {
                    let len = chunk.len();
                    self.buf.extend_from_slice(chunk);
                    self.inner.consume(len);
                    if self.buf.len() > limit {
                        self.line += 1;
                        return self.check_length(limit).map(|_| false);
                    }
                }
            }
        }
    }

    fn check_length(&self, limit: usize) -> Result<(), BvhError> {
        if self.buf.len() > limit {
            return Err(BvhError::LineTooLong {
                name: self.name.clone(),
                line: self.line,
                limit: crate::limits::format_bytes(limit as u64),
            });
        }
        Ok(())
    }

    fn strip_bom(&mut self) {
        if self.buf.starts_with(&[0xEF, 0xBB, 0xBF]) {
            self.buf.drain(..3);
        }
    }

    /// The next token, across lines: `{`, `}` or a run of other non-whitespace bytes.
    fn next_token(&mut self) -> Result<Option<Tok>, BvhError> {
        loop {
            while self.pos < self.buf.len() && self.buf[self.pos].is_ascii_whitespace() {
                self.pos += 1;
            }
            if self.pos < self.buf.len() {
                let start = self.pos;
                if matches!(self.buf[start], b'{' | b'}') {
                    self.pos += 1;
                } else {
                    while self.pos < self.buf.len()
                        && !self.buf[self.pos].is_ascii_whitespace()
                        && !matches!(self.buf[self.pos], b'{' | b'}')
                    {
                        self.pos += 1;
                    }
                }
                return Ok(Some(Tok {
                    start,
                    end: self.pos,
                    line: self.line,
                }));
            }
            if !self.next_line()? {
                return Ok(None);
            }
        }
    }

    /// The next token on the current line only.
    fn next_token_on_line(&mut self) -> Option<Tok> {
        while self.pos < self.buf.len() && self.buf[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        if self.pos >= self.buf.len() {
            return None;
        }
        let start = self.pos;
        if matches!(self.buf[start], b'{' | b'}') {
            self.pos += 1;
        } else {
            while self.pos < self.buf.len()
                && !self.buf[self.pos].is_ascii_whitespace()
                && !matches!(self.buf[self.pos], b'{' | b'}')
            {
                self.pos += 1;
            }
        }
        Some(Tok {
            start,
            end: self.pos,
            line: self.line,
        })
    }

    fn text(&self, t: Tok) -> String {
        String::from_utf8_lossy(&self.buf[t.start..t.end]).into_owned()
    }

    fn is(&self, t: Tok, word: &str) -> bool {
        &self.buf[t.start..t.end] == word.as_bytes()
    }

    /// The 1-based character column of byte `at` in the current line.
    fn column(&self, at: usize) -> usize {
        String::from_utf8_lossy(&self.buf[..at.min(self.buf.len())])
            .chars()
            .count()
            + 1
    }

    fn unexpected(&self, t: Tok, expected: impl Into<String>) -> BvhError {
        let found = self.text(t);
        if let Some(k) = KEYWORDS
            .iter()
            .find(|k| k.eq_ignore_ascii_case(&found) && **k != found)
        {
            return BvhError::KeywordCase {
                name: self.name.clone(),
                line: t.line,
                column: self.column(t.start),
                found,
                expected: k,
            };
        }
        BvhError::Unexpected {
            name: self.name.clone(),
            line: t.line,
            column: self.column(t.start),
            found: super::super::trc::snippet(&found),
            expected: expected.into(),
        }
    }

    fn end(&self, context: impl Into<String>, expected: impl Into<String>) -> BvhError {
        BvhError::UnexpectedEnd {
            name: self.name.clone(),
            line: self.line,
            context: context.into(),
            expected: expected.into(),
        }
    }

    /// The next token, which must exist.
    fn need(&mut self, context: &str, expected: &str) -> Result<Tok, BvhError> {
        self.next_token()?
            .ok_or_else(|| self.end(context.to_string(), expected.to_string()))
    }

    /// The next token, which must be `word`.
    fn expect(&mut self, word: &str, context: &str) -> Result<Tok, BvhError> {
        let t = self.need(context, word)?;
        if !self.is(t, word) {
            return Err(self.unexpected(t, format!("{word:?}")));
        }
        Ok(t)
    }

    /// A number token (finite).
    fn number(&mut self, what: &str, context: &str) -> Result<Real, BvhError> {
        let t = self.need(context, what)?;
        let text = &self.buf[t.start..t.end];
        match super::super::trc::parse_bytes(text) {
            Some(v) if v.is_finite() => Ok(v),
            _ => Err(BvhError::BadNumber {
                name: self.name.clone(),
                line: t.line,
                column: self.column(t.start),
                what: what.into(),
                found: super::super::trc::snippet(&self.text(t)),
                reason: "is not a finite number",
            }),
        }
    }

    // ---- the grammar ----

    fn parse_header(&mut self) -> Result<(), BvhError> {
        let Some(t) = self.next_token()? else {
            return Err(self.end("before any content (an empty file)", "HIERARCHY"));
        };
        if !self.is(t, "HIERARCHY") {
            let found = self.text(t);
            if found.eq_ignore_ascii_case("HIERARCHY") {
                return Err(self.unexpected(t, "HIERARCHY"));
            }
            return Err(BvhError::NotBvh {
                name: self.name.clone(),
                line: t.line,
                column: self.column(t.start),
                found: super::super::trc::snippet(&found),
            });
        }
        let t = self.need("after HIERARCHY", "ROOT")?;
        if !self.is(t, "ROOT") {
            return Err(self.unexpected(t, "ROOT"));
        }
        self.open_joint(None, t)?;
        // Joints still open; the last is the current one.
        let mut open: Vec<usize> = vec![0];
        while let Some(&j) = open.last() {
            let ctx = format!(
                "inside joint {:?} opened at line {}",
                self.skeleton.joints[j].name, self.skeleton.joints[j].line
            );
            let t = self.need(&ctx, "JOINT, End Site or }")?;
            if self.is(t, "JOINT") {
                let k = self.open_joint(Some(j), t)?;
                open.push(k);
            } else if self.is(t, "End") {
                self.end_site(j, t)?;
            } else if self.is(t, "}") {
                open.pop();
            } else if self.is(t, "ROOT") {
                return Err(self.unexpected(t, "JOINT, End Site or } (one ROOT per file)"));
            } else {
                return Err(self.unexpected(t, "JOINT, End Site or }"));
            }
        }
        let t = self.need("after the hierarchy", "MOTION")?;
        if !self.is(t, "MOTION") {
            if self.is(t, "ROOT") {
                return Err(
                    self.unexpected(t, "MOTION (files with several ROOTs are not supported)")
                );
            }
            return Err(self.unexpected(t, "MOTION"));
        }
        self.frames = self.frames_field()?;
        self.frame_time = self.frame_time_field()?;
        self.channel_owner = self
            .skeleton
            .joints
            .iter()
            .enumerate()
            .flat_map(|(i, j)| j.channels.iter().map(move |&c| (i, c)))
            .collect();
        Ok(())
    }

    /// `Frames: N`, `Frames:N`, `Frames :N`: a non-negative integer.
    fn frames_field(&mut self) -> Result<usize, BvhError> {
        let expected = "Frames:";
        let t = self.need("after MOTION", expected)?;
        let text = self.text(t);
        if !text.starts_with("Frames") {
            return Err(self.unexpected(t, format!("{expected:?}")));
        }
        let rest = text["Frames".len()..].to_string();
        let (value, vt) = self.after_colon(&rest, t, expected)?;
        let bad = |reason| BvhError::BadNumber {
            name: self.name.clone(),
            line: vt.line,
            column: self.column(vt.start),
            what: "Frames".into(),
            found: super::super::trc::snippet(&value),
            reason,
        };
        value
            .parse::<usize>()
            .map_err(|_| bad("is not a number of frames (a whole number ≥ 0)"))
    }

    /// The value after a `:` that ends `rest` (the rest of the keyword token) or starts the
    /// next token(s): `Frames: 5`, `Frames:5`, `Frames :5`, `Frames : 5`.
    fn after_colon(
        &mut self,
        rest: &str,
        t: Tok,
        expected: &str,
    ) -> Result<(String, Tok), BvhError> {
        let ctx = "in the motion header";
        let rest = match rest.strip_prefix(':') {
            Some(r) => r.to_string(),
            None if rest.is_empty() => {
                let c = self.need(ctx, expected)?;
                let ct = self.text(c);
                match ct.strip_prefix(':') {
                    Some(r) => {
                        if r.is_empty() {
                            let v = self.need(ctx, "a number")?;
                            return Ok((self.text(v), v));
                        }
                        return Ok((r.to_string(), c));
                    }
                    None => return Err(self.unexpected(c, format!("{expected:?}"))),
                }
            }
            None => return Err(self.unexpected(t, format!("{expected:?}"))),
        };
        if rest.is_empty() {
            let v = self.need(ctx, "a number")?;
            Ok((self.text(v), v))
        } else {
            Ok((rest, t))
        }
    }

    fn frame_time_field(&mut self) -> Result<Real, BvhError> {
        let t = self.need("after Frames", "Frame Time:")?;
        if !self.is(t, "Frame") {
            return Err(self.unexpected(t, "\"Frame Time:\""));
        }
        let t = self.need("after Frame", "Time:")?;
        let text = self.text(t);
        if !text.starts_with("Time") {
            return Err(self.unexpected(t, "\"Frame Time:\""));
        }
        let (value, vt) = self.after_colon(&text[4..], t, "Frame Time:")?;
        let bad = |reason| BvhError::BadNumber {
            name: self.name.clone(),
            line: vt.line,
            column: self.column(vt.start),
            what: "Frame Time".into(),
            found: super::super::trc::snippet(&value),
            reason,
        };
        match super::super::trc::parse_number(&value) {
            Some(v) if v.is_finite() && v > 0.0 => Ok(v),
            Some(_) => Err(bad("must be a finite number of seconds > 0")),
            None => Err(bad("is not a number of seconds")),
        }
    }

    /// After `ROOT`/`JOINT` (token `kw`): the name (the rest of the line, up to a `{`), `{`,
    /// `OFFSET x y z`, `CHANNELS n …` (optional). Returns the new joint's index.
    fn open_joint(&mut self, parent: Option<usize>, kw: Tok) -> Result<usize, BvhError> {
        let keyword = if parent.is_some() { "JOINT" } else { "ROOT" };
        let rest = &self.buf[kw.end..];
        let (name_bytes, brace) = match rest.iter().position(|&b| b == b'{') {
            Some(i) => (&rest[..i], true),
            None => (rest, false),
        };
        let name = String::from_utf8_lossy(name_bytes).trim().to_string();
        if name.is_empty() {
            return Err(BvhError::MissingName {
                name: self.name.clone(),
                line: kw.line,
                keyword,
            });
        }
        let line = kw.line;
        // Skip the name (and the brace, when on this line).
        self.pos = kw.end + name_bytes.len() + usize::from(brace);
        let ctx = format!("inside joint {name:?} opened at line {line}");
        if !brace {
            self.expect("{", &ctx)?;
        }
        self.expect("OFFSET", &ctx)?;
        let what = format!("OFFSET of joint {name:?}");
        let offset = Vec3::new(
            self.number(&what, &ctx)?,
            self.number(&what, &ctx)?,
            self.number(&what, &ctx)?,
        );
        let first_channel = self.channels_so_far;
        let mut joint = Joint {
            name,
            parent,
            offset,
            channels: Vec::new(),
            first_channel,
            line,
        };
        // CHANNELS is optional (a joint without channels has count 0).
        let t = self.need(&ctx, "CHANNELS, JOINT, End Site or }")?;
        if self.is(t, "CHANNELS") {
            self.channels(&mut joint, t)?;
        } else {
            // Not ours: the caller's loop reads it again (the token is on the current line).
            self.pos = t.start;
        }
        self.channels_so_far += joint.channels.len();
        self.skeleton.joints.push(joint);
        Ok(self.skeleton.joints.len() - 1)
    }

    /// `CHANNELS n name…`: the names on the keyword's line.
    fn channels(&mut self, joint: &mut Joint, kw: Tok) -> Result<(), BvhError> {
        let ctx = format!("in the CHANNELS of joint {:?}", joint.name);
        let t = self.need(&ctx, "the channel count")?;
        let text = self.text(t);
        let declared = match text.parse::<usize>() {
            Ok(n) if n <= 6 => n,
            _ => {
                return Err(BvhError::BadNumber {
                    name: self.name.clone(),
                    line: t.line,
                    column: self.column(t.start),
                    what: format!("CHANNELS count of joint {:?}", joint.name),
                    found: super::super::trc::snippet(&text),
                    reason: "is not a channel count (0 to 6)",
                });
            }
        };
        let mut names = Vec::new();
        if t.line == kw.line {
            while let Some(c) = self.next_token_on_line() {
                if matches!(self.buf[c.start], b'{' | b'}') {
                    self.pos = c.start;
                    break;
                }
                names.push(c);
            }
        }
        if names.len() != declared {
            return Err(BvhError::ChannelCount {
                name: self.name.clone(),
                line: kw.line,
                joint: joint.name.clone(),
                declared,
                found: names.len(),
            });
        }
        for c in names {
            let text = self.text(c);
            let bad = |reason| BvhError::BadChannel {
                name: self.name.clone(),
                line: c.line,
                column: self.column(c.start),
                joint: joint.name.clone(),
                found: super::super::trc::snippet(&text),
                reason,
            };
            let Some(ch) = Channel::parse(&text) else {
                return Err(bad(
                    "is not a channel name (Xposition … Zrotation, in any case)",
                ));
            };
            if joint.channels.contains(&ch) {
                return Err(bad("is listed twice"));
            }
            joint.channels.push(ch);
        }
        Ok(())
    }

    /// `End Site { OFFSET x y z }` after the token `End`.
    fn end_site(&mut self, parent: usize, kw: Tok) -> Result<(), BvhError> {
        let ctx = format!(
            "inside the End Site of joint {:?}",
            self.skeleton.joints[parent].name
        );
        let t = self.need(&ctx, "Site")?;
        if !self.is(t, "Site") {
            return Err(self.unexpected(t, "\"Site\" (End Site)"));
        }
        // Some exporters name the End Site: ignore the rest of the line up to a `{`.
        let brace = match self.buf[self.pos..].iter().position(|&b| b == b'{') {
            Some(i) => {
                self.pos += i + 1;
                true
            }
            None => {
                self.pos = self.buf.len();
                false
            }
        };
        if !brace {
            self.expect("{", &ctx)?;
        }
        self.expect("OFFSET", &ctx)?;
        let what = format!(
            "End Site OFFSET of joint {:?}",
            self.skeleton.joints[parent].name
        );
        let offset = Vec3::new(
            self.number(&what, &ctx)?,
            self.number(&what, &ctx)?,
            self.number(&what, &ctx)?,
        );
        self.expect("}", &ctx)?;
        self.skeleton.end_sites.push(EndSite {
            parent,
            offset,
            line: kw.line,
        });
        Ok(())
    }

    /// After the last frame: only whitespace may follow.
    fn check_trailing(&mut self) -> Result<(), BvhError> {
        let Some(first) = self.next_token()? else {
            return Ok(());
        };
        let (line, column) = (first.line, self.column(first.start));
        let mut extra = 1usize;
        while self.next_token()?.is_some() {
            extra += 1;
        }
        let per_frame = self.channel_owner.len();
        let frames_more = if per_frame == 0 {
            "with no channel to hold them".to_string()
        } else if extra.is_multiple_of(per_frame) {
            let k = extra / per_frame;
            format!("{k} frame{} more", if k == 1 { "" } else { "s" })
        } else {
            format!("{:.2} frames more", extra as Real / per_frame as Real)
        };
        Err(BvhError::ExtraMotion {
            name: self.name.clone(),
            line,
            column,
            declared: self.frames,
            per_frame,
            extra,
            frames_more,
        })
    }
}

/// Reads a whole BVH file.
///
/// # Errors
/// [`BvhError`], naming the file, the line and the column.
pub fn read_bvh(path: &Path) -> Result<Bvh, BvhError> {
    let name = path.display().to_string();
    let file = File::open(path).map_err(|source| BvhError::Io {
        name: name.clone(),
        source,
    })?;
    read_bvh_from(BufReader::with_capacity(1 << 16, file), &name)
}

/// Reads a whole BVH file from `inner`; `name` is used in messages only.
///
/// # Errors
/// [`BvhError`], naming the file, the line and the column.
pub fn read_bvh_from<R: BufRead>(inner: R, name: &str) -> Result<Bvh, BvhError> {
    Reader::new(inner, name)?.into_bvh()
}
