//! The project's one error type. Plain Rust; the pgrx layer maps each kind to a SQLSTATE
//! (`postgres::errors`).

use std::fmt;

/// What went wrong, in the terms a SQL user sees (each maps to one SQLSTATE).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// A parameter outside its domain: wrong array shape, fps <= 0, unknown joint (22023).
    InvalidParameter,
    /// NaN or infinity where a finite number is needed (22000, as pgvector does).
    NotFinite,
    /// A NULL element inside an array (22004).
    NullValue,
    /// Over a documented size limit (54000).
    TooLarge,
    /// Text that does not parse: malformed text input, BVH or ASF/AMC (22P02).
    InvalidText,
    /// Binary input that does not parse (22P03).
    InvalidBinary,
    /// A stored value that does not decode: written by a newer version or damaged (XX001).
    Corrupted,
    /// A name in a mapping or file that is not known (42704).
    UndefinedObject,
    /// A table named by the caller that does not exist (42P01).
    UndefinedTable,
    /// A column named by the caller that the table does not have (42703).
    UndefinedColumn,
    /// A column or value of the wrong type (42804).
    DatatypeMismatch,
    /// Something the call needs is not there yet, such as an active model (55000).
    NotReady,
    /// A number beyond the range of the type it must fit, such as `real` (22003).
    OutOfRange,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MotionError {
    pub kind: ErrorKind,
    pub message: String,
    pub hint: Option<String>,
}

impl MotionError {
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        MotionError {
            kind,
            message: message.into(),
            hint: None,
        }
    }

    pub fn with_hint(mut self, hint: impl Into<String>) -> Self {
        self.hint = Some(hint.into());
        self
    }

    pub fn invalid(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::InvalidParameter, message)
    }

    pub fn text(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::InvalidText, message)
    }
}

impl fmt::Display for MotionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for MotionError {}

pub type Result<T> = std::result::Result<T, MotionError>;

/// Longest token quoted in an error message, in characters.
const QUOTED_CHARS: usize = 40;

/// A token from the input cut to `QUOTED_CHARS` characters, so that an error message stays short.
pub fn short(tok: &str) -> std::borrow::Cow<'_, str> {
    match tok.char_indices().nth(QUOTED_CHARS) {
        Some((cut, _)) => format!("{}...", &tok[..cut]).into(),
        None => tok.into(),
    }
}
